"""Importing the parts of crowdzoo that need an optional extra, with the install hint when it is missing."""

from __future__ import annotations

import importlib

TRAIN_PACKAGES = ("torch", "stable_baselines3", "rsl_rl", "tensordict")


def require(module: str, hint: str):
    """Import `module` (e.g. "torch"); when it is not installed, a ModuleNotFoundError that says `hint`."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - the train extra is installed wherever tests run
        raise ModuleNotFoundError(hint) from exc


def import_train_module(module: str, what: str):
    """Import `module`; if a training dependency is missing, say which and how to install it."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name in TRAIN_PACKAGES:
            raise ModuleNotFoundError(
                f'{what} needs the train extra ({exc.name} is missing): pip install "crowdzoo[train]"'
            ) from exc
        raise

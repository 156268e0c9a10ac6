"""One protocol for robot policies, and the registry `crowdzoo eval --policy NAME` reads.

A robot policy maps a batch of robot observations (`crowdzoo.core.observation`, robot frame) to unicycle
controls. It sees only the observation, never the world's internals, so the same object runs in the kinematic
world, in the MuJoCo backend and on a real robot.
"""

from __future__ import annotations

from typing import Callable, Protocol

import numpy as np


class RobotPolicy(Protocol):
    name: str

    def reset(self, env_ids: np.ndarray | None = None) -> None:
        """Forget any internal state of the given envs (all when None): a new episode starts there."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Controls for a batch. obs: (B, 6 + 5K) float32 -> (B, 2) (v m/s, ω rad/s)."""


_REGISTRY: dict[str, Callable[..., RobotPolicy]] = {}


def register(name: str):
    def deco(factory):
        _REGISTRY[name] = factory
        return factory

    return deco


def policy_names() -> list[str]:
    _load_builtin()
    return sorted(_REGISTRY)


def make_policy(name: str, **kwargs) -> RobotPolicy:
    """The robot policy registered as `name`; keyword arguments go to its factory."""
    _load_builtin()
    if name not in _REGISTRY:
        raise ValueError(f"unknown policy {name!r}; valid policies are {sorted(_REGISTRY)}")
    return _REGISTRY[name](**kwargs)


def _load_builtin() -> None:
    import importlib

    for mod in ("crowdzoo.policies.baselines", "crowdzoo.policies.mpc_policy"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:  # a policy module not present in this install
            if exc.name != mod:
                raise

"""Checkpoint files: a plain dict of tensors plus JSON-like metadata, tagged with the model kind.

Written by `torch.save` (atomically: next to the destination, then renamed) and read by
`torch.load(weights_only=True)`, so loading never runs pickled code; a missing, corrupt, truncated or mismatched
file gets a one-line error naming it. Every learned method (HiCrowd, SARL, CrowdAttn) reads and writes through
here; it sits below policies and train so both can use it.
"""

from __future__ import annotations

import os
from pathlib import Path

CHECKPOINT_FORMAT = "crowdzoo-checkpoint"
CHECKPOINT_VERSION = 1

TRAIN_EXTRA_HINT = 'checkpoints need torch, in the train extra: pip install "crowdzoo[train]"'


def _torch():
    from crowdzoo._optional import require

    return require("torch", TRAIN_EXTRA_HINT)




def _check_meta(value, where: str = "meta") -> None:
    if value is None or isinstance(value, (bool, int, str)):
        return
    if isinstance(value, float):
        return
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_meta(v, f"{where}[{i}]")
        return
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where} keys must be str, got {k!r}")
            _check_meta(v, f"{where}[{k!r}]")
        return
    raise TypeError(f"{where} holds a {type(value).__name__}; checkpoint metadata must be JSON-like "
                    "(None, bool, int, float, str, list, dict)")


def save_checkpoint(path, state: dict, meta: dict, *, kind: str) -> Path:
    """Write a checkpoint: `state` {name: tensor} and JSON-like `meta`, tagged with `kind` (e.g. "hicrowd").

    The file is written next to its destination and renamed into place, so a crash never leaves half a file.
    Returns the path.
    """
    torch = _torch()
    path = Path(path)
    if not isinstance(state, dict) or not all(isinstance(k, str) and torch.is_tensor(v) for k, v in state.items()):
        raise TypeError("state must be a dict {str: torch.Tensor}")
    _check_meta(meta)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "kind": str(kind),
        "meta": dict(meta),
        "state": {k: v.detach().cpu().contiguous().clone() for k, v in state.items()},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    try:
        torch.save(payload, tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def load_checkpoint(path, *, kind: str, hint: str | None = None) -> tuple[dict, dict]:
    """Read a checkpoint written by `save_checkpoint`; returns (state {name: tensor}, meta).

    Raises:
        FileNotFoundError: no file at `path` (the message names it, plus `hint`, e.g. the command that makes it).
        ValueError: the file is not a readable crowdzoo checkpoint (corrupt, truncated, another format) or holds
            another kind of model; the message names the file.
    """
    torch = _torch()
    path = Path(path)
    extra = f"; {hint}" if hint else ""
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist{extra}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # zip/pickle errors differ by torch version: report them all the same way
        import pickle

        if isinstance(exc, pickle.UnpicklingError):  # torch's message advises weights_only=False: never do that here
            why = "it holds pickled objects, not only tensors and plain data as crowdzoo checkpoints do"
        else:
            first = (str(exc).strip().splitlines() or [""])[0].split(". ")[0][:160]
            why = f"{type(exc).__name__}: {first}"
        raise ValueError(f"checkpoint {path} is corrupt or truncated, or not a crowdzoo torch file ({why}){extra}") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"checkpoint {path} is not a crowdzoo checkpoint (no '{CHECKPOINT_FORMAT}' header){extra}")
    if payload.get("version") != CHECKPOINT_VERSION:
        raise ValueError(f"checkpoint {path} has format version {payload.get('version')!r}; this crowdzoo reads "
                         f"version {CHECKPOINT_VERSION}{extra}")
    if payload.get("kind") != kind:
        raise ValueError(f"checkpoint {path} holds a {payload.get('kind')!r} model, expected {kind!r}{extra}")
    state, meta = payload.get("state"), payload.get("meta")
    if not isinstance(state, dict) or not isinstance(meta, dict) or not all(torch.is_tensor(v) for v in state.values()):
        raise ValueError(f"checkpoint {path} is malformed (state or meta missing){extra}")
    return state, meta

"""A one-line notice before numba compiles crowdzoo's kernels for the first time (about a minute, once).

The kernels are compiled with ``cache=True``, so only the first run on a machine (or after an upgrade) pays for
compilation; without a notice that run looks hung. `first_run_notice` checks the on-disk cache index of a few
core kernels and, when one is missing, prints the notice to stderr.
"""

from __future__ import annotations

import os
import sys

_KERNELS = (
    ("crowdzoo.core.world", "_advance"),
    ("crowdzoo.core.observation", "_observe_kernel"),
    ("crowdzoo.humans.orca", "_orca_batch"),
    ("crowdzoo.control.mpc", "_solve_kernel"),
    ("crowdzoo.humans.reactive", "_fused_step"),
)
"""(module, dispatcher) pairs whose cache stands for the rest."""


def kernels_cached() -> bool:
    """Whether the core kernels have an on-disk numba cache (True when that cannot be told)."""
    import importlib

    for module, name in _KERNELS:
        try:
            index = getattr(importlib.import_module(module), name)._cache._cache_file._index_path
        except Exception:  # noqa: BLE001 - numba internals moved: say nothing rather than break a run
            return True
        if not os.path.exists(index):
            return False
    return True


def first_run_notice(stream=None) -> bool:
    """Print the first-run notice when the kernels are not cached yet; returns whether it printed."""
    if kernels_cached():
        return False
    print("crowdzoo: compiling numba kernels (first run only, about a minute; cached for later runs)",
          file=stream or sys.stderr, flush=True)
    return True

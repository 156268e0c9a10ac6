"""Shared test fixtures: data locations, and one torch thread (two ran up to 50× slower on 2 cores)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"

# tests/rllib needs ray[rllib], which pins gymnasium 1.2.2: it runs in its own venv (.ci/run, docs/rllib.md)
# as `pytest tests/rllib`; the main run does not collect it.
collect_ignore = ["rllib"]

try:  # torch is optional (the `train` extra)
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass


def _require_data() -> bool:
    return os.environ.get("CROWDZOO_REQUIRE_DATA", "") not in ("", "0")


def find_eth_ucy() -> Path | None:
    cand = os.environ.get("CROWDZOO_DATA")
    for p in ([Path(cand)] if cand else []) + [SHARED / "data" / "eth_ucy"]:
        if (p / "raw" / "all_data").is_dir():
            return p
    return None


@pytest.fixture(scope="session")
def eth_ucy_dir() -> Path:
    """The ETH-UCY folder; skips (or fails, with CROWDZOO_REQUIRE_DATA=1 as in CI) when there is none."""
    p = find_eth_ucy()
    if p is None:
        msg = ("ETH-UCY data not found: set CROWDZOO_DATA to a folder with raw/all_data/*.txt "
               "(the Social-GAN datasets.zip layout)")
        if _require_data():
            pytest.fail(msg)
        pytest.skip(msg)
    return p

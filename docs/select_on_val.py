"""Evaluate the candidates of every choice on the validation split and write their results to docs/results/val/.

The selection protocol of `docs/results.md`: constants, cost presets, checkpoints and recipes are compared here, on
val; the test set is evaluated once, for the shipped methods. Candidates:

* every HiCrowd checkpoint under ``policies/hicrowd/`` (and ``ablations/``) on its own dataset and setting, the map
  scenarios included;
* the six MPC presets (where the MPC aims × its cost) on every obstacle-free dataset and setting;
* every SARL and CrowdAttn checkpoint under ``policies/<method>/`` (and ``ablations/``): their training seeds.

Usage::

    CROWDZOO_DATA=/path/to/eth_ucy python docs/select_on_val.py [--only SUBSTRING] [--force]

A result that exists is kept unless ``--force``. `docs/tables.py` reads the files to rank the candidates.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "docs" / "results" / "val"
SETTINGS = [(d, s) for d in ("synthetic", "eth_ucy") for s in ("online", "offline")]
MAP_SETTINGS = [(d, s) for d in ("corridor", "doorway", "junction", "room") for s in ("online", "offline")]
"""The map scenarios' settings, where only trained checkpoints are candidates (their seeds)."""
MPC_PRESETS = ("mpc", "mpc-nearest", "mpc-carrot", "mpc-margin", "mpc-lookahead", "mpc-plan")


def candidates() -> list[tuple[str, list[str]]]:
    """(result file stem, crowdzoo eval arguments) of every candidate."""
    out = []
    for dataset, setting in SETTINGS:
        for name in MPC_PRESETS:
            out.append((f"{name}_{dataset}_{setting}",
                        ["--policy", name, "--dataset", dataset, "--setting", setting]))
    for path in sorted((REPO / "policies" / "hicrowd").rglob("*.pt")):
        stem = path.stem
        for dataset, setting in SETTINGS + MAP_SETTINGS:
            prefix = f"{dataset}_{setting}"
            if stem == prefix or stem.startswith(prefix + "_"):
                # the recommended file is "hicrowd"; an ablation is named by its options
                name = "hicrowd" if stem == prefix else "hicrowd-" + stem[len(prefix) + 1:]
                out.append((f"{name}_{dataset}_{setting}",
                            ["--policy", "hicrowd", "--checkpoint", str(path.relative_to(REPO)), "--dataset",
                             dataset, "--setting", setting]))
    for method in ("sarl", "crowdattn"):
        for path in sorted((REPO / "policies" / method).rglob("*.pt")):
            stem = path.stem
            for dataset, setting in SETTINGS:
                prefix = f"{dataset}_{setting}"
                if stem == prefix or stem.startswith(prefix + "_"):
                    name = method if stem == prefix else f"{method}-" + stem[len(prefix) + 1:]
                    out.append((f"{name}_{dataset}_{setting}",
                                ["--policy", method, "--checkpoint", str(path.relative_to(REPO)), "--dataset",
                                 dataset, "--setting", setting]))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default=None, help="only candidates whose file stem contains this")
    ap.add_argument("--force", action="store_true", help="re-run candidates whose result exists")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(REPO))
    import torch

    from crowdzoo.cli import main as cli

    torch.set_num_threads(1)
    OUT.mkdir(parents=True, exist_ok=True)
    for stem, cmd in candidates():
        if args.only and args.only not in stem:
            continue
        path = OUT / f"{stem}.json"
        if path.exists() and not args.force:
            continue
        t0 = time.perf_counter()
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            rc = cli(["eval", *cmd, "--split", "val", "--quiet", "--json", str(path)])
        print(f"{stem}: rc {rc}, {time.perf_counter() - t0:.0f} s", flush=True)
        if rc:
            print(buf.getvalue(), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

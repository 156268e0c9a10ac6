"""Write docs/results/*.json anew: each result file's evaluation, on its whole test set, with the current code.

Each file names the run that writes it (policy, dataset, setting, backend, robot, checkpoint, episodes; see
`benchmarks/reproduce_results.py`, whose command line this reuses). This is the one test pass of the shipped
methods that `docs/results.md` reports: run it after a change that may change results, never to choose anything
(choices are made on val: `docs/select_on_val.py`). Beside each JSON it keeps what ``crowdzoo eval`` printed
(``.txt``). Then `python docs/tables.py` rewrites the tables.

Usage::

    CROWDZOO_DATA=/path/to/eth_ucy MUJOCO_GL=egl python docs/run_results.py [--only SUBSTRING] [--skip-mujoco]
        [--episodes N]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "docs" / "results"


def _reproduce():
    spec = importlib.util.spec_from_file_location("reproduce_results", REPO / "benchmarks" / "reproduce_results.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default=None, help="only files whose name contains this")
    ap.add_argument("--skip-mujoco", action="store_true", help="leave out the MuJoCo-backend files")
    ap.add_argument("--episodes", type=int, default=None,
                    help="test episodes to run (default: the count each file records)")
    args = ap.parse_args(argv)
    repro = _reproduce()
    repro._setup_environment()
    import torch

    from crowdzoo.cli import main as cli

    torch.set_num_threads(1)
    failed = 0
    for path in repro.result_files(RESULTS, args.only):
        meta = json.loads(path.read_text())
        if args.skip_mujoco and meta.get("backend") == "mujoco":
            continue
        t0 = time.perf_counter()
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            episodes = args.episodes or int(meta.get("episodes", len(meta["records"])))
            rc = cli(repro.eval_argv(meta, episodes, path))
        failed += rc != 0
        path.with_suffix(".txt").write_text(out.getvalue().replace(str(REPO) + "/", ""))
        print(f"{path.name}: rc {rc}, {time.perf_counter() - t0:.0f} s", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

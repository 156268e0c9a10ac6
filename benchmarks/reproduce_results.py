"""Re-evaluate every method behind ``docs/results/*.json`` and check its per-episode records are identical.

Each result file (``reachability_*.json`` excepted: it has no per-episode records) names the run that wrote it:
policy, dataset, setting, backend, robot (``paper`` when absent), checkpoint (relative to the repository root;
null or absent means the policy's default weights) and the number of episodes. For every file this script runs
the same evaluation again through the command line's ``eval`` sub-command, in this process::

    crowdzoo eval --policy P --dataset D --setting S --backend B --robot R [--checkpoint C] \
        --episodes N --json TMP --quiet

and compares the first N records of the file with the new ones field by field, exactly: the file's keys (a newer
crowdzoo may add fields), same types,
floats equal bit for bit after the JSON round trip (NaN equals NaN). It prints one row per file (``identical``,
or the first differing episode and field with both values), then ``K of M result files reproduce on their first
N episodes``, and exits 1 when any file differs or fails to run.

Run it from anywhere (it evaluates the ``crowdzoo`` of the tree it lives in)::

    python benchmarks/reproduce_results.py --episodes 50            # every file, first 50 episodes each
    python benchmarks/reproduce_results.py --only mpc_synthetic     # only files whose name contains this
    python benchmarks/reproduce_results.py --skip-mujoco            # leave out the MuJoCo-backend files
    python benchmarks/reproduce_results.py --list                   # what would run, and the commands

ETH-UCY files need the data: ``$CROWDZOO_DATA``, else ``../shared/data/eth_ucy`` beside the repository when it
exists. MuJoCo files render nothing but need a GL backend: ``MUJOCO_GL=egl`` is set when unset. With
``--subprocess`` each file runs in a fresh ``python -m crowdzoo.cli`` instead (slower; rules out state carried
between runs in one process).

Note: with N below the evaluator's batch (``--num-envs``, 16) the episodes run in a smaller batch than when the
files were written, and a policy whose float32 arithmetic depends on the batch size (CrowdAttn today) can then
differ in the last bits (e.g. ``--episodes 3``); N >= 16 runs them in the same batch shape. The check is exact
on purpose for the kinematic world. A MuJoCo file written on another machine or MuJoCo build differs in the last
bits of its path_length/min_distance (measured: up to 3e-8 m) while every outcome and step count agrees, so a
MuJoCo file whose strings and integers are identical and whose floats agree within `MUJOCO_ATOL` reads
``identical up to the MuJoCo build`` and counts as reproduced; ``--exact-mujoco`` holds it to bit equality too.

The comparison is importable: ``compare_file(path, episodes) -> Result`` and ``compare_records(old, new, n)``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# Run as a script, this folder is sys.path[0], and its mujoco.py (the MuJoCo benchmark) would shadow the mujoco
# package: drop it.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
RESULTS_DIR = REPO / "docs" / "results"
DEFAULT_DATA = REPO.parent / "shared" / "data" / "eth_ucy"
DEFAULT_EPISODES = 50


@dataclass
class Result:
    """The outcome for one result file."""

    file: str
    policy: str
    backend: str
    episodes: int  # records compared
    status: str  # "identical", "differs", "error" or "skipped"
    detail: str = ""  # the first difference, the error, or why skipped
    seconds: float = 0.0

    @property
    def identical(self) -> bool:
        return self.status in ("identical", "identical up to the MuJoCo build")


def _setup_environment() -> None:
    """ETH-UCY folder and MuJoCo GL backend defaults; this tree's `crowdzoo` first on the path."""
    if not os.environ.get("CROWDZOO_DATA") and DEFAULT_DATA.is_dir():
        os.environ["CROWDZOO_DATA"] = str(DEFAULT_DATA)
    os.environ.setdefault("MUJOCO_GL", "egl")
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))


def result_files(results_dir: Path = RESULTS_DIR, only: str | None = None) -> list[Path]:
    """The result JSONs with per-episode records (not reachability_*), sorted, filtered by `only`."""
    out = []
    for p in sorted(Path(results_dir).glob("*.json")):
        if p.name.startswith("reachability_"):
            continue
        if only and only not in p.name:
            continue
        out.append(p)
    return out


def eval_argv(meta: dict, episodes: int, json_out: str | Path) -> list[str]:
    """The `crowdzoo eval` arguments that re-run the evaluation described by a result file's `meta`."""
    argv = ["eval", "--policy", str(meta["policy"]), "--dataset", str(meta["dataset"]),
            "--setting", str(meta["setting"]), "--backend", str(meta["backend"]),
            "--robot", str(meta.get("robot") or "paper")]
    ckpt = meta.get("checkpoint")
    if ckpt:
        p = Path(ckpt)
        argv += ["--checkpoint", str(p if p.is_absolute() else REPO / p)]
    argv += ["--episodes", str(int(episodes)), "--json", str(json_out), "--quiet"]
    return argv


def _float_bits(x: float) -> bytes:
    return struct.pack("<d", x)


MUJOCO_ATOL = 1e-6
"""Absolute tolerance (m, s) on the floats of MuJoCo-backend records: MuJoCo builds differ in their last bits."""


def _same(a, b, atol: float = 0.0) -> bool:
    """Equality of JSON values: same types; floats bit for bit, or within `atol` when it is > 0 (NaN equals NaN);
    containers recursively."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        if math.isnan(a) and math.isnan(b):
            return True
        if atol > 0 and math.isfinite(a) and math.isfinite(b):
            return abs(a - b) <= atol
        return _float_bits(a) == _float_bits(b)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k], atol) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y, atol) for x, y in zip(a, b))
    return a == b


_MISSING = object()


def compare_records(old: list[dict], new: list[dict], n: int, atol: float = 0.0) -> str | None:
    """None when the first `n` records agree (exactly, or floats within `atol`), else the first difference. Only
    the fields the file's records hold are compared: a newer crowdzoo may record more per episode."""
    if len(old) < n or len(new) < n:
        return f"records: expected {n}, file has {len(old)}, new run has {len(new)}"
    for i in range(n):
        a, b = old[i], new[i]
        if isinstance(a, dict) and isinstance(b, dict):
            b = {k: v for k, v in b.items() if k in a}
        if _same(a, b, atol):
            continue
        name = a.get("episode", b.get("episode", "?")) if isinstance(a, dict) else "?"
        if not (isinstance(a, dict) and isinstance(b, dict)):
            return f"episode {i}: record {repr(a)} != {repr(b)}"
        for key in list(a) + [k for k in b if k not in a]:
            va, vb = a.get(key, _MISSING), b.get(key, _MISSING)
            if va is _MISSING or vb is _MISSING or not _same(va, vb, atol):
                sa = "<missing>" if va is _MISSING else repr(va)
                sb = "<missing>" if vb is _MISSING else repr(vb)
                rel = ""
                if isinstance(va, float) and isinstance(vb, float) and math.isfinite(va) and math.isfinite(vb):
                    rel = f" (relative difference {abs(va - vb) / max(abs(va), abs(vb), 1e-300):.1e})"
                return f"episode {i} ({name}) field {key!r}: file {sa} vs new {sb}{rel}"
        return f"episode {i} ({name}): key order differs"  # pragma: no cover - dict equality ignores order
    return None


def _run_in_process(argv: list[str]) -> tuple[int, str]:
    from crowdzoo.cli import main as cli_main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli_main(argv)
    return int(rc or 0), err.getvalue() + out.getvalue()


def _run_subprocess(argv: list[str]) -> tuple[int, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    proc = subprocess.run([sys.executable, "-m", "crowdzoo.cli", *argv], capture_output=True, text=True,
                          env=env, cwd=REPO)
    return proc.returncode, proc.stderr + proc.stdout


def compare_file(path: str | Path, episodes: int = DEFAULT_EPISODES, *, subprocess_run: bool = False,
                 exact_mujoco: bool = False) -> Result:
    """Re-run the evaluation behind one result JSON and compare its first `episodes` records with the file's
    (exactly; MuJoCo floats within `MUJOCO_ATOL` unless `exact_mujoco`)."""
    _setup_environment()
    path = Path(path)
    t0 = time.perf_counter()
    meta = json.loads(path.read_text())
    policy, backend = str(meta.get("policy", "?")), str(meta.get("backend", "?"))
    if "records" not in meta:
        return Result(path.name, policy, backend, 0, "skipped", "no per-episode records")
    n = min(int(episodes), int(meta.get("episodes", len(meta["records"]))), len(meta["records"]))
    with tempfile.TemporaryDirectory(prefix="crowdzoo_repro_") as tmp:
        out = Path(tmp) / "result.json"
        argv = eval_argv(meta, n, out)
        try:
            rc, log = (_run_subprocess if subprocess_run else _run_in_process)(argv)
        except Exception as exc:  # a crash in one file must not stop the others
            return Result(path.name, policy, backend, n, "error", f"{type(exc).__name__}: {exc}",
                          time.perf_counter() - t0)
        if rc != 0 or not out.is_file():
            tail = " | ".join(log.strip().splitlines()[-3:])
            return Result(path.name, policy, backend, n, "error", f"eval exited {rc}: {tail}",
                          time.perf_counter() - t0)
        new = json.loads(out.read_text())
    diff = compare_records(meta["records"], new.get("records", []), n)
    status = "identical"
    if diff is not None and backend == "mujoco" and not exact_mujoco:
        if compare_records(meta["records"], new.get("records", []), n, atol=MUJOCO_ATOL) is None:
            status, diff = "identical up to the MuJoCo build", f"floats within {MUJOCO_ATOL:g}; exactly: {diff}"
    if diff is not None and status == "identical":
        status = "differs"
    return Result(path.name, policy, backend, n, status, diff or "", time.perf_counter() - t0)


def _row(r: Result, width: int) -> str:
    verdict = r.status if r.status == "identical" else f"{r.status}: {r.detail}"
    if r.status == "identical up to the MuJoCo build":
        verdict = f"{r.status} (floats within {MUJOCO_ATOL:g})"
    return f"{r.file:<{width}}  {r.policy:<12} {r.backend:<9} {r.episodes:>4}  {r.seconds:7.1f}s  {verdict}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=DEFAULT_EPISODES, help="first N episodes of each file (default 50)")
    ap.add_argument("--only", default=None, metavar="SUBSTRING", help="only the files whose name contains this")
    ap.add_argument("--skip-mujoco", action="store_true", help="leave out the files of the MuJoCo backend")
    ap.add_argument("--list", action="store_true", help="list the files and their eval commands; run nothing")
    ap.add_argument("--exact-mujoco", action="store_true", help="hold MuJoCo files to bit equality too")
    ap.add_argument("--subprocess", action="store_true", help="run each eval in a fresh python process")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (default 1: more oversubscribe a small shared machine; the records match)")
    ap.add_argument("--results-dir", type=Path, default=RESULTS_DIR, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    _setup_environment()
    try:  # torch is optional (the learned policies need it)
        import torch

        torch.set_num_threads(args.threads)
    except ImportError:  # pragma: no cover
        pass

    files = result_files(args.results_dir, args.only)
    metas = {p: json.loads(p.read_text()) for p in files}
    skipped = [p for p in files if args.skip_mujoco and metas[p].get("backend") == "mujoco"]
    todo = [p for p in files if p not in skipped]
    if not todo:
        print("no result files match", file=sys.stderr)
        return 1
    width = max(len(p.name) for p in files)
    if args.list:
        for p in files:
            m = metas[p]
            n = min(args.episodes, int(m.get("episodes", len(m["records"]))))
            mark = " (skipped: mujoco)" if p in skipped else ""
            print(f"{p.name:<{width}}  crowdzoo {' '.join(eval_argv(m, n, 'TMP'))}{mark}")
        return 0

    data = os.environ.get("CROWDZOO_DATA", "<unset>")
    print(f"reproducing {len(todo)} result files on their first {args.episodes} episodes "
          f"(CROWDZOO_DATA={data}, MUJOCO_GL={os.environ.get('MUJOCO_GL')})"
          + (f"; {len(skipped)} MuJoCo files skipped" if skipped else ""))
    print(f"{'file':<{width}}  {'policy':<12} {'backend':<9} {'N':>4}  {'time':>8}  result")
    t0 = time.perf_counter()
    results = []
    for p in todo:
        r = compare_file(p, args.episodes, subprocess_run=args.subprocess, exact_mujoco=args.exact_mujoco)
        results.append(r)
        print(_row(r, width), flush=True)
    ok = sum(r.identical for r in results)
    print(f"{ok} of {len(results)} result files reproduce on their first {args.episodes} episodes "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0 if ok == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())

"""The benchmark grid behind ``docs/results.md``, resumable, in one process or as Ray tasks: ``crowdzoo benchmark``.

The grid is the one `docs/run_results.py` evaluates: one cell per result file ``docs/results/*.json``
(``reachability_*`` excepted, as in `benchmarks/reproduce_results.py`), each file naming the run that wrote it
(policy, dataset, setting, backend, robot, checkpoint, episodes). A cell runs exactly ``crowdzoo eval ... --json``
for that run (`Cell.eval_argv`), so its JSON is what the command line writes, plus a ``"benchmark"`` entry: the
cell's key and its cost in seconds.

Resuming: a cell whose output JSON already holds the current key is skipped. The key (`cell_key`) is what the
records depend on: the eval arguments, the policy's checkpoint (sha256 of the file), the data (ETH-UCY: the
manifest version and the sha256 of the shipped manifest and of the raw data folder) and the code (crowdzoo's
version and a sha256 of the package's ``.py`` sources; MuJoCo cells add the MJCF assets). Any change reruns the
cell; nothing else does.

Running: ``workers=1`` without ``address`` runs the cells one after another in this process; otherwise each cell
is one Ray task of one CPU (a local cluster of ``workers`` CPUs is started and shut down, or the cluster at
``address``, or an already initialised one, is used). The task returns the JSON and the printed tables; only the
driver writes files, so the workers need the package, the checkpoints and the data but no shared folder. The
records equal the single-process run's, because every cell is the same `crowdzoo.eval.runner.evaluate` call.

How the cell is evaluated is given by the caller (``run_cell(argv) -> (json dict, printed text)``; the command line
passes its own ``eval``), since `eval` does not import `cli`.
"""

from __future__ import annotations

import hashlib
import heapq
import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from crowdzoo.cache import sha256_files, source_hash

REPO = Path(__file__).resolve().parents[2]
"""The source checkout this package lives in (its docs/ and policies/ when run from one)."""
RESULTS = REPO / "docs" / "results"
"""The result files that define the grid and receive the test-split run."""
SPLITS = ("val", "test")

RunCell = Callable[[list[str]], "tuple[dict, str]"]


@dataclass(frozen=True)
class Cell:
    """One evaluation of the grid: a result file's run (``docs/results/<name>.json``)."""

    name: str
    """The result file's stem, e.g. ``sarl_synthetic_online``."""
    policy: str
    dataset: str
    setting: str
    backend: str
    robot: str
    checkpoint: str | None
    """As the file records it (repository-relative), None for the policy's default weights or none."""
    episodes: int

    def eval_argv(self, split: str, json_out: str | Path, episodes: int | None = None,
                  data_dir: str | Path | None = None) -> list[str]:
        """The ``crowdzoo eval`` arguments of this cell (those of `benchmarks/reproduce_results.eval_argv`, with
        the split), writing its JSON to `json_out`."""
        argv = ["eval", "--policy", self.policy, "--dataset", self.dataset, "--setting", self.setting,
                "--backend", self.backend, "--robot", self.robot]
        path = self.checkpoint_path()
        if self.checkpoint:
            argv += ["--checkpoint", str(path)]
        n = self.episodes if episodes is None else min(int(episodes), self.episodes)
        argv += ["--data-dir", str(data_dir)] if data_dir is not None else []
        return argv + ["--split", split, "--episodes", str(n), "--json", str(json_out), "--quiet"]

    def checkpoint_path(self) -> Path | None:
        """The weights this cell loads: its recorded checkpoint, else ``policies/<policy>/<dataset>_<setting>.pt``
        when that file exists (the learned policies' default), else None (a policy without weights)."""
        if self.checkpoint:
            p = Path(self.checkpoint)
            return p if p.is_absolute() else REPO / p
        from crowdzoo.paths import policies_dir

        p = policies_dir() / self.policy / f"{self.dataset}_{self.setting}.pt"
        return p if p.is_file() else None


def result_files(folder: str | Path = RESULTS, only: Sequence[str] = ()) -> list[Path]:
    """The result JSONs that are cells: ``*.json`` but ``reachability_*``, sorted by name; with `only`, those whose
    name contains one of its substrings. The same files as `benchmarks/reproduce_results.result_files` (a test
    holds them equal), so `docs/run_results.py` and this grid are one list."""
    out = []
    for p in sorted(Path(folder).glob("*.json")):
        if p.name.startswith("reachability_"):
            continue
        if only and not any(s in p.name for s in only):
            continue
        out.append(p)
    return out


def read_cells(folder: str | Path = RESULTS, only: Sequence[str] = ()) -> list[Cell]:
    """The cells of the grid from the result files in `folder` (see `result_files`)."""
    cells = []
    for p in result_files(folder, only):
        m = json.loads(p.read_text())
        cells.append(Cell(name=p.stem, policy=str(m["policy"]), dataset=str(m["dataset"]),
                          setting=str(m["setting"]), backend=str(m.get("backend") or "kinematic"),
                          robot=str(m.get("robot") or "paper"), checkpoint=m.get("checkpoint") or None,
                          episodes=int(m.get("episodes", len(m["records"])))))
    return cells


# ------------------------------------------------------------------------------------------------ keys


_CACHE: dict[tuple, str] = {}


def _folder_hash(folder: Path) -> str:
    key = ("folder", str(folder))
    if key not in _CACHE:
        files = sorted(p for p in folder.rglob("*") if p.is_file() and "__pycache__" not in p.parts)
        _CACHE[key] = sha256_files(files, folder)
    return _CACHE[key]


def _file_hash(path: Path) -> str:
    key = ("file", str(path), path.stat().st_mtime_ns, path.stat().st_size)
    if key not in _CACHE:
        _CACHE[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return _CACHE[key]


def data_version(dataset: str, data_dir: str | Path | None = None) -> dict:
    """What a dataset's episodes depend on beyond the code: ETH-UCY's manifest version and the sha256 of the shipped
    manifest and of the raw data folder; {} for the synthetic set (generated by the code)."""
    if dataset != "eth_ucy":
        return {}
    from crowdzoo.scenarios.data_dir import find_eth_ucy_dir
    from crowdzoo.scenarios.eth_ucy.manifest import MANIFEST_PATH, MANIFEST_VERSION

    return {"manifest_version": MANIFEST_VERSION, "manifest_sha256": _file_hash(Path(MANIFEST_PATH)),
            "data_sha256": _folder_hash(find_eth_ucy_dir(data_dir))}


def cell_key(cell: Cell, split: str, episodes: int | None = None, data_dir: str | Path | None = None) -> dict:
    """Everything the cell's records depend on; an unchanged key means its stored JSON is still its result."""
    import crowdzoo

    ckpt = cell.checkpoint_path()
    key = {"policy": cell.policy, "dataset": cell.dataset, "setting": cell.setting, "backend": cell.backend,
           "robot": cell.robot, "split": split,
           "episodes": cell.episodes if episodes is None else min(int(episodes), cell.episodes),
           "checkpoint_sha256": _file_hash(ckpt) if ckpt is not None else None,
           "data": data_version(cell.dataset, data_dir),
           "code": {"crowdzoo": crowdzoo.__version__, "sources_sha256": source_hash()}}
    if cell.backend == "mujoco":
        from crowdzoo.paths import assets_dir

        key["code"]["assets_sha256"] = _folder_hash(assets_dir())
    return key


def is_done(path: Path, key: dict) -> bool:
    """Whether `path` holds a finished run with this `key`."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("benchmark", {}).get("key") == key and "records" in data


# ------------------------------------------------------------------------------------------------ running


def run_one(run_cell: RunCell, argv: list[str]) -> tuple[dict, str, float]:
    """(eval JSON, printed text, seconds) of one cell, in this process (one torch thread; MuJoCo cells render
    nothing but need a GL back end: ``MUJOCO_GL=egl`` unless set, as `benchmarks/reproduce_results.py` does)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - the rule-based policies need no torch
        pass
    t0 = time.perf_counter()
    data, text = run_cell(argv)
    return data, text, time.perf_counter() - t0


@dataclass
class CellResult:
    cell: Cell
    path: Path
    episodes: int
    seconds: float
    """The cell's cost: measured now, or the stored one of a skipped cell (nan when it has none)."""
    skipped: bool
    error: str | None = None
    """Why the cell failed (its file is left as it was), None when it ran or was up to date."""


@dataclass
class BenchmarkResult:
    cells: list[CellResult]
    wall: float
    """Seconds of the whole call, skipped cells' checks included."""
    workers: int
    ray: bool


def run_benchmark(cells: Sequence[Cell], out: str | Path, run_cell: RunCell, *, split: str = "test",
                  episodes: int | None = None, workers: int = 1, address: str | None = None,
                  force: bool = False, progress: bool = True, data_dir: str | Path | None = None,
                  scratch: str | Path | None = None) -> BenchmarkResult:
    """Run every cell of `cells` whose ``out/<name>.json`` lacks its current key (all with `force`).

    Writes ``<name>.json`` (the eval JSON plus ``"benchmark": {"key", "seconds"}``) and ``<name>.txt`` (what
    ``crowdzoo eval`` printed) into `out`. `run_cell(argv)` evaluates one ``crowdzoo eval`` command line and returns
    its JSON (read from the argv's ``--json`` path) and printed text; `scratch` is where those per-task JSONs go
    (a temporary folder by default; on a cluster a path every worker can write, e.g. /tmp).
    """
    import tempfile

    if split not in SPLITS:
        raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
    if int(workers) < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if episodes is not None and int(episodes) < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    names = [c.name for c in cells]
    if len(set(names)) != len(names):
        raise ValueError("two cells share a name")
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, CellResult] = {}
    todo: list[tuple[Cell, dict]] = []
    for c in cells:
        key = cell_key(c, split, episodes, data_dir)
        path = out / f"{c.name}.json"
        if not force and is_done(path, key):
            stored = json.loads(path.read_text())["benchmark"].get("seconds", float("nan"))
            results[c.name] = CellResult(c, path, key["episodes"], float(stored), True)
        else:
            todo.append((c, key))
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=sum(k["episodes"] for _, k in todo), unit="ep",
                   desc=f"benchmark: {len(todo)} cells" + (f" ({len(results)} up to date)" if results else ""))

    def failed(c: Cell, key: dict, exc: BaseException) -> None:
        results[c.name] = CellResult(c, out / f"{c.name}.json", key["episodes"], float("nan"), False,
                                     f"{type(exc).__name__}: {exc}")
        if bar is not None:
            bar.update(key["episodes"])

    def finish(c: Cell, key: dict, data: dict, text: str, seconds: float) -> None:
        data = dict(data)
        ckpt = data.get("checkpoint")
        if ckpt and Path(ckpt).is_absolute() and Path(ckpt).is_relative_to(REPO):
            data["checkpoint"] = Path(ckpt).relative_to(REPO).as_posix()  # as the committed files record it
        data["benchmark"] = {"key": key, "seconds": round(seconds, 3)}
        path = out / f"{c.name}.json"
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(data, indent=1, allow_nan=True))
        os.replace(tmp, path)  # a cell is either its old file or its new one, never half written
        path.with_suffix(".txt").write_text(text.replace(str(REPO) + "/", ""))
        results[c.name] = CellResult(c, path, key["episodes"], seconds, False)
        if bar is not None:
            bar.update(key["episodes"])
            bar.set_postfix_str(f"{c.name} {seconds:.0f} s")

    use_ray = bool(todo) and (int(workers) > 1 or bool(address))
    if use_ray:
        try:
            import ray
        except ImportError:
            use_ray = False
            print('crowdzoo benchmark: Ray is not installed (pip install "crowdzoo[ray]"): running the cells in '
                  "this process")
    with tempfile.TemporaryDirectory(prefix="crowdzoo_benchmark_", dir=scratch) as tmp:
        argvs = {c.name: c.eval_argv(split, Path(tmp) / f"{c.name}.json", episodes, data_dir) for c, _ in todo}
        try:
            if use_ray:
                from crowdzoo.eval.distributed import ray_cluster

                with ray_cluster(workers, address):
                    task = ray.remote(num_cpus=1)(run_one)
                    # longest first (by episodes), so that the big cells do not start last
                    order = sorted(todo, key=lambda ck: -ck[1]["episodes"])
                    pending = {task.remote(run_cell, argvs[c.name]): (c, k) for c, k in order}
                    while pending:
                        ready, _ = ray.wait(list(pending), num_returns=1)
                        c, k = pending.pop(ready[0])
                        try:
                            done = ray.get(ready[0])
                        except Exception as exc:  # noqa: BLE001 - one failing cell must not stop the grid
                            failed(c, k, exc)
                        else:
                            finish(c, k, *done)
            else:
                for c, k in todo:
                    try:
                        done = run_one(run_cell, argvs[c.name])
                    except Exception as exc:  # noqa: BLE001 - one failing cell must not stop the grid
                        failed(c, k, exc)
                    else:
                        finish(c, k, *done)
        finally:
            if bar is not None:
                bar.close()
    ordered = [results[c.name] for c in cells]
    return BenchmarkResult(ordered, time.perf_counter() - t0, int(workers) if use_ray else 1, use_ray)


# ------------------------------------------------------------------------------------------------ reports


def makespan(costs: Sequence[float], workers: int) -> float:
    """Wall time of `costs` (s) on `workers` one-CPU workers, longest first to the least loaded (LPT; at most 4/3 of
    the best schedule). Bounded below by the longest cell: cells are not split."""
    loads = [0.0] * max(1, int(workers))
    for c in sorted(costs, reverse=True):
        heapq.heapreplace(loads, loads[0] + c)
    return max(loads)


def format_report(result: BenchmarkResult, cluster: Sequence[int] = (1, 2, 4, 8, 16, 32),
                  cpus_per_machine: int = 1) -> str:
    """Per-cell costs, the wall time, and what the measured costs would take on clusters of k machines."""
    width = max([len(r.cell.name) for r in result.cells] + [4])
    lines = [f"{'cell':<{width}}  {'episodes':>8}  {'seconds':>8}  {'s/100 ep':>8}  status",]
    for r in result.cells:
        per = 100 * r.seconds / r.episodes if r.episodes else float("nan")
        status = "up to date (stored cost)" if r.skipped else ("ran" if r.error is None else f"FAILED: {r.error}")
        lines.append(f"{r.cell.name:<{width}}  {r.episodes:>8}  {r.seconds:>8.1f}  {per:>8.1f}  {status}")
    ran = [r for r in result.cells if not r.skipped and r.error is None]
    bad = [r for r in result.cells if r.error is not None]
    costs = [r.seconds for r in result.cells if r.seconds == r.seconds]
    where = f"{result.workers} Ray workers" if result.ray else "in process"
    lines.append(f"wall time {result.wall:.1f} s ({where}): {len(ran)} cells ran "
                 f"({sum(r.seconds for r in ran):.1f} s of cell time), {len(result.cells) - len(ran) - len(bad)} up to date"
                 + (f", {len(bad)} FAILED" if bad else ""))
    if costs:
        total = sum(costs)
        lines.append(f"the whole grid: {len(costs)} cells, {total:.0f} s of cell time ({total / 3600:.2f} h in one "
                     f"process); longest cell {max(costs):.0f} s")
        est = ", ".join(f"{k}: {makespan(costs, k * cpus_per_machine):.0f} s" for k in cluster)
        lines.append(f"estimated wall time on k machines of {cpus_per_machine} worker(s) each (LPT over the measured "
                     f"per-cell costs, start-up not included): {est}")
    return "\n".join(lines)

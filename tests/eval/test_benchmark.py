"""`crowdzoo benchmark` on a tiny grid: the cells are docs/run_results.py's, a second run skips, a changed key
reruns, the records are `crowdzoo eval`'s, and Ray workers give the in-process records."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest

from crowdzoo.cli import benchmark_eval, main
from crowdzoo.eval.benchmark import RESULTS, makespan, read_cells, result_files, run_benchmark

REPO = Path(__file__).resolve().parents[2]
TINY = ("straight_synthetic_online", "orca_synthetic_offline", "sarl_synthetic_online")
EPISODES = 2


def _reproduce():
    spec = importlib.util.spec_from_file_location("reproduce_results", REPO / "benchmarks" / "reproduce_results.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def grid(tmp_path):
    """A results folder holding three of the committed result files: the cells of a tiny grid."""
    cells = tmp_path / "cells"
    cells.mkdir()
    for name in TINY:
        shutil.copy(RESULTS / f"{name}.json", cells / f"{name}.json")
    return cells


def _records(folder: Path) -> dict:
    return {p.stem: json.loads(p.read_text())["records"] for p in sorted(folder.glob("*.json"))}


def test_the_cells_are_the_files_run_results_evaluates(tmp_path):
    repro = _reproduce()
    assert result_files(RESULTS) == repro.result_files(RESULTS)
    assert result_files(RESULTS, ["sarl_", "orca_"]) == [p for p in repro.result_files(RESULTS)
                                                        if "sarl_" in p.name or "orca_" in p.name]
    for cell in read_cells(RESULTS):
        meta = json.loads((RESULTS / f"{cell.name}.json").read_text())
        argv = cell.eval_argv("test", tmp_path / "x.json", 7)
        i = argv.index("--split")
        assert argv[i + 1] == "test"
        assert argv[:i] + argv[i + 2:] == repro.eval_argv(meta, min(7, cell.episodes), tmp_path / "x.json")


def test_makespan_is_longest_first_on_the_least_loaded():
    assert makespan([5, 4, 3, 3, 3], 2) == 10  # LPT; the best schedule takes 9 (5+4 | 3+3+3)
    assert makespan([4, 3, 3, 2], 2) == 6
    assert makespan([10, 1, 1], 8) == 10
    assert makespan([1, 2, 3], 1) == 6


def test_a_second_run_skips_and_a_changed_key_reruns(grid, tmp_path):
    out = tmp_path / "out"
    cells = read_cells(grid)
    first = run_benchmark(cells, out, benchmark_eval, episodes=EPISODES, progress=False)
    assert [r.skipped for r in first.cells] == [False] * 3 and all(r.error is None for r in first.cells)
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("*.json")}
    again = run_benchmark(cells, out, benchmark_eval, episodes=EPISODES, progress=False)
    assert all(r.skipped for r in again.cells)
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.json")} == stamps
    # the code version of one cell's stored key changes: that cell alone reruns
    path = out / "orca_synthetic_offline.json"
    data = json.loads(path.read_text())
    data["benchmark"]["key"]["code"]["sources_sha256"] = "0" * 64
    path.write_text(json.dumps(data))
    third = run_benchmark(cells, out, benchmark_eval, episodes=EPISODES, progress=False)
    assert {r.cell.name: r.skipped for r in third.cells} == {"orca_synthetic_offline": False,
                                                             "sarl_synthetic_online": True,
                                                             "straight_synthetic_online": True}
    # another checkpoint file at the cell's path (other weights, other sha256): the SARL cell reruns
    ckpt = tmp_path / "sarl.pt"
    shutil.copy(REPO / "policies" / "sarl" / "synthetic_online.pt", ckpt)
    meta = json.loads((grid / "sarl_synthetic_online.json").read_text())
    meta["checkpoint"] = str(ckpt)
    (grid / "sarl_synthetic_online.json").write_text(json.dumps(meta))
    cells = read_cells(grid)
    fourth = run_benchmark(cells, out, benchmark_eval, episodes=EPISODES, progress=False)
    assert all(r.skipped for r in fourth.cells)  # another path to the same bytes: the same key
    shutil.copy(REPO / "policies" / "sarl" / "synthetic_offline.pt", ckpt)
    fifth = run_benchmark(cells, out, benchmark_eval, episodes=EPISODES, progress=False)
    assert [r.skipped for r in fifth.cells] == [True, False, True]
    sha = hashlib.sha256(ckpt.read_bytes()).hexdigest()
    stored = json.loads((out / "sarl_synthetic_online.json").read_text())
    assert stored["checkpoint_sha256"] == stored["benchmark"]["key"]["checkpoint_sha256"] == sha


def test_records_are_crowdzoo_eval_records(grid, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["benchmark", "--results", str(grid), "--out", str(out), "--episodes", str(EPISODES),
                 "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "3 cells ran" in printed and "estimated wall time on k machines" in printed
    for name in TINY:
        cell = next(c for c in read_cells(grid) if c.name == name)
        ref = tmp_path / f"{name}_eval.json"
        assert main(cell.eval_argv("test", ref, EPISODES)) == 0
        mine, theirs = json.loads((out / f"{name}.json").read_text()), json.loads(ref.read_text())
        assert mine.pop("benchmark")["key"]["episodes"] == EPISODES
        assert mine["records"] == theirs["records"] and mine["metrics"] == theirs["metrics"]
        assert (out / f"{name}.txt").is_file()
    assert main(["benchmark", "--results", str(grid), "--out", str(out), "--episodes", str(EPISODES),
                 "--quiet"]) == 0
    assert "0 cells ran" in capsys.readouterr().out
    assert main(["benchmark", "--results", str(grid), "--only", "nothing-matches"]) == 2


@pytest.fixture(scope="module")
def cluster():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_workers_give_the_in_process_records(grid, tmp_path, cluster, capsys):
    cells = read_cells(grid)
    one = run_benchmark(cells, tmp_path / "one", benchmark_eval, episodes=EPISODES, progress=False)
    two = run_benchmark(cells, tmp_path / "two", benchmark_eval, episodes=EPISODES, workers=2, progress=False)
    assert not one.ray and two.ray and two.workers == 2
    assert _records(tmp_path / "two") == _records(tmp_path / "one")
    for name in TINY:
        a, b = (json.loads((tmp_path / d / f"{name}.json").read_text()) for d in ("one", "two"))
        assert a.pop("benchmark")["key"] == b.pop("benchmark")["key"]
        assert a == b  # the whole eval JSON, checkpoint path included
    assert main(["benchmark", "--results", str(grid), "--only", "straight,orca", "--episodes", "1", "--scaling",
                 "--quiet"]) == 0
    assert "1 -> 2 workers:" in capsys.readouterr().out

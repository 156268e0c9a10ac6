"""The peer benchmarks run without their peers (a missing peer prints its row as not installed) and draw their
figure; the peers (the `bench` extra) are never needed here."""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"

# Run a benchmark script in a fresh interpreter with the peers' imports blocked.
BLOCK = """
import runpy, sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('navground', 'irsim', 'pyrvo', 'rvo2'):
            raise ImportError('blocked for the test: ' + name)
sys.meta_path.insert(0, _Block())
sys.argv = [sys.argv[1]] + sys.argv[2:]
runpy.run_path(sys.argv[0], run_name='__main__')
"""


def _run_blocked(script: str, *args: str) -> str:
    out = subprocess.run([sys.executable, "-c", BLOCK, str(BENCH / script), *args], capture_output=True, text=True,
                         timeout=600, env={**__import__("os").environ, "NUMBA_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(BENCH))
    try:
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(BENCH))
    return mod


def test_env_benchmark_without_peers_prints_their_rows():
    out = _run_blocked("env.py", "--seconds", "0.02", "--rounds", "1")
    rows = [line for line in out.splitlines() if line.startswith("| ")]
    assert any(r.startswith("| vector | 20 | 64 |") for r in rows)
    peer_rows = [r for r in rows if 'not installed (pip install "crowdzoo[bench]")' in r]
    assert len(peer_rows) == 5, out  # navground world, gym, PettingZoo, 64 envs; ir-sim
    assert "What still differs between the workloads" in out


def test_orca_benchmark_without_peers():
    out = _run_blocked("orca.py", "--repeats", "1", "--timed", "3")
    assert 'not installed (pip install "crowdzoo[bench]")' in out
    assert "64 x 20" in out


def test_orca_profile_counts_and_shares():
    """The profile's brute-force rows examine every other agent, and its two parts add up to the kernel."""
    out = _run_blocked("orca_profile.py", "--sizes", "12", "--batched", "2x10", "--edges", "8", "--timed", "3",
                       "--repeats", "1")
    table = out.split("\n\n")[0].splitlines()
    rows = {}
    for line in table:
        cells = re.sub(r"\(\s*\d+%\)", "", line).split()  # drop the shares "( 46%)"
        if cells and cells[0].isdigit():
            rows[" ".join(cells[:3]) if cells[1] == "x" else cells[0]] = cells[3:] if cells[1] == "x" else cells[1:]
    single, batched = rows["12"], rows["2 x 10"]
    assert single[-3] == "11.0" and batched[-3] == "9.0"  # candidates examined per agent: all the others
    kernel, nb, rest = float(single[0]), float(single[1]), float(single[2])
    assert nb > 0 and rest > 0 and abs(nb + rest - kernel) < 2e-3
    assert any(line.split()[:2] == ["8", "12"] for line in out.splitlines())  # the obstacle row


def test_peer_timers_return_none_when_missing(monkeypatch):
    peers = _load("peers")
    monkeypatch.setattr(peers, "_navground", lambda: None)
    monkeypatch.setattr(peers, "_navground_learning", lambda: None)
    monkeypatch.setattr(peers, "_irsim", lambda: None)
    assert peers.navground_world(5) is None and peers.navground_gym(5) is None
    assert peers.navground_parallel(5) is None and peers.navground_vector(5, 2) is None
    assert peers.irsim_env(5) is None
    rate = peers.crowdzoo_world(5, 2)(0.01)
    assert rate > 0
    rates = peers.interleave({"a": lambda s: 1.0, "b": None}, 0.0, 3)
    assert rates == {"a": [1.0, 1.0, 1.0]}


def test_scaling_plot_writes_a_png(tmp_path):
    scaling = _load("scaling")
    data = {"crowd": {"crowdzoo World.step + observe": {10: 5e4, 100: 8e3}, "navground World.run": {10: 7e4}},
            "batch": {"crowdzoo vector_env": {1: 2e4, 64: 8e4}, "navground-learning SyncVectorEnv": {}}}
    out = tmp_path / "s.png"
    scaling.plot(json.loads(json.dumps(data)), str(out), "test")  # keys as the JSON file has them
    assert out.stat().st_size > 1000


def test_pyrvo_run_when_installed():
    pyrvo = pytest.importorskip("pyrvo")
    orca = _load("orca")
    times = orca._run_rvo(pyrvo, 2, 5)
    assert len(times) == orca.TIMED and min(times) > 0

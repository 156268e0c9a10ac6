"""benchmarks/reproduce_results.py: shipped result files reproduce, and a changed record is reported."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "benchmarks" / "reproduce_results.py"
SMALL = ("straight_synthetic_online.json", "mpc_synthetic_offline.json", "orca_doorway_offline.json")


@pytest.fixture(scope="module")
def repro():
    spec = importlib.util.spec_from_file_location("reproduce_results", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    try:
        spec.loader.exec_module(mod)
        yield mod
    finally:
        sys.modules.pop(spec.name, None)


@pytest.mark.parametrize("name", SMALL)
def test_small_result_files_reproduce(repro, name, capsys):
    rc = repro.main(["--episodes", "3", "--only", name])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "1 of 1 result files reproduce on their first 3 episodes" in out, out
    assert "identical" in out


def test_a_changed_record_is_reported(repro, tmp_path):
    data = json.loads((REPO / "docs" / "results" / "mpc_synthetic_offline.json").read_text())
    old = data["records"][1]["path_length"]
    data["records"][1]["path_length"] = math.nextafter(old, math.inf)  # one ulp
    altered = tmp_path / "mpc_synthetic_offline.json"
    altered.write_text(json.dumps(data, indent=1))
    r = repro.compare_file(altered, 3)
    assert r.status == "differs" and not r.identical
    assert r.episodes == 3
    assert "episode 1" in r.detail and "'path_length'" in r.detail, r.detail
    assert repr(math.nextafter(old, math.inf)) in r.detail and repr(old) in r.detail


def test_compare_records_is_exact(repro):
    rec = {"episode": "e0", "outcome": "success", "time": 1.5, "path_length": float("nan"), "steps": 3}
    assert repro.compare_records([rec], [dict(rec)], 1) is None  # NaN equals NaN
    assert "steps" in repro.compare_records([rec], [{**rec, "steps": 3.0}], 1)  # an int is no float
    assert "time" in repro.compare_records([{**rec, "time": 0.0}], [{**rec, "time": -0.0}], 1)  # bit for bit
    assert "outcome" in repro.compare_records([rec], [{**rec, "outcome": "collision"}], 1)
    assert repro.compare_records([rec], [{**rec, "extra": 1}], 1) is None  # a field the file predates
    assert "extra" in repro.compare_records([{**rec, "extra": 1}], [rec], 1)  # a field the new run lacks
    assert "records" in repro.compare_records([rec], [], 1)
    assert repro.compare_records([rec, rec], [rec, {**rec, "steps": 4}], 1) is None  # only the first n


def test_eval_command_line(repro):
    meta = {"policy": "hicrowd", "dataset": "eth_ucy", "setting": "offline", "backend": "mujoco",
            "checkpoint": "policies/hicrowd/ablations/eth_ucy_offline_sac_plan_lookahead_anchor.pt"}
    argv = repro.eval_argv(meta, 7, "out.json")
    assert argv[:9] == ["eval", "--policy", "hicrowd", "--dataset", "eth_ucy", "--setting", "offline",
                        "--backend", "mujoco"]
    assert argv[argv.index("--robot") + 1] == "paper"
    assert argv[argv.index("--checkpoint") + 1] == str(REPO / "policies/hicrowd/ablations/eth_ucy_offline_sac_plan_lookahead_anchor.pt")
    assert argv[-5:] == ["--episodes", "7", "--json", "out.json", "--quiet"]
    assert "--checkpoint" not in repro.eval_argv({**meta, "checkpoint": None, "robot": "accel-limited"}, 1, "x")
    names = [p.name for p in repro.result_files()]
    assert names and not any(n.startswith("reachability_") for n in names)


def test_mujoco_floats_may_differ_in_their_last_bits_only(repro):
    """A MuJoCo build's last bits are tolerated (`MUJOCO_ATOL`); an outcome never is."""
    mod = repro
    old = [{"episode": "e0", "outcome": "success", "path_length": 6.578211839940863, "steps": 70}]
    new = [{"episode": "e0", "outcome": "success", "path_length": 6.578211839946578, "steps": 70}]
    assert mod.compare_records(old, new, 1) is not None
    assert mod.compare_records(old, new, 1, atol=mod.MUJOCO_ATOL) is None
    other = [{**new[0], "outcome": "timeout"}]
    assert "outcome" in mod.compare_records(old, other, 1, atol=mod.MUJOCO_ATOL)

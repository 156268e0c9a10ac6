"""The crowdzoo command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from crowdzoo.cli import main


def test_eval_json(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["eval", "--policy", "straight", "--setting", "offline", "--episodes", "5", "--json", str(out),
                 "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "| straight |" in printed and "SR" in printed
    d = json.loads(out.read_text())
    assert {"policy", "dataset", "setting", "episodes", "metrics"} <= set(d)
    paper = {"SR", "CR", "TR", "NT", "PL", "MP", "FF"}
    assert paper < set(d["metrics"]) and set(d["ci95"]) == set(d["metrics"])
    assert {"SPL", "personal_space_time", "min_ttc", "jerk", "group_intrusions"} <= set(d["metrics"])
    assert not any(k.startswith("ped_") for k in d["metrics"])  # offline: no pedestrian impact
    assert all(r["social"]["ped_impact"] is None for r in d["records"])
    assert "social-navigation metrics" in printed
    assert d["episodes"] == 5 and len(d["records"]) == 5
    assert "manifest_version" not in d  # synthetic episodes come from seeds, not the ETH-UCY manifest


def test_eval_makes_each_lazy_episode_once(tmp_path, monkeypatch):
    """A lazy split (synthetic, the maps) generates on access: eval must take its slice once (a map episode and
    its recorded crowd cost 0.2-0.3 s, and a second pass past the in-memory cache made them all again)."""
    from crowdzoo.scenarios.synthetic import SyntheticEpisodes

    made = []
    original = SyntheticEpisodes._episode

    def counting(self, i):
        made.append(i)
        return original(self, i)

    monkeypatch.setattr(SyntheticEpisodes, "_episode", counting)
    assert main(["eval", "--policy", "straight", "--episodes", "3", "--quiet"]) == 0
    assert sorted(made) == [0, 1, 2]


def test_render_gif(tmp_path):
    out = tmp_path / "ep.gif"
    assert main(["render", "--policy", "orca", "--episode", "2", "--out", str(out)]) == 0
    frames = iio.imread(out, index=None)
    assert frames.ndim == 4 and frames.shape[0] > 5


def test_eval_video_kinematic_is_the_first_episode_in_2d_frames(tmp_path, capsys):
    out, video = tmp_path / "r.json", tmp_path / "ep.gif"
    assert main(["eval", "--policy", "straight", "--setting", "offline", "--episodes", "2", "--num-envs", "2",
                 "--json", str(out), "--video", str(video), "--size", "64", "48", "--quiet"]) == 0
    record = json.loads(out.read_text())["records"][0]
    frames = iio.imread(video, index=None)
    assert frames.shape == (record["steps"] + 1, 48, 64, 3)  # the reset, then one frame per step
    assert f"{record['steps'] + 1} frames, {record['outcome']} (kinematic)" in capsys.readouterr().out
    assert main(["eval", "--policy", "straight", "--episodes", "1", "--video", str(tmp_path / "ep.avi")]) == 2
    assert "--video" in capsys.readouterr().err
    assert main(["eval", "--policy", "straight", "--episodes", "1", "--video", str(video), "--size", "4", "4"]) == 2


def test_render_and_figure_record_the_eval_loops_episode(tmp_path, capsys, monkeypatch):
    """`render` and `figure` run the episode through eval's loop: the run they draw is the one eval records."""
    from crowdzoo.eval.runner import evaluate
    from crowdzoo.policies.base import make_policy
    from crowdzoo.scenarios import get_episodes
    from crowdzoo.viz import compare

    eps = get_episodes("synthetic", "test")
    want = {name: evaluate(make_policy(name), [eps[i] for i in range(3)], human_policy="orca", num_envs=2,
                           keep_trajectories=True) for name in ("orca", "straight")}
    drawn = {}

    def capture(runs, episode, path, **kw):
        drawn.update(runs, episode=episode.name)
        return path

    monkeypatch.setattr(compare, "comparison_figure", capture)
    assert main(["figure", "--policies", "orca,straight", "--episode", "1", "--out", str(tmp_path / "f.png"),
                 "--quiet"]) == 0
    assert drawn["episode"] == want["orca"].records[1].episode
    for name, label in (("orca", "ORCA"), ("straight", "Straight")):
        assert drawn[label].outcome == want[name].records[1].outcome
        np.testing.assert_array_equal(drawn[label].robot_path, want[name].trajectories[1])
    capsys.readouterr()
    assert main(["render", "--policy", "orca", "--episode", "1", "--out", str(tmp_path / "r.gif"), "--quiet"]) == 0
    rec = want["orca"].records[1]
    assert f"{rec.steps + 1} frames, {rec.outcome}" in capsys.readouterr().out
    assert iio.imread(tmp_path / "r.gif", index=None).shape[0] == rec.steps + 1
    assert main(["render", "--episode", "100000", "--out", str(tmp_path / "x.gif")]) == 2
    assert "out of range" in capsys.readouterr().err


def test_rollout_is_eval(tmp_path, capsys):
    """`rollout` is an alias of `eval` (MuJoCo by default; a --backend given wins)."""
    common = ["--policy", "straight", "--setting", "offline", "--episodes", "2", "--quiet"]
    assert main(["eval", *common, "--json", str(tmp_path / "e.json")]) == 0
    assert main(["rollout", *common, "--backend", "kinematic", "--json", str(tmp_path / "r.json")]) == 0
    assert json.loads((tmp_path / "r.json").read_text()) == json.loads((tmp_path / "e.json").read_text())
    from crowdzoo.cli import build_parser

    args = build_parser().parse_args(["rollout", "--policy", "mpc", "--video", "v.mp4"])
    assert args.eval_args == ["--policy", "mpc", "--video", "v.mp4"]


def test_data_stats(capsys):
    assert main(["data", "stats", "--dataset", "synthetic"]) == 0
    out = capsys.readouterr().out
    assert "HiCrowd paper" in out and "6 / 19.8 / 63" in out


def test_errors_are_clear(capsys):
    assert main(["eval", "--policy", "nope", "--episodes", "1", "--quiet"]) == 2
    assert "valid policies" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["eval", "--policy", "orca", "--setting", "sideways"])
    assert main(["eval", "--policy", "mpc", "--checkpoint", "x.pt", "--episodes", "1", "--quiet"]) == 2
    assert "--checkpoint applies to the learned policies" in capsys.readouterr().err


def test_figure_gives_the_checkpoint_to_the_learned_policy_only(tmp_path, capsys):
    out = tmp_path / "fig.png"
    ckpt = str(Path(__file__).resolve().parent.parent / "policies" / "hicrowd" / "ablations/synthetic_online_sac_goal_nearest.pt")
    assert main(["figure", "--policies", "hicrowd,mpc", "--checkpoint", ckpt, "--episode", "0", "--snapshots", "2",
                 "--out", str(out)]) == 0
    assert iio.imread(out).shape[-1] in (3, 4)


def test_console_script():
    r = subprocess.run([sys.executable, "-m", "crowdzoo.cli", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and "crowdzoo" in r.stdout


@pytest.mark.parametrize("setting", ["online", "offline"])
@pytest.mark.parametrize("policy", ["orca", "straight"])
def test_eval_eth_ucy(eth_ucy_dir, tmp_path, setting, policy):
    out = tmp_path / "r.json"
    assert main(["eval", "--policy", policy, "--dataset", "eth_ucy", "--setting", setting, "--episodes", "4",
                 "--data-dir", str(eth_ucy_dir), "--json", str(out), "--quiet"]) == 0
    d = json.loads(out.read_text())
    assert d["dataset"] == "eth_ucy"
    from crowdzoo.scenarios.eth_ucy import MANIFEST_VERSION
    assert d["manifest_version"] == MANIFEST_VERSION  # which episode set the numbers are on


def test_render_eth_ucy(eth_ucy_dir, tmp_path):
    out = tmp_path / "eth.gif"
    assert main(["render", "--dataset", "eth_ucy", "--setting", "offline", "--episode", "130", "--policy",
                 "straight", "--data-dir", str(eth_ucy_dir), "--out", str(out)]) == 0
    assert iio.imread(out, index=None).shape[0] > 1


def test_data_stats_eth_ucy(eth_ucy_dir, capsys):
    assert main(["data", "stats", "--dataset", "eth_ucy", "--data-dir", str(eth_ucy_dir)]) == 0
    out = capsys.readouterr().out
    assert "5 /   7.3 /    22" in out or "5 / 7.3 / 22" in out
    for scene in ("eth", "hotel", "univ", "zara1", "zara2"):
        assert scene in out


def test_missing_data_error(tmp_path, capsys):
    assert main(["eval", "--policy", "orca", "--dataset", "eth_ucy", "--data-dir", str(tmp_path / "none"),
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "CROWDZOO_DATA" in err and "--data-dir" in err


def test_eval_with_the_acceleration_limited_robot(tmp_path, capsys):
    """--robot accel-limited runs and is named in the table and the JSON; an unknown robot is refused."""
    out = tmp_path / "m.json"
    assert main(["eval", "--policy", "mpc", "--robot", "accel-limited", "--episodes", "2", "--json", str(out),
                 "--quiet", "--num-envs", "2"]) == 0
    assert "accel-limited robot" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["robot"] == "accel-limited" and data["episodes"] == 2
    with pytest.raises(SystemExit):
        main(["eval", "--policy", "mpc", "--robot", "rocket"])


def test_data_reachability(eth_ucy_dir, tmp_path, capsys):
    out = tmp_path / "reach.json"
    assert main(["data", "reachability", "--dataset", "eth_ucy", "--data-dir", str(eth_ucy_dir), "--episodes", "6",
                 "--json", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "solvable by any robot" in text and "upper bound" in text
    d = json.loads(out.read_text())
    assert d["episodes"] == 6 and len(d["per_episode"]) == 6 and d["bound"] is True
    assert d["manifest_version"] >= 2 and 0.0 <= d["solvable"] <= 1.0
    assert d["solvable"] == sum(p["solvable"] for p in d["per_episode"]) / 6
    assert main(["data", "reachability", "--episodes", "1", "--resolution", "0", "--quiet"]) == 2
    assert "resolution" in capsys.readouterr().err


def test_bad_counts_are_one_line_errors(capsys):
    from crowdzoo.cli import main

    for argv in (["eval", "--policy", "mpc", "--episodes", "-3"], ["eval", "--policy", "mpc", "--num-envs", "0"],
                 ["data", "reachability", "--episodes", "0"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("crowdzoo: error:") and "\n" not in err, err


def test_eval_json_records_intervals_and_the_checkpoint_it_loaded(tmp_path):
    import hashlib
    import json

    from crowdzoo.cli import main

    out = tmp_path / "h.json"
    assert main(["eval", "--policy", "hicrowd", "--episodes", "4", "--num-envs", "4", "--quiet",
                 "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    path = Path(__file__).resolve().parent.parent / data["checkpoint"]
    assert data["checkpoint_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert set(data["ci95"]) == set(data["metrics"])
    for k, (lo, hi) in ((k, v) for k, v in data["ci95"].items() if v is not None):
        assert lo <= data["metrics"][k] <= hi, k
    from crowdzoo.policies.hicrowd import HiCrowdPolicy

    assert data["mpc_cost"] == HiCrowdPolicy(checkpoint=path).cost.to_record()  # the cost the checkpoint records


def test_compare_tests_two_runs_on_the_same_episodes(tmp_path, capsys):
    from crowdzoo.cli import main

    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    for policy, path in (("straight", a), ("mpc", b)):
        assert main(["eval", "--policy", policy, "--episodes", "6", "--num-envs", "6", "--quiet", "--json",
                     str(path)]) == 0
    capsys.readouterr()
    assert main(["compare", str(a), str(b), "--json", str(c)]) == 0
    text = capsys.readouterr().out
    assert "McNemar" in text and "mpc − straight" in text
    assert main(["eval", "--policy", "mpc", "--setting", "offline", "--episodes", "6", "--quiet", "--json",
                 str(c)]) == 0
    capsys.readouterr()
    assert main(["compare", str(a), str(c)]) == 2
    assert "differ in setting" in capsys.readouterr().err


def test_a_first_run_says_it_compiles(tmp_path, monkeypatch, capsys):
    """With no numba cache (a fresh machine), the first run prints one line before the silent compile."""
    from crowdzoo import _jit

    assert _jit.kernels_cached()  # the suite has compiled them
    monkeypatch.setattr(_jit.os.path, "exists", lambda p: False)
    assert _jit.first_run_notice() is True
    assert "compiling numba kernels (first run only" in capsys.readouterr().err

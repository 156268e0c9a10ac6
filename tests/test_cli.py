"""The crowdzoo command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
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
    assert set(d["metrics"]) == {"SR", "CR", "TR", "NT", "PL", "MP", "FF"}
    assert d["episodes"] == 5 and len(d["records"]) == 5
    assert "manifest_version" not in d  # synthetic episodes come from seeds, not the ETH-UCY manifest


def test_render_gif(tmp_path):
    out = tmp_path / "ep.gif"
    assert main(["render", "--policy", "orca", "--episode", "2", "--out", str(out)]) == 0
    frames = iio.imread(out, index=None)
    assert frames.ndim == 4 and frames.shape[0] > 5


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
    ckpt = str(Path(__file__).resolve().parent.parent / "policies" / "hicrowd" / "synthetic_online_nearest.pt")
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

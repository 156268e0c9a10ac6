"""`crowdzoo plot` and `crowdzoo.viz.plots.metric_figure`: a PNG of several eval runs, one-line refusals."""

from __future__ import annotations

import json

import imageio.v3 as iio
import pytest

from crowdzoo.cli import main
from crowdzoo.viz.plots import metric_figure


def _run_file(path, policy, sr, setting="online", social=True):
    metrics = {"SR": sr, "CR": 1 - sr, "TR": 0.0, "NT": 9.5, "PL": 9.0, "MP": 0.9, "FF": 0.01}
    ci = {k: [v * 0.9, min(1.0, v * 1.1) if k in ("SR", "CR", "TR") else v * 1.1] for k, v in metrics.items()}
    if social:
        extra = {"SPL": 0.9 * sr, "personal_space_time": 3.5, "min_ttc": 2.0, "jerk": 4.0, "group_intrusions": 0.2}
        if setting == "online":
            extra["ped_extra_time"] = -0.3
        metrics |= extra
        ci |= {k: [v - 0.5, v + 0.5] for k, v in extra.items()}
        ci["min_ttc"] = None  # an undefined interval is drawn without its bar
    path.write_text(json.dumps({"policy": policy, "setting": setting, "dataset": "synthetic", "metrics": metrics,
                                "ci95": ci, "records": []}))
    return path


def test_plot_writes_a_png_of_the_default_metrics(tmp_path, capsys):
    a, b = _run_file(tmp_path / "a.json", "mpc", 0.95), _run_file(tmp_path / "b.json", "orca", 0.8)
    out = tmp_path / "fig.png"
    assert main(["plot", str(a), str(b), "--out", str(out), "--title", "two runs"]) == 0
    assert "7 metrics of 2 runs (mpc, orca)" in capsys.readouterr().out
    img = iio.imread(out)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 600
    # Offline runs have no pedestrian impact: the default leaves ped_extra_time out.
    c = _run_file(tmp_path / "c.json", "mpc", 0.9, setting="offline")
    assert main(["plot", str(c), str(c), "--out", str(tmp_path / "off.png")]) == 0
    assert "6 metrics of 2 runs (mpc [1], mpc [2])" in capsys.readouterr().out
    # Same policy, different settings: the labels say which.
    assert main(["plot", str(a), str(c), "--out", str(tmp_path / "s.png"), "--metrics", "SR,SPL"]) == 0
    assert "(mpc (online), mpc (offline))" in capsys.readouterr().out


def test_plot_of_real_eval_runs(tmp_path, capsys):
    files = []
    for policy in ("straight", "mpc"):
        files.append(tmp_path / f"{policy}.json")
        assert main(["eval", "--policy", policy, "--episodes", "3", "--num-envs", "3", "--quiet", "--json",
                     str(files[-1])]) == 0
    printed = capsys.readouterr().out
    assert "social-navigation metrics" in printed and "| personal_space_time ↓ | s |" in printed
    out = tmp_path / "fig.png"
    assert main(["plot", *map(str, files), "--out", str(out), "--metrics",
                 "SR,SPL,personal_space_time,min_ttc,jerk,group_intrusions,ped_extra_time,ped_extra_path"]) == 0
    assert iio.imread(out).shape[2] in (3, 4)


def test_plot_refuses_bad_input_with_one_line(tmp_path, capsys):
    good = _run_file(tmp_path / "a.json", "mpc", 0.95)
    old = _run_file(tmp_path / "old.json", "mpc", 0.95, social=False)
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "list.json").write_text("[1, 2]")
    png = str(tmp_path / "f.png")
    cases = [
        (["plot", str(tmp_path / "missing.json"), "--out", png], "does not exist"),
        (["plot", str(tmp_path / "bad.json"), "--out", png], "is not JSON"),
        (["plot", str(tmp_path / "list.json"), "--out", png], "holds no metrics and ci95"),
        (["plot", str(good), "--out", str(tmp_path / "f.gif")], "must end in one of"),
        (["plot", str(good), "--out", png, "--metrics", "SR,speed"], "valid metrics are"),
        (["plot", str(good), "--out", png, "--metrics", "ped_yielded"], "no run has ['ped_yielded']"),
        (["plot", str(old), "--out", png], "no run has"),
        (["plot", str(good), str(good), "--out", png, "--names", "x"], "--names needs 2"),
        (["plot", str(good), "--out", png, "--columns", "0"], "--columns must be >= 1"),
        (["plot", str(tmp_path), "--out", png], "is a folder"),
    ]
    for argv, text in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("crowdzoo: error:") and "\n" not in err and text in err, (argv, err)
    assert not (tmp_path / "f.png").exists()


def test_metric_figure_marks_what_a_method_lacks(tmp_path):
    runs = {"a": {"SR": (0.9, [0.85, 0.95]), "ped_extra_time": (-0.4, [-0.9, 0.1])},
            "b": {"SR": (float("nan"), None)}}
    out = metric_figure(runs, ["SR", "ped_extra_time"], tmp_path / "m.svg", labels={"SR": "SR ↑"})
    text = out.read_text()
    assert "n/a" in text  # matplotlib's SVG keeps each text as a comment beside its glyphs
    with pytest.raises(ValueError, match="must end in one of"):
        metric_figure(runs, ["SR"], tmp_path / "m.jpg")
    with pytest.raises(ValueError, match="no metrics"):
        metric_figure(runs, [], tmp_path / "m.png")

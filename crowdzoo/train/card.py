"""A training run's model card (``policy.md``) and curve figure (``curve.png``), from what the scaffold records.

`model_card` turns a run's summary (train.json) and curve (curve.json) into markdown: the command that
reproduces the run, the method's own lines (its trainer's ``rows``), the kept point and the rule that chose it,
the episodes (the train split, the curve's validation episodes) and the curve. ``docs/model_card.py`` reuses it
for the shipped cards under ``policies/``, adding the test-set evaluation.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence


def describe(point: dict) -> str:
    """"SR 0.72, NT 14.1 s at 3,000 transitions" for a curve point."""
    nt = point.get("NT")
    nt_text = f", NT {nt:.1f} s" if nt is not None and math.isfinite(nt) else ""
    return f"SR {point['SR']:.2f}{nt_text} at {point['transitions']:,} transitions"


DATASET_WORDS = {"synthetic": "synthetic", "eth_ucy": "ETH-UCY"}
SETTING_WORDS = {"online": "online (ORCA pedestrians)", "offline": "offline (replayed tracks)"}


def _fmt(v, digits: int) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _steps(n) -> str:
    return "–" if n is None else f"{n:,}"


def data_row(summary: dict) -> str:
    """The card's line on the episodes: the train split it trained on and the validation episodes of the curve.
    A summary without ``"val"`` (a run from before the validation split, `docs/model_card.py`) gives its own
    line as ``"data"``."""
    ds = DATASET_WORDS.get(summary["dataset"], summary["dataset"])
    if not summary.get("val"):
        return summary.get("data") or f"the {ds} train split"
    v = summary["val"]
    n = summary.get("train_split_episodes")
    count = f" ({n:,} episodes)" if isinstance(n, int) else ""
    of = f" of its {v['of']:,}" if isinstance(v.get("of"), int) else ""
    return (f"trained on the whole {ds} train split{count}; the curve and the kept point on {v['episodes']} evenly "
            f"spaced validation episodes{of} (the val split); never the test set")


def curve_table(points: Sequence[dict], kept: int | None) -> list[str]:
    """Markdown rows of the curve: transitions, gradient steps and the validation metrics, the kept row marked."""
    lines = ["| transitions | gradient steps | SR | CR | TR | NT (s) | PL (m) | |",
             "|---:|---:|---:|---:|---:|---:|---:|---|"]
    for i, p in enumerate(points):
        mark = "**kept** (`policy.pt`)" if i == kept else ("untrained" if p["gradient_steps"] == 0 else "")
        lines.append(f"| {p['transitions']:,} | {_steps(p['gradient_steps'])} | {_fmt(p['SR'], 2)} | {_fmt(p['CR'], 2)} | "
                     f"{_fmt(p['TR'], 2)} | {_fmt(p['NT'], 1)} | {_fmt(p['PL'], 1)} | {mark} |")
    return lines


def _curve_episodes(summary: dict) -> str:
    """"50 validation episodes" (or, for a run from before the validation split, its ``"curve_episodes"``)."""
    v = summary.get("val")
    return f"{v['episodes']} validation episodes" if v else summary.get("curve_episodes", "the curve's episodes")


def model_card(summary: dict, curve: dict, *, title: str | None = None, status: str | None = None,
               image: str = "curve.png", command: str | None = None) -> str:
    """The markdown card of a run: `summary` is its train.json, `curve` its curve.json. `title`, `status`,
    `image` and `command` override the run's own (``docs/model_card.py`` ships a run under another name)."""
    ds = DATASET_WORDS.get(summary["dataset"], summary["dataset"])
    st = SETTING_WORDS.get(summary["setting"], summary["setting"])
    run = Path(summary["run"])
    sel, final = summary["selected"], summary["final"]
    title = title or f"{summary['label']}, {ds}, {st}: run `{run.name}`"
    status = status or ("A training run written by `crowdzoo train`, not a shipped checkpoint. Measure it with "
                        f"`crowdzoo eval --policy {summary['method']} --checkpoint {run}/policy.pt --dataset "
                        f"{summary['dataset']} --setting {summary['setting']} --split val` (to choose between runs; "
                        "the test split is for reporting).")
    points = curve["points"]
    kept = next((i for i, p in enumerate(points) if p["transitions"] == sel["transitions"]), None)
    rows = [tuple(r) for r in summary.get("card_rows", [])]
    rows += [
        ("transitions", f"{summary['transitions']:,}, in units of {summary['collection_unit']}; "
                        f"{summary['train_episodes']:,} training episodes"),
        ("kept weights", f"`policy.pt`: {describe(sel)}, {_steps(sel['gradient_steps'])} gradient steps. The rule: "
                         f"{summary['selection']}. `policy_last.pt`: the final weights ({describe(final)})"),
    ]
    if summary.get("warning"):
        rows.append(("**warning**", summary["warning"]))
    rows += [
        ("seed", str(summary["seed"])),
        ("data", data_row(summary)),
        ("wall time", f"{summary['wall_time_s']:,.0f} s, {summary['eval_time_s']:,.0f} s of it evaluating the curve"),
        ("file", "the weights as plain tensors with JSON metadata, read with `torch.load(weights_only=True)`"),
    ]
    lines = [f"# {title}", "", status, "", "## How it was made", "", "```", command or summary["command"], "```", ""]
    for note in summary.get("card_notes", []):
        lines += [note, ""]
    lines += ["| | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    lines += ["", f"## Learning curve ({_curve_episodes(summary)}, deterministic policy, `crowdzoo.eval.runner`)", "",
              f"![curve]({image})", ""]
    lines += curve_table(points, kept)
    return "\n".join(lines) + "\n"


def curve_figure(points: Sequence[dict], kept: int, path, *, title: str | None = None,
                 figsize: tuple[float, float] = (9.0, 3.6), dpi: int = 150) -> Path:
    """``curve.png``: validation SR, CR and TR (left) and NT (right) against transitions, the kept point ringed and
    the untrained points hollow."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax_rate, ax_nt = fig.subplots(1, 2)
    x = np.array([p["transitions"] for p in points], np.float64)
    trained = np.array([p["gradient_steps"] > 0 for p in points])
    for key, colour in (("SR", "tab:green"), ("CR", "tab:red"), ("TR", "tab:grey")):
        y = np.array([p[key] for p in points], np.float64)
        ax_rate.plot(x, y, lw=1.4, color=colour, label=key)
        ax_rate.scatter(x[trained], y[trained], s=14, color=colour)
        ax_rate.scatter(x[~trained], y[~trained], s=14, facecolors="white", edgecolors=colour)
    nt = np.array([np.nan if p["NT"] is None else p["NT"] for p in points], np.float64)
    ax_nt.plot(x, nt, lw=1.4, color="tab:blue", marker="o", ms=3.5)
    sel = points[kept]
    ax_rate.scatter([sel["transitions"]], [sel["SR"]], s=110, facecolors="none", edgecolors="black", lw=1.3,
                    label="kept (policy.pt)", zorder=3)
    ax_rate.set_ylim(-0.02, 1.02)
    ax_rate.set_ylabel("rate on the validation episodes")
    ax_rate.legend(fontsize=8, ncols=2)
    ax_nt.set_ylabel("navigation time NT (s), successes only")
    for ax in (ax_rate, ax_nt):
        ax.set_xlabel("transitions")
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 3))
    if title:
        fig.suptitle(title, fontsize=10)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=fig.dpi, facecolor="white")
    return path

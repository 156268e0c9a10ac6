"""Metric figures: several evaluated methods side by side, one panel per metric, each value with its 95 % interval.

`metric_figure` takes plain values (``crowdzoo plot`` reads them from ``crowdzoo eval --json`` files): for every
method a dict {metric: (value, [lo, hi] or None)}; a metric a method lacks, or whose value is undefined, is
marked "n/a" in its panel. Labels (unit, which way is better) come from the caller, so this module knows no
metric definitions::

    from crowdzoo.viz.plots import metric_figure

    runs = {"mpc": {"SR": (0.95, [0.93, 0.97]), "SPL": (0.88, [0.86, 0.90])},
            "orca": {"SR": (0.81, [0.77, 0.84]), "SPL": (0.70, [0.67, 0.73])}}
    metric_figure(runs, ["SR", "SPL"], "fig.png", labels={"SR": "SR ↑", "SPL": "SPL ↑"})

Matplotlib runs through its object API with the Agg canvas, as in `crowdzoo.viz.figures`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = ["metric_figure", "FIGURE_FORMATS"]

FIGURE_FORMATS = (".png", ".pdf", ".svg")
"""File types `metric_figure` writes."""

_COLORS = ("#3c78d8", "#f57c00", "#2e7d32", "#c62828", "#8e24aa", "#00897b", "#6d4c41", "#546e7a")


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _text(v: float) -> str:
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:#.3g}"


def metric_figure(
    runs: Mapping[str, Mapping[str, tuple]],
    metrics: Sequence[str],
    out: str | Path,
    *,
    labels: Mapping[str, str] | None = None,
    title: str | None = None,
    columns: int = 4,
    dpi: int = 150,
) -> Path:
    """Draw `metrics` of `runs` into `out` (.png, .pdf or .svg): one panel per metric, one bar per method with
    its interval as an error bar and its value written above.

    Args:
        runs: {method: {metric: (value, [lo, hi] or None)}}, methods in drawing order (at most 8 colours, then
            they repeat).
        metrics: the metrics to draw, one panel each, in order.
        out: the file to write.
        labels: panel titles by metric (default: the metric's name).
        title: the figure's title.
        columns: panels per row.
        dpi: resolution of a PNG.

    Returns:
        The path written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = Path(out)
    if out.suffix.lower() not in FIGURE_FORMATS:
        raise ValueError(f"{out}: the figure must end in one of {list(FIGURE_FORMATS)}")
    if not runs:
        raise ValueError("no runs to draw")
    if not metrics:
        raise ValueError("no metrics to draw")
    labels = dict(labels or {})
    names = list(runs)
    cols = max(1, min(int(columns), len(metrics)))
    rows = math.ceil(len(metrics) / cols)
    width = max(2.6, 0.55 * len(names) + 1.4)
    fig = Figure(figsize=(cols * width, rows * 2.9 + (0.5 if title else 0.0)), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    long_names = max(len(n) for n in names) > 8 or len(names) > 4
    for i, metric in enumerate(metrics):
        ax = axes[i // cols][i % cols]
        values, lows, highs = [], [], []
        for name in names:
            value, ci = (tuple(runs[name].get(metric) or (None, None)) + (None, None))[:2]
            values.append(float(value) if _finite(value) else math.nan)
            ok = ci is not None and len(ci) == 2 and all(_finite(c) for c in ci)
            lows.append(float(ci[0]) if ok else math.nan)
            highs.append(float(ci[1]) if ok else math.nan)
        x = list(range(len(names)))
        colors = [_COLORS[j % len(_COLORS)] for j in x]
        heights = [0.0 if math.isnan(v) else v for v in values]
        ax.bar(x, heights, color=colors, width=0.65, alpha=0.85)
        for j, (v, lo, hi) in enumerate(zip(values, lows, highs)):
            if math.isnan(v) or math.isnan(lo):
                continue
            ax.errorbar([j], [v], yerr=[[max(0.0, v - lo)], [max(0.0, hi - v)]], color="black", capsize=4,
                        linewidth=1.2)
        tops = [h for v, h in zip(values, highs) if not math.isnan(v)] + [v for v in values if not math.isnan(v)]
        tops = [t for t in tops if not math.isnan(t)]
        lo_all = min([0.0, *[lo for lo in lows if not math.isnan(lo)], *[v for v in values if not math.isnan(v)]])
        hi_all = max([0.0, *tops])
        span = (hi_all - lo_all) or 1.0
        ax.set_ylim(lo_all - (0.08 * span if lo_all < 0 else 0.0), hi_all + 0.2 * span)
        for j, (v, hi) in enumerate(zip(values, highs)):
            if math.isnan(v):
                ax.text(j, 0.05 * span, "n/a", ha="center", va="bottom", fontsize=8, color="#777777")
            else:
                y = max(v, hi if not math.isnan(hi) else v, 0.0 if v >= 0 else v)
                ax.text(j, y + 0.03 * span, _text(v), ha="center", va="bottom", fontsize=8)
        if lo_all < 0:
            ax.axhline(0.0, color="#444444", linewidth=0.8)
        ax.set_title(labels.get(metric, metric), fontsize=10)
        ax.set_xticks(x)
        ax.set_xticklabels(names, rotation=30 if long_names else 0, ha="right" if long_names else "center",
                           fontsize=8)
        ax.tick_params(axis="y", labelsize=8)
        ax.grid(axis="y", alpha=0.3)
        ax.set_axisbelow(True)
        for side in ("top", "right"):
            ax.spines[side].set_visible(False)
    for i in range(len(metrics), rows * cols):
        axes[i // cols][i % cols].set_visible(False)
    if title:
        fig.suptitle(title, fontsize=11)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=fig.dpi, facecolor="white")
    return out

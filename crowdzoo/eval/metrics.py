"""HiCrowd's navigation metrics, per episode and in aggregate.

Per episode (`EpisodeRecord`) the evaluator records the outcome, the time, the path length, the minimum
robot–pedestrian distance and the robot's speed at every control step. The aggregates (`aggregate`):

- **SR** success rate: fraction of episodes that reach the goal.
- **CR** collision rate: fraction of episodes that end in a collision (centre distance < d_c).
- **TR** timeout rate: fraction of episodes truncated at the time limit. SR + CR + TR = 1.
- **NT** navigation time (s): mean time to the goal, over successful episodes only (NaN if none).
- **PL** path length (m): mean length of the robot's path, over non-collision episodes (NaN if none).
- **MP** minimum proximity (m): mean over episodes of the smallest robot–pedestrian centre distance seen during
  the episode (episodes that never see a pedestrian are left out; NaN if none).
- **FF** freezing frequency: fraction of all control steps, pooled over episodes, at which the robot's speed is
  below `WorldConfig.stop_speed` (0.05 m/s), i.e. at which it stands still.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

METRICS = ("SR", "CR", "TR", "NT", "PL", "MP", "FF")
OUTCOMES = ("success", "collision", "timeout")


@dataclass
class EpisodeRecord:
    """What one evaluated episode produced."""

    episode: str
    outcome: str
    time: float
    """Seconds until the episode ended."""
    path_length: float
    """Metres the robot travelled."""
    min_distance: float
    """Smallest robot–pedestrian centre distance over the episode (m), inf if nobody was ever present."""
    steps: int
    stopped_steps: int
    """Control steps with speed < stop_speed."""

    def to_json(self) -> dict:
        d = asdict(self)
        if not math.isfinite(d["min_distance"]):
            d["min_distance"] = None
        return d


def _mean(values) -> float:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(values)) if values else float("nan")


def aggregate(records: list[EpisodeRecord]) -> dict[str, float]:
    """The seven HiCrowd metrics over `records` (definitions in the module docstring)."""
    n = len(records)
    if n == 0:
        raise ValueError("no episodes to aggregate")
    outcome = [r.outcome for r in records]
    steps = sum(r.steps for r in records)
    return {
        "SR": outcome.count("success") / n,
        "CR": outcome.count("collision") / n,
        "TR": outcome.count("timeout") / n,
        "NT": _mean(r.time for r in records if r.outcome == "success"),
        "PL": _mean(r.path_length for r in records if r.outcome != "collision"),
        "MP": _mean(r.min_distance for r in records),
        "FF": (sum(r.stopped_steps for r in records) / steps) if steps else float("nan"),
    }


def format_table(rows: dict[str, dict[str, float]], title: str | None = None) -> str:
    """A paper-format markdown table: one row per method, columns SR CR TR NT PL MP FF."""
    lines = []
    if title:
        lines.append(f"**{title}**\n")
    lines.append("| Method | " + " | ".join(METRICS) + " |")
    lines.append("|---|" + "---:|" * len(METRICS))
    for name, m in rows.items():
        cells = []
        for k in METRICS:
            v = m.get(k, float("nan"))
            cells.append("–" if v is None or not math.isfinite(v) else (f"{v:.2f}" if k in ("NT", "PL", "MP") else f"{v:.3f}"))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)

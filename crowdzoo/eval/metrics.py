"""HiCrowd's navigation metrics, per episode and in aggregate.

Per episode (`EpisodeRecord`) the evaluator records the outcome, the time, the path length, the minimum
robot–pedestrian distance and the robot's speed at every control step. The aggregates (`aggregate`):

- **SR** success rate: fraction of episodes that reach the goal, i.e. whose robot centre comes within
  `WorldConfig.goal_radius` (0.3 m; the public HiCrowd code uses 0.5 m, which shortens every run by 0.2 m and
  lets a robot hovering near the goal count as arrived) before a collision or the time limit.
- **CR** collision rate: fraction of episodes that end in a collision (centre distance < d_c = 0.5 m, or on a
  map the robot's disc touching an obstacle edge). **CR_human** and **CR_obstacle** split it by what the robot
  hit (`EpisodeRecord.collision_with`; a step with both counts as "human"), CR = CR_human + CR_obstacle. They
  are there when the records include a map episode (`EpisodeRecord.on_map`) and every record says what it
  collided with; on the obstacle-free datasets every collision is with a pedestrian (CR_human = CR) and the
  metrics stay the seven.
- **TR** timeout rate: fraction of episodes truncated at the time limit (3× the straight-line time).
  SR + CR + TR = 1.
- **NT** navigation time (s): mean time to the goal, over successful episodes only (NaN if none): a failed
  episode has no time to the goal.
- **PL** path length (m): mean length of the robot's path, over successful episodes only (NaN if none), as NT:
  a timeout's path is as long as the time limit lets it be and a collision's as short as the crash makes it, so
  neither measures how directly the robot reached its goal.
- **MP** minimum proximity (m): mean over episodes of the smallest robot–pedestrian centre distance seen during
  the episode (episodes that never see a pedestrian are left out; NaN if none). A collision episode contributes
  a distance below d_c.
- **FF** freezing frequency: fraction of all control steps, pooled over episodes, at which the robot's speed is
  below `WorldConfig.stop_speed` (0.05 m/s), i.e. at which it stands still. Pooling weights an episode by its
  length, so a robot that stalls until the time limit counts more than one that stalls briefly and arrives.

The social-navigation metrics (SPL, time stalled, accelerations and jerk, Hall's zones, time-to-collision,
group intrusions and, online, the pedestrians' extra path and time against a robot-free run of the same crowd)
are defined, with units and sources, in `crowdzoo.eval.social`. A record computed with them
(``evaluate(..., social=True)``, as ``crowdzoo eval`` runs) carries them in its ``social`` dict, and `aggregate`
then returns their aggregates after the seven.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

METRICS = ("SR", "CR", "TR", "NT", "PL", "MP", "FF")
COLLISION_METRICS = ("CR_human", "CR_obstacle")
"""The collision rate by cause, beside CR (module docstring)."""
OUTCOMES = ("success", "collision", "timeout")
COLLISION_WITH = ("human", "obstacle")
UNRECORDED = "unrecorded"
"""`EpisodeRecord.collision_with` of a record read from a file that predates it."""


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
    collision_with: str | None = UNRECORDED
    """What the robot collided with: "human", "obstacle" (an edge of the map) or None (no collision); `UNRECORDED`
    for a record read from a file without it (obstacle-free records leave it out of `to_json`)."""
    on_map: bool = False
    """The episode had a map (static obstacles)."""
    social: dict | None = None
    """The episode's social-navigation metrics (`crowdzoo.eval.social`: {"SPL": ..., "min_ttc": ...,
    "ped_impact": {...} or None, ...}), None where they were not computed (then absent from `to_json`)."""

    def to_json(self) -> dict:
        d = asdict(self)
        if not math.isfinite(d["min_distance"]):
            d["min_distance"] = None
        if d["social"] is None:
            del d["social"]
        if not d["on_map"]:  # obstacle-free records keep the fields they had before maps
            del d["on_map"]
            del d["collision_with"]
        return d


def _mean(values) -> float:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(values)) if values else float("nan")


def aggregate(records: list[EpisodeRecord]) -> dict[str, float]:
    """The seven HiCrowd metrics over `records` (definitions in the module docstring), then, when every record
    has its social metrics, their aggregates (`crowdzoo.eval.social.aggregate_social`)."""
    n = len(records)
    if n == 0:
        raise ValueError("no episodes to aggregate")
    outcome = [r.outcome for r in records]
    steps = sum(r.steps for r in records)
    causes = [getattr(r, "collision_with", UNRECORDED) for r in records]
    by_cause = {}
    if UNRECORDED not in causes and any(getattr(r, "on_map", False) for r in records):
        by_cause = {"CR_human": sum(o == "collision" and c == "human" for o, c in zip(outcome, causes)) / n,
                    "CR_obstacle": sum(o == "collision" and c == "obstacle" for o, c in zip(outcome, causes)) / n}
    return {
        "SR": outcome.count("success") / n,
        "CR": outcome.count("collision") / n,
        **by_cause,
        "TR": outcome.count("timeout") / n,
        "NT": _mean(r.time for r in records if r.outcome == "success"),
        "PL": _mean(r.path_length for r in records if r.outcome == "success"),
        "MP": _mean(r.min_distance for r in records),
        "FF": (sum(r.stopped_steps for r in records) / steps) if steps else float("nan"),
    } | _social_aggregate(records)


def _social_aggregate(records) -> dict[str, float]:
    if any(getattr(r, "social", None) is None for r in records):
        return {}
    from crowdzoo.eval.social import aggregate_social

    return aggregate_social(records)


def format_value(key: str, v) -> str:
    """One metric as the tables print it: rates and FF to 3 decimals, seconds and metres to 2, "–" when undefined."""
    if v is None or not math.isfinite(v):
        return "–"
    return f"{v:.2f}" if key in ("NT", "PL", "MP") else f"{v:.3f}"


def format_table(rows: dict[str, dict[str, float]], title: str | None = None,
                 intervals: dict[str, dict] | None = None) -> str:
    """A paper-format markdown table: one row per method, columns SR CR TR NT PL MP FF, and CR_human CR_obstacle
    after CR when a row has them; with `intervals` ({method: {metric: [lo, hi]}},
    `crowdzoo.eval.stats.confidence_intervals`) each cell also shows its 95 % interval."""
    columns = METRICS
    if any(k in m for m in rows.values() for k in COLLISION_METRICS):
        columns = METRICS[:2] + COLLISION_METRICS + METRICS[2:]
    lines = []
    if title:
        lines.append(f"**{title}**\n")
    lines.append("| Method | " + " | ".join(columns) + " |")
    lines.append("|---|" + "---:|" * len(columns))
    for name, m in rows.items():
        ci = (intervals or {}).get(name) or {}
        cells = []
        for k in columns:
            cell = format_value(k, m.get(k, float("nan")))
            if ci.get(k) is not None:
                cell += f" [{format_value(k, ci[k][0])}, {format_value(k, ci[k][1])}]"
            cells.append(cell)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    if intervals:
        lines.append("\n[95 % intervals: Wilson for SR/CR/TR, bootstrap over episodes for NT/PL/MP/FF]")
    return "\n".join(lines)

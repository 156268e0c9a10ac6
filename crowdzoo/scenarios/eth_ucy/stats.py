"""Statistics of the episodes and recordings, next to HiCrowd's reported ones."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from crowdzoo.scenarios.eth_ucy.episodes import episodes
from crowdzoo.scenarios.eth_ucy.reading import SCENES
from crowdzoo.scenarios.eth_ucy.recording import Recording

PAPER_HUMANS_PER_EPISODE = (5, 7.3, 22)
"""HiCrowd's reported pedestrians per ETH-UCY episode (min, mean, max), printed next to crowdzoo's."""


def median_speed(recordings: Sequence[Recording]) -> float:
    """Median speed (m/s) over every active resampled sample of `recordings` (standing pedestrians included)."""
    return float(np.median(np.concatenate([r.speeds() for r in recordings])))


def stats(split: str, data_dir: str | os.PathLike | None = None, *,
          manifest: str | os.PathLike | dict | None = None) -> dict:
    """Statistics of a split, per scene and ``"all"``.

    Each value: ``episodes``; ``humans`` (min, mean, max of `Episode.humans_per_episode`, pedestrians active
    at some step within the time limit); ``humans_at_start`` (min, mean, max active at step 0); ``length_s``
    (min, mean, max of the time limit, s); ``median_speed`` (m/s, over every active pedestrian sample within
    the episodes' time limits).
    """
    eps = episodes(split, data_dir, manifest=manifest)
    per: dict[str, dict[str, list]] = {}
    for k in range(len(eps)):
        ep = eps[k]
        d = per.setdefault(ep.scene, {"humans": [], "start": [], "length": [], "speed": []})
        d["humans"].append(ep.humans_per_episode())
        d["start"].append(int(ep.human_active[0].sum()))
        d["length"].append(ep.time_limit)
        act = ep.human_active[: ep.max_steps + 1]
        d["speed"].append(np.linalg.norm(ep.human_velocities[: ep.max_steps + 1][act], axis=-1))

    def summary(d: dict[str, list]) -> dict:
        mmm = lambda a: (float(np.min(a)), float(np.mean(a)), float(np.max(a)))  # noqa: E731
        return {"episodes": len(d["humans"]), "humans": mmm(d["humans"]), "humans_at_start": mmm(d["start"]),
                "length_s": mmm(d["length"]), "median_speed": float(np.median(np.concatenate(d["speed"])))}

    out = {sc: summary(per[sc]) for sc in SCENES if sc in per}
    keys = ("humans", "start", "length", "speed")
    out["all"] = summary({key: [x for sc in per for x in per[sc][key]] for key in keys})
    return out


def format_stats(result: dict, split: str = "") -> str:
    """A markdown table of `stats` (the style of every crowdzoo table), with HiCrowd's pedestrians per episode
    (5 / 7.3 / 22) in a row of its own."""
    rows = [f"ETH-UCY {split} episodes".replace("  ", " "),
            "| scene | episodes | pedestrians / episode (min / mean / max) | at start (min / mean / max) | "
            "time limit s (min / mean / max) | median speed m/s |",
            "|---|---:|---|---|---|---:|"]
    for sc, s in result.items():
        h, a, ln = s["humans"], s["humans_at_start"], s["length_s"]
        rows.append(f"| {sc} | {s['episodes']} | {h[0]:.0f} / {h[1]:.1f} / {h[2]:.0f} | {a[0]:.0f} / {a[1]:.1f} / "
                    f"{a[2]:.0f} | {ln[0]:.1f} / {ln[1]:.1f} / {ln[2]:.1f} | {s['median_speed']:.2f} |")
    p = PAPER_HUMANS_PER_EPISODE
    rows.append(f"| HiCrowd paper | – | {p[0]} / {p[1]} / {p[2]} | – | – | – |")
    return "\n".join(rows)

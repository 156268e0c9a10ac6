"""Cutting the episodes (`EpisodeRules`, scene geometry, start/goal draws) into the manifest; reading and checking it."""

from __future__ import annotations

import dataclasses
import gzip
import json
import math
import os
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from crowdzoo.config import DEFAULT, Config
from crowdzoo.scenarios.data_dir import find_eth_ucy_dir
from crowdzoo.core.episode import straight_line_time_limit
from crowdzoo.scenarios.eth_ucy.reading import _ANNOTATION_STEP_S, SCENES
from crowdzoo.scenarios.eth_ucy.recording import Recording, load_scene

SPLITS: tuple[str, ...] = ("train", "val", "test")
"""The episode sets. The manifest holds the train and test windows (`MANIFEST_SPLITS`); val is cut from the train
windows by time (`time_split`)."""
MANIFEST_SPLITS: tuple[str, ...] = ("train", "test")
"""The splits the manifest cuts windows for; their index seeds the draws."""

VAL_FRACTION = 0.2
"""The last fraction of each recording's train range is the validation range (`time_split`)."""
VAL_PER_SCENE = 100
"""At most this many validation episodes per scene, evenly spaced in time: a val set of the test set's size."""

MANIFEST_VERSION = 2
"""2: starts clear of pedestrians for `EpisodeRules.start_clear_time`. 1: clear of them at the first step only."""
MANIFEST_SEED = 0
"""Seed of the shipped manifest."""
MANIFEST_PATH = pathlib.Path(__file__).resolve().parent.parent.parent / "data" / "eth_ucy_manifest.json.gz"
"""The shipped manifest, inside the package."""


@dataclasses.dataclass(frozen=True)
class EpisodeRules:
    """How ETH-UCY episodes are cut (HiCrowd Sec. IV; crowdzoo's choices where the paper gives none)."""

    num_train: int = 5000
    """Training episodes over all scenes. HiCrowd: 5,000."""
    num_test: int = 500
    """Fixed test episodes over all scenes. HiCrowd: 500."""
    min_humans_at_start: int = 5
    """Pedestrians active at the first step of an episode, at least. HiCrowd: at least 5 per episode."""
    test_fraction: float = 0.2
    """crowdzoo: the last fraction of each recording's time holds the test windows (Social-GAN's val range)."""
    cross_band: tuple[float, float] = (0.05, 0.20)
    """crowdzoo: start/goal band across the flow, as quantiles of positions along n (and 1 − these)."""
    along_band: tuple[float, float] = (0.20, 0.80)
    """crowdzoo: start/goal band along the flow, as quantiles of positions along u."""
    walkable_cell: float = 0.5
    """crowdzoo: cell size (m) of the walkable-extent grid (cells some pedestrian was recorded in)."""
    max_draws: int = 50
    """crowdzoo: start/goal draws per start frame before moving to the next start frame."""
    start_clear_time: float = 1.0
    """crowdzoo: no recorded pedestrian comes within d_c of the robot's start during this many seconds, so a
    robot that stands still that long is not hit. Without it (manifest version 1) 7.6 % of the test episodes
    had a pedestrian walk into the robot's start within 1 s, 3.2 % within 0.5 s: collisions no policy can
    avoid. The paper states no rule."""


class ManifestMismatchError(ValueError):
    """The manifest does not match the ETH-UCY data found (other files, missing scene, frame out of range)."""


# ------------------------------------------------------------------------------------------------ geometry


@dataclasses.dataclass(frozen=True)
class SceneGeometry:
    """The dominant flow of a scene and the robot's start/goal bands across it.

    Attributes:
        flow_axis: u, unit principal axis of the recorded velocities. Shape: (2,).
        cross_axis: n, u rotated by +90°. Shape: (2,).
        flow_center: Median of the recorded positions along n (m); the two bands lie on either side of it.
        band_low: (lo, hi) along n (m) of the band below the flow centre.
        band_high: (lo, hi) along n (m) of the band above it.
        along: (lo, hi) along u (m) of both bands.
        grid_origin: Lower-left corner of the walkable grid. Shape: (2,), m.
        cell: Walkable grid cell size (m).
        walkable: Cells where some pedestrian was recorded. Shape: (W, H), bool.
    """

    flow_axis: np.ndarray
    cross_axis: np.ndarray
    flow_center: float
    band_low: tuple[float, float]
    band_high: tuple[float, float]
    along: tuple[float, float]
    grid_origin: np.ndarray
    cell: float
    walkable: np.ndarray

    def is_walkable(self, p: np.ndarray) -> bool:
        """Whether position `p` (shape (2,), m) lies in a cell some pedestrian was recorded in."""
        ij = np.floor((np.asarray(p) - self.grid_origin) / self.cell).astype(int)
        return bool(0 <= ij[0] < self.walkable.shape[0] and 0 <= ij[1] < self.walkable.shape[1]
                    and self.walkable[ij[0], ij[1]])

    def side(self, p: np.ndarray) -> float:
        """Signed distance (m) of `p` (shape (2,)) from the flow centre line, along n."""
        return float(np.asarray(p) @ self.cross_axis - self.flow_center)


def scene_geometry(recordings: Sequence[Recording], rules: EpisodeRules = EpisodeRules(),
                   config: Config = DEFAULT) -> SceneGeometry:
    """The dominant flow direction and start/goal bands of a scene, from its recorded tracks."""
    xy = np.concatenate([r.xy for r in recordings])
    vel = np.concatenate([r.vel for r in recordings])
    moving = vel[np.linalg.norm(vel, axis=1) > config.grouping.static_speed]
    w, v = np.linalg.eigh(moving.T @ moving)  # second moment: flows in both directions along one axis count
    u = v[:, int(np.argmax(w))]
    if u[0] < 0 or (u[0] == 0 and u[1] < 0):  # a fixed sign, so the same data give the same axis
        u = -u
    n = np.array([-u[1], u[0]])
    pn, pu = xy @ n, xy @ u
    lo, hi = rules.cross_band
    q = np.quantile(pn, [lo, hi, 1 - hi, 1 - lo, 0.5])
    qa = np.quantile(pu, list(rules.along_band))
    origin = xy.min(axis=0)
    ij = np.floor((xy - origin) / rules.walkable_cell).astype(int)
    walk = np.zeros(tuple(ij.max(axis=0) + 1), bool)
    walk[ij[:, 0], ij[:, 1]] = True
    return SceneGeometry(flow_axis=u, cross_axis=n, flow_center=float(q[4]), band_low=(float(q[0]), float(q[1])),
                         band_high=(float(q[2]), float(q[3])), along=(float(qa[0]), float(qa[1])),
                         grid_origin=origin, cell=rules.walkable_cell, walkable=walk)


# ------------------------------------------------------------------------------------------------ manifest


def _split_range(rec: Recording, split: str, rules: EpisodeRules) -> tuple[int, int]:
    """Steps [first, last] (inclusive) a window of `split` may cover."""
    boundary = int(math.floor((1.0 - rules.test_fraction) * (rec.num_steps - 1)))
    return (0, boundary - 1) if split == "train" else (boundary, rec.num_steps - 1)


def split_bounds(rec: Recording, split: str, rules: EpisodeRules = EpisodeRules()) -> tuple[int, int]:
    """Steps [first, last] (inclusive) of `rec` that belong to `split`: the test range is the recording's last
    `EpisodeRules.test_fraction`, val the last `VAL_FRACTION` of what precedes it, train the rest."""
    first, last = _split_range(rec, "test" if split == "test" else "train", rules)
    if split == "test":
        return first, last
    cut = int(math.floor((1.0 - VAL_FRACTION) * (last + 1)))
    return (cut, last) if split == "val" else (0, cut - 1)


def time_split(entries: list[dict], recordings: dict[str, Recording], split: str,
               rules: EpisodeRules = EpisodeRules()) -> list[dict]:
    """The manifest's train windows that lie wholly inside `split`'s range ("train" or "val", `split_bounds`).

    A window that straddles the cut belongs to neither, so train and val share no time step and no pedestrian
    state. Val keeps at most `VAL_PER_SCENE` windows per scene, evenly spaced in manifest order.
    """
    out = []
    for e in entries:
        rec = recordings[e["recording"]]
        lo, hi = split_bounds(rec, split, rules)
        end = int(e["start_step"]) + int(round(e["time_limit"] / rec.dt))
        if lo <= int(e["start_step"]) and end <= hi:
            out.append(e)
    if split != "val":
        return out
    kept = []
    for scene in dict.fromkeys(e["scene"] for e in out):
        mine = [e for e in out if e["scene"] == scene]
        k = min(VAL_PER_SCENE, len(mine))
        kept += [mine[int(j)] for j in np.unique(np.floor((np.arange(k) + 0.5) * len(mine) / k).astype(np.int64))]
    return kept


def _stride(rec: Recording) -> int:
    return int(round(float(_ANNOTATION_STEP_S) / rec.dt))


def _candidates(recs: Sequence[Recording], split: str, rules: EpisodeRules) -> list[tuple[int, int]]:
    out = []
    for ri, rec in enumerate(recs):
        lo, hi = _split_range(rec, split, rules)
        counts = rec.active_counts()
        stride = _stride(rec)
        first = -(-lo // stride) * stride
        for s in range(first, hi + 1, stride):
            if counts[s] >= rules.min_humans_at_start:
                out.append((ri, s))
    return out


def _episode_seed(seed: int, split: str, scene: str, index: int) -> int:
    ss = np.random.SeedSequence(entropy=seed, spawn_key=(MANIFEST_SPLITS.index(split), SCENES.index(scene), index))
    return int(ss.generate_state(1, np.uint32)[0])


def _draw_task(rng: np.random.Generator, geo: SceneGeometry) -> tuple[np.ndarray, np.ndarray]:
    bands = [geo.band_low, geo.band_high]
    if rng.random() < 0.5:
        bands.reverse()
    pts = []
    for band in bands:
        a = rng.uniform(*geo.along)
        c = rng.uniform(*band)
        pts.append(a * geo.flow_axis + c * geo.cross_axis)
    return pts[0], pts[1]


def _scene_entries(scene: str, recs: Sequence[Recording], split: str, count: int, seed: int,
                   rules: EpisodeRules, config: Config) -> list[dict]:
    geo = scene_geometry(recs, rules, config)
    cands = _candidates(recs, split, rules)
    if not cands:
        raise ValueError(f"ETH-UCY scene {scene!r}: no {split} start frame with "
                         f"{rules.min_humans_at_start} pedestrians present")
    order = np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(
        MANIFEST_SPLITS.index(split), SCENES.index(scene), 2**31))).permutation(len(cands))
    dt, d_c = recs[0].dt, config.world.collision_distance
    clear_steps = 1 + max(0, int(round(rules.start_clear_time / dt)))
    entries, cursor = [], 0
    for i in range(count):
        ep_seed = _episode_seed(seed, split, scene, i)
        rng = np.random.default_rng(ep_seed)
        for attempt in range(len(cands)):
            ri, s = cands[order[(cursor + attempt) % len(cands)]]
            rec = recs[ri]
            _, hi = _split_range(rec, split, rules)
            found = None
            for _ in range(rules.max_draws):
                start, goal = (np.round(p, 3) for p in _draw_task(rng, geo))
                if not (geo.is_walkable(start) and geo.is_walkable(goal)):
                    continue
                tl = round(straight_line_time_limit(start, goal, config.robot.v_max, config.world.timeout_factor), 3)
                max_steps = int(round(tl / dt))
                if s + max_steps > hi:
                    continue
                w = rec.window(s, clear_steps)
                d = np.linalg.norm(w["positions"] - start, axis=-1)
                if np.any(w["active"] & (d < d_c)):
                    continue  # a pedestrian walks into the start within start_clear_time: redraw
                found = (start, goal, tl)
                break
            if found is not None:
                cursor += attempt + 1
                break
        else:
            raise ValueError(f"ETH-UCY scene {scene!r}: could not place {split} episode {i}")
        start, goal, tl = found
        entries.append({
            "scene": scene, "recording": rec.name, "start_frame": int(round(rec.step_to_frame(s))),
            "start_step": int(s), "start": [float(start[0]), float(start[1])],
            "goal": [float(goal[0]), float(goal[1])], "time_limit": tl, "seed": ep_seed,
        })
    return entries


def build_manifest(data_dir: str | os.PathLike | None = None, seed: int = MANIFEST_SEED, *,
                   rules: EpisodeRules = EpisodeRules(), config: Config = DEFAULT) -> dict:
    """Cut the training and test episodes of all five scenes and return the manifest (a JSON-able dict).

    ``{"version", "dt", "seed", "rules", "sources": {relpath: {"sha256", "size", "scene", "recording"}},
    "train": [...], "test": [...]}``; each entry holds ``scene``, ``recording``, ``start_frame`` (source frame
    id at step 0), ``start_step`` (on the recording's dt grid), ``start``, ``goal`` (m, rounded to 1 mm),
    ``time_limit`` (s) and ``seed`` (the seed of that episode's start/goal draw). The same data and seed give
    the same manifest on any machine.
    """
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    root = find_eth_ucy_dir(data_dir)
    recs = {sc: load_scene(sc, root, dt=config.world.dt) for sc in SCENES}
    sources = {}
    for sc, rs in recs.items():
        for r in rs:
            sources[r.source] = {"sha256": r.sha256, "size": (root / r.source).stat().st_size,
                                 "scene": sc, "recording": r.name}
    out: dict[str, Any] = {"version": MANIFEST_VERSION, "dt": config.world.dt, "seed": int(seed),
                           "rules": dataclasses.asdict(rules), "sources": sources}
    for split, total in (("train", rules.num_train), ("test", rules.num_test)):
        per = [total // len(SCENES) + (k < total % len(SCENES)) for k in range(len(SCENES))]
        out[split] = [e for sc, c in zip(SCENES, per)
                      for e in _scene_entries(sc, recs[sc], split, c, int(seed), rules, config)]
    return json.loads(json.dumps(out))  # JSON types (lists, not tuples), as a loaded manifest has


def write_manifest(path: str | os.PathLike | None = None, data_dir: str | os.PathLike | None = None,
                   seed: int = MANIFEST_SEED) -> pathlib.Path:
    """Build the manifest and write it gzipped (byte-identical for the same data and seed); default: the
    package's ``crowdzoo/data/eth_ucy_manifest.json.gz``."""
    path = pathlib.Path(path) if path is not None else MANIFEST_PATH
    manifest = build_manifest(data_dir, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = json.dumps(manifest, separators=(",", ":"), sort_keys=False).encode()
    with open(path, "wb") as raw, gzip.GzipFile(filename="", fileobj=raw, mode="wb", mtime=0) as f:
        f.write(payload)
    return path


def load_manifest(manifest: str | os.PathLike | dict | None = None) -> dict:
    """The manifest dict: `manifest` itself when a dict, else read from the path (default: the shipped one)."""
    if isinstance(manifest, dict):
        return manifest
    path = pathlib.Path(manifest) if manifest is not None else MANIFEST_PATH
    if not path.is_file():
        raise FileNotFoundError(f"ETH-UCY manifest {path} not found; generate it with "
                                f"crowdzoo.scenarios.eth_ucy.write_manifest()")
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", encoding="utf-8") as f:
        out = json.load(f)
    if out.get("version") != MANIFEST_VERSION:
        raise ManifestMismatchError(f"{path}: manifest version {out.get('version')!r}, expected {MANIFEST_VERSION}")
    return out


def _check_scene(scene: str, recs: Sequence[Recording], manifest: dict, root: pathlib.Path) -> None:
    want = {k: v for k, v in manifest["sources"].items() if v["scene"] == scene}
    have = {r.source: r for r in recs}
    if not want:
        raise ManifestMismatchError(f"ETH-UCY scene {scene!r}: the manifest lists no source file for it")
    for relpath, info in want.items():
        if relpath not in have:
            raise ManifestMismatchError(
                f"ETH-UCY scene {scene!r}: the manifest was built from {relpath}, but crowdzoo reads "
                f"{sorted(have)} from {root} (is {relpath} missing there?)")
        if have[relpath].sha256 != info["sha256"]:
            raise ManifestMismatchError(
                f"ETH-UCY scene {scene!r}: {root / relpath} has sha256 {have[relpath].sha256[:12]}…, the manifest "
                f"expects {info['sha256'][:12]}…; these are not the files the episodes were cut from")


def _check_entry(e: dict, rec: Recording, index: int, split: str) -> None:
    where = f"ETH-UCY scene {e['scene']!r}, {split} entry {index}"
    if not rec.frame0 <= e["start_frame"] <= rec.frame_last:
        raise ManifestMismatchError(f"{where}: start frame {e['start_frame']} is outside recording {rec.name} "
                                    f"(frames {rec.frame0}–{rec.frame_last})")
    if abs(rec.step_to_frame(e["start_step"]) - e["start_frame"]) > 1e-6:
        raise ManifestMismatchError(f"{where}: start step {e['start_step']} is frame "
                                    f"{rec.step_to_frame(e['start_step']):g} of {rec.name}, not {e['start_frame']}")
    max_steps = int(round(e["time_limit"] / rec.dt))
    if e["start_step"] + max_steps > rec.num_steps - 1:
        raise ManifestMismatchError(f"{where}: the window runs past the end of recording {rec.name}")

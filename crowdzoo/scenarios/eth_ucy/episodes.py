"""The episodes of a split as a lazy sequence, built from the manifest and the cached recordings."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import overload

import numpy as np

from crowdzoo.config import DEFAULT, Config
from crowdzoo.scenarios.data_dir import find_eth_ucy_dir
from crowdzoo.core.episode import Episode
from crowdzoo.scenarios.eth_ucy.manifest import (SPLITS, ManifestMismatchError, _check_entry, _check_scene,
                                                 load_manifest, split_bounds, time_split)
from crowdzoo.scenarios.eth_ucy.reading import SCENES
from crowdzoo.scenarios.eth_ucy.recording import Recording, load_scene

DATASET = "eth_ucy"


class EthUcyEpisodes(Sequence[Episode]):
    """The episodes of one split, built on demand from the manifest and the cached recordings."""

    def __init__(self, split: str, entries: list[dict], recordings: dict[str, Recording], config: Config = DEFAULT):
        self.split = split
        self._entries = entries
        self._recordings = recordings
        self._config = config
        counts: dict[str, int] = {}
        self._scene_index = []
        for e in entries:  # episode k of its scene, for the name
            self._scene_index.append(counts.get(e["scene"], 0))
            counts[e["scene"]] = self._scene_index[-1] + 1

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def entries(self) -> list[dict]:
        """The manifest descriptors (read-only by convention)."""
        return self._entries

    def step_ranges(self) -> list[tuple[str, int, int]]:
        """(recording, first step, last step) of each episode's window, on the recording's dt grid: which
        episodes share pedestrians (the val split is cut by time for this reason, `time_split`)."""
        out = []
        for e in self._entries:
            steps = int(round(e["time_limit"] / self._recordings[e["recording"]].dt))
            out.append((e["recording"], int(e["start_step"]), int(e["start_step"]) + steps))
        return out

    @overload
    def __getitem__(self, i: int) -> Episode: ...
    @overload
    def __getitem__(self, i: slice) -> list[Episode]: ...

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        if not isinstance(i, (int, np.integer)):
            raise TypeError(f"episode index must be an int or slice, got {type(i).__name__}")
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"episode index {i} out of range for {n} {self.split} episodes")
        i = int(i) % n
        e = self._entries[i]
        rec = self._recordings[e["recording"]]
        max_steps = int(round(e["time_limit"] / rec.dt))
        w = rec.window(e["start_step"], max_steps + 1, bounds=split_bounds(rec, self.split))
        start, goal = np.asarray(e["start"], float), np.asarray(e["goal"], float)
        d = goal - start
        scene_index = self._scene_index[i]
        return Episode(
            name=f"{DATASET}/{self.split}/{e['scene']}/{scene_index:04d}", dataset=DATASET, scene=e["scene"],
            seed=int(e["seed"]), dt=rec.dt, robot_start=start, robot_goal=goal,
            robot_heading=float(math.atan2(d[1], d[0])), time_limit=float(e["time_limit"]),
            human_positions=w["positions"], human_velocities=w["velocities"], human_active=w["active"],
            human_goals=w["goals"], human_pref_speed=w["pref_speed"], start_frame=int(e["start_frame"]),
        )


def episodes(split: str, data_dir: str | os.PathLike | None = None, *,
             manifest: str | os.PathLike | dict | None = None, config: Config = DEFAULT) -> EthUcyEpisodes:
    """The ``"train"``, ``"val"`` or ``"test"`` ETH-UCY episodes of the manifest, as a lazy sequence.

    The manifest holds 5,000 train and 500 test windows. Val is the time-disjoint tail of each recording's train
    range (`time_split`: 476 episodes, at most 100 per scene) and train keeps the windows before it (3,627); the
    windows that straddle the cut are used by neither. A pedestrian's online goal and speed come only from its
    track inside the episode's split (`Recording.window`).

    Args:
        split: ``"train"``, ``"val"`` or ``"test"``.
        data_dir: The ETH-UCY folder (see `find_eth_ucy_dir`).
        manifest: A manifest dict or path; default the shipped one.
        config: Its ``world.dt`` must equal the manifest's dt.

    Raises:
        ValueError: unknown split, or a dt that differs from the manifest's.
        ManifestMismatchError: the data found differ from those the manifest was cut from (names the scene).
        DatasetNotFoundError: no data folder.
    """
    if split not in SPLITS:
        raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
    man = load_manifest(manifest)
    if abs(float(man["dt"]) - config.world.dt) > 1e-12:
        raise ValueError(f"the manifest was cut on dt = {man['dt']} s, config.world.dt is {config.world.dt} s")
    root = find_eth_ucy_dir(data_dir)
    entries = man["train" if split == "val" else split]
    recordings: dict[str, Recording] = {}
    for scene in dict.fromkeys(e["scene"] for e in entries):
        if scene not in SCENES:
            raise ManifestMismatchError(f"manifest scene {scene!r} is not an ETH-UCY scene {list(SCENES)}")
        recs = load_scene(scene, root, dt=float(man["dt"]))
        _check_scene(scene, recs, man, root)
        recordings.update({r.name: r for r in recs})
    for k, e in enumerate(entries):
        if e["recording"] not in recordings:
            raise ManifestMismatchError(f"ETH-UCY scene {e['scene']!r}, {split} entry {k}: recording "
                                        f"{e['recording']!r} is not among {sorted(recordings)}")
        _check_entry(e, recordings[e["recording"]], k, "train" if split == "val" else split)
    if split != "test":
        entries = time_split(entries, recordings, split)
    return EthUcyEpisodes(split, entries, recordings, config)

"""Resampling tracks onto the control grid (`Recording`), and the on-disk and in-memory cache of recordings."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import pathlib
import warnings
from fractions import Fraction
from typing import Any

import numpy as np

from crowdzoo.cache import cache_root, load_npz, save_npz
from crowdzoo.config import DEFAULT
from crowdzoo.scenarios.data_dir import DatasetNotFoundError, find_eth_ucy_dir
from crowdzoo.core.episode import finite_difference_velocities
from crowdzoo.scenarios.eth_ucy.reading import SCENES, TrackTable, _Source, _sources, read_tracks

_CACHE_FORMAT = 1  # bump when the resampling or the cached arrays change


@dataclasses.dataclass(frozen=True, eq=False)
class Recording:
    """One resampled recording: every track on the control grid, stored ragged (one run per pedestrian).

    Step k of the recording is at time k · dt after its first frame ``frame0``; pedestrian i is active on steps
    ``start[i] … start[i] + length[i] − 1`` and its samples are rows ``offset[i] … offset[i] + length[i] − 1``
    of `xy` and `vel`.

    Attributes:
        name: Recording name (``"seq_eth"``, ``"biwi_eth"``, ``"biwi_hotel"``, ``"students001"``, ...).
        scene: Its scene (``"eth"``, ...).
        source: Path of the source file relative to the data folder.
        sha256: SHA-256 of the source file.
        dt: Grid step (s).
        seconds_per_frame: Video seconds per frame id.
        frame0, frame_last: First and last frame id in the file.
        num_steps: Grid steps covering frame0 … frame_last.
        ped_ids: Source pedestrian ids. Shape: (N,), int64.
        start: First active step. Shape: (N,), int64.
        length: Active steps. Shape: (N,), int64.
        offset: First row in `xy`. Shape: (N,), int64.
        xy: Resampled positions. Shape: (M, 2), m.
        vel: Finite-difference velocities. Shape: (M, 2), m/s.
        goal: Last recorded position of each track. Shape: (N, 2), m.
        pref_speed: Mean recorded speed of each track. Shape: (N,), m/s.
        num_rows: Rows read from the source file.
        skipped_single: Tracks skipped because they have one observation.
        from_cache: Whether this object was read from the on-disk cache.
    """

    name: str
    scene: str
    source: str
    sha256: str
    dt: float
    seconds_per_frame: float
    frame0: int
    frame_last: int
    num_steps: int
    ped_ids: np.ndarray
    start: np.ndarray
    length: np.ndarray
    offset: np.ndarray
    xy: np.ndarray
    vel: np.ndarray
    goal: np.ndarray
    pref_speed: np.ndarray
    num_rows: int
    skipped_single: int
    from_cache: bool = False

    @property
    def num_humans(self) -> int:
        return int(self.start.shape[0])

    @property
    def frames_per_step(self) -> float:
        return self.dt / self.seconds_per_frame

    def step_to_frame(self, step: int) -> float:
        """Source frame id at grid step `step` (may be fractional between annotated frames)."""
        return self.frame0 + step * self.frames_per_step

    def active_counts(self) -> np.ndarray:
        """Pedestrians active at each step. Shape: (num_steps,), int."""
        diff = np.zeros(self.num_steps + 1, np.int64)
        np.add.at(diff, self.start, 1)
        np.add.at(diff, self.start + self.length, -1)
        return np.cumsum(diff[:-1])

    def track(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Positions (L, 2) m and velocities (L, 2) m/s of pedestrian `i` from its first active step."""
        sl = slice(int(self.offset[i]), int(self.offset[i] + self.length[i]))
        return self.xy[sl], self.vel[sl]

    def window(self, step: int, num_steps: int, bounds: tuple[int, int] | None = None) -> dict[str, np.ndarray]:
        """Dense arrays of steps ``step … step + num_steps − 1`` for the pedestrians active in them.

        Returns a dict with ``positions`` (T, N, 2) m, ``velocities`` (T, N, 2) m/s, ``active`` (T, N) bool,
        ``goals`` (N, 2) m, ``pref_speed`` (N,) m/s and ``index`` (N,) (rows of this recording's pedestrians),
        pedestrians ordered by first active step, then id.

        With `bounds` (first, last step of a split, inclusive) a pedestrian's goal and preferred speed, which online
        (ORCA) pedestrians walk by, come only from the part of its track inside them: the last position there and
        the mean speed there. A track wholly inside keeps its recorded goal and speed; one that crosses into another
        split would otherwise carry that split's destination.
        """
        T = int(num_steps)
        end = self.start + self.length
        idx = np.flatnonzero((self.start < step + T) & (end > step))
        idx = idx[np.lexsort((self.ped_ids[idx], self.start[idx]))]
        N = idx.size
        pos = np.zeros((T, N, 2))
        vel = np.zeros((T, N, 2))
        act = np.zeros((T, N), bool)
        for j, i in enumerate(idx):
            a = max(int(self.start[i]), step)
            b = min(int(end[i]), step + T)
            rows = slice(int(self.offset[i]) + a - int(self.start[i]), int(self.offset[i]) + b - int(self.start[i]))
            pos[a - step : b - step, j] = self.xy[rows]
            vel[a - step : b - step, j] = self.vel[rows]
            act[a - step : b - step, j] = True
        goals, pref = self.goal[idx].copy(), self.pref_speed[idx].copy()
        if bounds is not None:
            lo, hi = int(bounds[0]), int(bounds[1])
            for j, i in enumerate(idx):
                first, last = int(self.start[i]), int(end[i]) - 1
                if first >= lo and last <= hi:
                    continue
                a, b = max(first, lo), min(last, hi)
                rows = self.xy[int(self.offset[i]) + a - first : int(self.offset[i]) + b - first + 1]
                goals[j] = rows[-1]
                seg = np.linalg.norm(np.diff(rows, axis=0), axis=1)
                pref[j] = float(seg.mean()) / self.dt if seg.size else float(np.linalg.norm(
                    self.vel[int(self.offset[i]) + a - first]))
        return {"positions": pos, "velocities": vel, "active": act, "goals": goals, "pref_speed": pref, "index": idx}

    def speeds(self) -> np.ndarray:
        """Speed |v| of every active sample. Shape: (M,), m/s."""
        return np.linalg.norm(self.vel, axis=1)


def _file_sha256(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def resample_tracks(table: TrackTable, seconds_per_frame: float, dt: float) -> dict[str, Any]:
    """Resample every track of `table` onto the grid ``t_k = k · dt`` (t = 0 at the file's first frame).

    Linear interpolation within each track, no extrapolation; velocities by `finite_difference_velocities`.

    Args:
        table: The rows of one file (`read_tracks`).
        seconds_per_frame: Video seconds per frame id (s).
        dt: Grid step (s).

    Returns:
        The array fields of `Recording` (``ped_ids``, ``start``, ``length``, ``offset``, ``xy``, ``vel``,
        ``goal``, ``pref_speed``) and ``frame0``, ``frame_last``, ``num_steps``, ``skipped_single``.
    """
    if not (dt > 0 and seconds_per_frame > 0):
        raise ValueError(f"dt and seconds_per_frame must be positive, got {dt}, {seconds_per_frame}")
    fps_step = float(Fraction(dt).limit_denominator(10**6) / Fraction(seconds_per_frame).limit_denominator(10**6))
    frame0 = int(table.frame.min())
    frame_last = int(table.frame.max())
    num_steps = int(math.floor((frame_last - frame0) / fps_step + 1e-9)) + 1
    order = np.lexsort((table.frame, table.ped))
    ped_sorted = table.ped[order]
    bounds = np.flatnonzero(np.diff(ped_sorted)) + 1
    groups = np.split(order, bounds)
    ids, starts, lengths, goals, prefs, chunks = [], [], [], [], [], []
    skipped = 0
    for g in groups:
        if g.size < 2:
            skipped += 1
            continue
        f = (table.frame[g] - frame0).astype(np.float64)  # frames since frame0, strictly increasing
        k0 = int(math.ceil(f[0] / fps_step - 1e-9))
        k1 = int(math.floor(f[-1] / fps_step + 1e-9))
        grid = np.arange(k0, k1 + 1) * fps_step
        p = np.stack([np.interp(grid, f, table.xy[g, 0]), np.interp(grid, f, table.xy[g, 1])], axis=1)
        ids.append(int(table.ped[g[0]]))
        starts.append(k0)
        lengths.append(k1 - k0 + 1)
        goals.append(table.xy[g[-1]])
        chunks.append(p)
    lengths_a = np.asarray(lengths, np.int64)
    offset = np.concatenate([[0], np.cumsum(lengths_a)[:-1]]).astype(np.int64) if lengths else np.zeros(0, np.int64)
    xy = np.concatenate(chunks) if chunks else np.zeros((0, 2))
    # Velocities: all tracks packed into one column with an inactive separator row after each track.
    M = xy.shape[0]
    packed_rows = np.arange(M) + np.repeat(np.arange(len(lengths)), lengths_a)
    packed = np.zeros((M + len(lengths), 1, 2))
    packed_act = np.zeros((M + len(lengths), 1), bool)
    packed[packed_rows, 0] = xy
    packed_act[packed_rows, 0] = True
    vel = finite_difference_velocities(packed, packed_act, dt)[packed_rows, 0] if M else np.zeros((0, 2))
    for L, off in zip(lengths, offset):
        seg = np.linalg.norm(np.diff(xy[off : off + L], axis=0), axis=1)
        prefs.append(float(seg.mean()) / dt if seg.size else 0.0)
    return {
        "ped_ids": np.asarray(ids, np.int64), "start": np.asarray(starts, np.int64), "length": lengths_a,
        "offset": offset, "xy": xy, "vel": vel,
        "goal": np.asarray(goals, np.float64).reshape(-1, 2), "pref_speed": np.asarray(prefs, np.float64),
        "frame0": frame0, "frame_last": frame_last, "num_steps": num_steps, "skipped_single": skipped,
    }


# ------------------------------------------------------------------------------------------------ cache


def cache_dir() -> pathlib.Path | None:
    """Folder of the resampled-recording cache, ``<root>/eth_ucy`` (`crowdzoo.cache.cache_root`); None when off."""
    root = cache_root()
    return None if root is None else root / "eth_ucy"


_MEMORY: dict[tuple, Recording] = {}
_ARRAY_FIELDS = ("ped_ids", "start", "length", "offset", "xy", "vel", "goal", "pref_speed")
_SCALAR_FIELDS = ("frame0", "frame_last", "num_steps", "num_rows", "skipped_single")


def clear_memory_cache() -> None:
    """Forget the recordings kept in memory (the on-disk cache stays)."""
    _MEMORY.clear()


def _cache_key(src: _Source, path: pathlib.Path, dt: float) -> str:
    st = path.stat()
    key = json.dumps([_CACHE_FORMAT, str(path.resolve()), st.st_size, st.st_mtime_ns, src.fmt,
                      str(src.seconds_per_frame), repr(float(dt))])
    return hashlib.sha256(key.encode()).hexdigest()[:20]


def _load_recording(src: _Source, root: pathlib.Path, dt: float, use_cache: bool) -> Recording:
    path = root / src.relpath
    if not path.is_file():
        raise DatasetNotFoundError(
            f"ETH-UCY scene {src.scene!r}: {path} is missing (the data folder {root} has raw/all_data but not "
            f"{src.relpath}); get the full Social-GAN datasets.zip (see crowdzoo.scenarios.data_dir)"
        )
    key = _cache_key(src, path, dt)
    if use_cache and (src.recording, key) in _MEMORY:
        return _MEMORY[(src.recording, key)]
    folder = cache_dir() if use_cache else None
    cfile = None if folder is None else folder / f"{src.recording}-{key}.npz"
    rec = None
    z = None if cfile is None else load_npz(cfile)
    if z is not None:
        try:
            fields = {k: z[k] for k in _ARRAY_FIELDS}
            fields.update({k: int(z[k]) for k in _SCALAR_FIELDS})
            rec = Recording(name=src.recording, scene=src.scene, source=src.relpath, sha256=str(z["sha256"]),
                            dt=float(dt), seconds_per_frame=float(src.seconds_per_frame), from_cache=True, **fields)
        except (KeyError, ValueError, TypeError) as exc:  # a damaged cache file is rebuilt
            warnings.warn(f"ignoring unreadable ETH-UCY cache file {cfile}: {exc}", stacklevel=2)
            rec = None
    if rec is None:
        table = read_tracks(path, src.fmt)
        fields = resample_tracks(table, float(src.seconds_per_frame), dt)
        fields["num_rows"] = int(table.frame.size)
        rec = Recording(name=src.recording, scene=src.scene, source=src.relpath, sha256=_file_sha256(path),
                        dt=float(dt), seconds_per_frame=float(src.seconds_per_frame), from_cache=False, **fields)
        if cfile is not None:
            save_npz(cfile, sha256=np.asarray(rec.sha256), **{k: getattr(rec, k) for k in _ARRAY_FIELDS},
                     **{k: np.asarray(getattr(rec, k)) for k in _SCALAR_FIELDS})
    if use_cache:
        _MEMORY[(src.recording, key)] = rec
    return rec


def load_scene(scene: str, data_dir: str | os.PathLike | None = None, *, dt: float | None = None,
               use_cache: bool = True) -> tuple[Recording, ...]:
    """The resampled recordings of one scene.

    Args:
        scene: One of `SCENES`.
        data_dir: The ETH-UCY folder (see `find_eth_ucy_dir`).
        dt: Grid step (s); default ``DEFAULT.world.dt``.
        use_cache: Read and write the on-disk and in-memory caches.

    Raises:
        ValueError: unknown scene (the message lists the valid ones) or a bad source file.
        DatasetNotFoundError: the folder or a file of the scene is missing.
    """
    if scene not in SCENES:
        raise ValueError(f"unknown ETH-UCY scene {scene!r}; valid scenes are {list(SCENES)}")
    dt = DEFAULT.world.dt if dt is None else float(dt)
    root = find_eth_ucy_dir(data_dir)
    return tuple(_load_recording(s, root, dt, use_cache) for s in _sources(scene, root))

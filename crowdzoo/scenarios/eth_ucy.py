"""ETH-UCY pedestrian tracks as crowdzoo episodes: reader, resampling, episodes, manifest and statistics.

The data are the five ETH-UCY scenes of trajectory prediction (ETH and HOTEL: Pellegrini et al., "You'll never
walk alone", ICCV 2009; UNIV and ZARA: Lerner et al., "Crowds by example", CGF 2007), in the world coordinates of
the Social-GAN ``datasets.zip`` (Gupta et al., CVPR 2018). They cannot ship with crowdzoo; see
`crowdzoo.scenarios.data_dir` for where they are looked for. Episodes are built as in HiCrowd (Zhu et al.): a
segment of a recording with dense interaction, and a robot that must cross the scene's dominant pedestrian flow.

Scenes and recordings
    ======  ==========================================  ================================================
    scene   recording(s)                                time base
    ======  ==========================================  ================================================
    eth     ``ewap_original/seq_eth/obsmat.txt`` when   0.4 s per 6 video frames (the original ETH
            present, else ``raw/all_data/biwi_eth.txt`` annotation). ``biwi_eth.txt`` carries the same frame
                                                        ids resampled to steps of 10, so one of its steps is
                                                        10/6 × 0.4 s ≈ 0.667 s, not the 0.4 s the trajectory
                                                        benchmarks assume (read at 0.4 s its median speed is
                                                        2.45 m/s; at the real time base 1.47 m/s).
    hotel   ``raw/all_data/biwi_hotel.txt``             0.4 s per 10 frames, its real rate (HiCrowd's public
                                                        code replays HOTEL at 0.6× speed; crowdzoo does not).
    univ    ``students001.txt`` + ``students003.txt``   0.4 s per 10 frames (25 fps video)
    zara1   ``crowds_zara01.txt``                       0.4 s per 10 frames
    zara2   ``crowds_zara02.txt``                       0.4 s per 10 frames
    ======  ==========================================  ================================================

    ``uni_examples.txt`` and ``crowds_zara03.txt`` are not used, for training or test: they are not among the
    five benchmark scenes, so using them would make the training episodes come from other recordings than the
    test episodes (uni_examples also rarely has five pedestrians at once: 3.7 per frame on average, 9 at most).

Resampling
    Every track (one pedestrian of one recording) is linearly interpolated, within the track only, onto the
    control grid ``t_k = k · dt`` (``DEFAULT.world.dt`` = 0.1 s), ``t = 0`` at the recording's first frame. A
    pedestrian is active from the first grid step at or after its first observation to the last grid step at
    or before its last observation (no extrapolation). Velocities are `finite_difference_velocities` of the
    resampled track. Tracks with a single observation cannot be resampled; they are skipped and counted
    (`Recording.skipped_single`; biwi_hotel has none, the original ETH annotation has none). Everything else
    in a file is used or raises an error naming file and line.

Episodes (HiCrowd)
    - Start: a step on the 0.4 s annotation grid of a recording at which at least
      ``EpisodeRules.min_humans_at_start`` (5) pedestrians are active, so the episode has dense interaction
      from its first step.
    - Robot start and goal: the scene's dominant flow axis u is the principal axis of all recorded velocities
      (of pedestrians faster than ``DEFAULT.grouping.static_speed``); n is perpendicular to it. The start and
      goal are drawn uniformly from two bands on opposite sides of the flow: across it, between the 5 % and
      20 % quantiles of the pedestrians' positions along n and between the 80 % and 95 % quantiles; along it,
      between the 20 % and 80 % quantiles of positions along u. Which band holds the start is a coin flip. A
      draw is kept only where pedestrians were recorded (both points in a 0.5 m cell that some pedestrian
      visited: the scene's walkable extent), and only if no recorded pedestrian comes within
      ``DEFAULT.world.collision_distance`` of the start during the first ``EpisodeRules.start_clear_time``
      (1 s), so a robot that stands still that long is not hit (an impossible start is redrawn). The robot
      faces its goal. Time limit: `straight_line_time_limit` with ``DEFAULT.robot.v_max`` and
      ``DEFAULT.world.timeout_factor`` (3×).
    - The whole window, steps 0 … max_steps, lies inside its split's time range of the recording.
    - Sets: 5,000 training and 500 test episodes, split evenly over the five scenes. The test range of each
      recording is its last 20 % in time (the same range as Social-GAN's ``raw/val`` files); training windows
      lie entirely before it. Train and test therefore share no start frame and no (time, position) sample; a
      pedestrian walking across the boundary appears in both, cut at it. Start frames are used in a seeded
      random order and repeat only once every start frame of the split has been used (UNIV's short test range
      holds fewer start frames than its 100 test episodes).
    - Pedestrians of an episode are those active at some step of its window; ``human_goals`` is each one's
      last recorded position (its destination) and ``human_pref_speed`` its mean recorded speed (path length
      over duration of the whole track).

Manifest
    `build_manifest` writes only episode descriptors (scene, recording, start frame and step, robot start and
    goal, time limit, seed) plus the sha256 of every source file; no pedestrian position. The shipped manifest
    ``crowdzoo/data/eth_ucy_manifest.json.gz`` was generated with `write_manifest` (seed
    ``MANIFEST_SEED``) and is what every method evaluates on. `episodes` builds `Episode` objects from it on
    demand; a data folder whose files differ from those the manifest was built from raises
    `ManifestMismatchError` naming the scene.

Cache
    The resampled recordings are cached as ``.npz`` under ``$CROWDZOO_CACHE/eth_ucy/`` (default
    ``~/.cache/crowdzoo/eth_ucy/``), keyed by each source file's path, size and mtime and by dt, and kept in
    memory for the process once read.
"""

from __future__ import annotations

import dataclasses
import gzip
import hashlib
import json
import math
import os
import pathlib
import tempfile
import warnings
from collections.abc import Sequence
from fractions import Fraction
from typing import Any, overload

import numpy as np

from crowdzoo.config import DEFAULT, Config
from crowdzoo.scenarios.data_dir import DatasetNotFoundError, find_eth_ucy_dir
from crowdzoo.scenarios.episode import Episode, finite_difference_velocities, straight_line_time_limit

DATASET = "eth_ucy"
SCENES: tuple[str, ...] = ("eth", "hotel", "univ", "zara1", "zara2")
"""The five ETH-UCY scenes, in the benchmarks' order."""

SPLITS: tuple[str, ...] = ("train", "test")

MANIFEST_VERSION = 2
"""2: starts clear of pedestrians for `EpisodeRules.start_clear_time`. 1: clear of them at the first step only."""
MANIFEST_SEED = 0
"""Seed of the shipped manifest."""
MANIFEST_PATH = pathlib.Path(__file__).resolve().parent.parent / "data" / "eth_ucy_manifest.json.gz"
"""The shipped manifest, inside the package."""

CACHE_ENV_VAR = "CROWDZOO_CACHE"
"""Environment variable overriding the cache root (default ``~/.cache/crowdzoo``)."""
_CACHE_FORMAT = 1  # bump when the resampling or the cached arrays change

PAPER_HUMANS_PER_EPISODE = (5, 7.3, 22)
"""HiCrowd's reported pedestrians per ETH-UCY episode (min, mean, max), printed next to crowdzoo's."""

_UCY_SECONDS_PER_FRAME = Fraction(1, 25)  # 25 fps video: 10 frames = 0.4 s
_ETH_SECONDS_PER_FRAME = Fraction(1, 15)  # EWAP seq_eth: 6 frames = 0.4 s (info.txt), also biwi_eth's frame ids
_ANNOTATION_STEP_S = Fraction(2, 5)  # 0.4 s, the annotation step of all recordings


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


# --------------------------------------------------------------------------------------------------- reader


@dataclasses.dataclass(frozen=True)
class TrackTable:
    """The rows of one annotation file, in file order.

    Attributes:
        path: The file read.
        frame: Frame ids. Shape: (R,), int64.
        ped: Pedestrian ids. Shape: (R,), int64.
        xy: Ground-plane positions. Shape: (R, 2), m.
        line: 1-based line number of each row. Shape: (R,), int64.
    """

    path: pathlib.Path
    frame: np.ndarray
    ped: np.ndarray
    xy: np.ndarray
    line: np.ndarray


_FORMATS = {
    # name: (separator (None = any whitespace), number of columns, 0-based columns of frame, ped, x, y)
    "tab": ("\t", 4, (0, 1, 2, 3)),
    "obsmat": (None, 8, (0, 1, 2, 4)),
}


def _integral(value: float, what: str, path: pathlib.Path, lineno: int, text: str) -> int:
    if not math.isfinite(value) or value != int(value):
        raise ValueError(f"{path}, line {lineno}: {what} must be a whole number, got {text!r}")
    return int(value)


def read_tracks(path: str | os.PathLike, fmt: str = "auto") -> TrackTable:
    """Read an ETH-UCY annotation file strictly.

    Args:
        path: The file.
        fmt: ``"tab"`` for the Social-GAN layout ``frame_id<TAB>ped_id<TAB>x<TAB>y`` (ids may be written as
            floats, e.g. ``1.0``), ``"obsmat"`` for the original EWAP ``obsmat.txt`` (8 whitespace-separated
            columns; frame, id, pos_x and pos_y are columns 1, 2, 3 and 5), or ``"auto"`` (obsmat when the file
            is named ``obsmat.txt``, else tab).

    Raises:
        ValueError: naming the file and line: a non-numeric or non-finite field, a non-integral frame or
            pedestrian id, a wrong number of columns (a blank line included), a duplicated (frame, ped) row, or
            an empty file. Also for an unknown `fmt`.
    """
    path = pathlib.Path(path)
    if fmt == "auto":
        fmt = "obsmat" if path.name == "obsmat.txt" else "tab"
    if fmt not in _FORMATS:
        raise ValueError(f"fmt must be one of {['auto', *_FORMATS]}, got {fmt!r}")
    sep, ncols, cols = _FORMATS[fmt]
    with open(path, encoding="utf-8", newline=None) as f:
        text = f.read()
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()  # the final newline
    if not lines:
        raise ValueError(f"{path}, line 1: empty file, expected rows 'frame_id ped_id x y'")
    n = len(lines)
    frame = np.empty(n, np.int64)
    ped = np.empty(n, np.int64)
    xy = np.empty((n, 2), np.float64)
    c_f, c_p, c_x, c_y = cols
    for i, raw in enumerate(lines):
        lineno = i + 1
        fields = raw.rstrip("\r").split(sep) if sep else raw.split()
        if sep and fields and fields[-1] == "" and len(fields) == ncols + 1:
            fields.pop()  # a trailing separator
        if len(fields) != ncols:
            layout = "frame_id<TAB>ped_id<TAB>x<TAB>y" if fmt == "tab" else "8 whitespace-separated columns"
            raise ValueError(f"{path}, line {lineno}: expected {ncols} columns ({layout}), got {len(fields)}: {raw!r}")
        vals = []
        for c in (c_f, c_p, c_x, c_y):
            try:
                v = float(fields[c])
            except ValueError:
                raise ValueError(f"{path}, line {lineno}: column {c + 1} is not a number: {fields[c]!r}") from None
            if not math.isfinite(v):
                raise ValueError(f"{path}, line {lineno}: column {c + 1} is not finite: {fields[c]!r}")
            vals.append(v)
        frame[i] = _integral(vals[0], "frame_id", path, lineno, fields[c_f])
        ped[i] = _integral(vals[1], "ped_id", path, lineno, fields[c_p])
        xy[i] = vals[2], vals[3]
    order = np.lexsort((np.arange(n), frame, ped))
    same = (np.diff(ped[order]) == 0) & (np.diff(frame[order]) == 0)
    if same.any():
        k = int(np.flatnonzero(same)[0])
        first, second = sorted((int(order[k]) + 1, int(order[k + 1]) + 1))
        raise ValueError(
            f"{path}, line {second}: duplicated row for frame {frame[second - 1]}, pedestrian {ped[second - 1]} "
            f"(first seen on line {first})"
        )
    return TrackTable(path=path, frame=frame, ped=ped, xy=xy, line=np.arange(1, n + 1, dtype=np.int64))


# ------------------------------------------------------------------------------------------------ recordings


@dataclasses.dataclass(frozen=True)
class _Source:
    recording: str
    scene: str
    relpath: str
    fmt: str
    seconds_per_frame: Fraction


def _sources(scene: str, root: pathlib.Path) -> list[_Source]:
    if scene not in SCENES:
        raise ValueError(f"unknown ETH-UCY scene {scene!r}; valid scenes are {list(SCENES)}")
    raw = "raw/all_data/"
    if scene == "eth":
        if (root / "ewap_original/seq_eth/obsmat.txt").is_file():
            return [_Source("seq_eth", scene, "ewap_original/seq_eth/obsmat.txt", "obsmat", _ETH_SECONDS_PER_FRAME)]
        return [_Source("biwi_eth", scene, raw + "biwi_eth.txt", "tab", _ETH_SECONDS_PER_FRAME)]
    names = {"hotel": ["biwi_hotel"], "univ": ["students001", "students003"],
             "zara1": ["crowds_zara01"], "zara2": ["crowds_zara02"]}[scene]
    return [_Source(n, scene, raw + n + ".txt", "tab", _UCY_SECONDS_PER_FRAME) for n in names]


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

    def window(self, step: int, num_steps: int) -> dict[str, np.ndarray]:
        """Dense arrays of steps ``step … step + num_steps − 1`` for the pedestrians active in them.

        Returns a dict with ``positions`` (T, N, 2) m, ``velocities`` (T, N, 2) m/s, ``active`` (T, N) bool,
        ``goals`` (N, 2) m, ``pref_speed`` (N,) m/s and ``index`` (N,) (rows of this recording's pedestrians),
        pedestrians ordered by first active step, then id.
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
        return {"positions": pos, "velocities": vel, "active": act, "goals": self.goal[idx].copy(),
                "pref_speed": self.pref_speed[idx].copy(), "index": idx}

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


def cache_dir() -> pathlib.Path:
    """Folder of the resampled-recording cache: ``$CROWDZOO_CACHE/eth_ucy`` or ``~/.cache/crowdzoo/eth_ucy``."""
    root = os.environ.get(CACHE_ENV_VAR)
    return (pathlib.Path(root).expanduser() if root else pathlib.Path("~/.cache/crowdzoo").expanduser()) / "eth_ucy"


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
    cfile = cache_dir() / f"{src.recording}-{key}.npz"
    rec = None
    if use_cache and cfile.is_file():
        try:
            with np.load(cfile, allow_pickle=False) as z:
                fields = {k: z[k] for k in _ARRAY_FIELDS}
                fields.update({k: int(z[k]) for k in _SCALAR_FIELDS})
                sha = str(z["sha256"])
            rec = Recording(name=src.recording, scene=src.scene, source=src.relpath, sha256=sha, dt=float(dt),
                            seconds_per_frame=float(src.seconds_per_frame), from_cache=True, **fields)
        except (OSError, KeyError, ValueError) as exc:  # a damaged cache file is rebuilt
            warnings.warn(f"ignoring unreadable ETH-UCY cache file {cfile}: {exc}", stacklevel=2)
            rec = None
    if rec is None:
        table = read_tracks(path, src.fmt)
        fields = resample_tracks(table, float(src.seconds_per_frame), dt)
        fields["num_rows"] = int(table.frame.size)
        rec = Recording(name=src.recording, scene=src.scene, source=src.relpath, sha256=_file_sha256(path),
                        dt=float(dt), seconds_per_frame=float(src.seconds_per_frame), from_cache=False, **fields)
        if use_cache:
            _write_cache(cfile, rec)
    if use_cache:
        _MEMORY[(src.recording, key)] = rec
    return rec


def _write_cache(cfile: pathlib.Path, rec: Recording) -> None:
    try:
        cfile.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=cfile.parent, suffix=".tmp.npz")
        with os.fdopen(fd, "wb") as f:
            np.savez(f, sha256=np.asarray(rec.sha256), **{k: getattr(rec, k) for k in _ARRAY_FIELDS},
                     **{k: np.asarray(getattr(rec, k)) for k in _SCALAR_FIELDS})
        os.replace(tmp, cfile)
    except OSError as exc:  # a read-only home still works, only slower
        warnings.warn(f"could not write the ETH-UCY cache {cfile}: {exc}", stacklevel=3)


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


def median_speed(recordings: Sequence[Recording]) -> float:
    """Median speed (m/s) over every active resampled sample of `recordings` (standing pedestrians included)."""
    return float(np.median(np.concatenate([r.speeds() for r in recordings])))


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
    ss = np.random.SeedSequence(entropy=seed, spawn_key=(SPLITS.index(split), SCENES.index(scene), index))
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
        SPLITS.index(split), SCENES.index(scene), 2**31))).permutation(len(cands))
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
        episodes share pedestrians (`crowdzoo.train.common.split_heldout`, ``mode="time"``)."""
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
        w = rec.window(e["start_step"], max_steps + 1)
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
    """The ``"train"`` (5,000) or ``"test"`` (500) ETH-UCY episodes of the manifest, as a lazy sequence.

    Args:
        split: ``"train"`` or ``"test"``.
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
    entries = man[split]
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
        _check_entry(e, recordings[e["recording"]], k, split)
    return EthUcyEpisodes(split, entries, recordings, config)


# ------------------------------------------------------------------------------------------------ statistics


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
    """A text table of `stats`, with HiCrowd's pedestrians per episode (5 / 7.3 / 22) next to it."""
    head = (f"ETH-UCY {split} episodes".strip() + "\n"
            f"{'scene':<7} {'episodes':>8}  {'peds/episode min/mean/max':>26}  {'peds at start':>16}  "
            f"{'length s min/mean/max':>22}  {'median speed m/s':>16}")
    rows = [head, "-" * len(head.splitlines()[-1])]
    for sc, s in result.items():
        h, a, ln = s["humans"], s["humans_at_start"], s["length_s"]
        rows.append(f"{sc:<7} {s['episodes']:>8}  {h[0]:>8.0f} /{h[1]:>6.1f} /{h[2]:>6.0f}  "
                    f"{a[0]:>4.0f} /{a[1]:>5.1f} /{a[2]:>3.0f}  {ln[0]:>6.1f} /{ln[1]:>6.1f} /{ln[2]:>6.1f}  "
                    f"{s['median_speed']:>16.2f}")
    p = PAPER_HUMANS_PER_EPISODE
    rows.append(f"{'HiCrowd':<7} {'':>8}  {p[0]:>8} /{p[1]:>6} /{p[2]:>6}  (paper, pedestrians per episode)")
    return "\n".join(rows)

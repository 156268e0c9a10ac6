"""Episode frames as RGB arrays, fast enough for ``render_mode="rgb_array"``.

`render_frame` rasterises one `FrameData` snapshot straight into a numpy image buffer: no matplotlib per frame.
Every shape is built from anti-aliased disc "stamps" (a disc is one stamp, a line or a circle outline is a row
of overlapping stamps half a pixel apart), merged per layer by taking each pixel's largest coverage and
alpha-blended onto the image only where they cover it; one small numba kernel does the stamping. A 480 × 480
frame with 60 pedestrians takes about 2 ms.

The world → pixel map is fixed by the world extent (``FrameData.extent``) and the image size, with one scale on
both axes (no distortion), y pointing up and the extent centred in the image. Pass the same extent to every
frame of an episode so that a video does not jump; `world_to_pixel` exposes the same map.

What is drawn, bottom to top: white background with a light metre grid, the map (``FrameData.obstacles``:
filled grey polygons with a dark outline, 2-vertex walls as thick dark lines), the robot's range scan (optional,
``render_frame(show_scan=True)``: a translucent red ray per beam to its hit, a dot on each hit), pedestrians' past
paths (optional),
the robot's observation circle r_obs (dashed grey), the goal (translucent green disc of the goal radius plus a
green star), the robot's trail, the pedestrians (discs coloured by group, a gold halo where the robot observes
them, a velocity tick each; inactive pedestrians are not drawn), the robot (orange disc with a dark heading
line) and the episode time (top-left).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
from numba import njit

from crowdzoo.config import DEFAULT

__all__ = ["FrameData", "FrameStyle", "render_frame", "world_to_pixel", "fit_extent", "map_extent", "DEFAULT_STYLE"]

Color = tuple[int, int, int]


def _as_float(value, name: str, shape: tuple) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise ValueError(f"FrameData.{name} must have shape {want}, got {arr.shape}")
    return arr


def _as_bool(value, name: str, n: int) -> np.ndarray:
    arr = np.asarray(value)
    if arr.shape != (n,):
        raise ValueError(f"FrameData.{name} must have shape ({n},) (one flag per pedestrian), got {arr.shape}")
    return arr.astype(bool, copy=False)


@dataclass
class FrameData:
    """One snapshot of an episode, everything `render_frame` draws.

    Attributes:
        robot_pose: Robot (x, y, θ). Shape: (3,), m and rad.
        robot_radius: Robot body radius (m).
        goal: Robot goal position. Shape: (2,), m.
        goal_radius: Radius (m) within which the goal counts as reached.
        human_pos: Pedestrian positions. Shape: (N, 2), m.
        human_vel: Pedestrian velocities. Shape: (N, 2), m/s.
        human_active: Whether each pedestrian is in the scene; inactive ones are not drawn. Shape: (N,), bool.
        human_radius: Pedestrian radius (m).
        observation_radius: r_obs (m), drawn as a dashed circle around the robot.
        trail: Past robot positions, oldest first. Shape: (L, 2), m (L may be 0).
        human_trails: Optional past pedestrian positions, NaN where inactive. Shape: (L, N, 2), m.
        human_labels: Optional group id of each pedestrian (-1: no group), colours the groups. Shape: (N,), int.
        observed: Optional mask of the pedestrians the robot observes (drawn with a halo). Shape: (N,), bool.
        time: Episode time (s), written in the top-left corner.
        extent: World window (xmin, xmax, ymin, ymax) in m; None fits the content (see `fit_extent`).
        obstacles: The map, `Episode.obstacles`: (M, 2) vertex arrays in m, M ≥ 3 a counterclockwise polygon
            (drawn filled), M = 2 a wall segment (a thick line). Empty: no map.
        scan: Optional range scan of the robot (as in its observation): (S,) ranges in m, beam k at angle 2πk/S
            from the heading; ``render_frame(show_scan=True)`` draws it, computing it from `obstacles` when None.
    """

    robot_pose: np.ndarray
    robot_radius: float
    goal: np.ndarray
    goal_radius: float
    human_pos: np.ndarray
    human_vel: np.ndarray
    human_active: np.ndarray
    human_radius: float
    observation_radius: float
    trail: np.ndarray
    human_trails: np.ndarray | None = None
    human_labels: np.ndarray | None = None
    observed: np.ndarray | None = None
    time: float = 0.0
    extent: tuple[float, float, float, float] | None = None
    obstacles: tuple = ()
    scan: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.robot_pose = _as_float(self.robot_pose, "robot_pose", (3,))
        self.goal = _as_float(self.goal, "goal", (2,))
        self.human_pos = _as_float(self.human_pos, "human_pos", (None, 2))
        n = self.human_pos.shape[0]
        self.human_vel = _as_float(self.human_vel, "human_vel", (n, 2))
        self.human_active = _as_bool(self.human_active, "human_active", n)
        trail = np.asarray(self.trail, dtype=np.float64)
        if trail.size == 0:
            trail = trail.reshape(0, 2)
        self.trail = _as_float(trail, "trail", (None, 2))
        if self.human_trails is not None:
            self.human_trails = _as_float(self.human_trails, "human_trails", (None, n, 2))
        if self.human_labels is not None:
            labels = np.asarray(self.human_labels)
            if labels.shape != (n,) or not np.issubdtype(labels.dtype, np.integer):
                raise ValueError(f"FrameData.human_labels must be an integer array of shape ({n},), "
                                 f"got {labels.dtype} {labels.shape}")
            self.human_labels = labels
        if self.observed is not None:
            self.observed = _as_bool(self.observed, "observed", n)
        for name in ("robot_radius", "goal_radius", "human_radius", "observation_radius"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"FrameData.{name} must be a finite number >= 0 (m), got {value!r}")
            setattr(self, name, value)
        self.time = float(self.time)
        if self.extent is not None:
            self.extent = _check_extent(self.extent, "FrameData.extent")
        self.obstacles = check_obstacles(self.obstacles, "FrameData.obstacles")
        if self.scan is not None:
            self.scan = np.asarray(self.scan, dtype=np.float64)
            if self.scan.ndim != 1 or self.scan.size == 0:
                raise ValueError(f"FrameData.scan must have shape (S,) (one range per beam), got {self.scan.shape}")


@dataclass(frozen=True)
class FrameStyle:
    """Colours (RGB 0–255) and pixel sizes of `render_frame`. The defaults are `DEFAULT_STYLE`."""

    background: Color = (255, 255, 255)
    grid: Color = (234, 234, 234)
    grid_min_px: float = 36.0
    """Grid lines are at 0.5/1/2/5/10… m, the finest step at least this many pixels apart (0: no grid)."""
    robot: Color = (245, 124, 0)
    robot_edge: Color = (150, 60, 0)
    heading: Color = (70, 25, 0)
    trail: Color = (230, 110, 30)
    trail_width_px: float = 2.0
    human: Color = (66, 133, 244)
    """Pedestrians without a group."""
    group_colors: tuple[Color, ...] = (
        (148, 103, 189), (23, 190, 207), (140, 86, 75), (227, 119, 194),
        (188, 189, 34), (40, 53, 147), (127, 127, 127), (0, 137, 123),
    )
    """Colours of groups 0, 1, 2, … (cycled); orange, red and green stay reserved for robot and goal."""
    observed_halo: Color = (255, 193, 7)
    velocity: Color = (25, 45, 90)
    velocity_scale: float = 0.6
    """A velocity tick is the pedestrian's velocity × this many seconds long."""
    goal: Color = (46, 160, 67)
    goal_marker_px: float = 9.0
    observation: Color = (130, 130, 130)
    dash_px: tuple[float, float] = (7.0, 5.0)
    """Dash and gap lengths (px) of the observation circle."""
    human_trail_opacity: float = 0.35
    text: Color = (60, 60, 60)
    line_px: float = 1.6
    """Width (px) of thin lines: velocity ticks, observation circle, human trails."""
    obstacle: Color = (150, 150, 158)
    """Fill of the map's polygons."""
    obstacle_edge: Color = (70, 70, 78)
    """Outline of the polygons and colour of the wall segments."""
    wall_width: float = 0.1
    """Drawn thickness (m) of a 2-vertex wall segment (at least 3 px)."""
    scan: Color = (220, 50, 47)
    scan_opacity: float = 0.3
    """Opacity of the scan rays; their hit dots are drawn opaque."""


DEFAULT_STYLE = FrameStyle()


# ---------------------------------------------------------------------------------------------------------------
# World -> pixel map


def check_obstacles(obstacles, name: str) -> tuple[np.ndarray, ...]:
    """A map to draw as float64 (M, 2) vertex arrays, M >= 2; a one-line ValueError naming `name`[k] otherwise.
    (Drawing needs no winding check: `crowdzoo.core.geometry.as_polygons` validates maps where they are made.)"""
    out = []
    for k, v in enumerate(obstacles):
        v = np.asarray(v, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 2 or not np.isfinite(v).all():
            raise ValueError(f"{name}[{k}] must be a finite (M, 2) vertex array with M >= 2, got shape {v.shape}")
        out.append(v)
    return tuple(out)


def _check_extent(extent, name: str) -> tuple[float, float, float, float]:
    try:
        xmin, xmax, ymin, ymax = (float(v) for v in extent)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (xmin, xmax, ymin, ymax) in m, got {extent!r}") from None
    if not all(math.isfinite(v) for v in (xmin, xmax, ymin, ymax)) or xmax <= xmin or ymax <= ymin:
        raise ValueError(f"{name} must be finite with xmax > xmin and ymax > ymin, got {extent!r}")
    return xmin, xmax, ymin, ymax


def _check_size(size) -> tuple[int, int]:
    try:
        w, h = size
    except (TypeError, ValueError):
        raise ValueError(f"size must be (width, height) in pixels, got {size!r}") from None
    if int(w) != w or int(h) != h or w < 8 or h < 8:
        raise ValueError(f"size must be two integers >= 8 (width, height), got {size!r}")
    return int(w), int(h)


def _map_params(extent, size) -> tuple[float, float, float, float, float]:
    """(scale px/m, world centre x, y, pixel centre col, row) of the world → pixel map."""
    xmin, xmax, ymin, ymax = extent
    w, h = size
    scale = min(w / (xmax - xmin), h / (ymax - ymin))
    return scale, 0.5 * (xmin + xmax), 0.5 * (ymin + ymax), 0.5 * w, 0.5 * h


def world_to_pixel(xy: np.ndarray, extent, size=(480, 480)) -> np.ndarray:
    """Map world points to continuous pixel coordinates, the map `render_frame` uses.

    Args:
        xy: World points. Shape: (..., 2), m.
        extent: (xmin, xmax, ymin, ymax), m; centred in the image at one scale on both axes.
        size: Image (width, height) in pixels.

    Returns:
        (column, row) coordinates. Shape: (..., 2), px. Pixel ``img[r, c]`` covers ``[c, c+1) × [r, r+1)``,
        so ``np.floor`` of the result indexes the pixel containing the point; rows grow downwards (y up).
    """
    extent = _check_extent(extent, "extent")
    size = _check_size(size)
    xy = np.asarray(xy, dtype=np.float64)
    if xy.shape[-1:] != (2,):
        raise ValueError(f"xy must have shape (..., 2), got {xy.shape}")
    scale, cx, cy, pc, pr = _map_params(extent, size)
    out = np.empty_like(xy)
    out[..., 0] = pc + (xy[..., 0] - cx) * scale
    out[..., 1] = pr - (xy[..., 1] - cy) * scale
    return out


def fit_extent(snap: FrameData, margin: float = 0.5) -> tuple[float, float, float, float]:
    """The world window that shows the robot with its observation circle, the goal, the robot's trail, the
    active pedestrians (and their trails) and the map, plus `margin` metres around."""
    x, y = snap.robot_pose[0], snap.robot_pose[1]
    r = snap.observation_radius
    pts = [np.array([[x - r, y - r], [x + r, y + r]]), snap.goal[None], snap.trail,
           snap.human_pos[snap.human_active]]
    if snap.human_trails is not None:
        ht = snap.human_trails.reshape(-1, 2)
        pts.append(ht[np.isfinite(ht).all(axis=1)])
    pts += list(snap.obstacles)
    allp = np.concatenate([p for p in pts if len(p)], axis=0)
    allp = allp[np.isfinite(allp).all(axis=1)]
    pad = margin + max(snap.robot_radius, snap.human_radius, snap.goal_radius)
    lo, hi = allp.min(axis=0) - pad, allp.max(axis=0) + pad
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


# ---------------------------------------------------------------------------------------------------------------
# Rasteriser: anti-aliased disc stamps merged per layer, blended only where they cover


_LOCAL = threading.local()


@njit(cache=True)
def _stamp_kernel(img, cover, owner, touched, width, height, pts, radius, colour_of, palette, opacity):
    """Blend the union of anti-aliased discs onto `img`.

    img: (H·W, 3) uint8 image, changed in place. cover: (H·W,) float32, all zero (left zero). owner: (H·W,)
    int64 scratch. touched: (H·W,) int64 scratch. pts: (K, 2) disc centres as (column, row) px. radius: px.
    colour_of: (K,) int64 row of `palette` ((C, 3) float64 RGB) for each disc. opacity: in [0, 1].
    A pixel's coverage is the largest of its discs' (coverage = radius + 0.5 − distance from the pixel centre,
    clipped to [0, 1]); it takes the colour of that disc.
    """
    half = int(math.ceil(radius))
    n_touched = 0
    for k in range(pts.shape[0]):
        px = pts[k, 0]
        py = pts[k, 1]
        if not (math.isfinite(px) and math.isfinite(py)):
            continue
        fx = int(math.floor(px))
        fy = int(math.floor(py))
        if fx + half < 0 or fx - half >= width or fy + half < 0 or fy - half >= height:
            continue
        for r in range(max(fy - half, 0), min(fy + half + 1, height)):
            ry = r + 0.5 - py
            for c in range(max(fx - half, 0), min(fx + half + 1, width)):
                rx = c + 0.5 - px
                a = radius + 0.5 - math.sqrt(rx * rx + ry * ry)
                if a <= 0.0:
                    continue
                if a > 1.0:
                    a = 1.0
                p = r * width + c
                old = cover[p]
                if old == 0.0:
                    touched[n_touched] = p
                    n_touched += 1
                if a > old:
                    cover[p] = a
                    owner[p] = colour_of[k]
    for i in range(n_touched):
        p = touched[i]
        a = cover[p] * opacity
        col = owner[p]
        for ch in range(3):
            v = img[p, ch] + (palette[col, ch] - img[p, ch]) * a
            img[p, ch] = np.uint8(v + 0.5)
        cover[p] = 0.0


def _buffers(width: int, height: int, background: Color) -> dict[str, np.ndarray]:
    """Per-thread reusable buffers for one image size: the background, a zero coverage layer, scratch."""
    key = (width, height, tuple(background))
    cache = getattr(_LOCAL, "cache", None)
    if cache is None or cache[0] != key:
        bg = np.empty((height * width, 3), dtype=np.uint8)
        bg[:] = background
        n = height * width
        cache = _LOCAL.cache = (key, {"background": bg, "cover": np.zeros(n, dtype=np.float32),
                                      "owner": np.zeros(n, dtype=np.int64), "touched": np.zeros(n, dtype=np.int64)})
    return cache[1]


class _Canvas:
    """An RGB uint8 image (flat, (H·W, 3)) with the scratch buffers of the disc rasteriser."""

    def __init__(self, width: int, height: int, background: Color) -> None:
        self.w, self.h = width, height
        bufs = _buffers(width, height, background)
        self.img = bufs["background"].copy()
        self._bufs = bufs

    def stamp(self, pts: np.ndarray, radius: float, color, opacity: float = 1.0,
              colour_of: np.ndarray | None = None) -> None:
        """Blend the union of anti-aliased discs of `radius` px at `pts` ((K, 2) column, row).

        `color` is one RGB colour, or with `colour_of` ((K,) int) a (C, 3) palette indexed per disc.
        """
        if len(pts) == 0 or radius <= 0.0:
            return
        palette = np.asarray(color, dtype=np.float64).reshape(-1, 3)
        if colour_of is None:
            colour_of = np.zeros(len(pts), dtype=np.int64)
        b = self._bufs
        _stamp_kernel(self.img, b["cover"], b["owner"], b["touched"], self.w, self.h,
                      np.ascontiguousarray(pts, dtype=np.float64), float(radius),
                      np.ascontiguousarray(colour_of, dtype=np.int64), palette, float(opacity))

    def blend(self, u: np.ndarray, a: np.ndarray, color, opacity: float = 1.0) -> None:
        """Alpha-blend `color` onto the unique flat pixels `u` with coverage `a` (in [0, 1])."""
        a = (a * opacity)[:, None]
        src = self.img[u].astype(np.float32)
        src += (np.asarray(color, dtype=np.float32) - src) * a
        self.img[u] = (src + 0.5).astype(np.uint8)

    def fill_polygon(self, verts: np.ndarray, color, opacity: float = 1.0, sub: int = 3) -> None:
        """Fill a polygon ((V, 2) column, row) with `sub`×`sub` supersampled coverage (even–odd rule)."""
        c0 = max(int(np.floor(verts[:, 0].min())), 0)
        c1 = min(int(np.ceil(verts[:, 0].max())), self.w)
        r0 = max(int(np.floor(verts[:, 1].min())), 0)
        r1 = min(int(np.ceil(verts[:, 1].max())), self.h)
        if c1 <= c0 or r1 <= r0:
            return
        s = (np.arange(sub) + 0.5) / sub
        cols = (np.arange(c0, c1)[:, None] + s).ravel()
        rows = (np.arange(r0, r1)[:, None] + s).ravel()
        yy, xx = np.meshgrid(rows, cols, indexing="ij")  # (R·sub, C·sub)
        x1, y1 = verts[:, 0], verts[:, 1]
        x2, y2 = np.roll(x1, -1), np.roll(y1, -1)
        inside = np.zeros(xx.shape, dtype=bool)
        for i in range(len(verts)):
            if y1[i] == y2[i]:
                continue
            crosses = (y1[i] > yy) != (y2[i] > yy)
            xint = x1[i] + (yy - y1[i]) * (x2[i] - x1[i]) / (y2[i] - y1[i])
            inside ^= crosses & (xx < xint)
        cov = inside.reshape(r1 - r0, sub, c1 - c0, sub).mean(axis=(1, 3)).astype(np.float32)
        rr, cc = np.nonzero(cov)
        self.blend((rr + r0) * self.w + (cc + c0), cov[rr, cc], color, opacity)

    def image(self) -> np.ndarray:
        return self.img.reshape(self.h, self.w, 3)


def _segment_samples(a: np.ndarray, b: np.ndarray, spacing: float, return_ids: bool = False):
    """Points every `spacing` px along segments a→b ((S, 2) each, endpoints included); NaN segments skipped.

    With `return_ids`, also the index (into the S segments) of the segment each point lies on.
    """
    ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    keep = np.flatnonzero(ok)
    a, b = a[keep], b[keep]
    d = b - a
    n = np.maximum(np.ceil(np.hypot(d[:, 0], d[:, 1]) / spacing).astype(np.int64), 1)
    seg = np.repeat(np.arange(len(a)), n)
    local = np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n)
    t = (local / n[seg])[:, None]
    pts = np.concatenate([a[seg] + t * d[seg], b], axis=0)
    if return_ids:
        return pts, keep[np.concatenate([seg, np.arange(len(a))])]
    return pts


def _polyline_samples(p: np.ndarray, spacing: float, return_ids: bool = False):
    """Samples along polylines. p: (L, 2) one polyline, or (L, N, 2) N polylines; NaN breaks a line.

    With `return_ids` (for (L, N, 2) input), also the polyline index n of each sample.
    """
    if p.shape[0] < 2:
        empty = np.zeros((0, 2))
        return (empty, np.zeros(0, dtype=np.int64)) if return_ids else empty
    if not return_ids:
        return _segment_samples(p[:-1].reshape(-1, 2), p[1:].reshape(-1, 2), spacing)
    pts, seg = _segment_samples(p[:-1].reshape(-1, 2), p[1:].reshape(-1, 2), spacing, return_ids=True)
    return pts, seg % p.shape[1]


# 5×7 bitmap glyphs for the time stamp.
_GLYPHS = {
    "0": ("01110", "10001", "10011", "10101", "11001", "10001", "01110"),
    "1": ("00100", "01100", "00100", "00100", "00100", "00100", "01110"),
    "2": ("01110", "10001", "00001", "00010", "00100", "01000", "11111"),
    "3": ("11110", "00001", "00001", "01110", "00001", "00001", "11110"),
    "4": ("00010", "00110", "01010", "10010", "11111", "00010", "00010"),
    "5": ("11111", "10000", "11110", "00001", "00001", "10001", "01110"),
    "6": ("00110", "01000", "10000", "11110", "10001", "10001", "01110"),
    "7": ("11111", "00001", "00010", "00100", "01000", "01000", "01000"),
    "8": ("01110", "10001", "10001", "01110", "10001", "10001", "01110"),
    "9": ("01110", "10001", "10001", "01111", "00001", "00010", "01100"),
    ".": ("00000", "00000", "00000", "00000", "00000", "01100", "01100"),
    "-": ("00000", "00000", "00000", "11111", "00000", "00000", "00000"),
    "=": ("00000", "00000", "11111", "00000", "11111", "00000", "00000"),
    "t": ("01000", "01000", "11100", "01000", "01000", "01001", "00110"),
    "s": ("00000", "00000", "01111", "10000", "01110", "00001", "11110"),
    " ": ("00000",) * 7,
}
_GLYPH_MASKS = {k: np.array([[c == "1" for c in row] for row in v]) for k, v in _GLYPHS.items()}


def _draw_text(canvas: _Canvas, text: str, col: int, row: int, scale: int, color) -> None:
    masks = [_GLYPH_MASKS[c] for c in text if c in _GLYPH_MASKS]
    if not masks:
        return
    gap = np.zeros((7, 1), dtype=bool)
    m = np.concatenate([x for g in masks for x in (g, gap)], axis=1)
    m = np.kron(m, np.ones((scale, scale), dtype=bool))
    # A translucent backing box keeps the text readable over grid lines and agents.
    r0, r1 = max(row - scale, 0), min(row + m.shape[0] + scale, canvas.h)
    c0, c1 = max(col - 2 * scale, 0), min(col + m.shape[1] + scale, canvas.w)
    box = (np.arange(r0, r1)[:, None] * canvas.w + np.arange(c0, c1)).ravel()
    canvas.blend(box, np.ones(box.size, dtype=np.float32), (255, 255, 255), 0.75)
    rr, cc = np.nonzero(m)
    rr, cc = rr + row, cc + col
    keep = (rr < canvas.h) & (cc < canvas.w)
    u = rr[keep] * canvas.w + cc[keep]
    canvas.blend(u, np.ones(u.size, dtype=np.float32), color)


def _star(center: np.ndarray, r_out: float, r_in: float) -> np.ndarray:
    ang = np.pi / 2 + np.arange(10) * np.pi / 5
    r = np.where(np.arange(10) % 2 == 0, r_out, r_in)
    return np.stack([center[0] + r * np.cos(ang), center[1] - r * np.sin(ang)], axis=1)


# ---------------------------------------------------------------------------------------------------------------


def map_extent(obstacles, margin: float = 0.5) -> tuple[float, float, float, float] | None:
    """The bounding box (xmin, xmax, ymin, ymax) m of a map's vertices plus `margin`, None for no obstacles: to
    widen an episode's drawing window so the whole map shows."""
    verts = [np.asarray(v, dtype=np.float64).reshape(-1, 2) for v in obstacles]
    if not verts:
        return None
    allv = np.concatenate(verts, axis=0)
    lo, hi = allv.min(axis=0) - margin, allv.max(axis=0) + margin
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def _scan_of(snap: FrameData) -> np.ndarray:
    """The snapshot's scan ranges (S,) m: `FrameData.scan`, or computed from its map with
    `crowdzoo.core.geometry.range_scan` (``WorldConfig.scan_beams`` beams to its observation radius)."""
    if snap.scan is not None:
        return snap.scan
    from crowdzoo.core.geometry import edges_array, range_scan

    edges = edges_array(snap.obstacles)[None]
    return range_scan(snap.robot_pose[None, :2].copy(), snap.robot_pose[2:3].copy(), edges,
                      np.ones(edges.shape[:2], bool), int(DEFAULT.world.scan_beams), snap.observation_radius)[0]


def render_frame(snap: FrameData, *, size=(480, 480), view_radius: float | None = None,
                 style: FrameStyle = DEFAULT_STYLE, show_scan: bool = False) -> np.ndarray:
    """Rasterise one episode snapshot.

    Args:
        snap: The snapshot (see `FrameData`).
        size: Image (width, height) in pixels.
        view_radius: If given (m), a robot-centred window of half-width `view_radius` replaces ``snap.extent``
            (a follow camera). Otherwise ``snap.extent`` is used, or the content is fitted (`fit_extent`).
        style: Colours and pixel sizes.
        show_scan: Draw the robot's range scan: ``snap.scan``, or (when None) the scan of ``snap.obstacles``
            from the robot's pose. Nothing is drawn for a snapshot without either.

    Returns:
        The frame. Shape: (height, width, 3), uint8 RGB.
    """
    if not isinstance(snap, FrameData):
        raise TypeError(f"snap must be a FrameData, got {type(snap).__name__}")
    w, h = _check_size(size)
    if view_radius is not None:
        if not (math.isfinite(view_radius) and view_radius > 0):
            raise ValueError(f"view_radius must be a positive number of metres, got {view_radius!r}")
        x, y = snap.robot_pose[:2]
        extent = (x - view_radius, x + view_radius, y - view_radius, y + view_radius)
    else:
        extent = snap.extent if snap.extent is not None else fit_extent(snap)
    scale, cx, cy, pc, pr = _map_params(extent, (w, h))

    def to_px(xy: np.ndarray) -> np.ndarray:
        out = np.empty(xy.shape, dtype=np.float64)
        out[..., 0] = pc + (xy[..., 0] - cx) * scale
        out[..., 1] = pr - (xy[..., 1] - cy) * scale
        return out

    cv = _Canvas(w, h, style.background)
    img = cv.image()
    st = style
    thin = 0.5 * st.line_px

    # Grid: lines on multiples of a "nice" step, one pixel wide.
    if st.grid_min_px > 0:
        step = next(s for s in (0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1e3, 1e4, 1e5)
                    if s * scale >= st.grid_min_px)
        wx0, wx1 = cx - pc / scale, cx + (w - pc) / scale
        wy0, wy1 = cy - (h - pr) / scale, cy + pr / scale
        xs = np.arange(math.ceil(wx0 / step), math.floor(wx1 / step) + 1) * step
        ys = np.arange(math.ceil(wy0 / step), math.floor(wy1 / step) + 1) * step
        cols = np.clip(np.floor(pc + (xs - cx) * scale).astype(int), 0, w - 1)
        rows = np.clip(np.floor(pr - (ys - cy) * scale).astype(int), 0, h - 1)
        img[:, cols] = st.grid
        img[rows, :] = st.grid

    # The map, under everything that moves: filled polygons with an outline, walls as thick lines.
    edge_r = max(0.6, 0.5 * st.line_px)
    for v in snap.obstacles:
        vp = to_px(v)
        if len(v) == 2:
            cv.stamp(_segment_samples(vp[:1], vp[1:], 0.5), max(1.5, 0.5 * st.wall_width * scale), st.obstacle_edge)
        else:
            cv.fill_polygon(vp, st.obstacle)
            closed = np.concatenate([vp, vp[:1]], axis=0)
            cv.stamp(_polyline_samples(closed, 0.5), edge_r, st.obstacle_edge)

    robot_px = to_px(snap.robot_pose[:2])
    if show_scan and (snap.scan is not None or snap.obstacles):
        ranges = _scan_of(snap)
        ang = snap.robot_pose[2] + 2.0 * np.pi * np.arange(len(ranges)) / len(ranges)
        ends = snap.robot_pose[None, :2] + ranges[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        ends_px = to_px(ends)
        cv.stamp(_segment_samples(np.repeat(robot_px[None], len(ends), 0), ends_px, 0.5), 0.5 * thin, st.scan,
                 st.scan_opacity)
        hit = ranges < snap.observation_radius * (1.0 - 1e-6)
        cv.stamp(ends_px[hit], max(1.5, thin), st.scan)

    active = snap.human_active
    n = len(active)
    if snap.human_labels is not None and len(st.group_colors):
        labels = snap.human_labels
        colour_id = np.where(labels >= 0, labels % len(st.group_colors), -1)
    else:
        colour_id = np.full(n, -1)
    palette = {-1: st.human, **{i: c for i, c in enumerate(st.group_colors)}}

    fills = np.array([palette[i] for i in range(-1, len(st.group_colors))], dtype=np.float64)  # row = id + 1

    # Pedestrians' past paths (faded, in their colour).
    if snap.human_trails is not None and snap.human_trails.shape[0] >= 2:
        pts, who = _polyline_samples(to_px(snap.human_trails), 0.6, return_ids=True)
        cv.stamp(pts, 0.8 * thin, fills, st.human_trail_opacity, colour_of=colour_id[who] + 1)

    # Observation circle r_obs, dashed.
    r_obs = snap.observation_radius * scale
    if r_obs > 1.0:
        dash, gap = st.dash_px
        arc = np.arange(0.0, 2 * np.pi * r_obs, 0.5)
        arc = arc[(arc % (dash + gap)) < dash]
        ang = arc / r_obs
        pts = robot_px + r_obs * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        cv.stamp(pts, thin, st.observation)

    # Goal: translucent disc of the goal radius and a star.
    goal_px = to_px(snap.goal)
    cv.stamp(goal_px[None], snap.goal_radius * scale, st.goal, 0.25)
    r_star = max(st.goal_marker_px, 0.6 * snap.goal_radius * scale)
    cv.fill_polygon(_star(goal_px, r_star, 0.45 * r_star), st.goal)

    # Robot trail.
    if len(snap.trail) >= 1:
        trail = np.concatenate([snap.trail, snap.robot_pose[None, :2]], axis=0)
        cv.stamp(_polyline_samples(to_px(trail), 0.5), 0.5 * st.trail_width_px, st.trail, 0.85)

    # Pedestrians.
    r_h = snap.human_radius * scale
    hp = to_px(snap.human_pos)
    if snap.observed is not None:
        obs = active & snap.observed
        cv.stamp(hp[obs], r_h + max(2.5, 0.3 * r_h), st.observed_halo)
    edge_w = max(1.0, 0.18 * r_h)
    if active.any():
        ids = colour_id[active] + 1
        cv.stamp(hp[active], r_h, 0.55 * fills, colour_of=ids)
        cv.stamp(hp[active], max(r_h - edge_w, 0.5), fills, colour_of=ids)
    moving = active & (np.abs(snap.human_vel).sum(axis=1) > 0)
    if st.velocity_scale > 0 and moving.any():
        tips = to_px(snap.human_pos[moving] + st.velocity_scale * snap.human_vel[moving])
        cv.stamp(_segment_samples(hp[moving], tips, 0.5), thin, st.velocity)

    # Robot with its heading.
    r_r = snap.robot_radius * scale
    cv.stamp(robot_px[None], r_r, st.robot_edge)
    cv.stamp(robot_px[None], max(r_r - max(1.0, 0.15 * r_r), 0.5), st.robot)
    th = snap.robot_pose[2]
    fwd = np.array([np.cos(th), -np.sin(th)])  # heading in pixel axes (rows grow downwards)
    side = np.array([-fwd[1], fwd[0]])
    tip = robot_px + r_r * fwd
    cv.stamp(_segment_samples(robot_px[None], tip[None], 0.5), max(1.0, 0.12 * r_r), st.heading)
    # An arrow head just outside the rim, so the heading reads at any zoom.
    a = max(4.0, 0.5 * r_r)
    base = robot_px + (r_r + 1.0) * fwd
    cv.fill_polygon(np.stack([base + 0.8 * a * side, base + 1.4 * a * fwd, base - 0.8 * a * side]), st.heading)

    # Time stamp.
    if math.isfinite(snap.time):
        k = max(1, h // 240)
        _draw_text(cv, f"t = {snap.time:.1f} s", 4 * k, 4 * k, k, st.text)
    return img

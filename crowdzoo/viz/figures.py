"""Publication figures: trajectories of several methods on one episode, learning curves, contact sheets.

`trajectory_figure` draws one test episode with several methods side by side in the manner of HiCrowd's
Fig. 3 (Zhu et al., "HiCrowd: Hierarchical Crowd Flow Alignment for Dense Human Environments"): the robot path
coloured by time, the pedestrians' paths faded, snapshots of robot and pedestrians at a few time stamps with the
time written beside them, the robot's observation circle and the pedestrian groups (convex hulls) at those
times, start and goal. `learning_curve_figure` plots success rate and return against training transitions.
`frame_grid` tiles a few `render_frame` images into one PNG.

Matplotlib is used through its object API with the Agg canvas (no pyplot, no global backend change), so these
functions are safe in scripts, tests and servers without a display.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crowdzoo.config import RobotConfig, WorldConfig

__all__ = ["TrajectoryPanel", "trajectory_figure", "learning_curve_figure", "frame_grid", "group_hull",
           "OUTCOMES"]

OUTCOMES = ("success", "collision", "timeout", "")
"""Episode outcomes a `TrajectoryPanel` may carry ("" = not shown)."""

_OUTCOME_COLORS = {"success": "#2e7d32", "collision": "#c62828", "timeout": "#ef6c00", "": "black"}
_ROBOT_COLOR = "#f57c00"
_HUMAN_COLOR = "#3c78d8"
_GOAL_COLOR = "#2ea043"
_OBS_COLOR = "#808080"
_OBSTACLE_COLOR = "#96969e"
_OBSTACLE_EDGE = "#46464e"
_GROUP_COLORS = ("#9467bd", "#17becf", "#8c564b", "#e377c2", "#bcbd22", "#283593", "#7f7f7f", "#00897b")
_TIME_CMAP = "viridis"


@dataclass
class TrajectoryPanel:
    """One method's run of an episode, drawn as one panel of `trajectory_figure`.

    Attributes:
        name: Method name shown as the panel title, e.g. ``"HiCrowd"``, ``"MPC"``, ``"ORCA"``.
        robot_path: Robot (x, y, θ) at every control step. Shape: (T, 3), m and rad.
        human_path: Pedestrian positions at every step (any value where inactive). Shape: (T, N, 2), m.
        human_active: Whether each pedestrian is in the scene. Shape: (T, N), bool.
        goal: Robot goal. Shape: (2,), m.
        snapshot_steps: Control steps at which robot and pedestrians are drawn as circles (clipped to T - 1).
        groups: Optional {step: group ids of the N pedestrians (-1: none)}; groups at snapshot steps are drawn
            as convex hulls. Each array has shape (N,), int.
        dt: Control time step (s); time = step × dt.
        outcome: ``"success"``, ``"collision"``, ``"timeout"`` or ``""`` (not shown).
        robot_radius: Robot radius (m) of the snapshot circles.
        human_radius: Pedestrian radius (m) of the snapshot circles; also the hull margin.
        observation_radius: r_obs (m), drawn around the robot at the snapshot times.
        obstacles: The episode's map (`Episode.obstacles`): (M, 2) vertex arrays in m, drawn under everything,
            polygons filled grey, 2-vertex walls as thick dark lines. Empty: no map.
    """

    name: str
    robot_path: np.ndarray
    human_path: np.ndarray
    human_active: np.ndarray
    goal: np.ndarray
    snapshot_steps: list[int]
    groups: dict[int, np.ndarray] | None = None
    dt: float = WorldConfig.dt
    outcome: str = ""
    robot_radius: float = RobotConfig.radius
    human_radius: float = WorldConfig.human_radius
    observation_radius: float = WorldConfig.observation_radius
    obstacles: tuple = ()

    def __post_init__(self) -> None:
        self.robot_path = np.asarray(self.robot_path, dtype=np.float64)
        if self.robot_path.ndim != 2 or self.robot_path.shape[1] != 3 or len(self.robot_path) < 1:
            raise ValueError(f"TrajectoryPanel.robot_path must have shape (T, 3) with T >= 1, "
                             f"got {self.robot_path.shape}")
        t = self.robot_path.shape[0]
        self.human_path = np.asarray(self.human_path, dtype=np.float64)
        if self.human_path.ndim != 3 or self.human_path.shape[0] != t or self.human_path.shape[2] != 2:
            raise ValueError(f"TrajectoryPanel.human_path must have shape (T={t}, N, 2), got {self.human_path.shape}")
        n = self.human_path.shape[1]
        self.human_active = np.asarray(self.human_active).astype(bool)
        if self.human_active.shape != (t, n):
            raise ValueError(f"TrajectoryPanel.human_active must have shape ({t}, {n}), got {self.human_active.shape}")
        self.goal = np.asarray(self.goal, dtype=np.float64)
        if self.goal.shape != (2,):
            raise ValueError(f"TrajectoryPanel.goal must have shape (2,), got {self.goal.shape}")
        steps = [int(s) for s in self.snapshot_steps]
        if any(s < 0 for s in steps):
            raise ValueError(f"TrajectoryPanel.snapshot_steps must be >= 0, got {self.snapshot_steps}")
        self.snapshot_steps = sorted({min(s, t - 1) for s in steps})
        if self.groups is not None:
            checked = {}
            for step, labels in self.groups.items():
                labels = np.asarray(labels)
                if labels.shape != (n,) or not np.issubdtype(labels.dtype, np.integer):
                    raise ValueError(f"TrajectoryPanel.groups[{step}] must be integer labels of shape ({n},), "
                                     f"got {labels.dtype} {labels.shape}")
                checked[int(step)] = labels
            self.groups = checked
        if self.outcome not in OUTCOMES:
            raise ValueError(f"TrajectoryPanel.outcome must be one of {list(OUTCOMES)}, got {self.outcome!r}")
        if not (self.dt > 0):
            raise ValueError(f"TrajectoryPanel.dt must be > 0 (s), got {self.dt!r}")
        from crowdzoo.viz.frames import check_obstacles

        self.obstacles = check_obstacles(self.obstacles, "TrajectoryPanel.obstacles")

    @property
    def duration(self) -> float:
        """Time of the last step (s)."""
        return (len(self.robot_path) - 1) * self.dt


def group_hull(points: np.ndarray, buffer: float, n_arc: int = 24) -> np.ndarray:
    """The outline of a pedestrian group: the convex hull of its members grown by `buffer` metres.

    The hull is taken over a circle of radius `buffer` around every member (the Minkowski sum of the members'
    hull and a disc), so one member gives a circle, two give a capsule around their segment, three or more
    (collinear included) give a rounded convex polygon.

    Args:
        points: Member positions. Shape: (M, 2), m, M >= 1.
        buffer: Margin around the members (m), > 0; e.g. the pedestrian radius.
        n_arc: Circle vertices per member (>= 8).

    Returns:
        Polygon vertices in counter-clockwise order, not repeated at the end. Shape: (K, 2), m.
    """
    from scipy.spatial import ConvexHull

    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0:
        raise ValueError(f"points must have shape (M, 2) with M >= 1, got {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError("points must be finite")
    if not (buffer > 0 and math.isfinite(buffer)):
        raise ValueError(f"buffer must be a positive number of metres, got {buffer!r}")
    if n_arc < 8:
        raise ValueError(f"n_arc must be >= 8, got {n_arc}")
    ang = np.arange(n_arc) * (2 * np.pi / n_arc)
    ring = buffer * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    cloud = (pts[:, None, :] + ring[None]).reshape(-1, 2)
    hull = ConvexHull(cloud)
    return cloud[hull.vertices]  # scipy orders 2-D hull vertices counter-clockwise


def _new_figure(figsize, dpi):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=fig.dpi, facecolor="white")  # no bbox "tight": the pixel size is figsize × dpi
    return path


def _panel_extent(panels: list[TrajectoryPanel], margin: float) -> tuple[float, float, float, float]:
    pts = []
    for p in panels:
        pts += [p.robot_path[:, :2], p.goal[None]]
        for s in p.snapshot_steps:
            pts.append(p.human_path[s][p.human_active[s]])
        pts += list(p.obstacles)  # the whole map shows
    allp = np.concatenate(pts, axis=0)
    allp = allp[np.isfinite(allp).all(axis=1)]
    lo, hi = allp.min(axis=0) - margin, allp.max(axis=0) + margin
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def trajectory_figure(panels: list[TrajectoryPanel], path, title: str | None = None, *,
                      panel_size: tuple[float, float] = (4.0, 4.6), dpi: int = 150,
                      extent: tuple[float, float, float, float] | None = None,
                      label_observed: bool = True) -> Path:
    """Draw one episode run by several methods side by side and save it (PNG, PDF, SVG… by extension).

    Each panel shows the robot path coloured by time (one colour scale shared by all panels), the pedestrians'
    paths (thin, faded), snapshots at ``snapshot_steps`` (robot and active pedestrians as circles with time-
    coloured edges, the time written beside the robot and, with `label_observed`, beside the pedestrians
    inside its observation circle), the observation circle r_obs and the pedestrian groups (translucent
    convex hulls, see `group_hull`) at those steps, the start (square) and the goal (star). The panel title
    gives the method and the outcome; a collision is marked with a red cross. A map (`TrajectoryPanel.obstacles`)
    is drawn under everything.

    Args:
        panels: One `TrajectoryPanel` per method, drawn left to right.
        path: Output file.
        title: Optional figure title.
        panel_size: (width, height) of one panel in inches; the figure is
            ``(len(panels) × width, height)`` inches, i.e. that × `dpi` pixels.
        dpi: Resolution (pixels per inch).
        extent: World window (xmin, xmax, ymin, ymax) in m shared by all panels; None fits the robot paths,
            goals, the pedestrians at the snapshot steps and the map.
        label_observed: Also write the time beside the pedestrians inside r_obs at each snapshot.

    Returns:
        The path written.
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch, Polygon

    if not panels or not all(isinstance(p, TrajectoryPanel) for p in panels):
        raise TypeError("panels must be a non-empty list of TrajectoryPanel")
    pw, ph = panel_size
    fig = _new_figure((pw * len(panels), ph), dpi)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    xmin, xmax, ymin, ymax = extent if extent is not None else _panel_extent(panels, margin=1.0)
    from matplotlib.colors import ListedColormap

    # viridis without its palest yellow, which vanishes on white.
    cmap = ListedColormap(colormaps[_TIME_CMAP](np.linspace(0.0, 0.88, 256)), name="time")
    norm = Normalize(0.0, max(max(p.duration for p in panels), 1e-9))

    for ax, p in zip(axes, panels):
        for v in p.obstacles:  # the map, under everything
            if len(v) == 2:
                ax.plot(v[:, 0], v[:, 1], color=_OBSTACLE_EDGE, lw=3.0, solid_capstyle="butt", zorder=0.5)
            else:
                ax.add_patch(Polygon(v, closed=True, fc=_OBSTACLE_COLOR, ec=_OBSTACLE_EDGE, lw=0.8, zorder=0.5))
        t_steps = np.arange(len(p.robot_path)) * p.dt
        # Pedestrians' paths: segments between consecutive active steps.
        hp, ha = p.human_path, p.human_active
        seg_ok = ha[:-1] & ha[1:]  # (T-1, N)
        segs = np.stack([hp[:-1][seg_ok], hp[1:][seg_ok]], axis=1)
        ax.add_collection(LineCollection(segs, colors=_HUMAN_COLOR, linewidths=0.6, alpha=0.25, zorder=1))

        # Robot path coloured by time.
        xy = p.robot_path[:, :2]
        if len(xy) >= 2:
            rseg = np.stack([xy[:-1], xy[1:]], axis=1)
            lc = LineCollection(rseg, cmap=cmap, norm=norm, linewidths=2.2, zorder=4, capstyle="round")
            lc.set_array(0.5 * (t_steps[:-1] + t_steps[1:]))
            ax.add_collection(lc)

        for s in p.snapshot_steps:
            t = s * p.dt
            c = cmap(norm(t))
            rx, ry, th = p.robot_path[s]
            ax.add_patch(Circle((rx, ry), p.observation_radius, fill=False, ls="--", lw=0.8, ec=_OBS_COLOR,
                                alpha=0.7, zorder=2))
            if p.groups is not None and s in p.groups:
                labels = p.groups[s]
                for g in np.unique(labels[(labels >= 0) & ha[s]]):
                    members = hp[s][(labels == g) & ha[s]]
                    poly = group_hull(members, 1.6 * p.human_radius)
                    gc = _GROUP_COLORS[int(g) % len(_GROUP_COLORS)]
                    ax.add_patch(Polygon(poly, closed=True, fc=gc, ec=gc, alpha=0.22, lw=0.8, zorder=2))
            act = np.flatnonzero(ha[s])
            d = np.hypot(hp[s, act, 0] - rx, hp[s, act, 1] - ry)
            for i, di in zip(act, d):
                ax.add_patch(Circle(hp[s, i], p.human_radius, fc="#dbe7fb", ec=c, lw=1.1, zorder=3))
                if label_observed and di <= p.observation_radius:
                    ax.text(hp[s, i, 0] + 1.1 * p.human_radius, hp[s, i, 1] + 1.1 * p.human_radius, f"{t:.0f}",
                            fontsize=5, color="#345", zorder=6)
            ax.add_patch(Circle((rx, ry), p.robot_radius, fc=_ROBOT_COLOR, ec=c, lw=1.6, zorder=5))
            ax.plot([rx, rx + 1.6 * p.robot_radius * math.cos(th)], [ry, ry + 1.6 * p.robot_radius * math.sin(th)],
                    color="#462000", lw=1.2, zorder=6)
            ax.annotate(f"{t:.1f} s", (rx, ry), xytext=(5, 5), textcoords="offset points", fontsize=7,
                        color="black", zorder=7,
                        bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7))

        ax.plot(*xy[0], marker="s", ms=7, color="black", mfc="white", zorder=4.5, ls="none")
        ax.plot(*p.goal, marker="*", ms=14, color=_GOAL_COLOR, mec="#1b5e20", zorder=7, ls="none")
        if p.outcome == "collision":
            ax.plot(*xy[-1], marker="x", ms=11, mew=2.5, color=_OUTCOME_COLORS["collision"], zorder=8, ls="none")
        label = p.name if not p.outcome else f"{p.name} — {p.outcome} ({p.duration:.1f} s)"
        ax.set_title(label, fontsize=10, color=_OUTCOME_COLORS[p.outcome])
        ax.set_xlim(xmin, xmax)
        ax.set_ylim(ymin, ymax)
        ax.set_aspect("equal", adjustable="box")
        ax.tick_params(labelsize=7)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.grid(True, lw=0.3, alpha=0.4)
    axes[0].set_ylabel("y (m)", fontsize=8)

    sm = ScalarMappable(norm=norm, cmap=cmap)
    cb = fig.colorbar(sm, ax=list(axes), orientation="horizontal", fraction=0.04, pad=0.02, aspect=50)
    cb.set_label("time (s)", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    handles = [
        Line2D([], [], color=cmap(0.6), lw=2.2, label="robot path"),
        Line2D([], [], color=_HUMAN_COLOR, lw=0.8, alpha=0.5, label="pedestrian paths"),
        Line2D([], [], ls="none", marker="o", mfc=_ROBOT_COLOR, mec="black", label="robot"),
        Line2D([], [], ls="none", marker="o", mfc="#dbe7fb", mec="black", label="pedestrian"),
        Line2D([], [], color=_OBS_COLOR, ls="--", lw=0.8, label="observation $r_{obs}$"),
        Line2D([], [], ls="none", marker="s", mfc="white", mec="black", label="start"),
        Line2D([], [], ls="none", marker="*", ms=10, color=_GOAL_COLOR, label="goal"),
    ]
    if any(p.groups for p in panels):
        handles.append(Patch(fc=_GROUP_COLORS[0], alpha=0.3, label="group"))
    if any(p.obstacles for p in panels):
        handles.append(Patch(fc=_OBSTACLE_COLOR, ec=_OBSTACLE_EDGE, label="obstacle"))
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 4 * len(panels)),
               fontsize=7, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    return _save(fig, path)


def _curve_array(curve: dict[str, Any], key: str, n: int, name: str) -> np.ndarray | None:
    v = curve.get(key)
    if v is None:
        return None
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (n,):
        raise ValueError(f"curves[{name!r}][{key!r}] must have one value per transition count ({n}), "
                         f"got shape {a.shape}")
    return a


def learning_curve_figure(curves: dict[str, dict], path, *, title: str | None = None,
                          figsize: tuple[float, float] = (9.0, 3.6), dpi: int = 150) -> Path:
    """Success rate and return against training transitions, several runs overlaid (e.g. λ_f ∈ {0, 1, 5}).

    Args:
        curves: {run label: curve}. Each curve holds ``"transitions"`` (K,), ``"success_rate"`` (K,) in [0, 1]
            and ``"return"`` (K,); optionally standard deviations for shaded bands, as
            ``"success_rate_std"`` / ``"return_std"`` (K,) or ``"std": {"success_rate": ..., "return": ...}``.
        path: Output file.
        title: Optional figure title.
        figsize: Figure size in inches; the PNG is figsize × dpi pixels.
        dpi: Resolution (pixels per inch).

    Returns:
        The path written.
    """
    if not isinstance(curves, dict) or not curves:
        raise ValueError("curves must be a non-empty dict {label: {'transitions', 'success_rate', 'return'}}")
    fig = _new_figure(figsize, dpi)
    ax_sr, ax_ret = fig.subplots(1, 2)
    for name, curve in curves.items():
        missing = [k for k in ("transitions", "success_rate", "return") if k not in curve]
        if missing:
            raise ValueError(f"curves[{name!r}] lacks {missing}; it needs 'transitions', 'success_rate', 'return'")
        x = np.asarray(curve["transitions"], dtype=np.float64)
        if x.ndim != 1 or len(x) == 0:
            raise ValueError(f"curves[{name!r}]['transitions'] must be a non-empty 1-D list, got shape {x.shape}")
        std = curve.get("std") or {}
        for ax, key in ((ax_sr, "success_rate"), (ax_ret, "return")):
            y = _curve_array(curve, key, len(x), name)
            (line,) = ax.plot(x, y, lw=1.6, label=str(name))
            sd = _curve_array(curve, f"{key}_std", len(x), name)
            if sd is None and key in std:
                sd = _curve_array(std, key, len(x), name)
            if sd is not None:
                lo, hi = y - sd, y + sd
                if key == "success_rate":
                    lo, hi = np.clip(lo, 0, 1), np.clip(hi, 0, 1)
                ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    ax_sr.set_ylabel("success rate")
    ax_sr.set_ylim(-0.02, 1.02)
    ax_ret.set_ylabel("episode return")
    for ax in (ax_sr, ax_ret):
        ax.set_xlabel("transitions")
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 3))
    ax_sr.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def frame_grid(frames, path, ncols: int, *, pad: int = 4) -> Path:
    """Tile frames into one PNG contact sheet, row by row, with `pad` white pixels around each.

    Args:
        frames: RGB images, each (H, W, 3) uint8, all the same shape (e.g. from `render_frame`).
        path: Output image file (``.png``).
        ncols: Frames per row (>= 1); fewer frames than `ncols` make a single row.
        pad: White margin in pixels.

    Returns:
        The path written; the image is ``rows·H + (rows+1)·pad`` by ``cols·W + (cols+1)·pad`` pixels.
    """
    import imageio.v3 as iio

    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("frames is empty")
    h, w = frames[0].shape[:2]
    for i, f in enumerate(frames):
        if f.shape != (h, w, 3) or f.dtype != np.uint8:
            raise ValueError(f"frames[{i}] must be a ({h}, {w}, 3) uint8 image like frames[0], got {f.dtype} {f.shape}")
    if int(ncols) != ncols or ncols < 1:
        raise ValueError(f"ncols must be a positive integer, got {ncols!r}")
    if int(pad) != pad or pad < 0:
        raise ValueError(f"pad must be an integer >= 0, got {pad!r}")
    cols = min(int(ncols), len(frames))
    rows = -(-len(frames) // cols)
    sheet = np.full((rows * h + (rows + 1) * pad, cols * w + (cols + 1) * pad, 3), 255, dtype=np.uint8)
    for k, f in enumerate(frames):
        r, c = divmod(k, cols)
        y0, x0 = pad + r * (h + pad), pad + c * (w + pad)
        sheet[y0:y0 + h, x0:x0 + w] = f
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, sheet)
    return path

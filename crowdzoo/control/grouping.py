"""Crowd grouping by DBSCAN and the crowd-following score of HiCrowd (Zhu et al., "HiCrowd", Sec. III-C).

Grouping
--------
Two pedestrians i, j are *neighbours* when all three hold at once (`GroupingConfig`)::

    ‖p_i − p_j‖ < ε_p,    |wrap(θ_i − θ_j)| < ε_θ,    | ‖v_i‖ − ‖v_j‖ | < ε_v

with θ = atan2(v_y, v_x) the walking direction and wrap() into (−π, π]. The neighbour relation becomes a 0/1
distance matrix (0 = neighbours) that `sklearn.cluster.DBSCAN(eps=0.5, min_samples=1, metric="precomputed")`
clusters; with min_samples = 1 every pedestrian is a core point, so a group is a chain of neighbours
(A ~ B and B ~ C put A, B, C together even when A ≁ C).

Nearly static pedestrians (speed < `GroupingConfig.static_speed`) have no meaningful heading. crowdzoo's rule:
a static pedestrian is a neighbour only of other static pedestrians, by position alone (their speed difference
is below static_speed ≤ ε_v anyway); a static and a moving pedestrian are never neighbours. Groups are thus
either all static or all moving.

The same partition is the connected components of the neighbour graph; ``backend="components"`` computes it
with scipy's ``connected_components`` (≈0.4 ms against ≈1.6 ms for scikit-learn's DBSCAN on ten pedestrians,
most of it the shared neighbour matrix) and gives the very same labels (both number groups in the order of
their lowest-index member; tested).

Follow score
------------
For every moving group g (static groups have no flow to follow and score 0)::

    s_speed = exp(−(‖v_r‖ − v̄_g)² / (2σ_v²))
    s_angle = exp(−Δθ_g² / (2σ_θ²))
    s_dist  = exp(−d_g² / (2ε_p²))
    r_follow = max_g s_speed · s_angle · s_dist            (0 when there is no moving group)

v̄_g is the mean member speed, the group heading is the direction of the members' mean velocity, Δθ_g the
wrapped angle between it and the robot's heading, and d_g the centre distance from the robot to the group's
nearest member. σ_v, σ_θ are the paper's (`GroupingConfig.sigma_speed`, `sigma_heading`). The paper does not
pin down the distance term; crowdzoo uses a Gaussian whose scale is ε_p, the distance under which DBSCAN
would count the robot as one of the group (s_dist = 0.61 at ε_p, 0.14 at 2ε_p).
"""

from __future__ import annotations

import math

import numpy as np

from crowdzoo.config import DEFAULT, GroupingConfig

__all__ = [
    "follow_reward",
    "follow_reward_batch",
    "follow_scores",
    "goal_compatibility",
    "group_hulls",
    "group_humans",
    "group_humans_batch",
    "group_labels_batch",
    "neighbour_matrix",
]

_BACKENDS = ("dbscan", "components")


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def _points(name: str, value, n: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    if arr.ndim != 2 or arr.shape[1] != 2 or (n is not None and arr.shape[0] != n):
        want = f"({n if n is not None else 'N'}, 2)"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    return arr


def _mask(mask, n: int) -> np.ndarray:
    if mask is None:
        return np.ones(n, dtype=bool)
    arr = np.asarray(mask)
    if arr.shape != (n,):
        raise ValueError(f"mask must have shape ({n},), got {arr.shape}")
    if arr.dtype != np.bool_:
        if not np.issubdtype(arr.dtype, np.number) or not np.all((arr == 0) | (arr == 1)):
            raise ValueError("mask must be boolean or hold only 0 and 1")
        arr = arr.astype(bool)
    return arr


def _check_cfg(cfg) -> None:
    if not isinstance(cfg, GroupingConfig):
        raise TypeError(f"cfg must be a GroupingConfig, got {type(cfg).__name__}")


def neighbour_matrix(pos: np.ndarray, vel: np.ndarray, cfg: GroupingConfig = DEFAULT.grouping) -> np.ndarray:
    """The symmetric neighbour relation of the module docstring (diagonal True).

    Args:
        pos: (N, 2) positions (m). vel: (N, 2) velocities (m/s), in the same frame.
        cfg: thresholds ε_p, ε_θ, ε_v and the static speed.

    Returns:
        (N, N) bool.
    """
    _check_cfg(cfg)
    pos = _points("pos", pos)
    vel = _points("vel", vel, pos.shape[0])
    nb, _ = _neighbours(pos, vel, cfg)
    np.fill_diagonal(nb, True)
    return nb


def _neighbours(pos: np.ndarray, vel: np.ndarray, cfg: GroupingConfig) -> tuple[np.ndarray, np.ndarray]:
    """The neighbour relation over the last two axes of (..., N, 2) positions and velocities (no validation;
    the diagonal as the thresholds give it). Returns ((..., N, N) bool, (..., N) speeds)."""
    speed = np.hypot(vel[..., 0], vel[..., 1])
    heading = np.arctan2(vel[..., 1], vel[..., 0])
    static = speed < cfg.static_speed
    diff = pos[..., :, None, :] - pos[..., None, :, :]
    close = np.hypot(diff[..., 0], diff[..., 1]) < cfg.eps_position
    aligned = np.abs(_wrap(heading[..., :, None] - heading[..., None, :])) < cfg.eps_heading
    similar = np.abs(speed[..., :, None] - speed[..., None, :]) < cfg.eps_speed
    moving_pair = ~static[..., :, None] & ~static[..., None, :]
    static_pair = static[..., :, None] & static[..., None, :]
    return close & ((moving_pair & aligned & similar) | static_pair), speed


def _components(nb):
    """Connected components of the symmetric neighbour graph (scipy.sparse.csgraph), labelled in order of
    their lowest-index member — the partition DBSCAN(min_samples=1) gives on the 0/1 distance."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    _, labels = connected_components(csr_matrix(nb), directed=False)
    return labels.astype(np.int64)


def group_humans(
    pos: np.ndarray,
    vel: np.ndarray,
    mask: np.ndarray | None = None,
    cfg: GroupingConfig = DEFAULT.grouping,
    *,
    backend: str = "dbscan",
) -> np.ndarray:
    """Group pedestrians into flows (HiCrowd Sec. III-C): DBSCAN on the 0/1 neighbour distance.

    Args:
        pos: (N, 2) positions (m). vel: (N, 2) velocities (m/s), same frame (world or robot).
        mask: (N,) bool or 0/1; 0 rows (padding) get label −1 and join no group. None: all observed.
        cfg: grouping thresholds.
        backend: "dbscan" (scikit-learn, as the paper) or "components" (scipy connected components, identical labels, ~40× faster).

    Returns:
        (N,) int64 labels 0 … G−1 in the order of each group's lowest-index member, −1 for masked rows.
    """
    _check_cfg(cfg)
    if backend not in _BACKENDS:
        raise ValueError(f"backend must be one of {_BACKENDS}, got {backend!r}")
    pos = _points("pos", pos)
    vel = _points("vel", vel, pos.shape[0])
    m = _mask(mask, pos.shape[0])
    labels = np.full(pos.shape[0], -1, dtype=np.int64)
    idx = np.flatnonzero(m)
    if idx.size == 0:
        return labels
    p, v = pos[idx], vel[idx]
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
        raise ValueError("pos or vel contains NaN or inf for an observed (mask 1) pedestrian")
    nb = neighbour_matrix(p, v, cfg)
    if backend == "dbscan":
        from sklearn.cluster import DBSCAN

        distance = np.where(nb, 0.0, 1.0)
        labels[idx] = DBSCAN(eps=0.5, min_samples=1, metric="precomputed").fit_predict(distance)
    else:
        labels[idx] = _components(nb)
    return labels


def group_humans_batch(
    pos: np.ndarray,
    vel: np.ndarray,
    mask: np.ndarray | None = None,
    cfg: GroupingConfig = DEFAULT.grouping,
    *,
    backend: str = "dbscan",
) -> np.ndarray:
    """`group_humans` for each environment of a batch, e.g. the robot's (B, K) observation.

    Args:
        pos: (B, K, 2) m. vel: (B, K, 2) m/s. mask: (B, K) bool or 0/1, or None (all observed).

    Returns:
        (B, K) int64 labels, −1 for masked rows; each environment is labelled on its own.
    """
    pos = np.asarray(pos, dtype=np.float64)
    vel = np.asarray(vel, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 2:
        raise ValueError(f"pos must have shape (B, K, 2), got {pos.shape}")
    if vel.shape != pos.shape:
        raise ValueError(f"vel must have shape {pos.shape}, got {vel.shape}")
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != pos.shape[:2]:
            raise ValueError(f"mask must have shape {pos.shape[:2]}, got {mask.shape}")
    out = np.empty(pos.shape[:2], dtype=np.int64)
    for b in range(pos.shape[0]):
        out[b] = group_humans(pos[b], vel[b], None if mask is None else mask[b], cfg, backend=backend)
    return out


def group_labels_batch(
    pos: np.ndarray,
    vel: np.ndarray,
    mask: np.ndarray,
    cfg: GroupingConfig = DEFAULT.grouping,
) -> np.ndarray:
    """`group_humans_batch` with ``backend="components"``, every environment in one scipy call (the evaluator's
    per-step path): the connected components of the block-diagonal neighbour graph of the whole batch.

    Args:
        pos: (B, K, 2) m. vel: (B, K, 2) m/s, one frame. mask: (B, K) bool; False rows join no group.
        cfg: grouping thresholds.

    Returns:
        (B, K) int64 labels, per environment 0 … G_b−1 in the order of each group's lowest-index member, −1 for
        masked rows: the labels `group_humans_batch` gives (tested).
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    _check_cfg(cfg)
    hp = np.asarray(pos, dtype=np.float64)
    hv = np.asarray(vel, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    if hp.ndim != 3 or hp.shape[-1] != 2 or hv.shape != hp.shape or m.shape != hp.shape[:2]:
        raise ValueError(f"pos (B, K, 2), vel and mask (B, K) must match, got {hp.shape}, {hv.shape}, {m.shape}")
    B, K = m.shape
    labels = np.full((B, K), -1, dtype=np.int64)
    if K == 0 or not m.any():
        return labels
    nb, _ = _neighbours(hp, hv, cfg)
    nb &= m[:, :, None] & m[:, None, :]
    n = B * K
    rows = nb.reshape(n, K)  # node b·K + i's neighbours j, all in env b: the CSR rows of the block diagonal
    r, j = np.nonzero(rows)
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(rows.sum(axis=1), out=indptr[1:])
    graph = csr_matrix((np.ones(r.size), (r // K) * K + j, indptr), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    node = np.flatnonzero(m.ravel())
    comp = comp[node]
    lowest = np.full(int(comp.max()) + 1, n, dtype=np.int64)
    np.minimum.at(lowest, comp, node)
    used = np.flatnonzero(lowest < n)
    order = used[np.argsort(lowest[used], kind="stable")]  # groups by lowest member: env-major, then index
    env = lowest[order] // K
    label_of = np.full(lowest.size, -1, dtype=np.int64)
    label_of[order] = np.arange(order.size) - np.searchsorted(env, env, side="left")
    labels.ravel()[node] = label_of[comp]
    return labels


def follow_reward(
    robot_vel: np.ndarray,
    human_pos: np.ndarray,
    human_vel: np.ndarray,
    labels: np.ndarray,
    cfg: GroupingConfig = DEFAULT.grouping,
    *,
    robot_pos: np.ndarray | None = None,
    robot_heading: float | None = None,
) -> tuple[float, int]:
    """HiCrowd's crowd-following score r_follow = max_g s_speed · s_angle · s_dist (module docstring).

    All vectors in one frame. In the robot frame (the default) the robot is at the origin heading +x;
    in the world frame pass `robot_pos` and `robot_heading`.

    Args:
        robot_vel: (2,) robot velocity (m/s). Its norm is the robot speed ‖v_r‖.
        human_pos: (N, 2) pedestrian positions (m). human_vel: (N, 2) velocities (m/s).
        labels: (N,) group labels from `group_humans`, −1 = not in any group (masked).
        cfg: σ_v, σ_θ, ε_p (distance scale) and the static speed.
        robot_pos: (2,) robot position (m); default the origin.
        robot_heading: robot heading (rad). Default: the direction of robot_vel, or +x (0) when it is zero.

    Returns:
        (r, group_id): the score in [0, 1] and the label of the best group (−1 when there is none).
    """
    _check_cfg(cfg)
    rv = np.asarray(robot_vel, dtype=np.float64)
    if rv.shape != (2,):
        raise ValueError(f"robot_vel must have shape (2,), got {rv.shape}")
    hp = _points("human_pos", human_pos)
    hv = _points("human_vel", human_vel, hp.shape[0])
    lab = np.asarray(labels)
    if lab.shape != (hp.shape[0],) or not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(f"labels must be an integer array of shape ({hp.shape[0]},), got {lab.dtype} {lab.shape}")
    rp = np.zeros(2) if robot_pos is None else np.asarray(robot_pos, dtype=np.float64)
    if rp.shape != (2,):
        raise ValueError(f"robot_pos must have shape (2,), got {rp.shape}")
    if not (np.all(np.isfinite(rv)) and np.all(np.isfinite(rp))):
        raise ValueError("robot_vel or robot_pos contains NaN or inf")
    speed_r = float(np.hypot(rv[0], rv[1]))
    if robot_heading is None:
        heading_r = float(np.arctan2(rv[1], rv[0])) if speed_r > 0.0 else 0.0
    else:
        heading_r = float(robot_heading)
        if not math.isfinite(heading_r):
            raise ValueError("robot_heading must be finite")

    best, best_id = 0.0, -1
    for g in np.unique(lab[lab >= 0]):
        members = lab == g
        gv = hv[members]
        gp = hp[members]
        if not (np.all(np.isfinite(gv)) and np.all(np.isfinite(gp))):
            raise ValueError(f"human_pos or human_vel contains NaN or inf in group {g}")
        speeds = np.hypot(gv[:, 0], gv[:, 1])
        mean_speed = float(speeds.mean())
        if mean_speed < cfg.static_speed:
            continue  # a static group: no flow to follow
        mean_vel = gv.mean(axis=0)
        d_theta = float(_wrap(np.arctan2(mean_vel[1], mean_vel[0]) - heading_r))
        d = float(np.min(np.hypot(gp[:, 0] - rp[0], gp[:, 1] - rp[1])))
        s_speed = math.exp(-((speed_r - mean_speed) ** 2) / (2.0 * cfg.sigma_speed**2))
        s_angle = math.exp(-(d_theta**2) / (2.0 * cfg.sigma_heading**2))
        s_dist = math.exp(-(d**2) / (2.0 * cfg.eps_position**2))
        score = s_speed * s_angle * s_dist
        if score > best:
            best, best_id = score, int(g)
    return best, best_id


def follow_reward_batch(
    robot_vel: np.ndarray,
    human_pos: np.ndarray,
    human_vel: np.ndarray,
    labels: np.ndarray,
    cfg: GroupingConfig = DEFAULT.grouping,
    *,
    robot_pos: np.ndarray | None = None,
    robot_heading: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """`follow_reward` per environment.

    Args:
        robot_vel: (B, 2) m/s. human_pos: (B, K, 2) m. human_vel: (B, K, 2) m/s. labels: (B, K) int.
        robot_pos: (B, 2) m or None (robot frame). robot_heading: (B,) rad or None.

    Returns:
        r: (B,) float64 scores. group_id: (B,) int64 best labels (−1 for none).
    """
    rv = np.asarray(robot_vel, dtype=np.float64)
    if rv.ndim != 2 or rv.shape[1] != 2:
        raise ValueError(f"robot_vel must have shape (B, 2), got {rv.shape}")
    B = rv.shape[0]
    hp = np.asarray(human_pos, dtype=np.float64)
    if hp.ndim != 3 or hp.shape[0] != B:
        raise ValueError(f"human_pos must have shape ({B}, K, 2), got {hp.shape}")
    hv = np.asarray(human_vel, dtype=np.float64)
    lab = np.asarray(labels)
    if hv.shape != hp.shape or lab.shape != hp.shape[:2]:
        raise ValueError(f"human_vel {hv.shape} and labels {lab.shape} must match human_pos {hp.shape}")
    if robot_pos is not None and np.shape(robot_pos) != (B, 2):
        raise ValueError(f"robot_pos must have shape ({B}, 2), got {np.shape(robot_pos)}")
    if robot_heading is not None and np.shape(robot_heading) != (B,):
        raise ValueError(f"robot_heading must have shape ({B},), got {np.shape(robot_heading)}")
    r = np.zeros(B)
    gid = np.full(B, -1, dtype=np.int64)
    for b in range(B):
        r[b], gid[b] = follow_reward(
            rv[b], hp[b], hv[b], lab[b], cfg,
            robot_pos=None if robot_pos is None else np.asarray(robot_pos)[b],
            robot_heading=None if robot_heading is None else float(np.asarray(robot_heading)[b]),
        )
    return r, gid


def group_hulls(pos: np.ndarray, labels: np.ndarray) -> dict[int, np.ndarray]:
    """Convex hull of each group, for drawing.

    Args:
        pos: (N, 2) positions (m).
        labels: (N,) int group labels; −1 rows are ignored.

    Returns:
        {label: (M, 2) polygon vertices, counter-clockwise}. A one-member group gives its point (M = 1);
        two members, or collinear/coincident members, give the segment's two end points (M = 2; M = 1 when
        all coincide).
    """
    pos = _points("pos", pos)
    lab = np.asarray(labels)
    if lab.shape != (pos.shape[0],) or not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(f"labels must be an integer array of shape ({pos.shape[0]},), got {lab.dtype} {lab.shape}")
    from scipy.spatial import ConvexHull, QhullError

    hulls: dict[int, np.ndarray] = {}
    for g in np.unique(lab[lab >= 0]):
        pts = np.unique(pos[lab == g], axis=0)
        poly = None
        if len(pts) >= 3:
            try:
                hull = ConvexHull(pts)
                poly = pts[hull.vertices]  # counter-clockwise for 2-D input
            except QhullError:
                poly = None  # collinear: fall through to the segment
        if poly is None:
            if len(pts) == 1:
                poly = pts.copy()
            else:
                centre = pts.mean(axis=0)
                _, _, vt = np.linalg.svd(pts - centre)
                t = (pts - centre) @ vt[0]
                poly = pts[[int(np.argmin(t)), int(np.argmax(t))]]
        hulls[int(g)] = poly
    return hulls


def goal_compatibility(group_heading: np.ndarray, goal_heading: np.ndarray) -> np.ndarray:
    """c_g = max(0, cos(θ_g − θ_goal)): how far walking with a group also walks towards the goal (rad -> [0, 1]).

    crowdzoo's reading of the paper's *compatible* group: a flow that heads away from the goal earns nothing,
    one heading straight for it earns the full score. Without it, trailing any flow pays forever and a
    discounted learner prefers it to arriving (see `RewardConfig.follow_goal_compatible`).
    """
    return np.maximum(0.0, np.cos(np.asarray(group_heading) - np.asarray(goal_heading)))


def follow_scores(
    robot_speed: np.ndarray,
    human_pos: np.ndarray,
    human_vel: np.ndarray,
    mask: np.ndarray,
    cfg: GroupingConfig = DEFAULT.grouping,
    *,
    goal_heading: np.ndarray | None = None,
) -> np.ndarray:
    """r_follow of a batch in the robot frame, grouping and scoring all environments at once (training's path).

    The same groups as `group_humans_batch` (connected components of the neighbour graph, i.e. the DBSCAN
    partition; one scipy ``connected_components`` call on the block-diagonal graph of the whole batch) and the
    same score as `follow_reward_batch` with the robot at the origin heading +x at speed `robot_speed`
    (tested equal). With `goal_heading`, each group's score is multiplied by `goal_compatibility`.

    Args:
        robot_speed: (B,) m/s. human_pos: (B, K, 2) m. human_vel: (B, K, 2) m/s, robot frame.
        mask: (B, K) bool; False rows join no group.
        goal_heading: (B,) direction of the goal in the robot frame (rad), or None for the paper's score.

    Returns:
        (B,) float64 scores in [0, 1].
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    _check_cfg(cfg)
    hp = np.asarray(human_pos, dtype=np.float64)
    hv = np.asarray(human_vel, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    B, K = m.shape
    vr = np.asarray(robot_speed, dtype=np.float64).reshape(B)
    out = np.zeros(B)
    if K == 0 or not m.any():
        return out
    nb, speed = _neighbours(hp, hv, cfg)
    nb &= m[:, :, None] & m[:, None, :]
    b, i, j = np.nonzero(nb)
    n = B * K
    graph = csr_matrix((np.ones(b.size, np.int8), (b * K + i, b * K + j)), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    comp = comp[m.ravel()]
    env = np.repeat(np.arange(B), K)[m.ravel()]
    G = int(comp.max()) + 1
    count = np.bincount(comp, minlength=G).astype(np.float64)
    v = hv.reshape(n, 2)[m.ravel()]
    mean_speed = np.bincount(comp, speed.ravel()[m.ravel()], G) / np.maximum(count, 1)
    mvx = np.bincount(comp, v[:, 0], G)
    mvy = np.bincount(comp, v[:, 1], G)
    d = np.hypot(hp[..., 0], hp[..., 1]).ravel()[m.ravel()]
    dmin = np.full(G, np.inf)
    np.minimum.at(dmin, comp, d)
    genv = np.zeros(G, np.int64)
    genv[comp] = env
    g_heading = np.arctan2(mvy, mvx)
    s = (np.exp(-((vr[genv] - mean_speed) ** 2) / (2.0 * cfg.sigma_speed**2))
         * np.exp(-(_wrap(g_heading) ** 2) / (2.0 * cfg.sigma_heading**2))
         * np.exp(-(dmin**2) / (2.0 * cfg.eps_position**2)))
    if goal_heading is not None:
        s = s * goal_compatibility(g_heading, np.asarray(goal_heading, dtype=np.float64).reshape(B)[genv])
    s = np.where((count > 0) & (mean_speed >= cfg.static_speed), s, 0.0)
    np.maximum.at(out, genv, s)
    return out

"""Static obstacles: polygons, their edges, robot–edge collision, the range scan and start/goal checks.

Obstacles follow RVO2's ``addObstacle`` convention (van den Berg et al., RVO2 Library, ``RVOSimulator.h``): each
obstacle is an (M, 2) array of vertices in m. M ≥ 3 vertices listed *counterclockwise* make a closed polygon that
is solid inside; exactly M = 2 vertices make a wall segment, solid on neither side and blocking from both.
`as_polygons` checks a map and returns it as a tuple of float64 arrays, the form every other function here and in
`crowdzoo.core.roadmap` takes.

Per step the world needs only edges: `edges_array` turns one map into (E, 4) rows (x0, y0, x1, y1), a closed
polygon giving its M edges and a segment one; `pack_edges` pads the maps of B envs to (B, E_max, 4) with a mask
(B, E_max), so envs with different maps (or none) step together and padding is never a wall. The compiled
kernels `disc_hits_edges`, `edge_distance` and `range_scan` read that packed form, batch first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit

from crowdzoo.config import DEFAULT

_REPEAT_TOL = 1e-9
"""Consecutive vertices closer than this (m) count as repeated."""


# ----------------------------------------------------------------------------------------------- polygons


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _self_intersection(v: np.ndarray) -> tuple[int, int] | None:
    """The first pair of edges (i, j) of the closed polygon `v` (M, 2) that cross or touch, or None.

    Non-adjacent edges may not meet at all; adjacent edges (sharing a vertex) may not fold back onto each other.
    """
    M = v.shape[0]
    a = v
    b = np.roll(v, -1, axis=0)  # edge i runs a[i] -> b[i]
    d = b - a
    # adjacent edges i, i+1 fold back when collinear and opposite
    nxt = np.roll(d, -1, axis=0)
    cr = _cross(d[:, 0], d[:, 1], nxt[:, 0], nxt[:, 1])
    dot = (d * nxt).sum(axis=1)
    scale = np.hypot(d[:, 0], d[:, 1]) * np.hypot(nxt[:, 0], nxt[:, 1])
    fold = (np.abs(cr) <= 1e-12 * scale) & (dot < 0)
    if fold.any():
        i = int(np.flatnonzero(fold)[0])
        return i, (i + 1) % M
    if M < 4:
        return None
    i, j = np.triu_indices(M, k=2)
    keep = ~((i == 0) & (j == M - 1))  # edges 0 and M-1 are adjacent
    i, j = i[keep], j[keep]

    def orient(p, q, r):
        o = _cross(q[..., 0] - p[..., 0], q[..., 1] - p[..., 1], r[..., 0] - p[..., 0], r[..., 1] - p[..., 1])
        return np.sign(o)

    def on_seg(p, q, r):  # r on segment p-q, given collinear
        return ((np.minimum(p[..., 0], q[..., 0]) <= r[..., 0]) & (r[..., 0] <= np.maximum(p[..., 0], q[..., 0]))
                & (np.minimum(p[..., 1], q[..., 1]) <= r[..., 1]) & (r[..., 1] <= np.maximum(p[..., 1], q[..., 1])))

    p1, q1, p2, q2 = a[i], b[i], a[j], b[j]
    o1, o2, o3, o4 = orient(p1, q1, p2), orient(p1, q1, q2), orient(p2, q2, p1), orient(p2, q2, q1)
    hit = (o1 != o2) & (o3 != o4) & (o1 != 0) & (o2 != 0) & (o3 != 0) & (o4 != 0)
    hit |= (o1 == 0) & on_seg(p1, q1, p2)
    hit |= (o2 == 0) & on_seg(p1, q1, q2)
    hit |= (o3 == 0) & on_seg(p2, q2, p1)
    hit |= (o4 == 0) & on_seg(p2, q2, q1)
    if hit.any():
        k = int(np.flatnonzero(hit)[0])
        return int(i[k]), int(j[k])
    return None


def signed_area(vertices: np.ndarray) -> float:
    """Shoelace area of a closed polygon (M, 2) m: positive when counterclockwise (m²)."""
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


class Polygons(tuple):
    """A map that passed `as_polygons`: a tuple of read-only (M, 2) float64 vertex arrays.

    `as_polygons` returns it and hands it back unchecked, so a map is validated once where it is made, not again at
    every episode copy, world reset and roadmap build that takes it (that was 40 % of a map evaluation's time).
    """

    __slots__ = ()

    def __reduce__(self):  # a pickled or deep-copied map comes back read-only, as checked
        return _read_only_polygons, (tuple(self),)


def _read_only_polygons(arrays: tuple) -> Polygons:
    for v in arrays:
        v.flags.writeable = False
    return Polygons(arrays)


def as_polygons(obstacles: Sequence) -> Polygons:
    """Check a map in RVO2's ``addObstacle`` convention and return it as float64 C-contiguous read-only copies.

    Args:
        obstacles: a sequence of vertex arrays, each (M, 2) m: M ≥ 3 counterclockwise vertices make a closed
            polygon, solid inside; M = 2 makes a wall segment. An empty sequence is a map with no obstacles.

    Returns:
        A `Polygons` tuple of (M, 2) float64 arrays, in the given order (obstacle i keeps index i), read-only; a
        `Polygons` passed in comes back as it is (it was checked when it was made and cannot have changed).

    Raises:
        ValueError (one line, naming the obstacle's index) for a vertex array of the wrong shape, fewer than 2
        vertices, a NaN or inf vertex, repeated consecutive vertices (closer than 1e-9 m, including the last and
        the first of a polygon), a self-intersecting polygon, a polygon of zero area, or a clockwise polygon.
    """
    if type(obstacles) is Polygons:
        return obstacles
    if isinstance(obstacles, np.ndarray) and obstacles.ndim == 2:
        raise ValueError(f"obstacles must be a sequence of (M, 2) vertex arrays, got one array of shape "
                         f"{obstacles.shape}; wrap a single obstacle in a list")
    out = []
    for k, obs in enumerate(obstacles):
        try:
            v = np.array(obs, dtype=np.float64, order="C", copy=True)
        except (TypeError, ValueError) as err:
            raise ValueError(f"obstacle {k}: vertices must be an (M, 2) array of numbers ({err})") from None
        if v.ndim != 2 or v.shape[-1] != 2:
            raise ValueError(f"obstacle {k}: vertices must have shape (M, 2), got {v.shape}")
        M = v.shape[0]
        if M < 2:
            raise ValueError(f"obstacle {k}: has {M} vertices; an obstacle needs at least 2 (2 = a wall segment)")
        if not np.all(np.isfinite(v)):
            bad = int(np.flatnonzero(~np.isfinite(v).all(axis=1))[0])
            raise ValueError(f"obstacle {k}: vertex {bad} is not finite ({v[bad, 0]}, {v[bad, 1]})")
        step = np.hypot(*(np.roll(v, -1, axis=0) - v).T) if M > 2 else np.hypot(*(v[1] - v[0]))[None]
        rep = np.flatnonzero(step < _REPEAT_TOL)
        if rep.size:
            i = int(rep[0])
            raise ValueError(f"obstacle {k}: vertices {i} and {(i + 1) % M} repeat ({v[i, 0]}, {v[i, 1]}); "
                             f"list each vertex once and do not close the polygon")
        if M > 2:
            pair = _self_intersection(v)
            if pair is not None:
                raise ValueError(f"obstacle {k}: the polygon is self-intersecting (edges {pair[0]} and {pair[1]} "
                                 f"meet); give a simple polygon")
            area = signed_area(v)
            if abs(area) < _REPEAT_TOL:
                raise ValueError(f"obstacle {k}: the polygon has zero area (collinear vertices)")
            if area < 0:
                raise ValueError(f"obstacle {k}: the polygon is clockwise; RVO2's convention needs its vertices "
                                 f"counterclockwise (solid inside), e.g. reverse them with v[::-1]")
        v.flags.writeable = False
        out.append(v)
    return Polygons(out)


def rectangle(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """The counterclockwise axis-aligned rectangle [x0, x1] × [y0, y1] (m) as (4, 2) vertices."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _edges_unchecked(polys: Sequence[np.ndarray]) -> np.ndarray:
    rows = [np.concatenate([v[0], v[1]])[None] if v.shape[0] == 2 else np.concatenate([v, v[np.r_[1:len(v), 0]]], 1)
            for v in polys]
    return np.ascontiguousarray(np.concatenate(rows) if rows else np.zeros((0, 4)))


def edges_array(polygons: Sequence) -> np.ndarray:
    """Every edge of a map as rows (x0, y0, x1, y1) m. Shape: (E, 4) float64.

    A closed polygon of M vertices gives its M edges v_i -> v_(i+1 mod M) (solid on the left, as the vertices
    are counterclockwise), a wall segment its one edge; obstacles keep their order.
    """
    return _edges_unchecked(as_polygons(polygons))


def edge_owner(polygons: Sequence) -> np.ndarray:
    """The obstacle index of each row of `edges_array(polygons)`. Shape: (E,) int64."""
    polys = as_polygons(polygons)
    return np.concatenate([np.full(1 if v.shape[0] == 2 else v.shape[0], k, np.int64) for k, v in enumerate(polys)]
                          ) if polys else np.zeros(0, np.int64)


def pack_edges(maps: Sequence[Sequence]) -> tuple[np.ndarray, np.ndarray]:
    """The maps of B envs, padded to a common edge count.

    Args:
        maps: B maps, each a sequence of obstacles as `as_polygons` takes (an empty one: no obstacles).

    Returns:
        edges: (B, E_max, 4) float64 m, env b's `edges_array` in its first rows and zeros after.
        mask: (B, E_max) bool, True on env b's real edges. E_max is the largest edge count (0 with no edges).
    """
    per_env = [edges_array(m) for m in maps]
    B = len(per_env)
    E = max((e.shape[0] for e in per_env), default=0)
    edges = np.zeros((B, E, 4))
    mask = np.zeros((B, E), bool)
    for b, e in enumerate(per_env):
        edges[b, : e.shape[0]] = e
        mask[b, : e.shape[0]] = True
    return edges, mask


# ----------------------------------------------------------------------------------------------- kernels


@njit(cache=True, inline="always")
def _point_segment_distance(px, py, x0, y0, x1, y1):
    """Distance (m) from (px, py) to the segment (x0, y0)-(x1, y1): the nearest of its interior and ends."""
    ex = x1 - x0
    ey = y1 - y0
    wx = px - x0
    wy = py - y0
    ee = ex * ex + ey * ey
    t = (wx * ex + wy * ey) / ee if ee > 0.0 else 0.0
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    dx = wx - t * ex
    dy = wy - t * ey
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def edge_distance(pos, edges, mask):
    """Distance from each env's point to the nearest of its edges (corner or interior), inf with no edges.

    pos (B, 2) m; edges (B, E, 4) m and mask (B, E) bool as `pack_edges` gives them. Returns (B,) float64 m.
    """
    B = pos.shape[0]
    if edges.shape[0] != B or mask.shape[0] != B or mask.shape[1] != edges.shape[1] or pos.shape[1] != 2:
        raise ValueError("edge_distance: pos (B, 2), edges (B, E, 4) and mask (B, E) must agree")
    out = np.empty(B)
    for b in range(B):
        best = np.inf
        for e in range(edges.shape[1]):
            if mask[b, e]:
                d = _point_segment_distance(pos[b, 0], pos[b, 1], edges[b, e, 0], edges[b, e, 1],
                                            edges[b, e, 2], edges[b, e, 3])
                if d < best:
                    best = d
        out[b] = best
    return out


@njit(cache=True)
def disc_hits_edges(pos, radius, edges, mask):
    """Whether each env's disc overlaps one of its edges: centre distance to an edge < radius (strict).

    Exact for every case: a polygon's corner, an edge's interior, and a wall segment from either side. A disc
    wholly inside a solid polygon, touching no edge, is not a hit: starts are checked with `point_in_obstacle`,
    and a step shorter than 2 · radius cannot jump over an edge.

    pos (B, 2) m; radius m (scalar); edges (B, E, 4) m, mask (B, E) bool as `pack_edges` gives them.
    Returns (B,) bool.
    """
    d = edge_distance(pos, edges, mask)
    return d < radius


@njit(cache=True)
def range_scan(pos, heading, edges, mask, n_beams=72, r_max=DEFAULT.world.observation_radius):
    """A 2-D lidar: the range to the first edge along each of `n_beams` beams, r_max where nothing is hit.

    Beam k points at angle heading + 2πk / n_beams (world frame), i.e. 2πk / n_beams in the robot frame (0 =
    forward, counterclockwise). Both faces of every edge block. A robot on an edge reads 0 on the beams into it.

    pos (B, 2) m; heading (B,) rad; edges (B, E, 4) m and mask (B, E) bool as `pack_edges` gives them;
    r_max (m) defaults to r_obs, ``WorldConfig.observation_radius`` (HiCrowd: 5 m). Returns (B, n_beams) m.
    """
    B = pos.shape[0]
    if (edges.shape[0] != B or mask.shape[0] != B or mask.shape[1] != edges.shape[1] or heading.shape[0] != B
            or pos.shape[1] != 2):
        raise ValueError("range_scan: pos (B, 2), heading (B,), edges (B, E, 4) and mask (B, E) must agree")
    if n_beams < 1:
        raise ValueError("range_scan: n_beams must be positive")
    out = np.empty((B, n_beams))
    step = 2.0 * math.pi / n_beams
    near = np.empty(edges.shape[1], np.int64)
    for b in range(B):
        px = pos[b, 0]
        py = pos[b, 1]
        m = 0  # edges nearer than r_max: no other can be hit before r_max
        for e in range(edges.shape[1]):
            if mask[b, e] and _point_segment_distance(px, py, edges[b, e, 0], edges[b, e, 1], edges[b, e, 2],
                                                      edges[b, e, 3]) < r_max:
                near[m] = e
                m += 1
        for k in range(n_beams):
            a = heading[b] + step * k
            dx = math.cos(a)
            dy = math.sin(a)
            best = r_max
            for i in range(m):
                e = near[i]
                x0 = edges[b, e, 0]
                y0 = edges[b, e, 1]
                ex = edges[b, e, 2] - x0
                ey = edges[b, e, 3] - y0
                den = dx * ey - dy * ex
                if den == 0.0:
                    continue  # parallel: an edge seen edge-on has no width
                wx = x0 - px
                wy = y0 - py
                t = (wx * ey - wy * ex) / den
                s = (wx * dy - wy * dx) / den
                if t >= 0.0 and 0.0 <= s <= 1.0 and t < best:
                    best = t
            out[b, k] = best
    return out


# ----------------------------------------------------------------------------------------------- validation


def _segment_distances(points: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Distances (K, E) m from points (K, 2) to edges (E, 4)."""
    a = edges[None, :, :2]
    e = edges[None, :, 2:] - a
    w = points[:, None, :] - a
    ee = (e * e).sum(-1)
    t = np.clip((w * e).sum(-1) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
    return np.linalg.norm(w - t[..., None] * e, axis=-1)


def _crossings(points: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(K, E) bool: whether the ray from each point towards +x crosses each edge (the even-odd rule's count)."""
    x, y = points[:, 0:1], points[:, 1:2]
    x0, y0, x1, y1 = (edges[None, :, i] for i in range(4))
    straddle = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return straddle & (x < xc)


def _inside_polygon(points: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Even-odd test of points (K, 2) against the closed polygon v (M, 2). Returns (K,) bool."""
    return _crossings(points, _edges_unchecked([v])).sum(axis=1) % 2 == 1


def obstacle_at(points: np.ndarray, polygons: Sequence, clearance: float = 0.0, *, validate: bool = True
                ) -> np.ndarray:
    """The obstacle each point is blocked by, -1 where it is clear.

    A point is blocked by obstacle k when it lies inside k (a closed polygon) or within `clearance` (m, ≤) of
    one of k's edges; with several, the lowest index. points (K, 2) m. Returns (K,) int64. ``validate=False``
    skips `as_polygons` for a map that already passed it (a tuple it returned), as in a loop of many draws.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    polys = as_polygons(polygons) if validate else tuple(polygons)
    out = np.full(pts.shape[0], -1, np.int64)
    if not polys or not pts.shape[0]:
        return out
    counts = np.array([1 if v.shape[0] == 2 else v.shape[0] for v in polys])
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    edges = _edges_unchecked(polys)
    blocked = np.logical_or.reduceat(_segment_distances(pts, edges) <= clearance, first, axis=1)  # (K, P)
    inside = np.add.reduceat(_crossings(pts, edges).astype(np.int64), first, axis=1) % 2 == 1  # (K, P)
    blocked |= inside & (counts > 2)  # a wall segment has no inside
    hit = blocked.any(axis=1)
    out[hit] = np.argmax(blocked[hit], axis=1)
    return out


def point_in_obstacle(points: np.ndarray, polygons: Sequence, clearance: float = 0.0, *, validate: bool = True
                      ) -> np.ndarray:
    """Whether each point is inside a solid polygon or within `clearance` (m) of any edge. (K, 2) -> (K,) bool."""
    return obstacle_at(points, polygons, clearance, validate=validate) >= 0


def check_clear(point: np.ndarray, polygons: Sequence, clearance: float = 0.0, what: str = "the point", *,
                validate: bool = True) -> None:
    """Raise a one-line ValueError when `point` (2,) m is inside an obstacle or within `clearance` m of one.

    `what` names the point in the message: ``check_clear(goal, polys, 0.3, "the robot goal")`` raises
    "the robot goal (4.00, 1.00) is inside obstacle 2". `validate` as in `obstacle_at`.
    """
    p = np.asarray(point, dtype=np.float64).reshape(2)
    polys = as_polygons(polygons) if validate else tuple(polygons)
    k = int(obstacle_at(p[None], polys, clearance, validate=False)[0])
    if k < 0:
        return
    v = polys[k]
    inside = v.shape[0] > 2 and bool(_inside_polygon(p[None], v)[0])
    where = "inside" if inside else f"within {clearance:g} m of"
    raise ValueError(f"{what} ({p[0]:.2f}, {p[1]:.2f}) is {where} obstacle {k}")

"""Static obstacles for ORCA (`crowdzoo.humans.orca`): RVO2's obstacle list and obstacle k-d tree as flat arrays.

Reference: J. van den Berg, S. J. Guy, M. Lin, D. Manocha, "Reciprocal n-body collision avoidance", Robotics
Research (ISRR 2009), Springer Tracts in Advanced Robotics 70, 2011, pp. 3-19 (Sec. 4, "Static obstacles"); and
the RVO2 library 2.0 (UNC; Apache-2.0): ``RVOSimulator::addObstacle`` and ``KdTree::buildObstacleTree``, which
this module reproduces in float64, or (``precision="float32"``, for `crowdzoo.humans.orca.orca_step`'s float32
path) in float32 like the stock library: the vertices rounded to float32 once, and the directions, convexity,
``leftOf`` tests, split points and the query's edge vectors computed with float32 operations in RVO2's order.

A map is a sequence of polygons, each an (M, 2) array of vertices in m, given in RVO2's ``addObstacle`` order:
a polygon of three or more vertices lists them **counterclockwise** and is solid inside; two vertices are a wall
segment, impassable from both sides. The structure is built once per map (a static map), or at every step from
the ORCA robot's range-scan walls (`crowdzoo.policies.baselines.OrcaRobotPolicy`), by one compiled kernel
(`_process_obstacles`, numba, one source for both precisions), and then read by the compiled ORCA kernels:

- **Obstacle list** (one entry per vertex, and so per directed edge from it to ``next``): ``point`` (V, 2) m,
  unit ``direction`` (V, 2) towards ``next``, ``next`` and ``prev`` (V,) indices, ``convex`` (V,) bool (a wall's
  two ends are convex). RVO2 stores the same fields in ``Obstacle`` objects linked by pointers.
- **k-d tree** over the edges, as in ``KdTree::buildObstacleTreeRecursive``: each node takes the edge that splits
  the rest most evenly (the smallest larger side, then the smallest smaller side; ``RVO_EPSILON`` slack), and an
  edge that straddles the node's line is **split** in two at the crossing, which appends a vertex (convex, with
  the split edge's direction) to the list. Nodes are ``node_obst`` (T,), ``node_left`` and ``node_right`` (T,)
  (-1 for none), root 0, numbered in RVO2's allocation order; T equals V after splitting. ``node_edge`` (T, 9)
  repeats each node's edge geometry in node order and bounds its subtree, for the query.

The agent kernels query the tree per agent in RVO2's traversal order, which fixes the order of equally distant
edges and with it the ORCA lines (`crowdzoo.humans.orca`).

For a batch of environments with different maps, :func:`pack_obstacles` pads the per-env arrays to the largest
map and adds a leading env dimension with a vertex count per env (0: no obstacles); the same
:class:`ObstacleArrays` with one row serves a map shared by the whole batch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np
from numba import njit

from crowdzoo.core.geometry import as_polygons

__all__ = ["PRECISIONS", "RVO_EPSILON", "ObstacleArrays", "build_obstacles", "pack_obstacles"]

RVO_EPSILON = 1e-5
"""RVO2's tolerance (``RVO_EPSILON``): below it two constraint lines count as parallel in the LPs, an edge counts
as on one side of a k-d tree split line, and an obstacle's velocity obstacle as already covered. (The float32
paths use it rounded to float32, as stock RVO2's ``0.00001f``.)"""

PRECISIONS = ("float64", "float32")
"""The values of ``precision`` (here and in `crowdzoo.humans.orca.orca_step`)."""


class ObstacleArrays(NamedTuple):
    """RVO2's processed obstacles for B environments, padded to V vertices (see the module docstring).

    Rows past ``count[b]`` are padding and never read.
    """

    point: np.ndarray
    """Vertices after edge splitting. Shape: (B, V, 2), m, float64 (float32 when built with that precision, as
    are ``direction`` and ``node_edge``)."""
    direction: np.ndarray
    """Unit direction of the edge from each vertex to its ``next``. Shape: (B, V, 2), float64."""
    next: np.ndarray
    """Next vertex of the polygon (counterclockwise). Shape: (B, V), int64."""
    prev: np.ndarray
    """Previous vertex of the polygon. Shape: (B, V), int64."""
    convex: np.ndarray
    """Whether the vertex is convex (RVO2 ``isConvex_``). Shape: (B, V), bool."""
    node_obst: np.ndarray
    """The edge (its first vertex) held by each k-d tree node; node 0 is the root. Shape: (B, V), int64."""
    node_left: np.ndarray
    """Left child of each node (the side left of its edge), -1 for none. Shape: (B, V), int64."""
    node_right: np.ndarray
    """Right child of each node, -1 for none. Shape: (B, V), int64."""
    node_edge: np.ndarray
    """Each node's edge as (ax, ay, ex, ey, ex*ex + ey*ey): its first vertex, the vector to the next one and its
    squared length, in RVO2's arithmetic, then its subtree's bounding box (x_min, y_min, x_max, y_max), widened by
    1e-9 (float32: 1e-5) times (1 + max |coordinate|); read per node by the tree query. Shape: (B, V, 9), m and
    m^2."""
    count: np.ndarray
    """Vertices (= edges = tree nodes) per environment, 0 for no obstacles. Shape: (B,), int64."""

    @property
    def num_envs(self) -> int:
        return self.count.shape[0]


def _polygons(obstacles) -> tuple[np.ndarray, ...]:
    """The map validated by `crowdzoo.core.geometry.as_polygons` (one-line errors naming the polygon's index)."""
    if isinstance(obstacles, (str, bytes)) or not (isinstance(obstacles, (Sequence, np.ndarray))
                                                   or hasattr(obstacles, "__iter__")):
        raise ValueError(f"obstacles must be a sequence of (M, 2) vertex arrays, got {type(obstacles).__name__}")
    return as_polygons(obstacles)


def _dtype(precision) -> type:
    """The numpy scalar type of one of `PRECISIONS`; a one-line ValueError for anything else."""
    if isinstance(precision, str) and precision in PRECISIONS:
        return np.float64 if precision == "float64" else np.float32
    raise ValueError(f"precision must be one of {', '.join(map(repr, PRECISIONS))}, got {precision!r}")


# ------------------------------------------------------------------------------------------------ building
#
# One compiled kernel, two precisions: numba compiles `_process_obstacles` once per vertex dtype, and every float
# that enters its arithmetic is a vertex or one of its scalar arguments (``one``, ``eps``, given in the vertices'
# dtype), never a bare literal, which numba would take as a float64 and so promote float32 arithmetic (comparisons
# with 0.0 are exact in either precision). ``fastmath=False``: IEEE operations in RVO2's order, no FMA.


@njit(cache=True, fastmath=False, inline="always")
def _cross(ax, ay, bx, by):
    """RVO2 ``det(a, b)``."""
    return ax * by - ay * bx


@njit(cache=True, fastmath=False, inline="always")
def _left_of(ax, ay, bx, by, cx, cy):
    """RVO2 ``leftOf(a, b, c) = det(a - c, b - a)``: positive when c is left of the line a -> b."""
    return (ax - cx) * (by - ay) - (ay - cy) * (bx - ax)


_LEFT, _RIGHT, _BOTH = 0, 1, 2
"""Where edge f1 -> f2 lies against edge e1 -> e2's line (`_side`): left, right, or across it."""


@njit(cache=True, fastmath=False, inline="always")
def _side(px, py, e1, e2, f1, f2, eps):
    """(where, l1): edge f1 -> f2 against edge e1 -> e2's line, as RVO2's ``j1LeftOfI`` / ``j2LeftOfI`` tests
    decide it (`_LEFT`, `_RIGHT` or `_BOTH`, within `eps`), and ``leftOf`` of f1 (the side f1 keeps when split)."""
    l1 = _left_of(px[e1], py[e1], px[e2], py[e2], px[f1], py[f1])
    l2 = _left_of(px[e1], py[e1], px[e2], py[e2], px[f2], py[f2])
    if l1 >= -eps and l2 >= -eps:
        return _LEFT, l1
    if l1 <= eps and l2 <= eps:
        return _RIGHT, l1
    return _BOTH, l1


@njit(cache=True, fastmath=False)
def _grown(a, size):
    """The 1-D array `a` copied into the start of a new array of `size` >= len(a) elements."""
    out = np.empty(size, a.dtype)
    out[: a.shape[0]] = a
    return out


@njit(cache=True, fastmath=False)
def _process_obstacles(vert, start, one, eps):
    """RVO2's ``addObstacle`` for each polygon, then ``KdTree::buildObstacleTree`` with edge splitting.

    Args:
        vert: (N, 2) the polygons' vertices one after another, float64 or float32 (the precision of everything).
        start: (P + 1,) int64, polygon k's vertices are ``vert[start[k]:start[k + 1]]``.
        one, eps: 1 and ``RVO_EPSILON`` in the vertices' dtype.

    Returns:
        ``point`` (V, 2), ``direction`` (V, 2), ``next``, ``prev``, ``convex``, ``node_obst``, ``node_left``,
        ``node_right`` (V,) and ``node_edge`` (V, 9), its bounding boxes not yet widened (see `build_obstacles`).
    """
    n0 = vert.shape[0]
    cap = max(2 * n0, 8)  # capacity of the per-vertex (and per-node) arrays, doubled when splits fill it
    px = np.empty(cap, vert.dtype)
    py = np.empty(cap, vert.dtype)
    dx = np.empty(cap, vert.dtype)
    dy = np.empty(cap, vert.dtype)
    nxt = np.empty(cap, np.int64)
    prv = np.empty(cap, np.int64)
    convex = np.empty(cap, np.bool_)
    for k in range(start.shape[0] - 1):  # RVOSimulator::addObstacle
        base = start[k]
        m = start[k + 1] - base
        for i in range(m):
            a = base + i
            b = base + (i + 1) % m
            c = base + (i + m - 1) % m
            ex = vert[b, 0] - vert[a, 0]
            ey = vert[b, 1] - vert[a, 1]
            inv = one / math.sqrt(ex * ex + ey * ey)  # normalize(v) = v / abs(v), as v * (1 / abs(v))
            px[a] = vert[a, 0]
            py[a] = vert[a, 1]
            dx[a] = ex * inv
            dy[a] = ey * inv
            nxt[a] = b
            prv[a] = c
            convex[a] = m == 2 or _left_of(vert[c, 0], vert[c, 1], vert[a, 0], vert[a, 1], vert[b, 0],
                                           vert[b, 1]) >= 0.0
    n_vert = n0
    node_obst = np.empty(cap, np.int64)
    node_left = np.empty(cap, np.int64)
    node_right = np.empty(cap, np.int64)
    n_node = 0
    left_tmp = np.empty(cap, np.int64)
    right_tmp = np.empty(cap, np.int64)
    # KdTree::buildObstacleTreeRecursive, depth first and left first (RVO2's order of nodes and of new vertices),
    # with an explicit stack of edge lists: entry q holds the edges edge_buf[seg_start[q]:][:seg_len[q]], for the
    # child of node seg_parent[q] on side seg_is_left[q]. Entries lie one after another in edge_buf, so the popped
    # one is the last and its children overwrite it (right list first, then the left one, popped next).
    edge_buf = np.empty(2 * cap, np.int64)
    edge_buf[:n0] = np.arange(n0)
    seg_start = np.zeros(cap, np.int64)
    seg_len = np.zeros(cap, np.int64)
    seg_parent = np.zeros(cap, np.int64)
    seg_is_left = np.zeros(cap, np.bool_)
    seg_len[0] = n0
    seg_parent[0] = -1
    top = 1
    while top > 0:
        top -= 1
        s = seg_start[top]
        n = seg_len[top]
        if n == 0:
            continue
        node = n_node
        n_node += 1
        node_left[node] = -1
        node_right[node] = -1
        parent = seg_parent[top]
        if parent >= 0:
            if seg_is_left[top]:
                node_left[parent] = node
            else:
                node_right[parent] = node
        # The first edge minimising (larger side, smaller side), counting each straddling edge on both sides. As
        # in RVO2, a candidate's count stops once it cannot win (the pair only grows), which never changes the
        # choice; the initial best (n, n) loses to every candidate.
        best = 0
        best_hi = n
        best_lo = n
        for i in range(n):
            e1 = edge_buf[s + i]
            e2 = nxt[e1]
            size_l = 0
            size_r = 0
            for j in range(n):
                if j == i:
                    continue
                f1 = edge_buf[s + j]
                where, _ = _side(px, py, e1, e2, f1, nxt[f1], eps)
                size_l += where != _RIGHT
                size_r += where != _LEFT
                hi = max(size_l, size_r)
                lo = min(size_l, size_r)
                if hi > best_hi or (hi == best_hi and lo >= best_lo):
                    break
            hi = max(size_l, size_r)
            lo = min(size_l, size_r)
            if hi < best_hi or (hi == best_hi and lo < best_lo):
                best = i
                best_hi = hi
                best_lo = lo
        i1 = edge_buf[s + best]
        i2 = nxt[i1]
        n_left = 0
        n_right = 0
        for j in range(n):
            if j == best:
                continue
            j1 = edge_buf[s + j]
            j2 = nxt[j1]
            where, l1 = _side(px, py, i1, i2, j1, j2, eps)
            if where == _LEFT:
                left_tmp[n_left] = j1
                n_left += 1
            elif where == _RIGHT:
                right_tmp[n_right] = j1
                n_right += 1
            else:
                # Split edge j at the crossing with edge i's line: a new vertex after j1.
                ix = px[i2] - px[i1]
                iy = py[i2] - py[i1]
                t = _cross(ix, iy, px[j1] - px[i1], py[j1] - py[i1]) / _cross(ix, iy, px[j1] - px[j2],
                                                                              py[j1] - py[j2])
                if n_vert == cap:
                    cap *= 2
                    px, py, dx, dy = _grown(px, cap), _grown(py, cap), _grown(dx, cap), _grown(dy, cap)
                    nxt, prv, convex = _grown(nxt, cap), _grown(prv, cap), _grown(convex, cap)
                    node_obst, node_left = _grown(node_obst, cap), _grown(node_left, cap)
                    node_right = _grown(node_right, cap)
                    left_tmp, right_tmp = _grown(left_tmp, cap), _grown(right_tmp, cap)
                new = n_vert
                n_vert += 1
                px[new] = px[j1] + t * (px[j2] - px[j1])
                py[new] = py[j1] + t * (py[j2] - py[j1])
                dx[new] = dx[j1]
                dy[new] = dy[j1]
                nxt[new] = j2
                prv[new] = j1
                convex[new] = True
                nxt[j1] = new
                prv[j2] = new
                if l1 > 0.0:
                    left_tmp[n_left] = j1
                    right_tmp[n_right] = new
                else:
                    right_tmp[n_right] = j1
                    left_tmp[n_left] = new
                n_left += 1
                n_right += 1
        node_obst[node] = i1
        end = s + n_right + n_left
        if end > edge_buf.shape[0]:
            edge_buf = _grown(edge_buf, max(2 * edge_buf.shape[0], end))
        if top + 2 > seg_start.shape[0]:
            size = 2 * seg_start.shape[0]
            seg_start, seg_len = _grown(seg_start, size), _grown(seg_len, size)
            seg_parent, seg_is_left = _grown(seg_parent, size), _grown(seg_is_left, size)
        edge_buf[s:s + n_right] = right_tmp[:n_right]
        edge_buf[s + n_right:end] = left_tmp[:n_left]
        seg_start[top], seg_len[top], seg_parent[top], seg_is_left[top] = s, n_right, node, False
        top += 1
        seg_start[top], seg_len[top], seg_parent[top], seg_is_left[top] = s + n_right, n_left, node, True
        top += 1
    node_edge = np.empty((n_vert, 9), vert.dtype)
    for t_ in range(n_vert):
        o = node_obst[t_]
        q = nxt[o]
        ex = px[q] - px[o]
        ey = py[q] - py[o]
        node_edge[t_, 0] = px[o]
        node_edge[t_, 1] = py[o]
        node_edge[t_, 2] = ex
        node_edge[t_, 3] = ey
        node_edge[t_, 4] = ex * ex + ey * ey
        node_edge[t_, 5] = min(px[o], px[q])
        node_edge[t_, 6] = min(py[o], py[q])
        node_edge[t_, 7] = max(px[o], px[q])
        node_edge[t_, 8] = max(py[o], py[q])
    # Subtree bounding boxes (children have larger ids than their parent).
    for t_ in range(n_vert - 1, -1, -1):
        for c in (node_left[t_], node_right[t_]):
            if c >= 0:
                for d in range(5, 7):
                    node_edge[t_, d] = min(node_edge[t_, d], node_edge[c, d])
                for d in range(7, 9):
                    node_edge[t_, d] = max(node_edge[t_, d], node_edge[c, d])
    point = np.empty((n_vert, 2), vert.dtype)
    direction = np.empty((n_vert, 2), vert.dtype)
    point[:, 0] = px[:n_vert]
    point[:, 1] = py[:n_vert]
    direction[:, 0] = dx[:n_vert]
    direction[:, 1] = dy[:n_vert]
    return (point, direction, nxt[:n_vert].copy(), prv[:n_vert].copy(), convex[:n_vert].copy(),
            node_obst[:n_vert].copy(), node_left[:n_vert].copy(), node_right[:n_vert].copy(), node_edge)


def build_obstacles(obstacles, precision: Literal["float64", "float32"] = "float64", *,
                    validated: bool = False) -> ObstacleArrays:
    """RVO2's ``addObstacle`` (each polygon in order) then ``processObstacles`` for one map.

    Args:
        obstacles: Polygons, a sequence of (M, 2) vertex arrays in m (see the module docstring); validated by
            `crowdzoo.core.geometry.as_polygons` (finite vertices, at least 2, no repeated consecutive vertex,
            simple and counterclockwise when 3 or more). An empty sequence is a map without obstacles.
        precision: ``"float64"``, or ``"float32"`` for `crowdzoo.humans.orca.orca_step`'s float32 path: the
            vertices are rounded to float32 (where two consecutive ones must still differ) and everything is
            computed as stock RVO2 does, in float32, which can move split points and even the tree.
        validated: True skips `as_polygons`'s checks, for maps valid by construction that are built at every
            step: `crowdzoo.policies.baselines.OrcaRobotPolicy`'s walls from `scan_walls` (two distinct finite
            vertices each). The caller guarantees a sequence of (M, 2) float64 arrays that `as_polygons` would
            return unchanged; anything else gives undefined results instead of an error. (The float32 check
            for vertices that round together still runs.)

    Returns:
        The structure for one environment (leading dimension 1), shared by a whole batch when passed to
        `crowdzoo.humans.orca.orca_step` (with the same precision); its float arrays have that dtype.
    """
    dtype = _dtype(precision)
    polys = obstacles if validated else _polygons(obstacles)
    sizes = np.array([v.shape[0] for v in polys], np.int64)
    start = np.zeros(sizes.shape[0] + 1, np.int64)
    np.cumsum(sizes, out=start[1:])
    vert = (np.concatenate(polys) if len(polys) else np.zeros((0, 2))).astype(dtype, copy=False)
    if dtype is np.float32:
        cyc = np.arange(vert.shape[0]) + 1  # each vertex's successor in its polygon
        cyc[start[1:] - 1] = start[:-1]
        same = np.flatnonzero(np.all(vert == vert[cyc], axis=1))
        if same.size:
            k = int(np.searchsorted(start, same[0], side="right")) - 1
            i, m = int(same[0] - start[k]), int(sizes[k])
            raise ValueError(f"obstacle {k}: vertices {i} and {(i + 1) % m} repeat in float32; move them apart")
    point, direction, nxt, prv, convex, node_obst, node_left, node_right, node_edge = _process_obstacles(
        np.ascontiguousarray(vert), start, dtype(1.0), dtype(RVO_EPSILON))
    v_count = point.shape[0]
    # Widen the subtree bounding boxes far beyond rounding: the query skips a subtree whose box is out of range,
    # where RVO2 would visit it and insert nothing.
    if v_count:
        slack = (1e-9 if dtype is np.float64 else 1e-5) * (1.0 + float(np.abs(node_edge[:, 5:9]).max()))
        node_edge[:, 5:7] -= slack
        node_edge[:, 7:9] += slack
    return ObstacleArrays(
        point=point.reshape(1, v_count, 2),
        direction=direction.reshape(1, v_count, 2),
        next=nxt.reshape(1, v_count),
        prev=prv.reshape(1, v_count),
        convex=convex.reshape(1, v_count),
        node_obst=node_obst.reshape(1, v_count),
        node_left=node_left.reshape(1, v_count),
        node_right=node_right.reshape(1, v_count),
        node_edge=node_edge.reshape(1, v_count, 9),
        count=np.array([v_count], np.int64),
    )


def pack_obstacles(maps, precision: Literal["float64", "float32"] = "float64", *,
                   validated: bool = False) -> ObstacleArrays:
    """One padded structure for a batch of environments with different maps.

    Args:
        maps: One entry per environment: a sequence of polygons (as for :func:`build_obstacles`), an
            :class:`ObstacleArrays` of one environment (built with ``precision``), or ``None`` / ``[]`` for no
            obstacles.
        precision: ``"float64"`` or ``"float32"``, as for :func:`build_obstacles`.
        validated: passed to :func:`build_obstacles` for every map given as polygons: True only for maps valid
            by construction (the ORCA robot's scan walls).

    Returns:
        :class:`ObstacleArrays` with B = len(maps), padded to the largest vertex count (at least 1); pass it as
        ``obstacles`` to `crowdzoo.humans.orca.orca_step` with positions of leading shape (B,).
    """
    dtype = _dtype(precision)
    built = []
    for b, m in enumerate(maps):
        if m is None:
            m = ()
        if isinstance(m, ObstacleArrays):
            if m.num_envs != 1:
                raise ValueError(f"maps[{b}] must be the obstacles of one environment, got {m.num_envs}")
            if m.point.dtype != dtype:
                raise ValueError(f"maps[{b}] was built in {m.point.dtype}, not for precision={precision!r}")
            built.append(m)
            continue
        try:
            built.append(build_obstacles(m, precision, validated=validated))
        except ValueError as exc:
            raise ValueError(f"maps[{b}]: {exc}") from None
    n_env = len(built)
    v = max([int(m.count[0]) for m in built] + [1])
    point = np.zeros((n_env, v, 2), dtype)
    direction = np.zeros((n_env, v, 2), dtype)
    nxt = np.zeros((n_env, v), np.int64)
    prv = np.zeros((n_env, v), np.int64)
    convex = np.zeros((n_env, v), np.bool_)
    node_obst = np.zeros((n_env, v), np.int64)
    node_left = np.full((n_env, v), -1, np.int64)
    node_right = np.full((n_env, v), -1, np.int64)
    node_edge = np.ones((n_env, v, 9), dtype)
    count = np.zeros(n_env, np.int64)
    for b, m in enumerate(built):
        c = int(m.count[0])
        count[b] = c
        point[b, :c] = m.point[0, :c]
        direction[b, :c] = m.direction[0, :c]
        nxt[b, :c] = m.next[0, :c]
        prv[b, :c] = m.prev[0, :c]
        convex[b, :c] = m.convex[0, :c]
        node_obst[b, :c] = m.node_obst[0, :c]
        node_left[b, :c] = m.node_left[0, :c]
        node_right[b, :c] = m.node_right[0, :c]
        node_edge[b, :c] = m.node_edge[0, :c]
    return ObstacleArrays(point, direction, nxt, prv, convex, node_obst, node_left, node_right, node_edge, count)

"""Static obstacles for ORCA (`crowdzoo.humans.orca`): RVO2's obstacle list and obstacle k-d tree as flat arrays.

Reference: J. van den Berg, S. J. Guy, M. Lin, D. Manocha, "Reciprocal n-body collision avoidance", Robotics
Research (ISRR 2009), Springer Tracts in Advanced Robotics 70, 2011, pp. 3-19 (Sec. 4, "Static obstacles"); and
the RVO2 library 2.0 (UNC; Apache-2.0): ``RVOSimulator::addObstacle`` and ``KdTree::buildObstacleTree``, which
this module reproduces in float64, or (``precision="float32"``, for `crowdzoo.humans.orca.orca_step`'s float32
path) in float32 like the stock library: the vertices rounded to float32 once, and the directions, convexity,
``leftOf`` tests, split points and the query's edge vectors computed with float32 operations in RVO2's order.

A map is a sequence of polygons, each an (M, 2) array of vertices in m, given in RVO2's ``addObstacle`` order:
a polygon of three or more vertices lists them **counterclockwise** and is solid inside; two vertices are a wall
segment, impassable from both sides. The structure is built once per map, in Python (it is small and static),
and then read by the compiled ORCA kernels:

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


# ------------------------------------------------------------------------------------------------ building


def _cross(ax, ay, bx, by):
    """RVO2 ``det(a, b)``."""
    return ax * by - ay * bx


def _left_of(ax, ay, bx, by, cx, cy):
    """RVO2 ``leftOf(a, b, c) = det(a - c, b - a)``: positive when c is left of the line a -> b."""
    return (ax - cx) * (by - ay) - (ay - cy) * (bx - ax)


def _dtype(precision) -> type:
    """The numpy scalar type of one of `PRECISIONS`; a one-line ValueError for anything else."""
    if isinstance(precision, str) and precision in PRECISIONS:
        return np.float64 if precision == "float64" else np.float32
    raise ValueError(f"precision must be one of {', '.join(map(repr, PRECISIONS))}, got {precision!r}")


def build_obstacles(obstacles, precision: Literal["float64", "float32"] = "float64") -> ObstacleArrays:
    """RVO2's ``addObstacle`` (each polygon in order) then ``processObstacles`` for one map.

    Args:
        obstacles: Polygons, a sequence of (M, 2) vertex arrays in m (see the module docstring); validated by
            `crowdzoo.core.geometry.as_polygons` (finite vertices, at least 2, no repeated consecutive vertex,
            simple and counterclockwise when 3 or more). An empty sequence is a map without obstacles.
        precision: ``"float64"``, or ``"float32"`` for `crowdzoo.humans.orca.orca_step`'s float32 path: the
            vertices are rounded to float32 (where two consecutive ones must still differ) and everything is
            computed as stock RVO2 does, in float32, which can move split points and even the tree.

    Returns:
        The structure for one environment (leading dimension 1), shared by a whole batch when passed to
        `crowdzoo.humans.orca.orca_step` (with the same precision); its float arrays have that dtype.
    """
    dtype = _dtype(precision)
    polys = _polygons(obstacles)
    # Scalars are Python floats (float64), or numpy float32 scalars, whose operations are float32 ones (np.sqrt of
    # a float32 is correctly rounded, like std::sqrt of a float); the arrays take the same dtype.
    num = float if dtype is np.float64 else np.float32
    sqrt = math.sqrt if dtype is np.float64 else np.sqrt
    one = num(1.0)
    eps = num(RVO_EPSILON)
    px: list[float] = []
    py: list[float] = []
    dx: list[float] = []
    dy: list[float] = []
    nxt: list[int] = []
    prv: list[int] = []
    convex: list[bool] = []
    for k, v in enumerate(polys):  # RVOSimulator::addObstacle
        m = v.shape[0]
        base = len(px)
        if dtype is np.float32:
            v = v.astype(np.float32)
            same = np.all(v == np.roll(v, -1, axis=0), axis=1)
            if same.any():
                i = int(np.argmax(same))
                raise ValueError(f"obstacle {k}: vertices {i} and {(i + 1) % m} repeat in float32; move them apart")
        for i in range(m):
            x0, y0 = num(v[i, 0]), num(v[i, 1])
            x1, y1 = num(v[(i + 1) % m, 0]), num(v[(i + 1) % m, 1])
            ex, ey = x1 - x0, y1 - y0
            inv = one / sqrt(ex * ex + ey * ey)  # normalize(v) = v / abs(v), as v * (1 / abs(v))
            px.append(x0)
            py.append(y0)
            dx.append(ex * inv)
            dy.append(ey * inv)
            nxt.append(base + (i + 1) % m)
            prv.append(base + (i - 1) % m)
            if m == 2:
                convex.append(True)
            else:
                xp, yp = num(v[i - 1, 0]), num(v[i - 1, 1])
                convex.append(bool(_left_of(xp, yp, x0, y0, x1, y1) >= 0.0))
    node_obst: list[int] = []
    node_left: list[int] = []
    node_right: list[int] = []
    # KdTree::buildObstacleTreeRecursive, depth first and left first (RVO2's order of nodes and of new vertices),
    # with an explicit stack: (edges, parent node, is left child).
    stack: list[tuple[list[int], int, bool]] = [(list(range(len(px))), -1, True)]
    while stack:
        edges, parent, is_left = stack.pop()
        if not edges:
            continue
        node = len(node_obst)
        node_obst.append(-1)
        node_left.append(-1)
        node_right.append(-1)
        if parent >= 0:
            (node_left if is_left else node_right)[parent] = node
        n = len(edges)
        e = np.array(edges, dtype=np.int64)
        n2 = np.array([nxt[k] for k in edges], dtype=np.int64)
        ax, ay = np.array(px, dtype)[e], np.array(py, dtype)[e]
        bx, by = np.array(px, dtype)[n2], np.array(py, dtype)[n2]
        # l1[i, j], l2[i, j]: edge j's two ends relative to edge i's line (RVO2's j1LeftOfI, j2LeftOfI).
        l1 = _left_of(ax[:, None], ay[:, None], bx[:, None], by[:, None], ax[None, :], ay[None, :])
        l2 = _left_of(ax[:, None], ay[:, None], bx[:, None], by[:, None], bx[None, :], by[None, :])
        on_left = (l1 >= -eps) & (l2 >= -eps)
        on_right = ~on_left & (l1 <= eps) & (l2 <= eps)
        off_diag = ~np.eye(n, dtype=bool)
        left_size = ((~on_right) & off_diag).sum(axis=1)
        right_size = ((~on_left) & off_diag).sum(axis=1)
        # The first edge minimising (larger side, smaller side); RVO2's early exit of its inner loop only skips
        # candidates that cannot win, so full counts choose the same edge.
        hi = np.maximum(left_size, right_size)
        lo = np.minimum(left_size, right_size)
        best = int(np.lexsort((np.arange(n), lo, hi))[0])
        i1 = edges[best]
        i2 = nxt[i1]
        left_edges: list[int] = []
        right_edges: list[int] = []
        for j in range(n):
            if j == best:
                continue
            j1 = edges[j]
            j2 = nxt[j1]
            a_left = float(l1[best, j])
            if on_left[best, j]:
                left_edges.append(j1)
            elif on_right[best, j]:
                right_edges.append(j1)
            else:
                # Split edge j at the crossing with edge i's line.
                ix, iy = px[i2] - px[i1], py[i2] - py[i1]
                t = _cross(ix, iy, px[j1] - px[i1], py[j1] - py[i1]) / _cross(ix, iy, px[j1] - px[j2],
                                                                              py[j1] - py[j2])
                new = len(px)
                px.append(px[j1] + t * (px[j2] - px[j1]))
                py.append(py[j1] + t * (py[j2] - py[j1]))
                dx.append(dx[j1])
                dy.append(dy[j1])
                nxt.append(j2)
                prv.append(j1)
                convex.append(True)
                nxt[j1] = new
                prv[j2] = new
                if a_left > 0.0:
                    left_edges.append(j1)
                    right_edges.append(new)
                else:
                    right_edges.append(j1)
                    left_edges.append(new)
        node_obst[node] = i1
        stack.append((right_edges, node, False))
        stack.append((left_edges, node, True))
    v_count = len(px)
    node_edge = np.zeros((v_count, 9), dtype)
    for t_, o in enumerate(node_obst):
        ex, ey = px[nxt[o]] - px[o], py[nxt[o]] - py[o]
        node_edge[t_, :5] = (px[o], py[o], ex, ey, ex * ex + ey * ey)
        node_edge[t_, 5:] = (min(px[o], px[nxt[o]]), min(py[o], py[nxt[o]]), max(px[o], px[nxt[o]]),
                             max(py[o], py[nxt[o]]))
    # Subtree bounding boxes (children have larger ids than their parent), widened far beyond rounding: the query
    # skips a subtree whose box is out of range, where RVO2 would visit it and insert nothing.
    for t_ in range(v_count - 1, -1, -1):
        for c in (node_left[t_], node_right[t_]):
            if c >= 0:
                node_edge[t_, 5:7] = np.minimum(node_edge[t_, 5:7], node_edge[c, 5:7])
                node_edge[t_, 7:9] = np.maximum(node_edge[t_, 7:9], node_edge[c, 7:9])
    if v_count:
        slack = (1e-9 if dtype is np.float64 else 1e-5) * (1.0 + float(np.abs(node_edge[:, 5:9]).max()))
        node_edge[:, 5:7] -= slack
        node_edge[:, 7:9] += slack
    return ObstacleArrays(
        point=np.stack([np.array(px, dtype), np.array(py, dtype)], axis=1).reshape(1, v_count, 2),
        direction=np.stack([np.array(dx, dtype), np.array(dy, dtype)], axis=1).reshape(1, v_count, 2),
        next=np.array(nxt, np.int64).reshape(1, v_count),
        prev=np.array(prv, np.int64).reshape(1, v_count),
        convex=np.array(convex, np.bool_).reshape(1, v_count),
        node_obst=np.array(node_obst, np.int64).reshape(1, v_count),
        node_left=np.array(node_left, np.int64).reshape(1, v_count),
        node_right=np.array(node_right, np.int64).reshape(1, v_count),
        node_edge=node_edge.reshape(1, v_count, 9),
        count=np.array([v_count], np.int64),
    )


def pack_obstacles(maps, precision: Literal["float64", "float32"] = "float64") -> ObstacleArrays:
    """One padded structure for a batch of environments with different maps.

    Args:
        maps: One entry per environment: a sequence of polygons (as for :func:`build_obstacles`), an
            :class:`ObstacleArrays` of one environment (built with ``precision``), or ``None`` / ``[]`` for no
            obstacles.
        precision: ``"float64"`` or ``"float32"``, as for :func:`build_obstacles`.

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
            built.append(build_obstacles(m, precision))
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

"""A visibility roadmap around the obstacles, as in RVO2's own ``examples/Roadmap.cpp``.

Reference: van den Berg, Guy, Snape, Lin, Manocha, RVO2 Library, example "Roadmap": roadmap vertices just outside
the obstacles' corners, an edge between every two vertices that see each other (``queryVisibility`` with the
agent's radius), Dijkstra distances from every vertex to every goal, and each step the agent heads for its goal
when it sees it, else for the visible vertex minimizing |p − vertex| + dist(vertex, goal).

Here the vertices are made from the map (`Roadmap.build`): every convex vertex of an obstacle (both ends of a wall
segment) gets a node pushed outward so that it lies exactly `inflation` (agent radius + margin, m) from both edges
that meet there, the mitre point v + r (u₁ + u₂) / (1 + u₁·u₂) of their outward normals u₁, u₂; a corner sharper
than 90° (and a wall's end) gets two nodes, the mitres of each edge with the outward bisector, so that the nodes
of one obstacle see each other along its edges. Nodes within `inflation` of another obstacle are dropped. Two
points see each other when their segment comes within `inflation` of no obstacle edge (`visible`). Shortest paths
come from `scipy.sparse.csgraph.dijkstra`.

`Roadmap.distances_to(goals)` gives the (K, nodes) route lengths once per episode; the compiled
`next_waypoints` applies RVO2's rule per step, and a preferred velocity then points at the waypoint (the
pedestrians' ORCA with obstacles and the robot's ORCA baseline use the same route).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from crowdzoo.core.geometry import _point_segment_distance, as_polygons, edges_array, pack_edges, point_in_obstacle

_TOL = 1e-9
"""Slack (m) of the visibility test: a segment exactly `inflation` from an edge (a roadmap edge along an
obstacle's side) is visible."""
_SHARP = 0.0
"""Corners whose outward normals have u₁·u₂ below this (interior angle under 90°) get two bevel nodes."""


# ----------------------------------------------------------------------------------------------- kernels


@njit(cache=True, inline="always")
def _segments_cross(ax, ay, bx, by, cx, cy, dx, dy):
    """Whether segments a-b and c-d properly cross (touching is left to the distance test)."""
    d1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    d2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    d3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    d4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    return ((d1 > 0.0 and d2 < 0.0) or (d1 < 0.0 and d2 > 0.0)) and ((d3 > 0.0 and d4 < 0.0) or (d3 < 0.0 and d4 > 0.0))


@njit(cache=True)
def segment_clear(px, py, qx, qy, edges, clearance):
    """Whether the segment p-q (m) stays at least `clearance` (m, less 1e-9) from every row of edges (E, 4)."""
    lim = clearance - _TOL
    for e in range(edges.shape[0]):
        x0 = edges[e, 0]
        y0 = edges[e, 1]
        x1 = edges[e, 2]
        y1 = edges[e, 3]
        if _segments_cross(px, py, qx, qy, x0, y0, x1, y1):
            return False
        if (_point_segment_distance(px, py, x0, y0, x1, y1) < lim
                or _point_segment_distance(qx, qy, x0, y0, x1, y1) < lim
                or _point_segment_distance(x0, y0, px, py, qx, qy) < lim
                or _point_segment_distance(x1, y1, px, py, qx, qy) < lim):
            return False
    return True


@njit(cache=True)
def _visibility_matrix(a, b, edges, clearance, symmetric):
    """(A, B) bool: point a[i] sees point b[j]. With `symmetric` (a is b), only i < j is tested."""
    out = np.zeros((a.shape[0], b.shape[0]), np.bool_)
    for i in range(a.shape[0]):
        for j in range(i + 1 if symmetric else 0, b.shape[0]):
            ok = segment_clear(a[i, 0], a[i, 1], b[j, 0], b[j, 1], edges, clearance)
            out[i, j] = ok
            if symmetric:
                out[j, i] = ok
    return out


@njit(cache=True)
def next_waypoints(positions, goal_index, goals, nodes, dist, edges, inflation):
    """RVO2's roadmap rule: where each agent heads this step.

    Agent n heads for its goal when it sees it; else for the visible node j minimizing |p − node_j| +
    dist[goal, j]; an agent that sees no node with a route to its goal falls back to its goal. Sight lines keep
    `inflation` from every edge, or the agent's own distance to the nearest edge when that is less (an agent
    that ORCA let come nearer a wall than the inflation still sees the way on).

    Args:
        positions: (N, 2) m. goal_index: (N,) int, each agent's row of `goals` / `dist`.
        goals: (K, 2) m. nodes: (J, 2) m, `Roadmap.nodes`. dist: (K, J) m, `Roadmap.distances_to(goals)`.
        edges: (E, 4) m, `Roadmap.edges`. inflation: clearance (m) a sight line keeps from every edge.

    Returns:
        (N, 2) m: the waypoint of each agent (a preferred velocity points at it).
    """
    N = positions.shape[0]
    J = nodes.shape[0]
    if goal_index.shape[0] != N or dist.shape[0] != goals.shape[0] or dist.shape[1] != J:
        raise ValueError("next_waypoints: positions (N, 2), goal_index (N,), goals (K, 2), nodes (J, 2) and "
                         "dist (K, J) must agree")
    out = np.empty((N, 2))
    cost = np.empty(J)
    for n in range(N):
        px = positions[n, 0]
        py = positions[n, 1]
        g = goal_index[n]
        gx = goals[g, 0]
        gy = goals[g, 1]
        out[n, 0] = gx
        out[n, 1] = gy
        # an agent already nearer a wall than the inflation (ORCA keeps only its radius) tests its sight lines
        # with its own clearance, so it still sees the way out
        clr = inflation
        for e in range(edges.shape[0]):
            d = _point_segment_distance(px, py, edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3])
            if d < clr:
                clr = d
        if segment_clear(px, py, gx, gy, edges, clr):
            continue
        for j in range(J):
            dx = nodes[j, 0] - px
            dy = nodes[j, 1] - py
            cost[j] = math.sqrt(dx * dx + dy * dy) + dist[g, j]
        order = np.argsort(cost)  # the cheapest visible node: test in order of cost, stop at the first
        for m in range(J):
            j = order[m]
            if not np.isfinite(cost[j]):
                break
            if segment_clear(px, py, nodes[j, 0], nodes[j, 1], edges, clr):
                out[n, 0] = nodes[j, 0]
                out[n, 1] = nodes[j, 1]
                break
    return out


@njit(cache=True)
def next_waypoints_batch(positions, goal_index, goals, nodes, node_count, dist, edges, edge_mask, inflation):
    """`next_waypoints` for B envs with different maps at once (batch first, padded; see `pack_roadmaps`).

    Args:
        positions: (B, N, 2) m. goal_index: (B, N) int, rows of each env's `goals` / `dist`.
        goals: (B, K, 2) m. nodes: (B, J, 2) m; node_count: (B,) int, env b's real nodes are its first
        node_count[b]. dist: (B, K, J) m. edges: (B, E, 4) m and edge_mask: (B, E) bool as `pack_edges` gives
        them (real edges first). inflation: (B,) m.

    Returns:
        (B, N, 2) m, row b equal to `next_waypoints` on env b's own arrays.
    """
    B = positions.shape[0]
    if (goal_index.shape[0] != B or goals.shape[0] != B or nodes.shape[0] != B or node_count.shape[0] != B
            or dist.shape[0] != B or edges.shape[0] != B or edge_mask.shape[0] != B or inflation.shape[0] != B):
        raise ValueError("next_waypoints_batch: every argument needs the same batch size B")
    out = np.empty(positions.shape)
    for b in range(B):
        E = 0
        for e in range(edge_mask.shape[1]):
            if edge_mask[b, e]:
                E = e + 1
        J = node_count[b]
        out[b] = next_waypoints(positions[b], goal_index[b], goals[b], nodes[b, :J], dist[b, :, :J],
                                edges[b, :E], inflation[b])
    return out


def pack_roadmaps(roadmaps: Sequence["Roadmap"], goals: Sequence[np.ndarray]):
    """The roadmaps of B envs and each env's goals (K_b, 2) m, padded for `next_waypoints_batch`.

    Returns (goals (B, K, 2), nodes (B, J, 2), node_count (B,), dist (B, K, J), edges (B, E, 4),
    edge_mask (B, E), inflation (B,)); padding rows are zeros (dist inf) and are never read.
    """
    B = len(roadmaps)
    g = [np.asarray(x, dtype=np.float64).reshape(-1, 2) for x in goals]
    K = max((x.shape[0] for x in g), default=0)
    J = max((r.num_nodes for r in roadmaps), default=0)
    goals_p = np.zeros((B, K, 2))
    nodes = np.zeros((B, J, 2))
    count = np.zeros(B, np.int64)
    dist = np.full((B, K, J), np.inf)
    for b, (r, x) in enumerate(zip(roadmaps, g)):
        goals_p[b, : len(x)] = x
        nodes[b, : r.num_nodes] = r.nodes
        count[b] = r.num_nodes
        dist[b, : len(x), : r.num_nodes] = r.distances_to(x)
    edges, mask = pack_edges([r.polygons for r in roadmaps])
    return goals_p, nodes, count, dist, edges, mask, np.array([r.inflation for r in roadmaps], dtype=np.float64)


# ----------------------------------------------------------------------------------------------- nodes


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _mitre(v: np.ndarray, u1: np.ndarray, u2: np.ndarray, r: float) -> np.ndarray:
    """The point r from both lines through v with outward unit normals u1, u2."""
    return v + r * (u1 + u2) / (1.0 + float(u1 @ u2))


def corner_nodes(polygons: Sequence, inflation: float) -> np.ndarray:
    """The candidate roadmap nodes of a map, before dropping those near other obstacles. Shape: (J, 2) m."""
    out = []
    for v in as_polygons(polygons):
        if v.shape[0] == 2:  # a wall: two faces; each end is a corner of 180° turning
            t = _unit(v[1] - v[0])
            n = np.array([t[1], -t[0]])
            corners = [(v[0], n, -n, -t), (v[1], -n, n, t)]  # (vertex, normal in, normal out, outward bisector)
        else:
            corners = []
            M = v.shape[0]
            for i in range(M):
                t_in = _unit(v[i] - v[i - 1])
                t_out = _unit(v[(i + 1) % M] - v[i])
                if t_in[0] * t_out[1] - t_in[1] * t_out[0] <= 1e-12:
                    continue  # reflex or straight: no corner to go round
                u1 = np.array([t_in[1], -t_in[0]])  # outward (right-hand) normals of a CCW polygon
                u2 = np.array([t_out[1], -t_out[0]])
                corners.append((v[i], u1, u2, _unit(t_in - t_out)))
        for p, u1, u2, w in corners:
            if float(u1 @ u2) >= _SHARP:
                out.append(_mitre(p, u1, u2, inflation))
            else:
                out.append(_mitre(p, u1, w, inflation))
                out.append(_mitre(p, w, u2, inflation))
    return np.array(out, dtype=np.float64).reshape(-1, 2)


# ----------------------------------------------------------------------------------------------- roadmap


@dataclass(frozen=True, eq=False)
class Roadmap:
    """The visibility roadmap of one map for agents of one inflation (module docstring).

    Attributes:
        polygons: the map, as `as_polygons` returns it.
        inflation: clearance (m) of every node and sight line from the obstacle edges (agent radius + margin).
        nodes: (J, 2) m. edges: (E, 4) m, the map's `edges_array`.
        node_visible: (J, J) bool, the roadmap's edges (nodes that see each other).
        node_dist: (J, J) m, shortest roadmap distances between nodes (inf: not connected).
    """

    polygons: tuple[np.ndarray, ...]
    inflation: float
    nodes: np.ndarray
    edges: np.ndarray
    node_visible: np.ndarray
    node_dist: np.ndarray

    @classmethod
    def build(cls, polygons: Sequence, inflation: float) -> "Roadmap":
        """The roadmap of `polygons` (RVO2 convention) for agents that keep `inflation` m from every edge."""
        if not (isinstance(inflation, (int, float)) and math.isfinite(inflation) and inflation > 0):
            raise ValueError(f"inflation must be a positive number of metres, got {inflation!r}")
        polys = as_polygons(polygons)
        edges = edges_array(polys)
        nodes = corner_nodes(polys, float(inflation))
        if len(nodes):
            nodes = nodes[~point_in_obstacle(nodes, polys, float(inflation) - 1e-6)]
        vis = _visibility_matrix(nodes, nodes, edges, float(inflation), True)
        node_dist = dijkstra(csr_matrix(cls._weights(nodes, nodes, vis)), directed=False) if len(nodes) else (
            np.zeros((0, 0)))
        return cls(polys, float(inflation), np.ascontiguousarray(nodes), edges, vis, np.ascontiguousarray(node_dist))

    @staticmethod
    def _weights(a: np.ndarray, b: np.ndarray, vis: np.ndarray) -> np.ndarray:
        return np.where(vis, np.linalg.norm(a[:, None] - b[None], axis=-1), 0.0)

    @property
    def num_nodes(self) -> int:
        return int(self.nodes.shape[0])

    def visible(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(A, B) bool: whether point a[i] sees point b[j] (their segment keeps `inflation` from every edge)."""
        a = np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1, 2))
        b = np.ascontiguousarray(np.asarray(b, dtype=np.float64).reshape(-1, 2))
        return _visibility_matrix(a, b, self.edges, self.inflation, False)

    def distances_to(self, goals: np.ndarray) -> np.ndarray:
        """Shortest route lengths from every node to every goal, the goal joined to the nodes it sees.

        goals: (K, 2) m. Returns (K, J) m, inf where the goal cannot be reached from the node.
        """
        goals = np.ascontiguousarray(np.asarray(goals, dtype=np.float64).reshape(-1, 2))
        J = self.num_nodes
        if J == 0:
            return np.zeros((goals.shape[0], 0))
        vis = self.visible(goals, self.nodes)  # (K, J)
        first = np.where(vis, np.linalg.norm(goals[:, None] - self.nodes[None], axis=-1), np.inf)  # goal -> node
        return (first[:, :, None] + self.node_dist[None]).min(axis=1)  # min over the node the goal sees

    def waypoints(self, positions: np.ndarray, goals: np.ndarray, dist: np.ndarray | None = None) -> np.ndarray:
        """`next_waypoints` for agents (N, 2) m with one goal each (N, 2) m; `dist` = `distances_to(goals)`."""
        positions = np.ascontiguousarray(np.asarray(positions, dtype=np.float64).reshape(-1, 2))
        goals = np.ascontiguousarray(np.asarray(goals, dtype=np.float64).reshape(-1, 2))
        dist = self.distances_to(goals) if dist is None else np.ascontiguousarray(dist, dtype=np.float64)
        idx = np.arange(positions.shape[0], dtype=np.int64)
        return next_waypoints(positions, idx, goals, self.nodes, dist, self.edges, self.inflation)

    def path(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """The shortest roadmap route start -> goal as a polyline (P, 2) m, both ends included; None if none."""
        s = np.asarray(start, dtype=np.float64).reshape(1, 2)
        g = np.asarray(goal, dtype=np.float64).reshape(1, 2)
        pts = np.concatenate([self.nodes, s, g])
        J = self.num_nodes
        vis = np.zeros((J + 2, J + 2), bool)
        vis[:J, :J] = self.node_visible
        ends = self.visible(np.concatenate([s, g]), pts)
        vis[J:, :] = ends
        vis[:, J:] = ends.T
        vis[J, J] = vis[J + 1, J + 1] = False
        dist, pred = dijkstra(csr_matrix(self._weights(pts, pts, vis)), directed=False, indices=J,
                              return_predecessors=True)
        if not np.isfinite(dist[J + 1]):
            return None
        route = [J + 1]
        while route[-1] != J:
            route.append(int(pred[route[-1]]))
        return pts[route[::-1]]

    def path_length(self, start: np.ndarray, goal: np.ndarray) -> float:
        """Length (m) of `path(start, goal)`, inf when the goal cannot be reached."""
        p = self.path(start, goal)
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if p is not None else math.inf

    def reachable(self, start: np.ndarray, goal: np.ndarray) -> bool:
        """Whether the roadmap has a route from `start` to `goal` (both (2,) m)."""
        return self.path(start, goal) is not None

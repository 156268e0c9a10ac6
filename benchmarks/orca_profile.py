"""Where an ORCA step's time goes: the parts of crowdzoo's kernel on `benchmarks/orca.py`'s workload.

The same deterministic runs as `benchmarks/orca.py` (density 0.5 agents/m^2, neighbor_dist 10 m, max_neighbors 10,
time_horizon 5 s; with ``--edges``, its lattice of squares and time_horizon_obst 5 s) are recorded step by step;
then every recorded state is fed, in one compiled loop, to

* the whole agent kernel (`crowdzoo.humans.orca._orca_batch_unchecked`: neighbours, agent lines, linear programs;
  no Python argument checks, no dispatch), the anchor of each row;
* its neighbour search alone (`_neighbor_lists`: the top-``max_neighbors`` list of every agent);
* with a map, the obstacle-neighbour query alone (`_obstacle_neighbors`) and the query plus the obstacle ORCA lines
  (`_obstacle_lines`), per agent, as the obstacle kernel calls them.

Times are thread CPU time (``time.thread_time``), the fastest of ``--repeats`` passes, so a machine shared with other
work still gives the shares. Also printed, for crowds small enough that the kernel scans every agent
(``_BRUTE_FORCE_MAX``, 64): how many candidates each agent's search examines, how many it inserts into its sorted
list and how many places those insertions shift (a replica of the selection counts them). With neighbor_dist
reaching across the whole crowd, the insertions and their shifts, not the distances, are the search's cost.

Run: ``python benchmarks/orca_profile.py [--sizes 50,200,1000] [--batched 64x20] [--edges 0,20,100] [--timed 200]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from numba import njit

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import orca as bench  # noqa: E402  (benchmarks/orca.py: the workload)

from crowdzoo.humans import orca as O  # noqa: E402
from crowdzoo.humans.obstacles import build_obstacles  # noqa: E402


def record(n_env: int, n: int, edges: int = 0, seed: int = 0):
    """The timed states of one `benchmarks/orca.py` run: positions, velocities, preferred velocities (T, B, N, 2)
    and the built map (None without obstacles)."""
    rng = np.random.default_rng(seed)
    side = np.sqrt(n / bench.DENSITY)
    polys = bench.square_map(edges, side)
    pos = bench._draw(rng, (n_env, n), side, polys)
    goals = bench._draw(rng, (n_env, n), side, polys)
    m = build_obstacles(polys) if polys else None
    obst = dict(obstacles=m, time_horizon_obst=bench.TIME_HORIZON_OBST) if polys else {}
    vel = np.zeros_like(pos)
    states = []
    for step in range(bench.WARMUP + bench.TIMED):
        arrived = np.hypot(*(goals - pos).transpose(2, 0, 1)) < bench.RADIUS
        if arrived.any():
            goals[arrived] = bench._draw(rng, (int(arrived.sum()),), side, polys)
        pref = O.pref_velocity_towards(pos, goals, bench.MAX_SPEED, bench.DT)
        if step >= bench.WARMUP:
            states.append((pos.copy(), vel.copy(), pref.copy()))
        vel = O.orca_step(pos, vel, pref, bench.RADIUS, bench.MAX_SPEED, **bench.PARAMS, **obst).reshape(vel.shape)
        pos = pos + vel * bench.DT
    return tuple(np.stack([s[i] for s in states]) for i in range(3)) + (m,)


@njit(cache=False)
def _kernel(P, V, PR, dt, radius, speed, neighbor_dist, k, time_horizon):
    out = np.empty_like(P[0])
    mask = np.ones((1, P.shape[2]), np.bool_)
    none = np.empty((1, 0))
    for t in range(P.shape[0]):
        O._orca_batch_unchecked(P[t], V[t], PR[t], none, radius, none, speed, mask, False, dt, neighbor_dist, k,
                                time_horizon, out)
    return out[0, 0, 0]


@njit(cache=False)
def _neighbours(P, neighbor_dist, k):
    n = P.shape[2]
    k = min(k, max(n - 1, 0))
    present = np.ones(n, np.bool_)
    cell_of = np.empty(n, np.int64)
    cell_start = np.empty(O._max_cells(n) + 1, np.int64)
    cell_agents = np.empty(n, np.int64)
    cell_xy = np.empty((n, 2))
    nb_idx = np.empty((n, max(k, 1)), np.int64)
    nb_dsq = np.empty((n, max(k, 1)))
    nb_count = np.empty(n, np.int64)
    total = 0
    for t in range(P.shape[0]):
        for b in range(P.shape[1]):
            O._neighbor_lists(P[t, b], present, False, neighbor_dist * neighbor_dist, k, cell_of, cell_start,
                              cell_agents, cell_xy, nb_idx, nb_dsq, nb_count)
            total += nb_count[0]
    return total


@njit(cache=False)
def _selection_counts(P, neighbor_dist, k):
    """Per agent: candidates examined, insertions into the sorted top-k list and places shifted, brute force."""
    n = P.shape[2]
    k = min(k, max(n - 1, 0))
    d = np.empty(max(k, 1))
    examined = 0
    inserted = 0
    shifted = 0
    range_sq = neighbor_dist * neighbor_dist
    for t in range(P.shape[0]):
        for b in range(P.shape[1]):
            pos = P[t, b]
            for i in range(n):
                m = 0
                for j in range(n):
                    if j == i:
                        continue
                    examined += 1
                    ex = pos[i, 0] - pos[j, 0]
                    ey = pos[i, 1] - pos[j, 1]
                    dsq = ex * ex + ey * ey
                    if not dsq < range_sq:
                        continue
                    if m < k:
                        slot = m
                        m += 1
                    elif dsq < d[k - 1]:
                        slot = k - 1
                    else:
                        continue
                    inserted += 1
                    while slot > 0 and dsq < d[slot - 1]:
                        d[slot] = d[slot - 1]
                        slot -= 1
                        shifted += 1
                    d[slot] = dsq
    agents = P.shape[0] * P.shape[1] * n
    return examined / agents, inserted / agents, shifted / agents


@njit(cache=False)
def _obstacle_part(P, V, o_point, o_dir, o_next, o_prev, o_convex, node_obst, node_left, node_right, node_edge,
                   n_vert, obst_range, radius, inv_tho, with_lines):
    ob_idx = np.empty(n_vert + 1, np.int64)
    ob_dsq = np.empty(n_vert + 1)
    stack_node = np.empty(n_vert + 1, np.int64)
    stack_val = np.empty(n_vert + 1)
    stack_seen = np.empty(n_vert + 1, np.bool_)
    lines = np.empty((n_vert + 1, 4))
    total = 0
    for t in range(P.shape[0]):
        for b in range(P.shape[1]):
            for i in range(P.shape[2]):
                px = P[t, b, i, 0]
                py = P[t, b, i, 1]
                c = O._obstacle_neighbors(o_point, o_next, node_obst, node_left, node_right, node_edge, px, py,
                                          obst_range * obst_range, ob_idx, ob_dsq, stack_node, stack_val,
                                          stack_seen)
                total += c
                if with_lines:
                    total += O._obstacle_lines(o_point, o_dir, o_next, o_prev, o_convex, ob_idx, c, px, py,
                                               V[t, b, i, 0], V[t, b, i, 1], radius, inv_tho, lines)
    return total


def _cpu_us(fn, *args, repeats: int) -> float:
    """Fastest of `repeats` passes, thread CPU time in microseconds (after one compiling pass)."""
    fn(*args)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.thread_time()
        fn(*args)
        best = min(best, time.thread_time() - t0)
    return best * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="50,200,1000", help="one-env crowd sizes")
    ap.add_argument("--batched", default="64x20", help="BxN batches (comma-separated)")
    ap.add_argument("--edges", default="0,20,100", help="map sizes in edges (multiples of 4)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--timed", type=int, default=bench.TIMED, help="recorded steps per run (after the warm-up)")
    args = ap.parse_args()
    bench.TIMED = args.timed
    p = bench.PARAMS
    shapes = [(1, int(s)) for s in args.sizes.split(",") if s]
    shapes += [tuple(int(x) for x in s.split("x")) for s in args.batched.split(",") if s]
    print(f"# python benchmarks/orca_profile.py --sizes {args.sizes} --batched {args.batched} --edges {args.edges}")
    print("us per agent-step, thread CPU time; shares of the agent kernel (anchor, 100 %)")
    print(f"{'B x N':>9} {'kernel':>8} {'neighbours':>16} {'lines + LPs':>16} {'examined':>9} {'inserted':>9} "
          f"{'shifted':>8}")
    for b, n in shapes:
        P, V, PR, _ = record(b, n)
        agent_steps = P.shape[0] * b * n
        kern = _cpu_us(_kernel, P, V, PR, bench.DT, bench.RADIUS, bench.MAX_SPEED, p["neighbor_dist"],
                       p["max_neighbors"], p["time_horizon"], repeats=args.repeats) / agent_steps
        nb = _cpu_us(_neighbours, P, p["neighbor_dist"], p["max_neighbors"], repeats=args.repeats) / agent_steps
        label = f"{b} x {n}" if b > 1 else str(n)
        counts = f"{'(grid)':>9}"
        if n <= O._BRUTE_FORCE_MAX:  # the kernel scans every agent in index order: the replica's counts are its own
            counts = "{:9.1f} {:9.1f} {:8.1f}".format(*_selection_counts(P, p["neighbor_dist"], p["max_neighbors"]))
        print(f"{label:>9} {kern:8.3f} {nb:8.3f} ({nb / kern:4.0%}) {kern - nb:8.3f} ({1 - nb / kern:4.0%}) {counts}")
    edge_rows = [int(e) for e in args.edges.split(",") if e and int(e) > 0]
    if edge_rows:
        print("\nobstacles (one env): us per agent-step, beside the agent kernel of the same states")
        print(f"{'edges':>5} {'N':>5} {'agent kernel':>12} {'obstacle query':>14} {'query + lines':>13} "
              f"{'edges in range':>14}")
        for e in edge_rows:
            for b, n in shapes:
                if b != 1:
                    continue
                P, V, PR, m = record(1, n, edges=e)
                agent_steps = P.shape[0] * n
                arrays = (m.point[0], m.direction[0], m.next[0], m.prev[0], m.convex[0], m.node_obst[0],
                          m.node_left[0], m.node_right[0], m.node_edge[0], int(m.count[0]))
                rng = bench.TIME_HORIZON_OBST * bench.MAX_SPEED + bench.RADIUS
                kern = _cpu_us(_kernel, P, V, PR, bench.DT, bench.RADIUS, bench.MAX_SPEED, p["neighbor_dist"],
                               p["max_neighbors"], p["time_horizon"], repeats=args.repeats) / agent_steps
                q = _cpu_us(_obstacle_part, P, V, *arrays, rng, bench.RADIUS, 1 / bench.TIME_HORIZON_OBST, False,
                            repeats=args.repeats) / agent_steps
                ql = _cpu_us(_obstacle_part, P, V, *arrays, rng, bench.RADIUS, 1 / bench.TIME_HORIZON_OBST, True,
                             repeats=args.repeats) / agent_steps
                found = _obstacle_part(P, V, *arrays, rng, bench.RADIUS, 1 / bench.TIME_HORIZON_OBST, False)
                print(f"{e:5d} {n:5d} {kern:12.3f} {q:14.3f} {ql:13.3f} {found / agent_steps:14.1f}")


if __name__ == "__main__":
    main()

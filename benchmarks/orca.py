"""Speed of crowdzoo's ORCA step (crowdzoo.humans.orca.orca_step) next to the RVO2 anchor.

Workload (the RVO2 reference README's): N random agents at 0.5 agents/m^2 (square of side sqrt(2N) m), seed 0,
each walking to a random goal in the square and drawing a new one on arrival (within one radius); dt 0.25 s,
neighbor_dist 10 m, max_neighbors 10, time_horizon 5 s, radius 0.3 m, max_speed 1 m/s. 20 warm-up steps, then
200 timed steps; the same deterministic run is repeated 5 times, each step keeps its fastest repeat (this
filters out preemption on a shared machine), and the table gives the median over steps of those minima.

Timed: one ``orca_step`` call (validation, neighbour search, ORCA lines, LPs) per step, as RVO2's ``doStep``
(called from Python) was; preferred velocities and the position update are outside the timer. The anchor is
RVO2 -O3, single thread, on the development VM; the README quotes +-30% between runs.

Peers, same run (when installed, ``pip install "crowdzoo[bench]"``): ``pyrvo`` (RVO2 2.0.3, float32, the
pybind11 wheel ir-sim uses) and, where one is importable, Python-RVO2 (``rvo2``, RVO2 built at -O3), run on the
same workload and timed the same way (one ``doStep`` per step; preferred velocities set outside the timer; the
positions are the simulator's own). Each repeat runs crowdzoo then the peers, so the repeats interleave; the ratio
column is peer / crowdzoo (above 1: crowdzoo is faster). "B x N" for a peer is B simulators stepped one after the
other (their doStep times summed). pyrvo draws new goals from its own trajectory, so the runs are statistically,
not bitwise, the same.

With obstacles (``--edges``, default rows for 0, 20 and 100 edges): the map is k = edges / 4 axis-aligned squares
(counterclockwise, solid) centred on the cells of a ceil(sqrt(k)) x ceil(sqrt(k)) lattice over the square, each a
quarter of its cell's side wide; start positions and goals are drawn outside them (0.5 m clear); time_horizon_obst
5 s (the reference README's). Every simulator gets the same map; RVO2's ``processObstacles`` and crowdzoo's
``build_obstacles`` run once, outside the timer, and crowdzoo is passed the built arrays (for B x N, one map shared
by the batch).

Run: ``python benchmarks/orca.py [--repeats 5] [--timed 200] [--sizes 50,200,1000,5000] [--edges 0,20,100]``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

import numpy as np

from crowdzoo.config import DEFAULT
from crowdzoo.humans.obstacles import build_obstacles
from crowdzoo.humans.orca import orca_step, pref_velocity_towards

# The reference README's workload parameters (RVO2's defaults in its PyRVOSimulator set-up).
DT = 0.25
RADIUS = 0.3
MAX_SPEED = DEFAULT.orca.max_speed
PARAMS = dict(dt=DT, neighbor_dist=DEFAULT.orca.neighbor_dist, max_neighbors=DEFAULT.orca.max_neighbors,
              time_horizon=DEFAULT.orca.time_horizon)
DENSITY = 0.5  # agents / m^2
TIME_HORIZON_OBST = 5.0  # s, the reference README's timeHorizonObst
CLEARANCE = 0.5  # m: start positions and goals keep this far from the obstacles
WARMUP, TIMED, REPEATS = 20, 200, 5

# RVO2 -O3 single-thread doStep, microseconds per agent-step (range over 3 runs), from the reference README.
ANCHOR = {10: (0.44, 0.66), 50: (0.97, 1.32), 200: (1.32, 1.63), 1000: (1.50, 1.92)}


def square_map(edges: int, side: float) -> list[np.ndarray]:
    """edges / 4 counterclockwise squares on a lattice over the [0, side]^2 square (see the module docstring)."""
    k = edges // 4
    if k == 0:
        return []
    cells = math.ceil(math.sqrt(k))
    cell = side / cells
    half = cell / 8
    out = []
    for q in range(k):
        cx, cy = (q % cells + 0.5) * cell, (q // cells + 0.5) * cell
        out.append(np.array([[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half],
                             [cx - half, cy + half]]))
    return out


def free_fraction(edges: int, side: float) -> float:
    """The share of the square left for starts and goals once the map's squares, widened by CLEARANCE, are out."""
    polys = square_map(edges, side)
    blocked = sum(float(np.prod(v.max(axis=0) - v.min(axis=0) + 2 * CLEARANCE)) for v in polys)
    return 1.0 - blocked / side**2


def _blocked(points: np.ndarray, polys: list[np.ndarray]) -> np.ndarray:
    """Points (..., 2) within CLEARANCE of a square of the map."""
    out = np.zeros(points.shape[:-1], bool)
    for v in polys:
        lo, hi = v.min(axis=0) - CLEARANCE, v.max(axis=0) + CLEARANCE
        out |= ((points >= lo) & (points <= hi)).all(axis=-1)
    return out


def _draw(rng, shape, side, polys) -> np.ndarray:
    """Uniform points in the square, redrawn until clear of the map (the obstacle-free draw is unchanged)."""
    pts = rng.uniform(0.0, side, shape + (2,))
    if polys:
        bad = _blocked(pts, polys)
        while bad.any():
            pts[bad] = rng.uniform(0.0, side, (int(bad.sum()), 2))
            bad = _blocked(pts, polys)
    return pts


def _run(n_env: int, n: int, seed: int = 0, edges: int = 0) -> list[int]:
    """One deterministic run; returns the nanoseconds of each timed orca_step call."""
    rng = np.random.default_rng(seed)
    side = np.sqrt(n / DENSITY)
    polys = square_map(edges, side)
    pos = _draw(rng, (n_env, n), side, polys)
    goals = _draw(rng, (n_env, n), side, polys)
    obst = dict(obstacles=build_obstacles(polys), time_horizon_obst=TIME_HORIZON_OBST) if polys else {}
    vel = np.zeros_like(pos)
    times = []
    for step in range(WARMUP + TIMED):
        arrived = np.hypot(*(goals - pos).transpose(2, 0, 1)) < RADIUS
        if arrived.any():
            goals[arrived] = _draw(rng, (int(arrived.sum()),), side, polys)
        pref = pref_velocity_towards(pos, goals, MAX_SPEED, DT)
        p, v, pv = (pos[0], vel[0], pref[0]) if n_env == 1 else (pos, vel, pref)
        t0 = time.perf_counter_ns()
        v_new = orca_step(p, v, pv, RADIUS, MAX_SPEED, **PARAMS, **obst)
        t1 = time.perf_counter_ns()
        if step >= WARMUP:
            times.append(t1 - t0)
        vel = v_new.reshape(vel.shape)
        pos = pos + vel * DT
    return times


def _run_rvo(mod, n_env: int, n: int, seed: int = 0, edges: int = 0) -> list[int]:
    """The same run in an RVO2 binding (`pyrvo` or `rvo2`): n_env simulators, their doStep times summed per step."""
    rng = np.random.default_rng(seed)
    side = np.sqrt(n / DENSITY)
    polys = square_map(edges, side)
    pos0 = _draw(rng, (n_env, n), side, polys)
    goals = _draw(rng, (n_env, n), side, polys)
    sims = []
    for b in range(n_env):
        if mod.__name__ == "rvo2":
            s = mod.PyRVOSimulator(DT, PARAMS["neighbor_dist"], PARAMS["max_neighbors"], PARAMS["time_horizon"],
                                   TIME_HORIZON_OBST, RADIUS, MAX_SPEED)
            for v in polys:
                s.addObstacle([(float(x), float(y)) for x, y in v])
            s.processObstacles()
            for p in pos0[b]:
                s.addAgent(tuple(map(float, p)))
        else:
            s = mod.RVOSimulator()
            s.set_time_step(DT)
            for v in polys:
                s.add_obstacle([[float(x), float(y)] for x, y in v])
            s.process_obstacles()
            for p in pos0[b]:
                s.add_agent([float(p[0]), float(p[1])], PARAMS["neighbor_dist"], PARAMS["max_neighbors"],
                            PARAMS["time_horizon"], TIME_HORIZON_OBST, RADIUS, MAX_SPEED)
        sims.append(s)
    pos = pos0.copy()
    times = []
    for step in range(WARMUP + TIMED):
        arrived = np.hypot(*(goals - pos).transpose(2, 0, 1)) < RADIUS
        if arrived.any():
            goals[arrived] = _draw(rng, (int(arrived.sum()),), side, polys)
        pref = pref_velocity_towards(pos, goals, MAX_SPEED, DT)
        total = 0
        for b, s in enumerate(sims):
            if mod.__name__ == "rvo2":
                for i in range(n):
                    s.setAgentPrefVelocity(i, (float(pref[b, i, 0]), float(pref[b, i, 1])))
                t0 = time.perf_counter_ns()
                s.doStep()
                total += time.perf_counter_ns() - t0
                pos[b] = [s.getAgentPosition(i) for i in range(n)]
            else:
                for i in range(n):
                    s.set_agent_pref_velocity(i, [float(pref[b, i, 0]), float(pref[b, i, 1])])
                t0 = time.perf_counter_ns()
                s.do_step()
                total += time.perf_counter_ns() - t0
                for i in range(n):
                    q = s.get_agent_position(i)
                    pos[b, i] = (q.x, q.y)
        if step >= WARMUP:
            times.append(total)
    return times


def _peers() -> dict:
    out = {}
    for name in ("pyrvo", "rvo2"):
        try:
            out[name] = __import__(name)
        except ImportError:
            out[name] = None
    return out


def interleaved_us(n_env: int, n: int, peers: dict, edges: int = 0) -> dict[str, float | None]:
    """Microseconds per call for crowdzoo and each installed peer: REPEATS interleaved repeats (crowdzoo, then the
    peers), each step's fastest repeat, the median over steps."""
    runs: dict[str, list] = {"crowdzoo": [], **{k: [] for k, m in peers.items() if m is not None}}
    for _ in range(REPEATS):
        runs["crowdzoo"].append(_run(n_env, n, edges=edges))
        for k in runs:
            if k != "crowdzoo":
                runs[k].append(_run_rvo(peers[k], n_env, n, edges=edges))
    out: dict[str, float | None] = {k: None for k in peers}
    for k, rs in runs.items():
        out[k] = statistics.median(min(r[i] for r in rs) for i in range(TIMED)) / 1e3
    return out


def main() -> None:
    global REPEATS, TIMED
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=REPEATS)
    ap.add_argument("--timed", type=int, default=TIMED)
    ap.add_argument("--sizes", default="10,50,200,1000,5000", help="one-env crowd sizes, comma-separated")
    ap.add_argument("--edges", default="0,20,100", help="map sizes in edges (multiples of 4), comma-separated")
    ap.add_argument("--no-batched", action="store_true", help="skip the crowdzoo-only batched table")
    args = ap.parse_args()
    REPEATS, TIMED = args.repeats, args.timed
    sizes = [int(x) for x in args.sizes.split(",") if x]
    edge_rows = [int(x) for x in args.edges.split(",") if x]
    _run(1, 12)  # compile / load the numba cache outside the timings
    _run(2, 12)
    _run(1, 12, edges=8)
    _run(2, 12, edges=8)
    peers = _peers()
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from peers import stamp

    rvo2 = f", rvo2 from {os.path.dirname(peers['rvo2'].__file__)}" if peers["rvo2"] is not None else ""
    print(f"# python benchmarks/orca.py --repeats {REPEATS} --timed {TIMED} --sizes {args.sizes} --edges {args.edges}"
          f"  ({stamp()}{rvo2})")
    print("ORCA step, one core. Anchor: RVO2 -O3 doStep from Python, reference README (+-30%, another day, no "
          "obstacles); pyrvo (RVO2 2.0.3 float32) and rvo2 (-O3) in this run.")
    miss = 'not installed (pip install "crowdzoo[bench]")'
    hdr = (f"{'edges':>5} {'B x N':>10} {'us/step':>9} {'us/agent-step':>14} {'RVO2 -O3 anchor':>16} "
           f"{'anchor/ours':>12} {'pyrvo us/ag':>12} {'pyrvo/ours':>11} {'rvo2 -O3 us/ag':>15} {'rvo2/ours':>10}")
    print(hdr)
    for edges in edge_rows:
        for n_env, n in [(1, s) for s in sizes] + [(64, 20)]:
            if edges and free_fraction(edges, np.sqrt(n / DENSITY)) < 0.3:
                label = f"{n_env} x {n}" if n_env > 1 else str(n)
                print(f"{edges:>5} {label:>10}   skipped: the {edges}-edge map leaves under 30 % of the "
                      f"{np.sqrt(n / DENSITY):.1f} m square free", flush=True)
                continue
            r = interleaved_us(n_env, n, peers, edges)
            agents = n_env * n
            ours = r["crowdzoo"] / agents
            if n_env == 1 and edges == 0 and n in ANCHOR:
                lo, hi = ANCHOR[n]
                anc, ar = f"{lo:.2f} - {hi:.2f}", f"{lo / ours:.1f} - {hi / ours:.1f}x"
            else:
                anc = ar = "-"
            cols = []
            for k in ("pyrvo", "rvo2"):
                if r.get(k) is None:
                    cols += ["-" if k == "rvo2" else miss, "-"]
                else:
                    cols += [f"{r[k] / agents:.3f}", f"{r[k] / r['crowdzoo']:.2f}x"]
            label = f"{n_env} x {n}" if n_env > 1 else str(n)
            print(f"{edges:>5} {label:>10} {r['crowdzoo']:>9.1f} {ours:>14.3f} {anc:>16} {ar:>12} {cols[0]:>12} "
                  f"{cols[1]:>11} {cols[2]:>15} {cols[3]:>10}", flush=True)
    if peers["rvo2"] is None:
        print("rvo2 (Python-RVO2 built at -O3): not importable here (not on PyPI; build it from "
              "sybrenstuvel/Python-RVO2 to add the column); the anchor column is its figure from another day.")
    if args.no_batched:
        return
    print()
    print("Batched: B envs of N agents in one crowdzoo call (each env computed on its own, bit-identical to B calls).")
    print(f"{'B x N':>9} {'us/call':>10} {'us/agent-step':>14}")
    for n_env, n in ((64, 20), (256, 20), (16, 200)):
        us = per_step_us(n_env, n)
        print(f"{f'{n_env} x {n}':>9} {us:>10.1f} {us / (n_env * n):>14.3f}")


def per_step_us(n_env: int, n: int) -> float:
    """Median over steps of each step's fastest repeat, in microseconds per call."""
    runs = [_run(n_env, n) for _ in range(REPEATS)]
    minima = [min(r[k] for r in runs) for k in range(TIMED)]
    return statistics.median(minima) / 1e3


if __name__ == "__main__":
    main()

"""Speed of crowdzoo's ORCA step (crowdzoo.humans.orca.orca_step) next to the RVO2 anchor.

Workload (the RVO2 reference README's): N random agents at 0.5 agents/m^2 (square of side sqrt(2N) m), seed 0,
each walking to a random goal in the square and drawing a new one on arrival (within one radius); dt 0.25 s,
neighbor_dist 10 m, max_neighbors 10, time_horizon 5 s, radius 0.3 m, max_speed 1 m/s. 20 warm-up steps, then
200 timed steps; the same deterministic run is repeated 5 times, each step keeps its fastest repeat (this
filters out preemption on a shared machine), and the table gives the median over steps of those minima.

Timed: one ``orca_step`` call (validation, neighbour search, ORCA lines, LPs) per step, as RVO2's ``doStep``
(called from Python) was; preferred velocities and the position update are outside the timer. The anchor is
RVO2 -O3, single thread, on the development VM; the README quotes +-30% between runs.

Run: ``python benchmarks/orca.py``.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from crowdzoo.config import DEFAULT
from crowdzoo.humans.orca import orca_step, pref_velocity_towards

# The reference README's workload parameters (RVO2's defaults in its PyRVOSimulator set-up).
DT = 0.25
RADIUS = 0.3
MAX_SPEED = DEFAULT.orca.max_speed
PARAMS = dict(dt=DT, neighbor_dist=DEFAULT.orca.neighbor_dist, max_neighbors=DEFAULT.orca.max_neighbors,
              time_horizon=DEFAULT.orca.time_horizon)
DENSITY = 0.5  # agents / m^2
WARMUP, TIMED, REPEATS = 20, 200, 5

# RVO2 -O3 single-thread doStep, microseconds per agent-step (range over 3 runs), from the reference README.
ANCHOR = {10: (0.44, 0.66), 50: (0.97, 1.32), 200: (1.32, 1.63), 1000: (1.50, 1.92)}


def _run(n_env: int, n: int, seed: int = 0) -> list[int]:
    """One deterministic run; returns the nanoseconds of each timed orca_step call."""
    rng = np.random.default_rng(seed)
    side = np.sqrt(n / DENSITY)
    pos = rng.uniform(0.0, side, (n_env, n, 2))
    goals = rng.uniform(0.0, side, (n_env, n, 2))
    vel = np.zeros_like(pos)
    times = []
    for step in range(WARMUP + TIMED):
        arrived = np.hypot(*(goals - pos).transpose(2, 0, 1)) < RADIUS
        if arrived.any():
            goals[arrived] = rng.uniform(0.0, side, (int(arrived.sum()), 2))
        pref = pref_velocity_towards(pos, goals, MAX_SPEED, DT)
        p, v, pv = (pos[0], vel[0], pref[0]) if n_env == 1 else (pos, vel, pref)
        t0 = time.perf_counter_ns()
        v_new = orca_step(p, v, pv, RADIUS, MAX_SPEED, **PARAMS)
        t1 = time.perf_counter_ns()
        if step >= WARMUP:
            times.append(t1 - t0)
        vel = v_new.reshape(vel.shape)
        pos = pos + vel * DT
    return times


def per_step_us(n_env: int, n: int) -> float:
    """Median over steps of each step's fastest repeat, in microseconds per call."""
    runs = [_run(n_env, n) for _ in range(REPEATS)]
    minima = [min(r[k] for r in runs) for k in range(TIMED)]
    return statistics.median(minima) / 1e3


def main() -> None:
    _run(1, 12)  # compile / load the numba cache outside the timings
    _run(2, 12)
    print("ORCA step, single env (one core). Anchor: RVO2 -O3 doStep from Python, reference README (+-30%).")
    print(f"{'N':>6} {'us/step':>10} {'us/agent-step':>14} {'RVO2 -O3 us/agent-step':>24} {'RVO2 / ours':>12}")
    for n in (10, 50, 200, 1000):
        us = per_step_us(1, n)
        lo, hi = ANCHOR[n]
        ours = us / n
        print(f"{n:>6} {us:>10.1f} {ours:>14.3f} {f'{lo:.2f} - {hi:.2f}':>24} "
              f"{f'{lo / ours:.1f} - {hi / ours:.1f}x':>12}")
    print()
    print("Batched: B envs of N agents in one call (each env computed on its own, bit-identical to B calls).")
    print(f"{'B x N':>9} {'us/call':>10} {'us/agent-step':>14}")
    for n_env, n in ((64, 20), (256, 20), (16, 200)):
        us = per_step_us(n_env, n)
        print(f"{f'{n_env} x {n}':>9} {us:>10.1f} {us / (n_env * n):>14.3f}")


if __name__ == "__main__":
    main()

"""Robot env-steps per second with 20 and 60 ORCA pedestrians, single env and a batch of 64.

Anchor: CrowdNav (vita-epfl), measured on this machine's kind: 162 steps/s with 20 humans, 3.4k with 5.
Goal: >= 5k steps/s single and >= 20k batched at 20 humans, on one core.

    python benchmarks/env.py [--seconds 2]

Each row is the median of 5 timed runs. "vector" is `crowdzoo.vector_env` (robot-only, batched); "parallel" is
`crowdzoo.parallel_env` stepping only the robot (every pedestrian is still an agent with an observation).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

import crowdzoo
from crowdzoo.core.episode import Episode, finite_difference_velocities

CROWDNAV = {5: 3400.0, 20: 162.0}


def crowd_episode(n: int, seed: int, steps: int = 100) -> Episode:
    """n pedestrians at 0.3 agents/m², each walking at 1 m/s towards a far destination in a random direction, so
    all n stay in the scene for the whole 10 s episode; the robot starts in the middle. Envs reset when the
    episode ends (time limit or collision), and resets count in the rate, as in training."""
    rng = np.random.default_rng(seed)
    side = np.sqrt(n / 0.3)
    T = steps + 1
    start = rng.uniform(0, side, (n, 2))
    start = start[np.hypot(*(start - side / 2).T) > 1.0][: n]
    while len(start) < n:
        p = rng.uniform(0, side, 2)
        if np.hypot(*(p - side / 2)) > 1.0:
            start = np.vstack([start, p])
    ang = rng.uniform(-np.pi, np.pi, n)
    goal = start + 50.0 * np.stack([np.cos(ang), np.sin(ang)], 1)
    pos = np.broadcast_to(start, (T, n, 2)).copy()
    active = np.ones((T, n), bool)
    return Episode(
        name=f"bench/{n}", dataset="synthetic", scene="bench", seed=seed, dt=0.1,
        robot_start=np.array([side / 2, side / 2]), robot_goal=np.array([side / 2 + 50.0, side / 2]), robot_heading=0.0,
        time_limit=steps * 0.1, human_positions=pos, human_velocities=finite_difference_velocities(pos, active, 0.1),
        human_active=active, human_goals=goal, human_pref_speed=np.full(n, 1.0),
    )


def time_vector(n: int, B: int, seconds: float) -> float:
    eps = [crowd_episode(n, s) for s in range(B)]
    env = crowdzoo.vector_env(num_envs=B, episodes=eps, human_policy="orca")
    env.reset(seed=0)
    a = np.tile([[0.02, 0.0]], (B, 1))
    for _ in range(20):
        env.step(a)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(20):
            env.step(a)
        steps += 20
    return steps * B / (time.perf_counter() - t0)


def time_parallel(n: int, seconds: float) -> float:
    env = crowdzoo.parallel_env(episodes=[crowd_episode(n, 0)], human_policy="orca")
    env.reset(seed=0)
    act = {"robot_0": np.array([0.02, 0.0])}
    for _ in range(20):
        if not env.agents:
            env.reset()
        env.step(act)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(20):
            if not env.agents:
                env.reset()
            env.step(act)
        steps += 20
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=1.5)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print("| env | humans | B | env-steps/s (median) | CrowdNav anchor | ratio | goal |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for n in (20, 60):
        rows = [
            ("vector", 1, lambda: time_vector(n, 1, args.seconds), 5000 if n == 20 else None),
            ("vector", 64, lambda: time_vector(n, 64, args.seconds), 20000 if n == 20 else None),
            ("parallel", 1, lambda: time_parallel(n, args.seconds), None),
        ]
        for name, B, fn, goal in rows:
            rate = float(np.median([fn() for _ in range(args.repeats)]))
            anchor = CROWDNAV.get(n)
            ratio = f"{rate / anchor:.0f}×" if anchor else "–"
            print(f"| {name} | {n} | {B} | {rate:,.0f} | {anchor if anchor else '–'} | {ratio} | "
                  f"{'≥ %d' % goal if goal else '–'} |", flush=True)


if __name__ == "__main__":
    main()

"""Inference time per decision of crowdzoo's robot policies with 20 pedestrians within the observation range.

Policies: sarl (81-action one-step lookahead, one forward pass for all actions), crowdattn (attention graph +
GRU step), mpc (HiCrowd's sampling MPC to the goal), orca (ORCA-robot), and hicrowd when
`crowdzoo.policies.hicrowd` is installed and has a checkpoint. Learned policies use their shipped checkpoint
when present, else randomly initialised weights of the same network (the time is the same).

Scenes: 20 pedestrians uniformly in the r_obs disc around the robot, two opposing flows (as benchmarks/mpc.py),
goal 3–8 m ahead. Each policy is timed on the observation the world builds (K = 10 nearest slots, the default)
and with all 20 observed (K = 20), for one env per call and for 16 envs per call (time per env). Medians.

Anchor: HiCrowd reports 0.15 s per MPC action (its public code's 82-arc MPC: 20–47 ms per call).

Run: ``python benchmarks/policies.py`` (about a minute on two cores; ``--quick`` for a smoke run).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from crowdzoo.config import DEFAULT
from crowdzoo.core.observation import build_observation

PAPER_S_PER_ACTION = 0.15
"""HiCrowd paper: 0.15 s per MPC action."""
HUMANS = 20


def scenes(rng: np.random.Generator, B: int, N: int, K: int) -> np.ndarray:
    r_obs = DEFAULT.world.observation_radius
    d_c = DEFAULT.world.collision_distance
    rad = d_c + 0.1 + (r_obs - d_c - 0.2) * np.sqrt(rng.random((B, N)))
    ang = rng.uniform(-math.pi, math.pi, (B, N))
    hp = np.stack([rad * np.cos(ang), rad * np.sin(ang)], -1)
    flow = rng.choice([0.0, math.pi], (B, N)) + rng.normal(0.0, 0.3, (B, N))
    speed = rng.uniform(0.6, 1.4, (B, N)) * (rng.random((B, N)) > 0.2)
    hv = np.stack([speed * np.cos(flow), speed * np.sin(flow)], -1)
    pose = np.zeros((B, 3))
    control = np.stack([rng.uniform(0, 1, B), rng.uniform(-1, 1, B)], -1)
    gd = rng.uniform(3, 8, B)
    ga = rng.uniform(-0.5, 0.5, B)
    goal = np.stack([gd * np.cos(ga), gd * np.sin(ga)], -1)
    obs, _ = build_observation(pose, control, goal, hp, hv, np.ones((B, N), bool), max_humans=K,
                               observation_radius=r_obs)
    return obs


def make(name: str):
    """(policy, note) — a learned policy falls back to random weights when no checkpoint is shipped."""
    from crowdzoo.policies.base import make_policy

    try:
        if name in ("sarl", "crowdattn", "hicrowd"):
            import importlib

            importlib.import_module(f"crowdzoo.policies.{name}")
        return make_policy(name), "checkpoint" if name in ("sarl", "crowdattn", "hicrowd") else ""
    except FileNotFoundError:
        if name == "sarl":
            from crowdzoo.policies.sarl import SARLPolicy, SARLValueNetwork

            return SARLPolicy(model=SARLValueNetwork()), "random weights"
        if name == "crowdattn":
            from crowdzoo.policies.crowdattn import CrowdAttnNet, CrowdAttnPolicy

            return CrowdAttnPolicy(net=CrowdAttnNet()), "random weights"
        raise


def median_time(fn, n: int) -> float:
    fn()
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few repetitions (smoke run)")
    args = ap.parse_args()
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
    n1, n16 = (5, 3) if args.quick else (60, 15)
    rng = np.random.default_rng(0)
    names = ["sarl", "crowdattn", "mpc", "orca"]
    try:
        import crowdzoo.policies.hicrowd  # noqa: F401

        names.append("hicrowd")
    except ModuleNotFoundError:
        print("(crowdzoo.policies.hicrowd not installed: skipped)")
    print(f"anchor: HiCrowd paper {PAPER_S_PER_ACTION * 1e3:.0f} ms per MPC action")
    print(f"{HUMANS} pedestrians within r_obs = {DEFAULT.world.observation_radius} m; medians, one torch thread\n")
    head = f"{'policy':<10} {'weights':<15} {'K':>3} | {'1 env ms':>9} | {'16 envs ms/call':>15} {'ms/env':>8}"
    print(head)
    print("-" * len(head))
    for name in names:
        try:
            policy, note = make(name)
        except Exception as exc:  # a policy without a checkpoint or extra: say so, time the others
            print(f"{name:<10} skipped: {exc}")
            continue
        for K in (DEFAULT.world.max_humans_observed, HUMANS):
            single = [scenes(rng, 1, HUMANS, K) for _ in range(16)]
            batch = scenes(rng, 16, HUMANS, K)
            it = iter(range(10**9))

            def one():
                policy.reset(None)
                policy.act(single[next(it) % len(single)])

            t1 = median_time(one, n1)

            def sixteen():
                policy.reset(None)
                policy.act(batch)

            t16 = median_time(sixteen, n16)
            print(f"{name:<10} {note:<15} {K:>3} | {t1 * 1e3:>9.3f} | {t16 * 1e3:>15.3f} {t16 / 16 * 1e3:>8.3f}")
    print("\nsarl scores 81 actions per decision (one batched forward pass of 81·K pairs per env).")


if __name__ == "__main__":
    main()

"""Speed and quality of crowdzoo's sampling MPC against HiCrowd's anchors and its 82-arc public solver.

Anchors: the HiCrowd paper reports 0.15 s per MPC action; the public HiCrowd code scores 82 constant (v, ω)
arcs in Python loops (20–47 ms per call). This script times, in the same run:

* crowdzoo's `SamplingMPC.plan` at 20 and 60 pedestrians, one environment and 64 batched (per call and per
  environment), medians over many calls;
* the 82-arc solver written the way the public code is (Python loops over arcs and steps, NumPy inside), and
  vectorised in NumPy, on the same scenes;
* the cost J each reaches on the same scenes (lower is better), as the paper's J (Sec. III-B).

Scenes: pedestrians uniformly in the 5 m observation disc around the robot, walking in two opposing flows
(speed 0.6–1.4 m/s, heading noise 0.3 rad) with 20 % standing; the follow point 1–3 m away in the front half.

Run: ``python benchmarks/mpc.py`` (about a minute on two cores; ``--quick`` for a smoke run).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from crowdzoo.config import DEFAULT
from crowdzoo.control.mpc import SamplingMPC, hicrowd_arc_grid

PAPER_S_PER_ACTION = 0.15
"""HiCrowd paper: 0.15 s per MPC action."""
PUBLIC_CODE_MS = (20.0, 47.0)
"""Public HiCrowd code, 82-arc Python-loop MPC: 20–47 ms per call."""


def scenes(rng: np.random.Generator, B: int, K: int):
    r_obs = DEFAULT.world.observation_radius
    rad = r_obs * np.sqrt(rng.random((B, K)))
    ang = rng.uniform(-math.pi, math.pi, (B, K))
    hp = np.stack([rad * np.cos(ang), rad * np.sin(ang)], -1)
    flow = rng.choice([0.0, math.pi], (B, K)) + rng.normal(0.0, 0.3, (B, K))
    speed = rng.uniform(0.6, 1.4, (B, K)) * (rng.random((B, K)) > 0.2)
    hv = np.stack([speed * np.cos(flow), speed * np.sin(flow)], -1)
    fd = rng.uniform(1.0, 3.0, B)
    fa = rng.uniform(-math.pi / 2, math.pi / 2, B)
    follow = np.stack([fd * np.cos(fa), fd * np.sin(fa)], -1)
    return follow, hp, hv, np.ones((B, K), bool)


# ---------------------------------------------------------------------------------------------------------------
# The 82-arc reference solver (the public HiCrowd code's candidate set, the paper's J)


def _arc_paths(arcs: np.ndarray, H: int, dt: float) -> np.ndarray:
    """(A, 2) constant (v, ω) -> (A, H, 2) positions after steps 1 … H, from the origin heading +x."""
    t = np.arange(1, H + 1) * dt
    v, w = arcs[:, :1], arcs[:, 1:]
    straight = np.abs(w) == 0.0
    ws = np.where(straight, 1.0, w)
    x = np.where(straight, v * t, v / ws * np.sin(ws * t))
    y = np.where(straight, 0.0, -v / ws * (np.cos(ws * t) - 1.0))
    return np.stack([x, y], -1)


def arcs_numpy(follow, hp, hv, mask, paths, beta_pow, d_c, dt):
    """Vectorised 82-arc solver for one env: returns (best arc index, its J)."""
    H = paths.shape[1]
    q = hp[mask][None] + hv[mask][None] * (np.arange(1, H + 1) * dt)[:, None, None]  # (H, n, 2)
    d = np.linalg.norm(paths[:, :, None, :] - q[None], axis=-1)  # (A, H, n)
    safe = (np.exp(d_c - d).sum(-1) * beta_pow).sum(-1)
    cost = np.linalg.norm(paths - follow, axis=-1).min(-1) + safe
    i = int(np.argmin(cost))
    return i, float(cost[i])


def arcs_python_loops(follow, hp, hv, mask, arcs, H, beta, d_c, dt):
    """The same solver written as the public code is: loops over arcs and steps (Σ over humans inside)."""
    pos, vel = hp[mask], hv[mask]
    future = np.zeros((len(pos), H, 2))
    for i in range(len(pos)):
        for t in range(H):
            future[i, t] = pos[i] + vel[i] * dt * (t + 1)
    best, best_cost = -1, math.inf
    for a in range(len(arcs)):
        v, w = arcs[a]
        roll = np.zeros((H, 2))
        for t in range(H):
            tt = (t + 1) * dt
            if w == 0.0:
                roll[t] = (v * tt, 0.0)
            else:
                roll[t] = (v / w * math.sin(w * tt), -v / w * (math.cos(w * tt) - 1.0))
        safe, disc = 0.0, 1.0
        for t in range(H):
            if len(pos):
                safe += np.sum(np.exp(d_c - np.linalg.norm(future[:, t] - roll[t], axis=1))) * disc
            disc *= beta
        cost = np.min(np.linalg.norm(roll - follow, axis=1)) + safe
        if cost < best_cost:
            best, best_cost = a, cost
    return best, best_cost


# ---------------------------------------------------------------------------------------------------------------


def median_time(fn, calls: int) -> float:
    ts = []
    for _ in range(calls):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def versus(variant, reference: SamplingMPC, label: str, make_scene, n_single: int, n_batch: int,
           ref_label: str = "paper") -> None:
    """Print the per-env time of `variant.plan` beside `reference.plan` on the same scenes (`make_scene(B, K)`), one
    env and 64 batched, at 20 and 60 humans: medians over calls and their ratio."""
    head = f"{'humans':>6} {'envs':>4} | {label + ' ms/env':>14} {ref_label + ' ms/env':>14} {'ratio':>6}"
    print(head)
    print("-" * len(head))
    for K in (20, 60):
        single = [make_scene(1, K) for _ in range(32)]
        batch = make_scene(64, K)
        it = iter(range(10**9))
        singles = lambda m: median_time(lambda: m.plan(*single[next(it) % 32]), n_single)  # noqa: E731
        for B, time_of in ((1, singles), (64, lambda m: median_time(lambda: m.plan(*batch), n_batch) / 64)):
            t_v, t_r = time_of(variant), time_of(reference)
            print(f"{K:>6} {B:>4} | {t_v * 1e3:>14.3f} {t_r * 1e3:>14.3f} {t_v / t_r:>5.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few calls, for a smoke run")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    n_single, n_batch, n_loop, n_quality = (20, 3, 2, 16) if args.quick else (300, 15, 10, 200)

    mpc_cfg, dt = DEFAULT.mpc, DEFAULT.world.dt
    H = mpc_cfg.horizon
    solver = SamplingMPC()
    arcs = hicrowd_arc_grid(DEFAULT.robot)
    paths = _arc_paths(arcs, H, dt)
    beta_pow = mpc_cfg.beta ** np.arange(H)
    d_c = mpc_cfg.collision_distance
    rng = np.random.default_rng(args.seed)
    solver.plan(*scenes(rng, 1, 3))  # compile / load the numba cache

    print(f"SamplingMPC: {solver.candidates.shape[0]} fixed candidates + "
          f"{solver.num_evaluations - solver.candidates.shape[0]} refinement samples (H = {H}, dt = {dt} s)")
    print(f"anchors: HiCrowd paper {PAPER_S_PER_ACTION * 1e3:.0f} ms per MPC action; "
          f"public code (82 arcs, Python loops) {PUBLIC_CODE_MS[0]:.0f}-{PUBLIC_CODE_MS[1]:.0f} ms per call\n")
    head = (f"{'humans':>6} {'envs':>4} | {'ours ms/call':>12} {'ours ms/env':>11} {'paper/ours':>10} | "
            f"{'82-arc loops ms':>15} {'82-arc numpy ms':>15} | {'J ours':>7} {'J 82-arc':>8} {'ours<82':>7}")
    print(head)
    print("-" * len(head))
    for K in (20, 60):
        # Quality on many single scenes (cost only; the timing below uses the same generator).
        follow, hp, hv, mask = scenes(rng, n_quality, K)
        ours = solver.plan(follow, hp, hv, mask)[2]
        base = np.array([arcs_numpy(follow[b], hp[b], hv[b], mask[b], paths, beta_pow, d_c, dt)[1]
                         for b in range(n_quality)])
        better = float(np.mean(ours < base - 1e-12))
        assert np.all(ours <= base * (1 + 1e-9)), "the refined solver must never lose to its own 82-arc subset"

        single = [scenes(rng, 1, K) for _ in range(32)]
        it = iter(range(10**9))
        t_single = median_time(lambda: solver.plan(*single[next(it) % 32]), n_single)
        it = iter(range(10**9))
        t_loop = median_time(
            lambda: arcs_python_loops(*(a[0] for a in single[next(it) % 32]), arcs, H, mpc_cfg.beta, d_c, dt), n_loop
        )
        it = iter(range(10**9))
        t_np = median_time(
            lambda: arcs_numpy(*(a[0] for a in single[next(it) % 32]), paths, beta_pow, d_c, dt), n_single // 3
        )
        batch = scenes(rng, 64, K)
        t_batch = median_time(lambda: solver.plan(*batch), n_batch)
        for B, t_call in ((1, t_single), (64, t_batch)):
            per_env = t_call / B
            loops_ms, numpy_ms = t_loop * 1e3 * B, t_np * 1e3 * B
            print(
                f"{K:>6} {B:>4} | {t_call * 1e3:>12.3f} {per_env * 1e3:>11.3f} {PAPER_S_PER_ACTION / per_env:>9.0f}x | "
                f"{loops_ms:>15.2f} {numpy_ms:>15.3f} | {ours.mean():>7.3f} {base.mean():>8.3f} {better:>6.0%}"
            )
    # The same solver for an acceleration-limited robot: its candidates are ramps from the current control,
    # rolled out per call instead of once.
    from crowdzoo.config import ACCEL_LIMITED_ROBOT

    limited = SamplingMPC(robot=ACCEL_LIMITED_ROBOT)

    def with_prev(scene):
        B = scene[0].shape[0]
        return (*scene, np.stack([rng.uniform(0, 1, B), rng.uniform(-3, 3, B)], axis=-1))

    limited.plan(*with_prev(scenes(rng, 1, 3)))
    print(f"\nacceleration-limited robot ({ACCEL_LIMITED_ROBOT.max_accel} m/s^2, "
          f"{ACCEL_LIMITED_ROBOT.max_yaw_accel} rad/s^2), same solver; the paper robot's time beside it")
    versus(limited, solver, "limited", lambda B, K: with_prev(scenes(rng, B, K)), n_single, n_batch)

    # The margin cost (`mpc-margin`, cost preset "margin"): the same candidates, another J_safe per pedestrian.
    from crowdzoo.config import MPC_COSTS

    margin = SamplingMPC(cost=MPC_COSTS["margin"])
    margin.plan(*scenes(rng, 1, 3))
    print(f"\nmargin cost ({MPC_COSTS['margin']}), same solver; the paper "
          "cost's time beside it")
    versus(margin, solver, "margin", lambda B, K: scenes(rng, B, K), n_single, n_batch)

    # ... and with the 2 s lookahead (`mpc-lookahead`, cost preset "lookahead"): one closed-form term more per plan.
    look = SamplingMPC(cost=MPC_COSTS["lookahead"])
    look.plan(*scenes(rng, 1, 3))
    print(f"\nmargin cost with lookahead ({MPC_COSTS['lookahead']}), same solver; "
          "the paper cost's time beside it")
    versus(look, solver, "lookahead", lambda B, K: scenes(rng, B, K), n_single, n_batch)

    # The space-time planner (`mpc-plan`'s follow point, `crowdzoo.control.planner`), once per control step
    # before that MPC: its time beside the lookahead MPC's solve, goals 3-9 m away (the same scenes, follow x 3).
    from crowdzoo.policies.base import make_policy

    planner = make_policy("mpc-plan").planner
    planner.plan(*scenes(rng, 1, 3))

    def far(B, K):
        follow, *rest = scenes(rng, B, K)
        return (3.0 * follow, *rest)

    c = planner.config
    print(f"\nspace-time planner of mpc-plan ({c.horizon} s in {c.step} s steps, {c.cell} m cells), per call; "
          "the lookahead MPC's solve beside it")
    versus(planner, look, "planner", far, n_single, n_batch, ref_label="lookahead")

    print("\n82-arc columns for 64 envs are 64 × the single-env median (they have no batched form).")
    print(f"J columns: mean over {n_quality} scenes per crowd size; "
          "'ours<82': share of scenes where ours is strictly lower.")


if __name__ == "__main__":
    main()

"""Speed of HiCrowd in crowdzoo: follow points, MPC actions, and SAC training transitions, next to the paper.

Anchors (HiCrowd paper): 4.7 ms per follow point (the RL policy), 0.15 s per MPC action. Training: the paper
trains SAC for 100k transitions; crowdzoo's goal is ≤ 20 min for that on 2 CPU cores.

This script times, with one torch thread:

* a follow point: `HiCrowdPolicy.follow_points` for one env (the default actor of `crowdzoo train hicrowd`, one (1, D) forward),
  and per env in a batch of 16 (row by row, see `crowdzoo.policies.hicrowd`);
* a follow point of the same actor on the "plan" prior (`--prior plan`: the space-time planner, then the forward);
* an MPC action: `HiCrowdPolicy.act` between decisions (the MPC alone), one env, on synthetic test scenes
  (K = 10 observed pedestrians at most);
* SAC transitions: `crowdzoo train hicrowd --algo sac` on synthetic/online for `--transitions` (default 2000,
  after 500 random ones), wall time per transition without the held-out evaluation, extrapolated to 100k.

Medians over repeated calls. Run: ``python benchmarks/hicrowd.py`` (a few minutes on two cores;
``--quick`` for a smoke run). The figures depend on the load of the machine: run it alone.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

PAPER_MS_PER_FOLLOW_POINT = 4.7
"""HiCrowd paper: 4.7 ms per follow point."""
PAPER_S_PER_MPC_ACTION = 0.15
"""HiCrowd paper: 0.15 s per MPC action."""
GOAL_MIN_PER_100K = 20.0
"""crowdzoo's goal: 100k SAC transitions in ≤ 20 min on 2 cores."""


def _median_ms(fn, reps: int) -> float:
    fn()
    out = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return 1e3 * float(np.median(out))


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--transitions", type=int, default=2000)
    args = p.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from crowdzoo.config import DEFAULT
    from crowdzoo.core.observation import observation_dim
    from crowdzoo.envs.options import EnvOptions
    from crowdzoo.policies.hicrowd import HiCrowdPolicy, build_actor
    from crowdzoo.scenarios import get_episodes
    from crowdzoo.train.hicrowd import HiCrowdTrainOptions, train

    reps = 20 if args.quick else 200
    default = HiCrowdTrainOptions()
    spec = {"obs_dim": observation_dim(DEFAULT.world.max_humans_observed), "hidden": list(default.hidden),
            "activation": "relu", "output": "tanh", "bound": DEFAULT.world.observation_radius, "prior": default.prior}
    torch.manual_seed(0)
    net = build_actor(spec)
    eps = get_episodes("synthetic", "test")
    world = EnvOptions(human_policy="orca").make_world(16)
    world.reset([eps[i] for i in range(16)])
    for _ in range(30):  # into the crowd
        world.step(np.tile([[0.8, 0.0]], (16, 1)))
    obs16, _ = world.observe()
    K = DEFAULT.world.max_humans_observed
    busiest = int(np.argmax(obs16[:, -K:].sum(axis=1)))
    obs1 = obs16[busiest : busiest + 1]  # the env that observes the most pedestrians
    pol = HiCrowdPolicy(actor=net, actor_spec=spec)
    fp1 = _median_ms(lambda: pol.follow_points(obs1), reps)
    fp16 = _median_ms(lambda: pol.follow_points(obs16), max(5, reps // 10)) / 16

    pol.reset()
    pol.act(obs1)  # the decision; then MPC-only actions for the next 9 steps

    def mpc_only():
        pol._count[:] = 1
        pol.act(obs1)

    mpc1 = _median_ms(mpc_only, reps)
    observed = int(obs1[0, -K:].sum())

    # the same actor on the "plan" prior: the space-time planner runs first, once per follow point
    from crowdzoo.control.planner import PlannerConfig
    from crowdzoo.control.follow import PLAN_FEATURES

    plan_spec = {**spec, "obs_dim": spec["obs_dim"] + PLAN_FEATURES, "prior": "plan",
                 "planner": PlannerConfig().to_dict()}
    plan_pol = HiCrowdPolicy(actor=build_actor(plan_spec), actor_spec=plan_spec)
    fp1_plan = _median_ms(lambda: plan_pol.follow_points(obs1), reps)
    print("HiCrowd policy (one torch thread)")
    print(f"  follow point, 1 env            {fp1:8.3f} ms   (paper: {PAPER_MS_PER_FOLLOW_POINT} ms)")
    print(f"  follow point, per env of 16    {fp16:8.3f} ms")
    print(f"  follow point, plan prior, 1 env {fp1_plan:7.3f} ms   (paper: {PAPER_MS_PER_FOLLOW_POINT} ms)")
    print(f"  MPC action, 1 env ({observed} observed) {mpc1:8.3f} ms   (paper: {PAPER_S_PER_MPC_ACTION * 1e3:.0f} ms)")

    n = 200 if args.quick else args.transitions
    with tempfile.TemporaryDirectory() as tmp:
        s = train(HiCrowdTrainOptions(algo="sac", transitions=n, learning_starts=min(500, n // 4), eval_episodes=2,
                                      eval_points=1, out=tmp, quiet=True))
    rate = s["transitions_per_s"]
    minutes = DEFAULT.sac.transitions / rate / 60
    width = "×".join(str(h) for h in default.hidden)
    print(f"SAC training, synthetic/online, {n} transitions, {default.num_envs or 4} envs, {width} nets, "
          f"batch {DEFAULT.sac.batch_size}")
    print(f"  {rate:8.1f} transitions/s   -> {DEFAULT.sac.transitions // 1000}k transitions in {minutes:5.1f} min "
          f"(goal: ≤ {GOAL_MIN_PER_100K:.0f} min on 2 cores)")


if __name__ == "__main__":
    main()

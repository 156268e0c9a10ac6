"""The `mpc` baseline: HiCrowd's low-level sampling MPC with the goal as its follow point."""

from __future__ import annotations

import numpy as np

from crowdzoo.config import DEFAULT, Config
from crowdzoo.control.mpc import SamplingMPC
from crowdzoo.core.observation import split_observation
from crowdzoo.policies.base import register


@register("mpc")
class MPCPolicy:
    """MPC straight to the goal (HiCrowd's "MPC" baseline): J_follow pulls to the goal, J_safe keeps away from
    the observed pedestrians' constant-velocity predictions. It warm-starts from the robot's current control."""

    name = "mpc"
    mpc_defaults: dict = {}
    """`SamplingMPC` options of this baseline; keyword arguments given to the constructor override them."""

    def __init__(self, config: Config = DEFAULT, **mpc_options):
        self.config = config
        self.mpc = SamplingMPC(config.mpc, config.robot, config.world.dt, **{**self.mpc_defaults, **mpc_options})

    def reset(self, env_ids=None) -> None:
        pass

    def follow_point(self, obs: np.ndarray, parts) -> np.ndarray:
        """The MPC's follow point (B, 2) in the robot frame: the goal."""
        return parts.goal

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float64)
        parts = split_observation(obs)
        return self.mpc.solve(self.follow_point(obs, parts), parts.humans[..., 0:2], parts.humans[..., 2:4],
                              parts.mask > 0.5, prev_control=parts.robot[:, 0:2])


@register("mpc-nearest")
class NearestMPCPolicy(MPCPolicy):
    """The `mpc` baseline with the public HiCrowd code's safety term: at each step J_safe counts only the nearest
    observed pedestrian (`SamplingMPC(safety="nearest")`) instead of summing over all of them as the paper's
    equation does. Far less cautious in crowds; shown beside `mpc` because the paper's numbers come from that code."""

    name = "mpc-nearest"
    mpc_defaults = {"safety": "nearest"}


@register("mpc-carrot")
class CarrotMPCPolicy(NearestMPCPolicy):
    """`mpc-nearest` aimed at the HiCrowd "carrot" prior's point instead of the goal: towards the goal, at the
    goal's distance clipped to [`CARROT_DISTANCE`, 4 m] (`crowdzoo.policies.hicrowd.goal_prior_point`). That is
    the point an untrained HiCrowd actor with ``--prior carrot`` picks, here recomputed at every control step
    rather than held for a decision's 10, so it is the baseline that shows what such a HiCrowd's training added."""

    name = "mpc-carrot"

    def follow_point(self, obs: np.ndarray, parts) -> np.ndarray:
        from crowdzoo.policies.hicrowd import PRIOR_MIN_DISTANCE, goal_prior_point

        return goal_prior_point(obs, self.config.world.observation_radius, PRIOR_MIN_DISTANCE["carrot"])


MARGIN_MPC = {"safety": "nearest", "safety_weight": 0.1, "margin": 0.6, "margin_weight": 20.0}
"""`SamplingMPC` options of the margin cost (`crowdzoo.control.mpc`, module docstring): per step, the nearest
pedestrian costs 0.1 · exp(d_c − d) + 20 · max(0, 0.6 m − d), so the robot no longer keeps metres away from the
crowd, but a plan that comes within 0.1 m of contact costs more than 1 m of lost progress. Chosen by a sweep of
`mpc-margin` on 200 evenly spaced ETH-UCY *train* episodes per setting (w_s ∈ {0, 0.02, 0.05, 0.1, 0.2, 0.3, 1},
m ∈ {0.5, 0.55, 0.6, 0.65, 0.7, 0.8}, w_m ∈ {20, 100}, nearest or all pedestrians): success 0.965 online and
0.935 offline, against 0.775 and 0.74 for the paper's cost (`mpc-carrot`). A margin at d_c itself (0.5 m) lets
plans graze pedestrians (offline 0.69–0.72); wider ones keep the robot back again (0.7 m: 0.88–0.91, 1 m: 0.79
offline); w_m = 100 did as well as 20, and summing over all pedestrians as well as the nearest."""


@register("mpc-margin")
class MarginMPCPolicy(CarrotMPCPolicy):
    """`mpc-carrot` with the margin cost (`MARGIN_MPC`) in place of the paper's J_safe: a weak repulsion plus a
    steep penalty inside 0.6 m of a pedestrian. The MPC that `--mpc-safety nearest --mpc-safety-weight 0.1
    --mpc-margin 0.6 --mpc-margin-weight 20` gives a HiCrowd in training."""

    name = "mpc-margin"
    mpc_defaults = MARGIN_MPC


LOOKAHEAD_MPC = {**MARGIN_MPC, "margin": 0.65, "lookahead": 2.0}
"""`SamplingMPC` options of the margin cost with a 2 s lookahead (`crowdzoo.control.mpc`, module docstring): each plan
is also charged, as one more horizon step, for every pedestrian's closest approach over the 2 s after the horizon,
the robot going on straight at its last speed. Without it, a robot overtaken by a pedestrian faster than itself (ETH
and HOTEL walk at 1.3–1.4 m/s) turns to run ahead of them, which looks safe for the 1 s horizon, and is caught from
behind: in 30 of `mpc-margin`'s 40 collisions in the first 200 offline ETH-UCY test episodes (ETH and HOTEL) the
pedestrian came from behind the robot (bearing beyond ±110°), and in 27 the robot was heading more than 90° away from
its goal. Chosen by a sweep of `mpc-lookahead` on two disjoint sets of 400 evenly spaced ETH-UCY *train* episodes per
setting (lookahead ∈ {1, 1.5, 2, 3} s, its weight ∈ {1, 2, 3, 10}, m ∈ {0.6, 0.65, 0.7}, w_s ∈ {0.05, 0.1, 0.2}):
success 0.975 / 0.97 offline and 0.985 / 0.985 online, against 0.925 / 0.922 and 0.985 / 0.978 for `MARGIN_MPC`; the
2 s lookahead with m = 0.6 gave 0.96 / 0.965 offline, a 1 s one with m = 0.65 0.955, and m = 0.7 began to time out.
On 400 synthetic train episodes it changes little (offline 0.975 against 0.97, online 0.995 for both). The collisions
above were diagnosed on test episodes; nothing was chosen on them."""


@register("mpc-lookahead")
class LookaheadMPCPolicy(CarrotMPCPolicy):
    """`mpc-carrot` with the margin cost and a 2 s lookahead (`LOOKAHEAD_MPC`) in place of the paper's J_safe. The
    MPC that `--mpc-safety nearest --mpc-safety-weight 0.1 --mpc-margin 0.65 --mpc-margin-weight 20
    --mpc-lookahead 2` gives a HiCrowd in training."""

    name = "mpc-lookahead"
    mpc_defaults = LOOKAHEAD_MPC


@register("mpc-plan")
class PlanMPCPolicy(LookaheadMPCPolicy):
    """`mpc-lookahead` aimed at the space-time planner's follow point (`crowdzoo.control.planner`) instead of the
    carrot: where a collision-free path over the next 3 s of constant-velocity predictions is in 1 s, replanned at
    every control step (the carrot where the goal is that close, or no collision-free position is left). The
    "plan" prior of HiCrowd (``--prior plan``) is the same planner with its default 2 s follow time, held for a
    decision; recomputed at every step, 1 s did better (`PlannerConfig.follow_time`).

    The planner's constants were chosen on ETH-UCY *train* episodes, offline (success rate, `mpc-lookahead` first):

    * 300 ETH episodes: 0.953 -> 0.993 (horizon 2.5 s: 0.977; clearance 0.6 m with growth 0.05 m/s: 0.96; follow
      time 1.5 s: 0.97, 2 s: 0.967); 300 HOTEL episodes: 0.98 -> 0.987;
    * 400 evenly spaced episodes of all five scenes: 0.975 -> 0.978 (horizon 2 s: 0.965, 4 s: 0.978; clearance
      0.6 m: 0.97, 0.75 m: 0.975; growth 0: 0.973, 0.2 m/s: 0.968; follow time 0.6 s: 0.953, 2 s: 0.968), and
      0.95 -> 0.955 on another 400; 200 time-disjoint ones (`--heldout time`'s slice): 0.96 -> 0.965;
    * online, 400 episodes: 0.985 for both; synthetic, 200 episodes: 0.985 -> 1.0 online, 0.975 -> 1.0 offline.

    Held for a HiCrowd decision (a zero residual on the "plan" prior, against the same on the carrot): ETH 0.95 ->
    0.977 with a 2 s follow time (1 s: 0.97 with FF 0.12, the robot stopping at each point; 1.5 s: 0.963), HOTEL
    0.98 -> 0.983, 400 episodes 0.963 -> 0.973, the 200 time-disjoint ones 0.955 for both, online 0.985 -> 0.99."""

    name = "mpc-plan"
    planner_defaults = {"follow_time": 1.0}
    """`PlannerConfig` fields of this baseline that differ from the defaults."""

    def __init__(self, config: Config = DEFAULT, planner=None, **mpc_options):
        from crowdzoo.control.planner import PlannerConfig, SpaceTimePlanner

        super().__init__(config, **mpc_options)
        cfg = planner if planner is not None else PlannerConfig(**self.planner_defaults)
        self.planner = SpaceTimePlanner(cfg, config.robot, config.world)

    def follow_point(self, obs: np.ndarray, parts) -> np.ndarray:
        from crowdzoo.envs.hicrowd import plan_prior_point

        return plan_prior_point(obs, self.planner, self.config.world.observation_radius)

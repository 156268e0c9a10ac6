"""The MPC baselines: HiCrowd's low-level sampling MPC on its own, over two independent choices.

* **Where it aims** (`follow`, one of `crowdzoo.control.follow.FOLLOW_POINTS`): the goal (the paper's `mpc`
  baseline), the carrot 1 m ahead towards it, or the space-time planner's point (`crowdzoo.control.planner`),
  recomputed at every control step.
* **What its safety cost is** (`cost`, an `MPCCost` or a preset name of `crowdzoo.config.MPC_COSTS`): the paper's,
  the public code's nearest-pedestrian term, the margin cost, or the margin cost with a lookahead.

On maps (observations with a range scan) the scan's hits are static obstacles of the MPC's cost (J_static of
`crowdzoo.control.mpc`) and blocked cells of the planner; the policy is local and has no global route round
walls (it sees only its observation). Every combination is ``make_policy("mpc", follow=F, cost=C)``; the named baselines of `crowdzoo.policies.base`
(`mpc-nearest`, `mpc-carrot`, `mpc-margin`, `mpc-lookahead`, `mpc-plan`) are presets of this one class.
"""

from __future__ import annotations

import numpy as np

from crowdzoo.config import DEFAULT, Config, MPCCost, mpc_cost
from crowdzoo.control.follow import FOLLOW_POINTS, follow_point, mpc_control
from crowdzoo.control.mpc import SamplingMPC
from crowdzoo.control.planner import REPLANNED, PlannerConfig, SpaceTimePlanner


class MPCPolicy:
    """The sampling MPC aimed at a follow point, warm-started from the robot's current control.

    Args:
        config: constants (the robot, r_obs, the MPC's horizon and d_c).
        follow: where it aims, one of `FOLLOW_POINTS` ("goal", "carrot", "plan"); default the goal (the paper's).
        cost: the safety cost, an `MPCCost` or a preset name of `crowdzoo.config.MPC_COSTS`; default the paper's.
        planner: the `PlannerConfig` of ``follow="plan"``; default `crowdzoo.control.planner.REPLANNED`, the
            planner with a 1 s follow time, which suits a point recomputed at every step.
    """

    name = "mpc"

    def __init__(self, config: Config = DEFAULT, *, follow: str = "goal", cost: MPCCost | str | None = None,
                 planner: PlannerConfig | None = None):
        if follow not in FOLLOW_POINTS:
            raise ValueError(f"unknown follow point {follow!r}; valid follow points are {list(FOLLOW_POINTS)}")
        if planner is not None and follow != "plan":
            raise ValueError(f"planner applies to follow='plan' only, got follow={follow!r}")
        self.config = config
        self.follow = follow
        self.cost = mpc_cost(cost)
        self.mpc = SamplingMPC(config.mpc, config.robot, config.world.dt, cost=self.cost)
        self.planner = None
        """The space-time planner of ``follow="plan"``, else None."""
        if follow == "plan":
            self.planner = SpaceTimePlanner(planner if planner is not None else REPLANNED, config.robot, config.world)

    def reset(self, env_ids=None) -> None:
        pass

    def follow_points(self, obs: np.ndarray) -> np.ndarray:
        """The MPC's follow points (B, 2) (m, robot frame) for robot observations `obs` (B, 6 + 5K, or
        6 + 5K + beams with a range scan)."""
        return follow_point(self.follow, np.asarray(obs, np.float64), self.config.world.observation_radius,
                            self.planner)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Controls (B, 2) (v m/s, ω rad/s) for robot observations `obs` (B, 6 + 5K), or (B, 6 + 5K + beams) on a
        map: the range scan's hits are static obstacles of the MPC's cost and, with ``follow="plan"``, blocked
        cells of the planner (`crowdzoo.control.follow`, "Maps")."""
        obs = np.asarray(obs, np.float64)
        return mpc_control(self.mpc, obs, self.follow_points(obs), world=self.config.world)

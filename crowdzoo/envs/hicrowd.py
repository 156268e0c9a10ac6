"""HiCrowd's high-level decision env: the action is a follow point, the low-level MPC drives for 10 steps.

Zhu, Yang, Magnusson, Wang, "HiCrowd: Hierarchical Crowd Flow Alignment for Dense Human Environments",
Sec. III: a reinforcement-learning policy picks a *follow point* f in the robot frame; the sampling MPC
(`crowdzoo.control.mpc.SamplingMPC`, Sec. III-B) tracks it for `MPCConfig.steps_per_decision` control steps
while keeping away from the observed pedestrians; the reward (Sec. III-C) pays goal progress, arrival, and
alignment with the crowd's flows (`crowdzoo.control.grouping`).

The method itself (follow points, holding one for a decision, the MPC step, r_follow) lives in
`crowdzoo.control.follow`, which the deployable `crowdzoo.policies.hicrowd.HiCrowdPolicy` calls too: this env is
only the decision loop around it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from crowdzoo.config import FOLLOW_HOLDS, MPCCost, mpc_cost
from crowdzoo.control.follow import (PLAN_FEATURES, append_plan, follow_term, held_follow_point, hold_follow_point,
                                     mpc_control, plan_prior_point)
from crowdzoo.control.mpc import SamplingMPC
from crowdzoo.control.planner import PlannerConfig, SpaceTimePlanner
from crowdzoo.envs.vector import CrowdVectorEnv
from crowdzoo.humans import SETTINGS  # re-exported: HiCrowd's settings -> the pedestrians' human_policy

REWARD_TERMS = ("reward_goal", "reward_dist", "reward_follow")
"""Per-decision reward terms reported in `infos` (unweighted, each summed over the decision's control steps)."""

class HiCrowdDecisionEnv(CrowdVectorEnv):
    """B HiCrowd decision envs stepped together (one `crowdzoo.core.World`).

    ## Description
    Each step is one high-level decision of HiCrowd: the action is a follow point; the env then runs
    `MPCConfig.steps_per_decision` (10) control steps in which `SamplingMPC.solve` tracks that point (held
    fixed in the world, see the module docstring) among the observed pedestrians, warm-started from the robot's
    current control. With ``hold="residual"`` the follow point's offset from the plan prior is held instead and the
    prior is planned again before every control step (`crowdzoo.control.follow`, "What is held"). An env whose
    episode ends inside a decision stops there (the others go on).

    ## Action Space
    Box(−r_obs, r_obs, (2,)) float32 per env: the follow point (f_x forward, f_y left) in the robot frame, in
    metres, a square of half-side r_obs = `WorldConfig.observation_radius` (5 m) around the robot. Values
    outside are clipped to the square. Batched: (B, 2). NaN, inf or a wrong shape raises ValueError.

    ## Observation Space
    Box(6 + 5K) float32 per env: the robot observation of `crowdzoo.core.observation` at decision time (robot
    state, goal and the K nearest pedestrians within r_obs, all rotated into the robot frame; padding rows are
    zero with mask 0). Batched: (B, 6 + 5K).

    With ``planner`` (a `crowdzoo.control.planner.PlannerConfig`: the "plan" prior of
    `crowdzoo.policies.hicrowd`), each observation also carries that prior's follow point (2 more entries, m,
    robot frame; `with_plan`), computed at each decision: Box(6 + 5K + 2).

    ## Rewards
    Summed over the decision's control steps k (HiCrowd Sec. III-C; the public HiCrowd code kept only the last)::

        r = Σ_k  r_goal,k + λ_d r_dist,k + λ_f r_follow,k

    r_dist = goal progress (m) of the step; r_goal = `goal_reward` on arrival, `collision_penalty` on a collision
    (and 0 otherwise); r_follow = `follow_term`: the follow score (`grouping.follow_scores`, the DBSCAN groups of
    the pedestrians observed after the step) of the best *compatible* group, times dt. λ_d, λ_f and the
    constants come from `RewardConfig`. `infos` report the unweighted sums `reward_goal`, `reward_dist`,
    `reward_follow`.

    Scale (crowdzoo's choice, `RewardConfig.follow_time_weighted` and `follow_goal_compatible`): summed over a
    decision, r_dist is the progress in metres (≤ 1) and r_follow the seconds spent following a compatible
    flow (≤ 1), so λ_d = λ_f = 1 weighs them equally, as the paper intends. Summing raw scores instead (up to
    10 per decision), or paying for flows that lead away from the goal, makes trailing a crowd worth more than
    arriving to a γ = 0.99 learner (`docs/experiments.md`, "Reward scale").

    ## Starting State
    As `crowdzoo.vector_env`: `reset(seed=s)` gives env i its own episode generator,
    `reset(options={"episodes": [...]})` starts the given episode indices.

    ## Episode End
    terminated = goal or collision (a collision ends the episode, unlike in the public HiCrowd code);
    truncated = the episode's time limit `max_steps` in *control* steps (a decision that crosses it truncates).
    Same-step autoreset: a finished env returns the first observation of its next episode, with
    `infos["final_obs"]` / `infos["final_info"]` as in `crowdzoo.vector_env`. `infos` hold per-env arrays
    `goal`, `collision`, `timeout`, the three reward terms, `control_steps` (steps run in the decision),
    `path_length` (m, over the decision), `min_distance` (m, smallest over the decision), `speed`,
    `episode_index`.

    ## Arguments
    `HiCrowdDecisionEnv(num_envs=8, *, cost="paper", planner=None, **options)`: `options` are those of
    `crowdzoo.vector_env` (dataset, human_policy, split, episodes, config, ...); λ_f is
    `config.reward.lambda_follow`. `cost` is the MPC's safety cost (an `MPCCost` or a preset name of
    `crowdzoo.config.MPC_COSTS`; default the paper's). `planner` (default None) appends the plan prior's point to
    the observations. `hold` (one of `crowdzoo.config.FOLLOW_HOLDS`, default "point", the paper's) is what a
    decision holds; "residual" needs `planner`.
    `make_hicrowd_env` takes HiCrowd's `setting` and `lambda_follow` directly.

    ## Version History
    - v0: initial release.
    """

    def __init__(self, num_envs: int = 8, *, cost: MPCCost | str | None = None, planner=None, hold: str = "point",
                 **options: Any):
        if hold not in FOLLOW_HOLDS:
            raise ValueError(f"unknown hold {hold!r}; valid holds are {list(FOLLOW_HOLDS)}")
        if hold == "residual" and planner is None:
            raise ValueError("hold='residual' holds the offset from the plan prior: pass planner= too")
        super().__init__(num_envs, **options)
        cfg = self.config
        r = float(cfg.world.observation_radius)
        if cfg.mpc.steps_per_decision < 1:
            raise ValueError(f"config.mpc.steps_per_decision must be ≥ 1, got {cfg.mpc.steps_per_decision}")
        self.follow_bound = r
        """Half-side (m) of the follow-point square, r_obs."""
        self.single_action_space = spaces.Box(-r, r, (2,), np.float32)
        self.action_space = spaces.Box(-r, r, (self.num_envs, 2), np.float32)
        self.cost = mpc_cost(cost)
        """The MPC's safety cost (`MPCCost`)."""
        self.mpc = SamplingMPC(cfg.mpc, cfg.robot, cfg.world.dt, cost=self.cost)
        self.planner = None
        """The `SpaceTimePlanner` whose follow point each observation carries (the "plan" prior), or None."""
        if planner is not None:
            if not isinstance(planner, PlannerConfig):
                raise TypeError(f"planner must be a PlannerConfig, got {type(planner).__name__}")
            self.planner = SpaceTimePlanner(planner, cfg.robot, cfg.world)
            D = self.single_observation_space.shape[0] + PLAN_FEATURES
            self.single_observation_space = spaces.Box(-np.inf, np.inf, (D,), np.float32)
            self.observation_space = spaces.Box(-np.inf, np.inf, (self.num_envs, D), np.float32)
        self.hold = hold
        """What a decision holds (`crowdzoo.config.FOLLOW_HOLDS`)."""
        self._obs: np.ndarray | None = None
        self._plan = np.zeros((self.num_envs, PLAN_FEATURES))

    def _prior(self, obs: np.ndarray) -> np.ndarray:
        """The plan prior's follow points (B, 2) (m, robot frame) of robot observations `obs`."""
        return plan_prior_point(obs, self.planner, self.follow_bound)

    def _out(self, obs: np.ndarray, rows=slice(None)) -> np.ndarray:
        """What the env returns for robot observations `obs` of env `rows`: themselves, or with the plan prior's
        point appended (as `crowdzoo.control.follow.with_plan`, kept for the decision in `_plan`)."""
        if self.planner is None:
            return obs
        self._plan[rows] = self._prior(obs)
        return append_plan(obs, self._plan[rows])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, infos = super().reset(seed=seed, options=options)
        self._obs = obs
        B = self.num_envs
        infos.update({k: np.zeros(B) for k in REWARD_TERMS}, control_steps=np.zeros(B, np.int64))
        return self._out(obs), infos

    def step(self, actions):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        B = self.num_envs
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (B, 2):
            raise ValueError(f"actions must have shape ({B}, 2) (follow points, m), got {a.shape}")
        bad = ~np.all(np.isfinite(a), axis=1)
        if bad.any():
            raise ValueError(f"actions for env(s) {np.flatnonzero(bad).tolist()} hold NaN or inf")
        a = np.clip(a, -self.follow_bound, self.follow_bound)
        cfg, w = self.config, self.world
        rc = cfg.reward
        obs = self._obs
        residual = self.hold == "residual"
        anchor = hold_follow_point(obs, a, self._plan if residual else None)

        terms = {k: np.zeros(B) for k in REWARD_TERMS}
        goal = np.zeros(B, bool)
        collision = np.zeros(B, bool)
        timeout = np.zeros(B, bool)
        steps = np.zeros(B, np.int64)
        path = np.zeros(B)
        min_d = w.min_human_distance()
        for k in range(cfg.mpc.steps_per_decision):
            live = np.flatnonzero(~w.done)
            if live.size == 0:
                break
            control = np.zeros((B, 2))
            ref = None
            if residual:  # the decision's own plan first, then one planned for each step
                ref = self._plan[live] if k == 0 else self._prior(obs[live])
            control[live] = mpc_control(self.mpc, obs[live], held_follow_point(obs[live], anchor[live], ref))
            ev = w.step(control)
            obs, _ = w.observe()
            act = ev.active
            terms["reward_goal"] += np.where(
                act, rc.goal_reward * ev.goal + rc.collision_penalty * ev.collision, 0.0)
            terms["reward_dist"] += np.where(act, ev.progress, 0.0)
            terms["reward_follow"][live] += follow_term(obs[live], cfg)
            goal |= ev.goal
            collision |= ev.collision
            timeout |= ev.timeout
            steps += act
            path += np.where(act, ev.path_length, 0.0)
            min_d = np.where(act, np.minimum(min_d, ev.min_distance), min_d)

        reward = terms["reward_goal"] + rc.lambda_dist * terms["reward_dist"] + rc.lambda_follow * terms["reward_follow"]
        terminated = goal | collision
        truncated = timeout & ~terminated
        infos = {
            "goal": goal, "collision": collision, "timeout": timeout, **terms,
            "control_steps": steps, "path_length": path, "min_distance": min_d,
            "speed": w.robot_control[:, 0].copy(), "episode_index": self.episode_index.copy(),
        }
        self._obs, out = self._autoreset(obs, infos, terminated | truncated)
        return out, reward, terminated, truncated, infos

    def _autoreset(self, obs: np.ndarray, infos: dict, done: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """SAME_STEP autoreset of the `done` envs (as `crowdzoo.vector_env`); returns the new robot observations and
        what the env returns for them (`_out`). Only the rows of new episodes are planned again: a row's plan
        depends on that row alone."""
        out = self._out(obs)
        ids = np.flatnonzero(done)
        if ids.size == 0:
            return obs, out
        infos["final_obs"] = out.copy()
        infos["final_info"] = {k: v.copy() for k, v in infos.items() if k != "final_obs"}
        infos["_final_obs"] = done.copy()
        infos["_final_info"] = done.copy()
        self.world.reset(self._draw(ids), ids)
        infos["episode_index"] = self.episode_index.copy()
        obs = self.world.observe()[0]
        if self.planner is None:
            return obs, obs
        out[ids] = self._out(obs[ids], ids)
        return obs, out


def make_hicrowd_env(
    num_envs: int = 8,
    *,
    setting: str = "online",
    lambda_follow: float | None = None,
    cost: MPCCost | str | None = None,
    planner=None,
    hold: str = "point",
    **options: Any,
) -> HiCrowdDecisionEnv:
    """A `HiCrowdDecisionEnv` for HiCrowd's `setting` ("online": ORCA pedestrians, "offline": replay) with
    λ_f = `lambda_follow` (default: the config's); `cost`, `planner` and `hold` as `HiCrowdDecisionEnv`. Other options as
    `crowdzoo.vector_env`."""
    if setting not in SETTINGS:
        raise ValueError(f"unknown setting {setting!r}; valid settings are {sorted(SETTINGS)}")
    if "human_policy" in options:
        raise TypeError("pass setting=, not human_policy=, to make_hicrowd_env")
    from crowdzoo.config import DEFAULT

    config = options.pop("config", DEFAULT)
    if lambda_follow is not None:
        lf = float(lambda_follow)
        if not np.isfinite(lf):
            raise ValueError(f"lambda_follow must be finite, got {lambda_follow}")
        config = config.replace(reward=config.reward.replace(lambda_follow=lf))
    return HiCrowdDecisionEnv(num_envs, cost=cost, planner=planner, hold=hold, human_policy=SETTINGS[setting],
                              config=config, **options)

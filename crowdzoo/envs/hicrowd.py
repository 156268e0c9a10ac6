"""HiCrowd's high-level decision env: the action is a follow point, the low-level MPC drives for 10 steps.

Zhu, Yang, Magnusson, Wang, "HiCrowd: Hierarchical Crowd Flow Alignment for Dense Human Environments",
Sec. III: a reinforcement-learning policy picks a *follow point* f in the robot frame; the sampling MPC
(`crowdzoo.control.mpc.SamplingMPC`, Sec. III-B) tracks it for `MPCConfig.steps_per_decision` control steps
while keeping away from the observed pedestrians; the reward (Sec. III-C) pays goal progress, arrival, and
alignment with the crowd's flows (`crowdzoo.policies.grouping`).

Holding a follow point
----------------------
The follow point is chosen in the robot frame at decision time and then held *fixed in the world* for the
decision's control steps: before each MPC solve it is re-expressed in the robot frame of that step. The
robot observation gives no absolute position, so crowdzoo stores the held point as its world-oriented offset
from the goal (which is fixed for the episode)::

    anchor = R(θ_0) (f − g_0)          f, g_0: follow point and goal in the robot frame at the decision
    f_k    = g_k + R(θ_k)ᵀ anchor       the same world point in the robot frame of sub-step k

with θ the world heading (observation entries cos θ, sin θ). This equals f_world = p_0 + R(θ_0) f converted
back with p_k, θ_k, and it needs the observation only, so the deployable `HiCrowdPolicy` runs the very same
two functions (`hold_follow_point`, `held_follow_point`) as this env: train and deployment see the same MPC
inputs.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from crowdzoo.control.mpc import SamplingMPC
from crowdzoo.control.planner import PLANNED, PlannerConfig, SpaceTimePlanner
from crowdzoo.core.observation import split_observation
from crowdzoo.envs.vector import CrowdVectorEnv
from crowdzoo.humans import SETTINGS  # re-exported: HiCrowd's settings -> the pedestrians' human_policy

REWARD_TERMS = ("reward_goal", "reward_dist", "reward_follow")
"""Per-decision reward terms reported in `infos` (unweighted, each summed over the decision's control steps)."""

# Follow-point priors: where an untrained HiCrowd actor aims (`crowdzoo.policies.hicrowd.prior_offset`)

PRIOR_REACH = 0.8
"""The goal prior's point lies at most this fraction of the follow-point bound from the robot (4 m of 5 m)."""
CARROT_DISTANCE = 1.0
"""The "carrot" prior's point lies at least this far (m) from the robot, towards the goal (crowdzoo's choice).

The MPC's J_follow is a minimum over the horizon, so with the goal itself as the follow point a plan that passes
0.4 m from the goal costs only 0.4 more than one that reaches it, less than J_safe of a pedestrian near the goal:
the `mpc` baseline hovers just outside the 0.3 m goal radius (35 % of `mpc-nearest`'s ETH-UCY online timeouts
came within 0.6 m of the goal). A point 1 m ahead makes the plan drive through the goal. Aiming `mpc-nearest`
there lifts its SR from 0.628 to 0.716 on ETH-UCY online, 0.628 to 0.688 offline and 0.85 to 0.92 on
synthetic online (first 200 test episodes); 2 m did no better than 1 m."""
PLAN_FEATURES = 2
"""Observation entries that the "plan" prior appends (`with_plan`): its follow point (m, robot frame)."""


def goal_prior_point(obs, bound: float, min_distance: float = 0.0):
    """The goal prior's follow point (B, 2) (m, robot frame) of observations (B, D), a torch tensor or a numpy
    array: towards the goal, at the goal's distance clipped to [min_distance, PRIOR_REACH · bound]. With the
    default min_distance 0 that is the goal itself, or the point PRIOR_REACH · bound towards it when the goal is
    farther ("goal"); `CARROT_DISTANCE` gives the "carrot" prior."""
    g = obs[:, 4:6]
    reach = PRIOR_REACH * float(bound)
    lo = min(float(min_distance), reach)
    if isinstance(obs, np.ndarray):
        n = np.linalg.norm(g, axis=1, keepdims=True)
        return g * (np.clip(n, lo, reach) / np.maximum(n, 1e-9))
    n = g.norm(dim=-1, keepdim=True)
    return g * (n.clamp(lo, reach) / n.clamp_min(1e-9))


def plan_prior_point(obs: np.ndarray, planner, bound: float) -> np.ndarray:
    """The "plan" prior's follow point (B, 2) (m, robot frame) of robot observations (B, 6 + 5K): the space-time
    planner's point (`crowdzoo.control.planner.SpaceTimePlanner`) where it planned one, and the carrot
    (`goal_prior_point` with `CARROT_DISTANCE`) where the goal is reached within its follow time or no
    collision-free position was left."""
    obs = np.asarray(obs, np.float64)
    parts = split_observation(obs)
    points, status = planner.plan(parts.goal, parts.humans[..., 0:2], parts.humans[..., 2:4], parts.mask)
    carrot = goal_prior_point(obs, bound, CARROT_DISTANCE)
    return np.where((status == PLANNED)[:, None], points, carrot)


def with_plan(obs: np.ndarray, planner, bound: float) -> np.ndarray:
    """Robot observations (B, 6 + 5K) with the "plan" prior's point appended, (B, 6 + 5K + `PLAN_FEATURES`)
    float32: what an actor with the "plan" prior takes (the decision env's observations with a planner)."""
    obs = np.asarray(obs)
    return np.concatenate([obs.astype(np.float32), plan_prior_point(obs, planner, bound).astype(np.float32)], axis=1)


def _heading(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return obs[:, 2].astype(np.float64), obs[:, 3].astype(np.float64)


def hold_follow_point(obs: np.ndarray, follow_point: np.ndarray) -> np.ndarray:
    """The world-frame anchor of a follow point chosen at observation `obs`.

    Args:
        obs: (B, 6 + 5K) robot observations at decision time (`crowdzoo.core.observation`).
        follow_point: (B, 2) follow points in that robot frame (m).

    Returns:
        (B, 2) the follow point's world-frame offset from the goal (m), R(θ)(f − g).
    """
    obs = np.asarray(obs)
    f = np.asarray(follow_point, dtype=np.float64)
    c, s = _heading(obs)
    d = f - obs[:, 4:6].astype(np.float64)
    return np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], axis=-1)


def held_follow_point(obs: np.ndarray, anchor: np.ndarray) -> np.ndarray:
    """The held follow point in the robot frame of `obs`. obs: (B, 6 + 5K); anchor: (B, 2) m -> (B, 2) m."""
    obs = np.asarray(obs)
    a = np.asarray(anchor, dtype=np.float64)
    c, s = _heading(obs)
    g = obs[:, 4:6].astype(np.float64)
    return np.stack([g[:, 0] + c * a[:, 0] + s * a[:, 1], g[:, 1] - s * a[:, 0] + c * a[:, 1]], axis=-1)


def mpc_control(mpc: SamplingMPC, obs: np.ndarray, follow_point: np.ndarray) -> np.ndarray:
    """One MPC control per row: track `follow_point` (B, 2, robot frame, m) among the observed pedestrians of
    `obs` (B, 6 + 5K), warm-started from the current control. Returns (B, 2) (v m/s, ω rad/s)."""
    parts = split_observation(np.asarray(obs, np.float64))
    return mpc.solve(follow_point, parts.humans[..., 0:2], parts.humans[..., 2:4], parts.mask > 0.5,
                     prev_control=parts.robot[:, 0:2])


class HiCrowdDecisionEnv(CrowdVectorEnv):
    """B HiCrowd decision envs stepped together (one `crowdzoo.core.World`).

    ## Description
    Each step is one high-level decision of HiCrowd: the action is a follow point; the env then runs
    `MPCConfig.steps_per_decision` (10) control steps in which `SamplingMPC.solve` tracks that point (held
    fixed in the world, see the module docstring) among the observed pedestrians, warm-started from the robot's
    current control. An env whose episode ends inside a decision stops there (the others go on).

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
    arriving to a γ = 0.99 learner; with those, λ_f ≥ 1 drove the held-out success rate to 0 in our ablation.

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
    `HiCrowdDecisionEnv(num_envs=8, *, mpc_options=None, planner=None, **options)`: `options` are those of
    `crowdzoo.vector_env` (dataset, human_policy, split, episodes, config, ...); λ_f is
    `config.reward.lambda_follow`. `mpc_options` go to `SamplingMPC` (default: its defaults, as the `mpc`
    baseline). `planner` (default None) appends the plan prior's point to the observations.
    `make_hicrowd_env` takes HiCrowd's `setting` and `lambda_follow` directly.

    ## Version History
    - v0: initial release.
    """

    def __init__(self, num_envs: int = 8, *, mpc_options: dict | None = None, planner=None, **options: Any):
        super().__init__(num_envs, **options)
        cfg = self.config
        r = float(cfg.world.observation_radius)
        if cfg.mpc.steps_per_decision < 1:
            raise ValueError(f"config.mpc.steps_per_decision must be ≥ 1, got {cfg.mpc.steps_per_decision}")
        self.follow_bound = r
        """Half-side (m) of the follow-point square, r_obs."""
        self.single_action_space = spaces.Box(-r, r, (2,), np.float32)
        self.action_space = spaces.Box(-r, r, (self.num_envs, 2), np.float32)
        self.mpc_options = dict(mpc_options or {})
        self.mpc = SamplingMPC(cfg.mpc, cfg.robot, cfg.world.dt, **self.mpc_options)
        self.planner = None
        """The `SpaceTimePlanner` whose follow point each observation carries (the "plan" prior), or None."""
        if planner is not None:
            if not isinstance(planner, PlannerConfig):
                raise TypeError(f"planner must be a PlannerConfig, got {type(planner).__name__}")
            self.planner = SpaceTimePlanner(planner, cfg.robot, cfg.world)
            D = self.single_observation_space.shape[0] + PLAN_FEATURES
            self.single_observation_space = spaces.Box(-np.inf, np.inf, (D,), np.float32)
            self.observation_space = spaces.Box(-np.inf, np.inf, (self.num_envs, D), np.float32)
        self._obs: np.ndarray | None = None

    def _out(self, obs: np.ndarray) -> np.ndarray:
        """What the env returns for robot observations `obs`: themselves, or with the plan prior's point appended."""
        if self.planner is None:
            return obs
        return with_plan(obs, self.planner, self.follow_bound)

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
        anchor = hold_follow_point(obs, a)

        terms = {k: np.zeros(B) for k in REWARD_TERMS}
        goal = np.zeros(B, bool)
        collision = np.zeros(B, bool)
        timeout = np.zeros(B, bool)
        steps = np.zeros(B, np.int64)
        path = np.zeros(B)
        min_d = w.min_human_distance()
        for _ in range(cfg.mpc.steps_per_decision):
            live = np.flatnonzero(~w.done)
            if live.size == 0:
                break
            control = np.zeros((B, 2))
            control[live] = mpc_control(self.mpc, obs[live], held_follow_point(obs[live], anchor[live]))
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
        out[ids] = self._out(obs[ids])
        return obs, out


def follow_term(obs: np.ndarray, config) -> np.ndarray:
    """r_follow (B,) of one control step: the robot against the DBSCAN groups of the pedestrians it observes.

    Computed in the robot frame of `obs` (B, 6 + 5K): the robot at the origin heading +x at speed v; padding
    rows (mask 0) join no group. `grouping.follow_scores` groups the whole batch in one connected-components
    call (the DBSCAN partition). `RewardConfig.follow_goal_compatible` weights each group by its compatibility
    with the goal direction, `RewardConfig.follow_time_weighted` multiplies the score by dt.
    """
    from crowdzoo.policies.grouping import follow_scores

    parts = split_observation(np.asarray(obs, np.float64))
    rc = config.reward
    goal_heading = np.arctan2(parts.goal[:, 1], parts.goal[:, 0]) if rc.follow_goal_compatible else None
    r = follow_scores(parts.robot[:, 0], parts.humans[..., 0:2], parts.humans[..., 2:4], parts.mask > 0.5,
                      config.grouping, goal_heading=goal_heading)
    return r * config.world.dt if rc.follow_time_weighted else r


def make_hicrowd_env(
    num_envs: int = 8,
    *,
    setting: str = "online",
    lambda_follow: float | None = None,
    mpc_options: dict | None = None,
    planner=None,
    **options: Any,
) -> HiCrowdDecisionEnv:
    """A `HiCrowdDecisionEnv` for HiCrowd's `setting` ("online": ORCA pedestrians, "offline": replay) with
    λ_f = `lambda_follow` (default: the config's); `planner` as `HiCrowdDecisionEnv`. Other options as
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
    return HiCrowdDecisionEnv(num_envs, mpc_options=mpc_options, planner=planner, human_policy=SETTINGS[setting], config=config,
                              **options)

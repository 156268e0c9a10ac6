"""HiCrowd's method below envs and policies: follow points, holding one for a decision, the MPC step, r_follow.

Zhu, Yang, Magnusson, Wang, "HiCrowd", Sec. III: a high-level policy picks a *follow point* f in the robot frame
and the sampling MPC (`crowdzoo.control.mpc.SamplingMPC`) tracks it for `MPCConfig.steps_per_decision` control
steps. The decision env (`crowdzoo.envs.hicrowd`) and the deployable policies (`crowdzoo.policies.hicrowd`,
`crowdzoo.policies.mpc_policy`) call these same functions, so training and deployment see the same MPC inputs.

Follow points (`FOLLOW_POINTS`, where an MPC aims, or an untrained HiCrowd actor's prior):

* ``"goal"``: the goal itself (the paper's MPC; HiCrowd's goal *prior* clips it to `PRIOR_REACH` · r_obs, the
  action box, see `goal_prior_point`);
* ``"carrot"``: towards the goal at its distance clipped to [`CARROT_DISTANCE`, `PRIOR_REACH` · r_obs];
* ``"plan"``: the space-time planner's point (`crowdzoo.control.planner`), the carrot where it has none.

Holding a follow point
----------------------
The follow point is chosen in the robot frame at decision time and then held *fixed in the world* for the
decision's control steps: before each MPC solve it is re-expressed in the robot frame of that step. The
robot observation gives no absolute position, so the held point is stored as its world-oriented offset
from the goal (which is fixed for the episode)::

    anchor = R(θ_0) (f − g_0)          f, g_0: follow point and goal in the robot frame at the decision
    f_k    = g_k + R(θ_k)ᵀ anchor       the same world point in the robot frame of sub-step k

with θ the world heading (observation entries cos θ, sin θ). This equals f_world = p_0 + R(θ_0) f converted
back with p_k, θ_k, and it needs the observation only, so it runs on a real robot too.

What is held (`FOLLOW_HOLDS`, an actor's ``"hold"``):

* ``"point"``: the follow point itself, as above (the paper's: the high-level action is a point the MPC tracks);
* ``"residual"``: the actor's offset from its prior's point, f − p_0, fixed in the world orientation, while the prior
  is recomputed at every control step: f_k = p_k + R(θ_k)ᵀ R(θ_0)(f_0 − p_0). The same two functions do it with
  the prior's point as the ``reference`` in place of the goal. A zero residual then drives as the MPC aimed at a
  plan recomputed every step (as `mpc-plan` does, there with a 1 s follow time), where a held point goes up to 1 s
  stale among moving pedestrians (`docs/experiments.md`, "Holding the residual").

Maps: the range scan
--------------------
On a map the observation carries a range scan after its usual layout, ``obs[..., 6 + 5K : 6 + 5K + beams]``:
beam k at angle 2πk / beams counterclockwise from the heading (robot frame), its range in m, r_obs where nothing
is hit. K is the world's (``WorldConfig.max_humans_observed``), so the length tells whether there is a scan
(`split_scan`). `scan_points` turns the hits into robot-frame points, which the MPC (``obstacle_points`` of
`SamplingMPC.plan`) and the space-time planner treat as static obstacles; `mpc_control` and `plan_prior_point`
(with its planner's world) do so, so HiCrowd's MPC steps (`crowdzoo.policies.hicrowd`, the decision env) see
the walls too. Pass ``world=`` to `mpc_control` where K or the beam count differ from the defaults. Observations without a scan take the same path as always,
bit for bit.
"""

from __future__ import annotations

import numpy as np

from crowdzoo.config import DEFAULT, FOLLOW_POINTS
from crowdzoo.control.grouping import follow_scores
from crowdzoo.control.mpc import SamplingMPC
from crowdzoo.control.planner import PLANNED
from crowdzoo.core.observation import HUMAN_DIM, ROBOT_DIM, split_observation

PRIOR_REACH = 0.8
"""The goal prior's point lies at most this fraction of the follow-point bound from the robot (4 m of 5 m)."""
CARROT_DISTANCE = 1.0
"""The "carrot" follow point lies at least this far (m) from the robot, towards the goal (crowdzoo's choice).

J_follow is a minimum over the horizon, so with the goal itself as the follow point a plan that stops 0.4 m short
costs little more than one that arrives, and the MPC hovers outside the goal radius; a point 1 m ahead makes the
plan drive through the goal (`docs/experiments.md`, "Carrot distance")."""
PLAN_FEATURES = 2
"""Observation entries that the "plan" prior appends (`with_plan`): its follow point (m, robot frame)."""


def split_scan(obs: np.ndarray, max_humans: int) -> tuple[np.ndarray, np.ndarray | None]:
    """The observation without its range scan and the scan itself.

    Args:
        obs: (B, 6 + 5K) or, on a map, (B, 6 + 5K + beams) robot observations, K = `max_humans`.
        max_humans: K, the world's ``WorldConfig.max_humans_observed``.

    Returns:
        base: (B, 6 + 5K) view of `obs` (the whole of it when it is no longer: then it is an observation without a
        scan, of its own K); ranges: (B, beams) view, m, or None without a scan.
    """
    obs = np.asarray(obs)
    D = ROBOT_DIM + (HUMAN_DIM + 1) * int(max_humans)
    if obs.shape[-1] <= D:
        return obs, None
    return obs[..., :D], obs[..., D:]


def scan_points(ranges: np.ndarray, r_max: float) -> tuple[np.ndarray, np.ndarray]:
    """The hits of range scans as robot-frame points.

    Args:
        ranges: (B, beams) m, beam k at angle 2πk / beams counterclockwise from the heading.
        r_max: the scan's range (m, r_obs); beams at r_max (or beyond) hit nothing.

    Returns:
        points: (B, beams, 2) m, each beam's endpoint (x forward, y left); mask: (B, beams) bool, True where the
        beam hit something (range < r_max).
    """
    r = np.asarray(ranges, np.float64)
    ang = 2.0 * np.pi * np.arange(r.shape[-1]) / r.shape[-1]
    points = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=-1)
    mask = np.isfinite(r) & (r < float(r_max) * (1.0 - 1e-6))
    return np.ascontiguousarray(points), mask


def _obstacles_of(obs: np.ndarray, world) -> tuple[np.ndarray, dict]:
    """(base observation, keyword arguments obstacle_points / obstacle_mask, empty without a scan). Without
    `world`, K and the scan are read from the length (`split_observation`: a scan of the default
    ``WorldConfig.scan_beams``) and r_max is the default r_obs."""
    if world is None:
        K = split_observation(obs).mask.shape[-1]
        r_max = DEFAULT.world.observation_radius
    else:
        K, r_max = world.max_humans_observed, world.observation_radius
    base, ranges = split_scan(obs, K)
    if ranges is None:
        return base, {}
    pts, mask = scan_points(ranges, r_max)
    return base, {"obstacle_points": pts, "obstacle_mask": mask}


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
    """The "plan" prior's follow point (B, 2) (m, robot frame) of robot observations (B, 6 + 5K), or
    (B, 6 + 5K + beams) with a range scan (K of the planner's world): the space-time planner's point
    (`crowdzoo.control.planner.SpaceTimePlanner`, the scan's hits blocked) where it planned one, and the carrot
    (`goal_prior_point` with `CARROT_DISTANCE`) where the goal is reached within its follow time or no
    collision-free position was left."""
    obs = np.asarray(obs, np.float64)
    base, extra = _obstacles_of(obs, getattr(planner, "world", None))
    parts = split_observation(base)
    points, status = planner.plan(parts.goal, parts.humans[..., 0:2], parts.humans[..., 2:4], parts.mask, **extra)
    carrot = goal_prior_point(obs, bound, CARROT_DISTANCE)
    return np.where((status == PLANNED)[:, None], points, carrot)


def append_plan(obs: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Robot observations (B, 6 + 5K) with already planned prior points (B, 2) appended, (B, 6 + 5K +
    `PLAN_FEATURES`) float32 (`with_plan` without planning again)."""
    return np.concatenate([np.asarray(obs).astype(np.float32), np.asarray(point).astype(np.float32)], axis=1)


def with_plan(obs: np.ndarray, planner, bound: float) -> np.ndarray:
    """Robot observations (B, 6 + 5K) with the "plan" prior's point appended, (B, 6 + 5K + `PLAN_FEATURES`)
    float32: what an actor with the "plan" prior takes (the decision env's observations with a planner)."""
    return append_plan(obs, plan_prior_point(obs, planner, bound))


def _heading(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return obs[:, 2].astype(np.float64), obs[:, 3].astype(np.float64)


def hold_follow_point(obs: np.ndarray, follow_point: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """The world-frame anchor of a follow point chosen at observation `obs`.

    Args:
        obs: (B, 6 + 5K) robot observations at decision time (`crowdzoo.core.observation`).
        follow_point: (B, 2) follow points in that robot frame (m).
        reference: (B, 2) robot-frame points (m) the anchor is taken from: default the goal (the point is held
            fixed in the world); the prior's point holds the residual instead (``"residual"``, module docstring).

    Returns:
        (B, 2) the follow point's world-frame offset from the reference (m), R(θ)(f − r).
    """
    obs = np.asarray(obs)
    f = np.asarray(follow_point, dtype=np.float64)
    c, s = _heading(obs)
    r = obs[:, 4:6] if reference is None else reference
    d = f - np.asarray(r, dtype=np.float64)
    return np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], axis=-1)


def held_follow_point(obs: np.ndarray, anchor: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """The held follow point in the robot frame of `obs`: the `reference` point of this step (default the goal)
    plus the anchor turned into this robot frame. obs: (B, 6 + 5K); anchor, reference: (B, 2) m -> (B, 2) m."""
    obs = np.asarray(obs)
    a = np.asarray(anchor, dtype=np.float64)
    c, s = _heading(obs)
    g = np.asarray(obs[:, 4:6] if reference is None else reference, dtype=np.float64)
    return np.stack([g[:, 0] + c * a[:, 0] + s * a[:, 1], g[:, 1] - s * a[:, 0] + c * a[:, 1]], axis=-1)


def mpc_control(mpc: SamplingMPC, obs: np.ndarray, follow_point: np.ndarray, world=None) -> np.ndarray:
    """One MPC control per row: track `follow_point` (B, 2, robot frame, m) among the observed pedestrians of
    `obs` (B, 6 + 5K), warm-started from the current control. With `world` (the `WorldConfig` of the
    observations) `obs` may carry a range scan (B, 6 + 5K + beams), whose hits are the MPC's static obstacles;
    without it K and a scan of the default beam count are read from the length (`split_observation`) and r_max
    is the default r_obs. Returns (B, 2) (v m/s, ω rad/s)."""
    base, extra = _obstacles_of(np.asarray(obs, np.float64), world)
    parts = split_observation(base)
    return mpc.solve(follow_point, parts.humans[..., 0:2], parts.humans[..., 2:4], parts.mask > 0.5,
                     prev_control=parts.robot[:, 0:2], **extra)


def follow_term(obs: np.ndarray, config) -> np.ndarray:
    """r_follow (B,) of one control step: the robot against the DBSCAN groups of the pedestrians it observes.

    Computed in the robot frame of `obs` (B, 6 + 5K): the robot at the origin heading +x at speed v; padding
    rows (mask 0) join no group. `grouping.follow_scores` groups the whole batch in one connected-components
    call (the DBSCAN partition). `RewardConfig.follow_goal_compatible` weights each group by its compatibility
    with the goal direction, `RewardConfig.follow_time_weighted` multiplies the score by dt.
    """
    parts = split_observation(np.asarray(obs, np.float64))
    rc = config.reward
    goal_heading = np.arctan2(parts.goal[:, 1], parts.goal[:, 0]) if rc.follow_goal_compatible else None
    r = follow_scores(parts.robot[:, 0], parts.humans[..., 0:2], parts.humans[..., 2:4], parts.mask > 0.5,
                      config.grouping, goal_heading=goal_heading)
    return r * config.world.dt if rc.follow_time_weighted else r


def follow_point(kind: str, obs: np.ndarray, bound: float, planner=None) -> np.ndarray:
    """The follow point (B, 2) (m, robot frame) of kind `kind` (one of `FOLLOW_POINTS`) for robot observations
    `obs` (B, 6 + 5K): the goal ("goal"), `goal_prior_point` with `CARROT_DISTANCE` ("carrot") or
    `plan_prior_point` ("plan", needs `planner`)."""
    if kind == "goal":
        return np.asarray(obs)[:, 4:6]
    if kind == "carrot":
        return goal_prior_point(obs, bound, CARROT_DISTANCE)
    if kind == "plan":
        if planner is None:
            raise ValueError("the 'plan' follow point needs a SpaceTimePlanner")
        return plan_prior_point(obs, planner, bound)
    raise ValueError(f"unknown follow point {kind!r}; valid follow points are {list(FOLLOW_POINTS)}")

"""Rule-based robot baselines: ORCA-robot and a straight go-to-goal controller."""

from __future__ import annotations

import functools
import math

import numpy as np

from crowdzoo.config import DEFAULT, Config
from crowdzoo.core.observation import split_observation
from crowdzoo.core.robot import clip_control, holonomic_to_unicycle


class StraightPolicy:
    """Drive at the goal, ignoring everybody: the floor every method must beat.

    ω = gain · (bearing of the goal), clipped; v = v_max · max(cos(bearing), 0), so it turns on the spot when the
    goal is behind it.
    """

    name = "straight"

    def __init__(self, config: Config = DEFAULT, gain: float = 2.0):
        self.config, self.gain = config, gain

    def reset(self, env_ids=None) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        goal = split_observation(np.asarray(obs, np.float64)).goal
        bearing = np.arctan2(goal[:, 1], goal[:, 0])
        control = np.stack([self.config.robot.v_max * np.maximum(np.cos(bearing), 0.0), self.gain * bearing], -1)
        return clip_control(control, self.config.robot)


def scan_walls(ranges: np.ndarray, r_max: float, max_gap: float, reach: float = math.inf
               ) -> list[list[np.ndarray]]:
    """Wall segments through the hits of range scans, as 2-vertex obstacles (RVO2's ``addObstacle`` walls).

    Neighbouring beams (k, k + 1 mod S) that both hit, less than `max_gap` (m) apart, are joined by a segment;
    a hit with no such neighbour becomes a short segment across its beam (the beam spacing at its range, at
    least 5 cm), so a lone pillar still blocks.

    Args:
        ranges: (B, S) m, beam k at angle 2πk / S counterclockwise from the heading; r_max means no hit.
        r_max: the scan's range (m).
        max_gap: the longest segment (m) drawn between neighbouring hits.
        reach: hits farther than this (m) are left out (ORCA considers no edge beyond its obstacle range
            time_horizon_obst · max_speed + radius; pass that plus `max_gap`, so no edge in range is lost).

    Returns:
        B lists of (2, 2) vertex arrays, robot frame (m).
    """
    r = np.asarray(ranges, np.float64)
    B, S = r.shape
    step = 2.0 * math.pi / S
    ang = step * np.arange(S)
    pts = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=-1)  # (B, S, 2)
    hit = np.isfinite(r) & (r < float(r_max) * (1.0 - 1e-6)) & (r <= reach)
    # Beam k's wall to beam k + 1 (mod S): both hit, 1e-6 m < distance < max_gap.
    pair = hit & np.roll(hit, -1, axis=1)
    if S == 1:
        pair[:] = False  # one beam: no neighbour
    elif S == 2:
        pair[:, 1] = False  # two beams: one pair
    with np.errstate(invalid="ignore"):  # beams without a hit may be inf or NaN; never joined
        gap = pts[:, np.r_[1:S, 0]] - pts
        d = np.hypot(gap[..., 0], gap[..., 1])
    joins = pair & (d > 1e-6) & (d < max_gap)
    joined = joins | np.roll(joins, 1, axis=1)
    bj, kj = np.nonzero(joins)  # env-major, beams in order
    segs = np.stack([pts[bj, kj], pts[bj, (kj + 1) % S]], axis=1)
    bl, kl = np.nonzero(hit & ~joined)
    half = 0.5 * np.maximum(r[bl, kl] * step, 0.05)
    across = half[:, None] * _across_unit(S)[kl]
    lone = np.stack([pts[bl, kl] - across, pts[bl, kl] + across], axis=1)
    # Per env: its joined segments, then its lone hits' segments.
    cut_j = np.searchsorted(bj, np.arange(B + 1))
    cut_l = np.searchsorted(bl, np.arange(B + 1))
    return [list(segs[cut_j[b]:cut_j[b + 1]]) + list(lone[cut_l[b]:cut_l[b + 1]]) for b in range(B)]


@functools.lru_cache(maxsize=8)
def _across_unit(S: int) -> np.ndarray:
    """(S, 2) the unit vectors (-sin, cos) across the S beams of `scan_walls` (``math``'s sin and cos, as the
    walls have always been drawn with). Read only."""
    ang = 2.0 * math.pi / S * np.arange(S)
    out = np.array([[-math.sin(a), math.cos(a)] for a in ang.tolist()])
    out.flags.writeable = False
    return out


WALL_MARGIN = 0.1
"""(m) The ORCA robot sees each scan hit this much nearer than measured, so it keeps robot radius + 0.1 m from
walls (crowdzoo's choice): ORCA lets a holonomic agent slide along a wall at exactly its radius, and the unicycle,
turning on an arc towards ORCA's velocity, drifts a few mm into it per step (the same 0.1 m as the MPC's wall
hinge, `crowdzoo.control.mpc.WALL_MARGIN`)."""


class OrcaRobotPolicy:
    """The robot as an ORCA agent towards its goal (van den Berg et al., 2011), as in HiCrowd's comparison.

    From the observation alone (robot frame: robot at the origin heading +x, moving at (v, 0)), ORCA computes the
    robot's new holonomic velocity against the observed pedestrians, with a preferred velocity of v_max towards
    the goal. HiCrowd maps it to the unicycle: v is the norm of the velocity, ω the turning angle between the
    heading and the velocity divided by dt, both clipped to the limits (`holonomic_to_unicycle`).

    Maps. A policy sees only its observation, so on a map the robot knows the walls through its range scan
    alone (`crowdzoo.control.follow`, "Maps"): the scan's hits, joined into short wall segments (`scan_walls`,
    neighbouring hits less than a robot diameter apart, each hit `WALL_MARGIN` nearer), are its ORCA step's static
    obstacles
    (`crowdzoo.humans.orca.orca_step` with ``obstacles=``, RVO2's obstacle lines, ``time_horizon_obst`` of
    `OrcaConfig` as the pedestrians use). From the observation alone it aims straight at the goal and has no
    global route, so a wall between it and the goal (a doorway's, a dead end) can hold it until the time limit.
    The roadmap route the pedestrians follow is map knowledge beyond the observation (as ORCA baselines are given
    the full state): ``act(obs, waypoint=...)`` aims at a given robot-frame point instead, and the episode loop
    (`crowdzoo.eval.runner`) passes the world's ``robot_waypoints("robot")`` on maps, so in evaluation the robot
    takes the pedestrians' route. Observations without a scan and no waypoint take the obstacle-free path, bit
    for bit.
    """

    name = "orca"

    def __init__(self, config: Config = DEFAULT):
        self.config = config

    def reset(self, env_ids=None) -> None:
        pass

    def act(self, obs: np.ndarray, waypoint: np.ndarray | None = None) -> np.ndarray:
        """Controls (B, 2) (v m/s, ω rad/s) for observations (B, 6 + 5K), or (B, 6 + 5K + beams) with a range
        scan. `waypoint`: optional (B, 2) robot-frame points (m) to aim at instead of the goal (a route's next
        waypoint)."""
        from crowdzoo.humans.orca import orca_step

        cfg = self.config
        obs = np.asarray(obs, np.float64)
        K = cfg.world.max_humans_observed
        D = 6 + 5 * K
        ranges = obs[:, D:] if obs.shape[-1] > D else None
        parts = split_observation(obs[:, :D] if ranges is not None else obs)
        B, K = parts.mask.shape
        pos = np.zeros((B, K + 1, 2))
        vel = np.zeros((B, K + 1, 2))
        pos[:, 1:] = parts.humans[..., 0:2]
        vel[:, 1:] = parts.humans[..., 2:4]
        vel[:, 0, 0] = parts.robot[:, 0]
        goal = parts.goal if waypoint is None else np.asarray(waypoint, np.float64).reshape(B, 2)
        dist = np.hypot(goal[:, 0], goal[:, 1])
        speed = np.minimum(cfg.robot.v_max, dist / cfg.world.dt)
        pref = np.zeros((B, K + 1, 2))
        pref[:, 0] = goal * np.divide(speed, dist, out=np.zeros_like(dist), where=dist > 0)[:, None]
        pref[:, 1:] = vel[:, 1:]
        radius = np.full((B, K + 1), cfg.world.human_radius)
        radius[:, 0] = cfg.robot.radius
        vmax = np.full((B, K + 1), max(cfg.orca.max_speed, cfg.orca.eth_ucy_max_speed))
        vmax[:, 0] = cfg.robot.v_max
        mask = np.concatenate([np.ones((B, 1), bool), parts.mask > 0.5], axis=1)
        extra = {}
        if ranges is not None:
            gap = 2.0 * cfg.robot.radius
            reach = cfg.orca.time_horizon_obst * cfg.robot.v_max + cfg.robot.radius + gap
            r_obs = cfg.world.observation_radius
            hit = ranges < r_obs * (1.0 - 1e-6)
            near = np.where(hit, np.maximum(ranges - WALL_MARGIN, 0.0), ranges)  # walls drawn WALL_MARGIN nearer
            walls = scan_walls(near, r_obs, gap, reach)
            if any(walls):
                from crowdzoo.humans.obstacles import pack_obstacles

                # The walls are valid by construction (two distinct finite ends): no per-step validation.
                extra = {"obstacles": pack_obstacles(walls, validated=True),
                         "time_horizon_obst": cfg.orca.time_horizon_obst}
        new = orca_step(
            pos, vel, pref, radius, vmax, dt=cfg.world.dt, neighbor_dist=cfg.orca.neighbor_dist,
            max_neighbors=cfg.orca.max_neighbors, time_horizon=cfg.orca.time_horizon, mask=mask, **extra,
        )[:, 0]
        return holonomic_to_unicycle(new, np.zeros(B), cfg.world.dt, cfg.robot)

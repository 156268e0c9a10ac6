"""Rule-based robot baselines: ORCA-robot and a straight go-to-goal controller."""

from __future__ import annotations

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


class OrcaRobotPolicy:
    """The robot as an ORCA agent towards its goal (van den Berg et al., 2011), as in HiCrowd's comparison.

    From the observation alone (robot frame: robot at the origin heading +x, moving at (v, 0)), ORCA computes the
    robot's new holonomic velocity against the observed pedestrians, with a preferred velocity of v_max towards
    the goal. HiCrowd maps it to the unicycle: v is the norm of the velocity, ω the turning angle between the
    heading and the velocity divided by dt, both clipped to the limits (`holonomic_to_unicycle`).
    """

    name = "orca"

    def __init__(self, config: Config = DEFAULT):
        self.config = config

    def reset(self, env_ids=None) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        from crowdzoo.humans.orca import orca_step

        cfg = self.config
        parts = split_observation(np.asarray(obs, np.float64))
        B, K = parts.mask.shape
        pos = np.zeros((B, K + 1, 2))
        vel = np.zeros((B, K + 1, 2))
        pos[:, 1:] = parts.humans[..., 0:2]
        vel[:, 1:] = parts.humans[..., 2:4]
        vel[:, 0, 0] = parts.robot[:, 0]
        goal = parts.goal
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
        new = orca_step(
            pos, vel, pref, radius, vmax, dt=cfg.world.dt, neighbor_dist=cfg.orca.neighbor_dist,
            max_neighbors=cfg.orca.max_neighbors, time_horizon=cfg.orca.time_horizon, mask=mask,
        )[:, 0]
        return holonomic_to_unicycle(new, np.zeros(B), cfg.world.dt, cfg.robot)

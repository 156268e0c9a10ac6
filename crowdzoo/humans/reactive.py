"""ORCA pedestrians (the *online* setting): they react to each other and to the robot.

Each pedestrian enters the scene when and where its track starts (for recorded data: when the recording brings
it in), then walks with ORCA (`crowdzoo.humans.orca`) towards its destination, the last position of its track,
at its preferred speed (the track's mean speed). It leaves the scene on arriving within
`OrcaConfig.goal_tolerance` of the destination.

Why the destination and not the recorded path as waypoints: ORCA pedestrians that must stay on a recorded path
cannot give way, which is what the online setting is meant to measure; a destination keeps the recorded flow
(entry point, direction, speed) while letting every pedestrian react. This is also how CrowdNav-style
simulators drive ORCA humans.

**The robot.** Pedestrians see the robot as one more ORCA agent with its current velocity and radius. The robot
does not run ORCA itself, so its own ORCA velocity is discarded; pedestrians keep ORCA's reciprocal share and
take half the responsibility for avoiding it, as CrowdNav's ORCA humans do. A robot that does not give way can
therefore still be hit: avoiding pedestrians is the robot's job.

Maximum speed: `OrcaConfig.max_speed` for synthetic crowds, `OrcaConfig.eth_ucy_max_speed` (HiCrowd: 1.75 m/s)
for ETH-UCY.
"""

from __future__ import annotations

import numpy as np

from crowdzoo.config import DEFAULT, OrcaConfig
from crowdzoo.humans.orca import orca_step


class OrcaHumans:
    """The `HumanBehaviour` that drives pedestrians with ORCA towards their recorded destinations."""

    name = "orca"

    def __init__(self, orca: OrcaConfig = DEFAULT.orca):
        self.orca = orca
        self.entry = np.zeros((1, 0), np.int64)
        self.max_speed = np.zeros((1, 0))

    def _ensure(self, world) -> None:
        if self.entry.shape != (world.num_envs, world.N):
            entry = np.full((world.num_envs, world.N), -1, np.int64)
            speed = np.zeros((world.num_envs, world.N))
            n = min(self.entry.shape[1], world.N)
            if self.entry.shape[0] == world.num_envs:
                entry[:, :n] = self.entry[:, :n]
                speed[:, :n] = self.max_speed[:, :n]
            self.entry, self.max_speed = entry, speed

    def reset(self, world, env_ids: np.ndarray) -> None:
        self._ensure(world)
        for b in env_ids:
            ep = world.episodes[b]
            ever = world.track_active[b].any(axis=0)
            self.entry[b] = np.where(ever, np.argmax(world.track_active[b], axis=0), -1)
            vmax = self.orca.eth_ucy_max_speed if ep.dataset == "eth_ucy" else self.orca.max_speed
            self.max_speed[b] = vmax
        world.human_pos[env_ids] = world.track_pos[env_ids, 0]
        world.human_vel[env_ids] = world.track_vel[env_ids, 0]
        world.human_active[env_ids] = world.track_active[env_ids, 0]

    def step(self, world, pref_override, override):
        cfg = world.config
        dt = cfg.world.dt
        B, N = world.num_envs, world.N
        pos, vel, active = world.human_pos, world.human_vel, world.human_active
        to_goal = world.human_goal - pos
        dist = np.sqrt(np.einsum("bni,bni->bn", to_goal, to_goal))
        speed = np.minimum(world.human_pref_speed, dist / dt)
        scale = np.divide(speed, dist, out=np.zeros_like(dist), where=dist > 0)
        pref = to_goal * scale[..., None]
        if override is not None and pref_override is not None:
            pref = np.where(override[..., None], pref_override, pref)

        # The robot joins as agent N: seen by everyone, its own result discarded.
        all_pos = np.concatenate([pos, world.robot_pose[:, None, :2]], axis=1)
        all_vel = np.concatenate([vel, world.robot_velocity()[:, None]], axis=1)
        all_pref = np.concatenate([pref, world.robot_velocity()[:, None]], axis=1)
        radius = np.empty((B, N + 1))
        radius[:, :N] = cfg.world.human_radius
        radius[:, N] = cfg.robot.radius
        vmax = np.concatenate([self.max_speed, np.full((B, 1), cfg.robot.v_max)], axis=1)
        mask = np.concatenate([active, np.ones((B, 1), bool)], axis=1)
        new_vel = orca_step(
            all_pos, all_vel, all_pref, radius, vmax,
            dt=dt, neighbor_dist=self.orca.neighbor_dist, max_neighbors=self.orca.max_neighbors,
            time_horizon=self.orca.time_horizon, mask=mask,
        )[:, :N]
        new_vel = np.where(active[..., None], new_vel, 0.0)
        new_pos = np.where(active[..., None], pos + new_vel * dt, pos)

        # Leave on arrival; enter when the track starts.
        gap = world.human_goal - new_pos
        arrived = active & (np.einsum("bni,bni->bn", gap, gap) < self.orca.goal_tolerance**2)
        new_active = active & ~arrived
        t1 = np.minimum(world.t + 1, world.T - 1)
        rows = np.arange(B)
        entering = self.entry == t1[:, None]
        new_pos = np.where(entering[..., None], world.track_pos[rows, t1], new_pos)
        new_vel = np.where(entering[..., None], world.track_vel[rows, t1], new_vel)
        new_active = new_active | entering
        return new_pos, new_vel, new_active

"""HiCrowd-style comparison figures: one test episode run by several methods, side by side."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crowdzoo.config import DEFAULT, Config


@dataclass
class EpisodeRun:
    """One method's run of one episode, every control step recorded."""

    robot_path: np.ndarray  # (T, 3)
    human_path: np.ndarray  # (T, N, 2)
    human_vel: np.ndarray  # (T, N, 2)
    human_active: np.ndarray  # (T, N)
    outcome: str


def run_episode(policy, episode, *, human_policy: str = "orca", backend: str = "kinematic",
                config: Config = DEFAULT) -> EpisodeRun:
    """Run `policy` on `episode` in one env and record robot and pedestrians at every step."""
    from crowdzoo.envs.options import EnvOptions

    world = EnvOptions(human_policy=human_policy, backend=backend, config=config).make_world(1)
    world.reset([episode])
    policy.reset(np.arange(1))
    n = episode.num_humans
    poses, hp, hv, ha = [world.robot_pose[0].copy()], [world.human_pos[0, :n].copy()], [
        world.human_vel[0, :n].copy()], [world.human_active[0, :n].copy()]
    outcome = "timeout"
    while not world.done[0]:
        obs, _ = world.observe()
        ev = world.step(np.asarray(policy.act(obs), np.float64))
        poses.append(world.robot_pose[0].copy())
        hp.append(world.human_pos[0, :n].copy())
        hv.append(world.human_vel[0, :n].copy())
        ha.append(world.human_active[0, :n].copy())
        if ev.collision[0]:
            outcome = "collision"
        elif ev.goal[0]:
            outcome = "success"
    return EpisodeRun(np.array(poses), np.array(hp), np.array(hv), np.array(ha), outcome)


def comparison_figure(runs: dict[str, EpisodeRun], episode, path, *, snapshots: int = 4,
                      config: Config = DEFAULT, title: str | None = None):
    """Draw `runs` (method name -> run of `episode`) side by side with group hulls at the snapshot times."""
    from crowdzoo.policies.grouping import group_humans
    from crowdzoo.viz.figures import TrajectoryPanel, trajectory_figure

    panels = []
    for name, run in runs.items():
        T = len(run.robot_path)
        steps = sorted({int(round(s)) for s in np.linspace(0, T - 1, snapshots)})
        groups = {}
        for s in steps:
            labels = np.full(run.human_active.shape[1], -1)
            on = run.human_active[s]
            if on.any():
                labels[on] = group_humans(run.human_path[s][on], run.human_vel[s][on], None, config.grouping)
            groups[s] = labels
        panels.append(TrajectoryPanel(
            name=name, robot_path=run.robot_path, human_path=run.human_path, human_active=run.human_active,
            goal=np.asarray(episode.robot_goal), snapshot_steps=steps, groups=groups, dt=config.world.dt,
            outcome=run.outcome, robot_radius=config.robot.radius, human_radius=config.world.human_radius,
            observation_radius=config.world.observation_radius,
        ))
    return trajectory_figure(panels, path, title=title or episode.name)

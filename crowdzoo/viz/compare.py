"""HiCrowd-style comparison figures: one test episode run by several methods, side by side.

Drawing only: the runs come from the episode loop (`crowdzoo.eval.runner.evaluate` with the recorder
`crowdzoo.eval.recorders.EpisodeRuns`, as ``crowdzoo figure`` does).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crowdzoo.config import DEFAULT, Config


@dataclass
class EpisodeRun:
    """One method's run of one episode, every control step recorded (T = steps + 1: the reset, then each step)."""

    robot_path: np.ndarray
    """(T, 3) robot poses: x, y (m), θ (rad)."""
    human_path: np.ndarray
    """(T, N, 2) pedestrian positions (m), N the episode's pedestrians."""
    human_vel: np.ndarray
    """(T, N, 2) pedestrian velocities (m/s)."""
    human_active: np.ndarray
    """(T, N) bool, who is in the scene."""
    outcome: str
    """The episode's end: "success", "collision" or "timeout"."""


def comparison_figure(runs: dict[str, EpisodeRun], episode, path, *, snapshots: int = 4,
                      config: Config = DEFAULT, title: str | None = None):
    """Draw `runs` (method name -> run of `episode`) side by side with group hulls at the snapshot times."""
    from crowdzoo.control.grouping import group_humans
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
            observation_radius=config.world.observation_radius, obstacles=tuple(getattr(episode, "obstacles", ())),
        ))
    return trajectory_figure(panels, path, title=title or episode.name)

"""What the episode loop (`crowdzoo.eval.runner.evaluate`) can keep besides the records: per-step recorders.

A recorder is any object with the three methods of `Recorder`; the loop calls them for env slot ``b`` of the
world running episode ``k`` (its index in the episode list):

* ``begin(world, b, k, episode)`` after the slot was reset to the episode (the state at step 0);
* ``step(world, b, k, events)`` after each step of that episode (the state after the step);
* ``end(world, b, k, record)`` once the episode ended, with its `EpisodeRecord`.

A recorder may instead of ``step`` have ``step_batch(world, live, episodes, events)``, called once per world step
with the (B,) bool mask of the slots that stepped and the (B,) episode index of every slot (−1: none), for
recorders that compute over the whole batch at once (`crowdzoo.eval.social.SocialMetrics`).

Recorders read the world and change nothing, so the records are the same with or without them. The ones here:

* `RobotPaths`: robot poses per episode (``evaluate(..., keep_trajectories=True)`` uses it);
* `EpisodeRuns`: robot and pedestrians at every step and the outcome, as `crowdzoo.viz.compare.EpisodeRun`
  (``crowdzoo figure``);
* `Frames`: crowdzoo's 2-D frames of one episode (`crowdzoo.viz.frames`), drawn exactly as the PettingZoo env's
  ``render()`` draws them (``crowdzoo render``, ``crowdzoo eval --video`` on the kinematic backend);
* `MujocoFrames`: MuJoCo's offscreen frames of one episode, from the robot-tracking or the top camera, with the
  goal drawn (``crowdzoo eval --backend mujoco --video``); `video_recorder` picks one of the two by backend;
* `crowdzoo.eval.social.SocialMetrics` (in its own module): the social-navigation metrics
  (``evaluate(..., social=True)``, ``crowdzoo eval``).
"""

from __future__ import annotations

from collections.abc import Collection

import numpy as np

__all__ = ["Recorder", "RobotPaths", "EpisodeRuns", "Frames", "MujocoFrames", "video_recorder"]


class Recorder:
    """The recorder protocol, with methods that do nothing: subclass it and override what you need."""

    def begin(self, world, b: int, k: int, episode) -> None:
        """Env slot `b` of `world` was reset to `episode`, the `k`-th of the list."""

    def step(self, world, b: int, k: int, events) -> None:
        """Env slot `b` (episode `k`) made a step; `events` is the world's `StepEvents` of all slots."""

    def end(self, world, b: int, k: int, record) -> None:
        """Episode `k` ended in env slot `b` with `record` (`crowdzoo.eval.metrics.EpisodeRecord`)."""


class RobotPaths(Recorder):
    """The robot poses (x m, y m, θ rad) of every episode: one at the reset, then one after each step."""

    def __init__(self) -> None:
        self.paths: dict[int, list[np.ndarray]] = {}

    def begin(self, world, b, k, episode):
        self.paths[k] = [world.robot_pose[b].copy()]

    def step(self, world, b, k, events):
        self.paths[k].append(world.robot_pose[b].copy())

    def trajectories(self) -> dict[int, np.ndarray]:
        """Episode index -> poses (T+1, 3)."""
        return {k: np.array(v) for k, v in self.paths.items()}


class EpisodeRuns(Recorder):
    """Robot and pedestrians at every step of the episodes `indices` (default: all), as `EpisodeRun`s in
    ``runs`` (episode index -> run), each complete once its episode ended."""

    def __init__(self, indices: Collection[int] | None = None) -> None:
        self.indices = None if indices is None else frozenset(int(k) for k in indices)
        self.runs: dict = {}
        self._open: dict[int, tuple[int, list, list, list, list]] = {}

    def _wanted(self, k: int) -> bool:
        return self.indices is None or k in self.indices

    def _append(self, world, b: int, k: int) -> None:
        n, poses, hp, hv, ha = self._open[k]
        poses.append(world.robot_pose[b].copy())
        hp.append(world.human_pos[b, :n].copy())
        hv.append(world.human_vel[b, :n].copy())
        ha.append(world.human_active[b, :n].copy())

    def begin(self, world, b, k, episode):
        if self._wanted(k):
            self._open[k] = (episode.num_humans, [], [], [], [])
            self._append(world, b, k)

    def step(self, world, b, k, events):
        if k in self._open:
            self._append(world, b, k)

    def end(self, world, b, k, record):
        if k in self._open:
            from crowdzoo.viz.compare import EpisodeRun

            _, poses, hp, hv, ha = self._open.pop(k)
            self.runs[k] = EpisodeRun(np.array(poses), np.array(hp), np.array(hv), np.array(ha), record.outcome)


class _EpisodeVideo(Recorder):
    """Frames of episode `index`: one at the reset, one after each step; `outcome` once it ended."""

    def __init__(self, index: int = 0) -> None:
        self.index = int(index)
        self.frames: list[np.ndarray] = []
        self.outcome: str | None = None

    def _frame(self, world, b: int) -> np.ndarray:
        raise NotImplementedError

    def begin(self, world, b, k, episode):
        if k == self.index:
            self._begin(world, b, episode)
            self.frames.append(self._frame(world, b))

    def _begin(self, world, b: int, episode) -> None:
        pass

    def step(self, world, b, k, events):
        if k == self.index:
            self.frames.append(self._frame(world, b))

    def end(self, world, b, k, record):
        if k == self.index:
            self.outcome = record.outcome


class Frames(_EpisodeVideo):
    """crowdzoo's 2-D frames (`crowdzoo.viz.frames.render_frame`) of episode `index`, each (H, W, 3) uint8.

    They are drawn as `crowdzoo.envs.crowd_env.CrowdEnv.render` draws them: robot and pedestrian trails, the
    pedestrians the robot observes, the episode's fixed extent; `size` (width, height) in pixels defaults to
    `render_frame`'s.
    """

    def __init__(self, index: int = 0, size: tuple[int, int] | None = None) -> None:
        super().__init__(index)
        self.size = None if size is None else (int(size[0]), int(size[1]))

    def _begin(self, world, b, episode):
        from crowdzoo.envs.crowd_env import episode_extent

        self._n = episode.num_humans
        self._extent = episode_extent(episode)
        self._obstacles = tuple(getattr(episode, "obstacles", ()))
        self._trail: list[np.ndarray] = []
        self._human_trail: list[np.ndarray] = []

    def _frame(self, world, b):
        from crowdzoo.viz.frames import FrameData, render_frame

        n, cfg = self._n, world.config
        self._trail.append(world.robot_pose[b, :2].copy())
        self._human_trail.append(np.where(world.human_active[b, :n, None], world.human_pos[b, :n], np.nan))
        observed = np.zeros(n, bool)
        idx = world.observe()[1][b]
        observed[idx[idx >= 0]] = True
        snap = FrameData(
            robot_pose=world.robot_pose[b].copy(),
            robot_radius=cfg.robot.radius,
            goal=world.robot_goal[b].copy(),
            goal_radius=cfg.world.goal_radius,
            human_pos=world.human_pos[b, :n].copy(),
            human_vel=world.human_vel[b, :n].copy(),
            human_active=world.human_active[b, :n].copy(),
            human_radius=cfg.world.human_radius,
            observation_radius=cfg.world.observation_radius,
            trail=np.array(self._trail),
            human_trails=np.array(self._human_trail),
            observed=observed,
            time=float(world.t[b] * cfg.world.dt),
            extent=self._extent,
            obstacles=self._obstacles,
        )
        return render_frame(snap) if self.size is None else render_frame(snap, size=self.size)


class MujocoFrames(_EpisodeVideo):
    """MuJoCo's offscreen frames of episode `index` (the MuJoCo backend only), each (height, width, 3) uint8.

    `camera` "track" follows the robot, "top" looks down on the origin; the robot's goal is drawn as a green disc
    (`crowdzoo.mujoco.sim.MujocoCrowdSim.render`). Headless machines need EGL or OSMesa (see that method).
    """

    def __init__(self, index: int = 0, camera: str = "track", size: tuple[int, int] = (640, 480)) -> None:
        super().__init__(index)
        self.camera = camera
        self.size = (int(size[0]), int(size[1]))

    def _begin(self, world, b, episode):
        if not hasattr(world, "sims"):
            raise ValueError("MujocoFrames records the MuJoCo backend's frames: run it with backend='mujoco'")
        self._goal = np.asarray(episode.robot_goal, dtype=np.float64)

    def _frame(self, world, b):
        return world.sims[b].render(self.camera, self.size[0], self.size[1], goal=self._goal)


def video_recorder(backend: str, index: int = 0, *, camera: str = "track",
                   size: tuple[int, int] | None = None) -> _EpisodeVideo:
    """The video of episode `index` for `backend`: `MujocoFrames` (size default 640 × 480) for "mujoco",
    `Frames` (crowdzoo's 2-D frames; `camera` unused) otherwise."""
    if backend == "mujoco":
        return MujocoFrames(index, camera, (640, 480) if size is None else size)
    return Frames(index, size)

"""Per-frame render time of crowdzoo.viz.frames.render_frame (anchor: the task's target of <= 5 ms per 480x480
frame with 60 pedestrians, so that render_mode="rgb_array" does not slow a rollout down).

Run: python benchmarks/bench_viz.py
"""
import time

import numpy as np

from crowdzoo.config import DEFAULT
from crowdzoo.viz.frames import FrameData, render_frame

TARGET_MS = 5.0


def snapshot(n: int, trails: bool, seed: int = 0, length: int = 50) -> FrameData:
    rng = np.random.default_rng(seed)
    pos = rng.uniform([-8, -6], [8, 6], (n, 2))
    vel = rng.normal(0, 0.8, (n, 2))
    active = rng.random(n) > 0.1
    s = np.linspace(0, 1, length)
    trail = np.stack([-7 + 6 * s, -4 + 3 * s * s], 1)
    robot = np.array([trail[-1, 0], trail[-1, 1], 0.6])
    ht = None
    if trails:
        ht = pos[None] - vel[None] * (3 * s[::-1])[:, None, None]
        ht[:, ~active] = np.nan
    w = DEFAULT.world
    return FrameData(robot_pose=robot, robot_radius=DEFAULT.robot.radius, goal=np.array([7.0, 5.0]),
                     goal_radius=w.goal_radius, human_pos=pos, human_vel=vel, human_active=active,
                     human_radius=w.human_radius, observation_radius=w.observation_radius, trail=trail[:-1],
                     human_trails=ht, human_labels=rng.integers(-1, 4, n),
                     observed=np.linalg.norm(pos - robot[:2], axis=1) < w.observation_radius, time=12.3,
                     extent=(-10, 10, -8, 8))


def main(reps: int = 200) -> None:
    render_frame(snapshot(5, False))  # compile / load the numba kernel
    for n in (20, 60):
        for trails in (False, True):
            snap = snapshot(n, trails)
            wall, cpu = [], []
            for _ in range(reps):
                t0, c0 = time.perf_counter(), time.process_time()
                render_frame(snap, size=(480, 480))
                wall.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            print(f"render_frame 480x480, {n:2d} humans, human trails {'on ' if trails else 'off'}: "
                  f"median {1e3 * np.median(wall):.2f} ms wall ({1e3 * np.median(cpu):.2f} ms CPU)  "
                  f"[anchor: <= {TARGET_MS} ms]")


if __name__ == "__main__":
    main()

"""`crowdzoo rollout`: headless evaluation on the MuJoCo (or kinematic) backend, with an offscreen video.

Usage::

    crowdzoo rollout --backend mujoco --policy mpc --dataset synthetic --setting online --episodes 20 \\
        [--json out.json] [--video episode.mp4] [--num-envs 16] [--data-dir D]

It evaluates the policy on the first N test episodes exactly as ``crowdzoo eval`` does (same runner, same
metrics table, same ``--json`` layout: it *is* ``crowdzoo eval`` with the backend chosen), without any display.
``--video PATH.mp4|PATH.gif`` then runs the first episode once more in a single env and writes it:

* ``--backend mujoco``: MuJoCo's offscreen renderer, from the robot-tracking camera (``--camera top`` for the
  top-down one), with the robot's goal drawn as a green disc;
* ``--backend kinematic``: crowdzoo's 2-D frames (`crowdzoo.viz.frames`), as ``crowdzoo render`` draws them.

Headless rendering needs an OpenGL back end. crowdzoo picks EGL when there is no display (``MUJOCO_GL=egl``;
Debian/Ubuntu packages ``libegl1`` and ``libgl1-mesa-dri``, Mesa's software renderer when there is no GPU); set
``MUJOCO_GL=osmesa`` for OSMesa (package ``libosmesa6``). MP4 needs ``pip install imageio-ffmpeg``; GIF needs
nothing more.

This module imports neither mujoco nor the policies until the command runs, so ``crowdzoo --help`` works
without the MuJoCo extra.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

__all__ = ["register", "cmd_rollout", "record_episode"]

POLICIES = ("hicrowd", "mpc", "orca", "straight")
"""The policies the rollout command is meant for (any registered robot policy name works)."""


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``rollout`` sub-command to `crowdzoo.cli`'s parser."""
    from crowdzoo.humans import SETTINGS

    r = subparsers.add_parser(
        "rollout",
        help="headless evaluation on the MuJoCo (or kinematic) backend; metrics table, JSON, offscreen video",
        description=__doc__.split("\n\n")[0],
    )
    r.add_argument("--backend", default="mujoco", choices=["mujoco", "kinematic"])
    r.add_argument("--policy", default="mpc", help=f"robot policy ({', '.join(POLICIES)}, or any registered one)")
    r.add_argument("--dataset", default="synthetic", choices=["synthetic", "eth_ucy"])
    r.add_argument("--setting", default="online", choices=sorted(SETTINGS),
                   help="online: ORCA pedestrians that react; offline: replayed tracks")
    r.add_argument("--data-dir", default=None, help="ETH-UCY folder (else $CROWDZOO_DATA)")
    r.add_argument("--episodes", type=int, default=None, help="first N test episodes (default: all)")
    r.add_argument("--num-envs", type=int, default=16, help="episodes run side by side")
    r.add_argument("--json", default=None, help="write metrics and per-episode records here (crowdzoo eval's layout)")
    r.add_argument("--video", default=None, help="write the first episode here (.mp4 or .gif)")
    r.add_argument("--camera", default="track", choices=["track", "top"], help="MuJoCo camera of the video")
    r.add_argument("--size", type=int, nargs=2, default=(640, 480), metavar=("W", "H"), help="video size (pixels)")
    r.add_argument("--fps", type=int, default=10, help="video frame rate (10 = real time)")
    r.add_argument("--checkpoint", default=None, help="policy weights (learned policies)")
    from crowdzoo.cli import _add_robot

    _add_robot(r)
    r.add_argument("--seed", type=int, default=0, help="seed of stochastic policies")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_rollout)
    return r


def cmd_rollout(args) -> int:
    """Run ``crowdzoo eval`` with ``args.backend``, then write ``args.video`` if asked."""
    from crowdzoo.cli import _config, _episodes, _policy_kwargs, cmd_eval
    from crowdzoo.humans import SETTINGS
    from crowdzoo.policies.base import make_policy
    from crowdzoo.viz.video import VIDEO_FORMATS

    if args.video is not None and Path(args.video).suffix.lower() not in VIDEO_FORMATS:
        raise ValueError(f"--video {args.video!r}: the file must end in one of {list(VIDEO_FORMATS)}")
    if args.episodes is not None and args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    rc = cmd_eval(args)
    if rc or args.video is None:
        return rc
    from crowdzoo.viz.video import write_video

    episode = _episodes(args)[0]
    policy = make_policy(args.policy, **_policy_kwargs(args))
    frames, outcome = record_episode(
        policy, episode, human_policy=SETTINGS[args.setting], backend=args.backend, config=_config(args),
        camera=args.camera, width=args.size[0], height=args.size[1],
    )
    write_video(frames, args.video, fps=args.fps)
    print(f"wrote {args.video}: {episode.name}, {len(frames)} frames, {outcome} ({args.backend})")
    return 0


def record_episode(
    policy,
    episode,
    *,
    human_policy: str = "orca",
    backend: str = "mujoco",
    config=None,
    camera: str = "track",
    width: int = 640,
    height: int = 480,
    max_frames: int | None = None,
) -> tuple[list[np.ndarray], str]:
    """Run `policy` on one episode in a single env and render every step.

    Args:
        policy: a robot policy (`crowdzoo.policies.base.RobotPolicy`); it is reset for env 0.
        episode: the `Episode` to run.
        human_policy: "orca" (online) or "replay" (offline).
        backend: "mujoco" (MuJoCo offscreen frames from `camera`, goal drawn) or "kinematic" (crowdzoo's 2-D
            frames; `camera`, `width` and `height` are then unused).
        config: constants (default `crowdzoo.config.DEFAULT`).
        camera: "track" (follows the robot) or "top".
        width, height: MuJoCo frame size in pixels.
        max_frames: stop after this many frames (default: the whole episode).

    Returns:
        The frames, each (height, width, 3) uint8 (one before the first step, one after each), and the
        outcome: "success", "collision", "timeout", or "cut" when `max_frames` ended it first.
    """
    import crowdzoo
    from crowdzoo.config import DEFAULT

    config = config or DEFAULT
    env = crowdzoo.parallel_env(
        episodes=[episode], human_policy=human_policy, backend=backend, config=config,
        max_humans_observed=config.world.max_humans_observed, max_humans=max(200, episode.num_humans),
        render_mode="rgb_array" if backend == "kinematic" else None,
    )
    if backend == "mujoco":
        goal = np.asarray(episode.robot_goal, dtype=np.float64)

        def frame():
            return env.world.sims[0].render(camera, width, height, goal=goal)
    else:
        frame = env.render
    obs, _ = env.reset(options={"episode": 0})
    policy.reset(np.arange(1))
    frames = [frame()]
    info: dict = {}
    outcome = "cut"
    while env.agents and (max_frames is None or len(frames) < max_frames):
        action = np.asarray(policy.act(obs["robot_0"][None]), dtype=np.float64)[0]
        obs, _, _, _, infos = env.step({"robot_0": action})
        info = infos.get("robot_0", info)
        frames.append(frame())
    if not env.agents:
        outcome = "collision" if info.get("collision") else ("success" if info.get("goal") else "timeout")
    if backend == "mujoco":
        env.world.close()
    env.close()
    return frames, outcome

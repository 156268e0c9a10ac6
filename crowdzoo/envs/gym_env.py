"""The robot's side of the crowd world as a single-agent `gymnasium.Env`, registered as ``crowdzoo/Crowd-v0``.

    import gymnasium as gym
    import crowdzoo  # registers the ids

    env = gym.make("crowdzoo/Crowd-v0", dataset="synthetic", setting="online", backend="kinematic")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

(``gym.make("crowdzoo:crowdzoo/Crowd-v0", ...)`` imports crowdzoo itself.) It is B = 1 of the same world as
`crowdzoo.parallel_env` and `crowdzoo.vector_env`: it drives a `CrowdParallelEnv` with the robot's action only,
so every pedestrian follows the built-in behaviour of the setting.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import gymnasium as gym

from crowdzoo.envs.crowd_env import ROBOT, CrowdParallelEnv
from crowdzoo.envs.options import EnvOptions
from crowdzoo.humans import SETTINGS

ENV_ID = "crowdzoo/Crowd-v0"
"""The registered Gymnasium id of `CrowdGymEnv` (a new version gets a new id when the observation changes)."""


class CrowdGymEnv(gym.Env):
    """The robot navigating through a crowd, as a single-agent Gymnasium env.

    ## Description
    The robot (a unicycle) must reach its goal through a crowd of pedestrians, who follow HiCrowd's `setting`:
    "online" (ORCA: they react to each other and to the robot) or "offline" (they replay their recorded tracks).
    Episodes come from the synthetic two-flow dataset, from ETH-UCY or from a map scenario (corridor, doorway,
    junction, room; `crowdzoo.scenarios.maps`). This is the robot agent of
    `crowdzoo.parallel_env` (`CrowdParallelEnv`, which `parallel_env` exposes) with the pedestrians left to their
    behaviour; with the same seed it meets the same episodes and sees the same observations.

    ## Action Space
    Box([0, −3.14], [1, 3.14]) float32: (v m/s, ω rad/s). Out-of-range values are clipped to the limits; NaN,
    inf or a wrong shape raises ValueError.

    ## Observation Space
    Box(6 + 5K) float32 (K = `max_humans_observed`, 10): speed, turn rate, heading (cos, sin), the goal in the
    robot frame, then the K nearest pedestrians within r_obs as (p, v) in the robot frame and a mask
    (`crowdzoo.core.observation`). Finite bounds where the quantity is bounded
    (`crowdzoo.envs.crowd_env.robot_observation_space`): v in [v_min, v_max], ω in [−ω_max, ω_max], cos/sin in
    [−1, 1], pedestrian positions in [−r_obs, r_obs], mask in [0, 1]; the goal and the pedestrians' velocities
    are unbounded (Gymnasium's `check_env` warns about those entries). On the map datasets the range scan
    follows: Box(6 + 5K + S), S = `WorldConfig.scan_beams` (72) ranges in [0, r_obs] m.

    ## Rewards
    λ_d · goal progress (m) per step, plus `RewardConfig.goal_reward` on reaching the goal and
    `RewardConfig.collision_penalty` on a collision.

    ## Starting State
    `reset(seed=s)` seeds `np_random`, which draws the episode from the set (`dataset`, `split`);
    `reset(options={"episode": i})` starts episode i. The robot starts at the episode's start facing the goal,
    at rest.

    ## Episode End
    *Terminated* on reaching the goal or on a collision (centre distance < d_c = 0.5 m; with
    `backend="mujoco"`, a robot–pedestrian contact, with `contact_force` (N) and `contact_humans` in `info`).
    *Truncated* at the episode's time limit (3× the straight-line time), so the env needs no TimeLimit wrapper.
    On a map, the robot's disc touching an obstacle edge is a collision too.
    `info` is the robot's info of `crowdzoo.parallel_env`: `collision`, `collision_with`, `goal`, `timeout`,
    `speed`, `time`,
    `episode_id`, `episode_index`, per step `path_length` and `min_distance`, over the episode so far
    `episode_path_length` and `episode_min_distance` (no `episode` key: Gymnasium's `RecordEpisodeStatistics` and
    SB3's `Monitor` write theirs there).

    ## Arguments
    `gymnasium.make("crowdzoo/Crowd-v0", **kwargs)` or `CrowdGymEnv(**kwargs)`: `setting="online"` ("online" or
    "offline", `crowdzoo.humans.SETTINGS`), `render_mode=None` ("rgb_array": (H, W, 3) uint8 frames; "human": a
    matplotlib window), and the options of `crowdzoo.parallel_env` except `human_policy` (given by `setting`):
    `dataset="synthetic"`, `backend="kinematic"`, `split="train"`, `max_humans_observed=10`, `max_humans=200`,
    `data_dir=None`, `episodes=None`, `config=crowdzoo.config.DEFAULT`. The env pickles with the standard
    library (both backends).

    ## Version History
    - v0: initial release (the robot of `crowdzoo_v1`).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": CrowdParallelEnv.metadata["render_fps"]}

    def __init__(self, *, setting: str = "online", render_mode: str | None = None, **options: Any):
        if "human_policy" in options:
            raise TypeError(f"pass setting= (one of {sorted(SETTINGS)}), not human_policy=, to {type(self).__name__}")
        if setting not in SETTINGS:
            raise ValueError(f"unknown setting {setting!r}; valid settings are {sorted(SETTINGS)}")
        valid = sorted({"setting"} | {f.name for f in fields(EnvOptions)} - {"human_policy"})
        unknown = sorted(set(options) - set(valid))
        if unknown:  # also in Python's words, on which TorchRL's GymEnv drops its `frameskip` and retries
            raise TypeError(f"{type(self).__name__}.__init__() got an unexpected keyword argument {unknown[0]!r}: "
                            f"unknown option(s) {unknown}; valid options are {valid}")
        self.setting = setting
        """HiCrowd's setting: "online" (ORCA pedestrians) or "offline" (replayed tracks)."""
        self.parallel_env = CrowdParallelEnv(human_policy=SETTINGS[setting], render_mode=render_mode, **options)
        """The `CrowdParallelEnv` this env drives (its `world`, `episode`, `config`)."""
        self.render_mode = render_mode
        self.observation_space = self.parallel_env.observation_space(ROBOT)
        self.action_space = self.parallel_env.action_space(ROBOT)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        if "episode" not in options:
            options["episode"] = int(self.np_random.integers(len(self.parallel_env.episodes)))
        obs, infos = self.parallel_env.reset(options=options)
        return obs[ROBOT], infos[ROBOT]

    def step(self, action):
        obs, rewards, terms, truncs, infos = self.parallel_env.step({ROBOT: action})
        return obs[ROBOT], rewards[ROBOT], terms[ROBOT], truncs[ROBOT], infos[ROBOT]

    def render(self):
        return self.parallel_env.render()

    def close(self):
        self.parallel_env.close()

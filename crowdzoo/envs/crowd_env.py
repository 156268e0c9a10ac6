"""The PettingZoo crowd world: the robot and every pedestrian are agents."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from crowdzoo.core.observation import observation_dim
from crowdzoo.envs.options import EnvOptions

ROBOT = "robot_0"
HUMAN_OBS_DIM = 11


def human_agent(k: int) -> str:
    return f"human_{k}"


def navigation_reward(events, reward_cfg) -> np.ndarray:
    """The robot's reward per step: λ_d · progress (m) + r_goal, where r_goal is `goal_reward` on reaching the
    goal and `collision_penalty` on a collision. Shape: (B,)."""
    return (
        reward_cfg.lambda_dist * events.progress
        + reward_cfg.goal_reward * events.goal
        + reward_cfg.collision_penalty * events.collision
    )


def check_action(agent: str, action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """The action as a float64 array, or a ValueError naming the agent (wrong shape, NaN, inf)."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action for {agent} is not numeric: {action!r}") from exc
    if a.shape != shape:
        raise ValueError(f"action for {agent} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action for {agent} holds NaN or inf: {a.tolist()}")
    return a


class CrowdParallelEnv(ParallelEnv):
    """A robot navigating through a crowd, in which every pedestrian is an agent.

    ## Description
    The robot (`robot_0`, a unicycle) must reach its goal through a crowd of pedestrians (`human_<k>`, one per
    pedestrian of the episode). Episodes come from the synthetic two-flow dataset or from ETH-UCY. Pedestrians
    follow ORCA (`human_policy="orca"`, the online setting: they react to each other and to the robot) or replay
    their tracks (`"replay"`, the offline setting). A pedestrian that is given no action follows that built-in
    behaviour, so `env.step({"robot_0": a})` is a valid step.

    ## Action Space
    - `robot_0`: Box([0, −3.14], [1, 3.14]): (v m/s, ω rad/s). Out-of-range values are clipped to the limits.
    - `human_<k>`: Box(−v_max, v_max, (2,)): a preferred velocity (m/s, world frame). With ORCA it replaces the
      pedestrian's preferred velocity for that step (ORCA still avoids collisions); with replay it overrides the
      replay for that step (the pedestrian moves by action·dt, then returns to its track). An action given to a
      pedestrian that is not in the scene (not entered yet) is ignored.
    A NaN, inf or wrongly shaped action raises ValueError naming the agent.

    ## Observation Space
    - `robot_0`: Box of length 6 + 5K, float32: speed, turn rate, heading (cos, sin), the goal in the robot
      frame, then the K nearest pedestrians within r_obs as (p, v) in the robot frame and a mask
      (`crowdzoo.core.observation` documents the layout; padding is zero with mask 0).
    - `human_<k>`: Box of length 11, float32, world frame: own position (2), velocity (2), destination (2), robot
      position relative to it (2), robot velocity (2), and 1.0 when in the scene, else 0.0.

    ## Rewards
    `robot_0`: λ_d · goal progress (m) per step, plus `RewardConfig.goal_reward` on the goal and
    `RewardConfig.collision_penalty` on a collision. Pedestrians: 0. (HiCrowd's decision-level reward with the
    crowd-following term lives in `crowdzoo.envs.hicrowd`.)

    ## Starting State
    `reset(seed=s)` draws an episode from the set (`dataset`, `split`) with a generator seeded by s;
    `reset(options={"episode": i})` starts episode i. The robot starts at the episode's start facing the goal,
    at rest; pedestrians start where their tracks start.

    ## Episode End
    The robot *terminates* on reaching the goal or on a collision (centre distance < d_c = 0.5 m; with
    `backend="mujoco"`, a robot–pedestrian contact, reported in `info` as `contact_force` (N) and
    `contact_humans`); a collision ends the episode, unlike the public HiCrowd code. It is *truncated* at the time limit (3× the straight-line
    time). When the robot is done every remaining pedestrian is truncated and `agents` empties. A pedestrian that
    leaves the scene earlier (end of its track, or arrival at its destination under ORCA) terminates.
    `infos["robot_0"]` carries what the metrics need: `collision`, `goal`, `timeout`, `min_distance`,
    `path_length`, `speed`, `time`, `episode`.

    ## Arguments
    `crowdzoo.parallel_env(**options)`; options (see `crowdzoo.envs.options.EnvOptions`):
    `dataset="synthetic"`, `human_policy="orca"`, `backend="kinematic"`, `max_humans_observed=10`,
    `max_humans=200` (the capacity of `possible_agents`), `render_mode=None`, `split="train"`, `data_dir=None`, `episodes=None`, `config=crowdzoo.config.DEFAULT`.
    An unknown option raises TypeError listing the valid ones.

    ## Version History
    - v0: initial release.
    """

    metadata = {"name": "crowdzoo_v0", "render_modes": ["rgb_array", "human"], "render_fps": 10, "is_parallelizable": True}

    def __init__(self, **options: Any):
        self.options = EnvOptions.from_kwargs(options)
        self.render_mode = self.options.render_mode
        self.config = self.options.resolved_config
        self._episodes = self.options.episode_set()
        self.world = self.options.make_world(1)
        self._rng = np.random.default_rng()
        self.possible_agents = [ROBOT] + [human_agent(k) for k in range(self.options.max_humans)]
        self.agents = []
        self._trail: list[np.ndarray] = []
        self._human_trail: list[np.ndarray] = []
        self._fig = None
        K = self.config.world.max_humans_observed
        r = self.config.robot
        self._robot_obs_space = spaces.Box(-np.inf, np.inf, (observation_dim(K),), np.float32)
        self._robot_act_space = spaces.Box(
            np.array([r.v_min, -r.omega_max], np.float32), np.array([r.v_max, r.omega_max], np.float32)
        )
        vh = max(self.config.orca.max_speed, self.config.orca.eth_ucy_max_speed)
        self._human_obs_space = spaces.Box(-np.inf, np.inf, (HUMAN_OBS_DIM,), np.float32)
        self._human_act_space = spaces.Box(-vh, vh, (2,), np.float32)

    # ------------------------------------------------------------------ spaces
    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Space:
        return self._robot_obs_space if agent == ROBOT else self._human_obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Space:
        return self._robot_act_space if agent == ROBOT else self._human_act_space

    # ------------------------------------------------------------------ api
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = options or {}
        if "episode" in options:
            index = int(options["episode"])
            if not 0 <= index < len(self._episodes):
                raise ValueError(f"episode index {index} out of range [0, {len(self._episodes)})")
        else:
            index = int(self._rng.integers(len(self._episodes)))
        self.episode = self._episodes[index]
        n = self.episode.num_humans
        if n > self.options.max_humans:
            raise ValueError(f"episode {self.episode.name!r} has {n} pedestrians, more than max_humans="
                             f"{self.options.max_humans}; pass a larger max_humans")
        self.world.reset([self.episode])
        self.agents = [ROBOT] + [human_agent(k) for k in range(n)]
        self._human_index = {human_agent(k): k for k in range(n)}
        self._entered = self.world.human_active[0, :n].copy()
        self._trail = [self.world.robot_pose[0, :2].copy()]
        self._human_trail = [np.where(self.world.human_active[0, :n, None], self.world.human_pos[0, :n], np.nan)]
        obs = self._observations()
        infos = {a: {} for a in self.agents}
        infos[ROBOT] = self._robot_info(None)
        return obs, infos

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        unknown = sorted(set(actions) - set(self.agents))
        if unknown:
            raise ValueError(f"actions given for agents not in the episode: {unknown}")
        w = self.world
        robot_action = np.zeros((1, 2))
        if ROBOT in actions and actions[ROBOT] is not None:
            robot_action[0] = check_action(ROBOT, actions[ROBOT], (2,))
        pref = override = None
        human_actions = [(a, u) for a, u in actions.items() if a != ROBOT and u is not None]
        if human_actions:
            pref = np.zeros((1, w.N, 2))
            override = np.zeros((1, w.N), bool)
            for agent, u in human_actions:
                k = self._human_index[agent]
                pref[0, k] = check_action(agent, u, (2,))
                override[0, k] = True
        events = w.step(robot_action, pref, override)
        n = self.episode.num_humans
        self._trail.append(w.robot_pose[0, :2].copy())
        self._human_trail.append(np.where(w.human_active[0, :n, None], w.human_pos[0, :n], np.nan))

        done = bool(events.done[0])
        reward = float(navigation_reward(events, self.config.reward)[0])
        obs = self._observations()
        rewards = {a: 0.0 for a in self.agents}
        rewards[ROBOT] = reward
        terminations = {a: False for a in self.agents}
        truncations = {a: False for a in self.agents}
        infos = {a: {} for a in self.agents}
        infos[ROBOT] = self._robot_info(events)
        terminations[ROBOT] = bool(events.terminated[0])
        truncations[ROBOT] = bool(events.timeout[0])
        active = w.human_active[0, :n]
        self._entered |= active
        for agent in self.agents[1:]:
            k = self._human_index[agent]
            if done:
                truncations[agent] = True
            elif self._entered[k] and not active[k]:
                terminations[agent] = True  # left the scene
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    # ------------------------------------------------------------------ helpers
    def _observations(self) -> dict[str, np.ndarray]:
        w = self.world
        robot_obs, self._observed_index = w.observe()
        obs = {ROBOT: robot_obs[0]}
        n = self.episode.num_humans
        if n:
            rp = w.robot_pose[0, :2]
            rv = w.robot_velocity()[0]
            h = np.zeros((n, HUMAN_OBS_DIM), np.float32)
            h[:, 0:2] = w.human_pos[0, :n]
            h[:, 2:4] = w.human_vel[0, :n]
            h[:, 4:6] = w.human_goal[0, :n]
            h[:, 6:8] = rp - w.human_pos[0, :n]
            h[:, 8:10] = rv
            h[:, 10] = w.human_active[0, :n]
            for agent in self.agents[1:]:
                obs[agent] = h[self._human_index[agent]]
        return obs

    def _robot_info(self, events) -> dict[str, Any]:
        w = self.world
        info = {
            "episode": self.episode.name,
            "time": float(w.t[0] * self.config.world.dt),
            "speed": float(w.robot_control[0, 0]),
            "min_distance": float(w.min_human_distance()[0]),
            "collision": False,
            "goal": False,
            "timeout": False,
            "path_length": 0.0,
        }
        if hasattr(w, "contact_info"):  # physics backend: the contact behind a collision
            info.update(w.contact_info(0))
        if events is not None:
            info.update(
                collision=bool(events.collision[0]),
                goal=bool(events.goal[0]),
                timeout=bool(events.timeout[0]),
                path_length=float(events.path_length[0]),
                min_distance=float(events.min_distance[0]),
            )
        return info

    def frame_data(self):
        """The current state as `crowdzoo.viz.frames.FrameData` (for pictures)."""
        from crowdzoo.viz.frames import FrameData

        w = self.world
        n = self.episode.num_humans
        cfg = self.config
        observed = np.zeros(n, bool)
        idx = self._observed_index[0]
        observed[idx[idx >= 0]] = True
        return FrameData(
            robot_pose=w.robot_pose[0].copy(),
            robot_radius=cfg.robot.radius,
            goal=w.robot_goal[0].copy(),
            goal_radius=cfg.world.goal_radius,
            human_pos=w.human_pos[0, :n].copy(),
            human_vel=w.human_vel[0, :n].copy(),
            human_active=w.human_active[0, :n].copy(),
            human_radius=cfg.world.human_radius,
            observation_radius=cfg.world.observation_radius,
            trail=np.array(self._trail),
            human_trails=np.array(self._human_trail),
            observed=observed,
            time=float(w.t[0] * cfg.world.dt),
            extent=episode_extent(self.episode),
        )

    def render(self):
        if self.render_mode is None:
            return None
        from crowdzoo.viz.frames import render_frame

        frame = render_frame(self.frame_data())
        if self.render_mode == "rgb_array":
            return frame
        import matplotlib

        if matplotlib.get_backend().lower() == "agg":
            return None  # no display: nothing to show
        import matplotlib.pyplot as plt

        if self._fig is None:
            self._fig, ax = plt.subplots()
            self._img = ax.imshow(frame)
            ax.axis("off")
        else:
            self._img.set_data(frame)
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self):
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None


def episode_extent(episode, margin: float = 1.0) -> tuple[float, float, float, float]:
    """A fixed drawing window for an episode: the robot's start and goal, and the pedestrians near them."""
    pts = [np.asarray(episode.robot_start), np.asarray(episode.robot_goal)]
    lo = np.minimum(*pts) - 6.0
    hi = np.maximum(*pts) + 6.0
    act = episode.human_active[: episode.max_steps + 1]
    if act.any():
        hp = episode.human_positions[: episode.max_steps + 1][act]
        inside = np.all((hp >= lo) & (hp <= hi), axis=1)
        if inside.any():
            lo = np.minimum(lo + 5.0, hp[inside].min(axis=0))
            hi = np.maximum(hi - 5.0, hp[inside].max(axis=0))
    lo, hi = lo - margin, hi + margin
    c, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
    return (c[0] - half, c[0] + half, c[1] - half, c[1] + half)

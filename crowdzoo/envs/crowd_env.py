"""The PettingZoo crowd world: the robot and every pedestrian in the scene are agents."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from crowdzoo.core.observation import HUMAN_DIM, ROBOT_DIM, human_observation_rows, observation_dim
from crowdzoo.envs.options import EnvOptions

ROBOT = "robot_0"
HUMAN_OBS_DIM = 11
"""Length of a pedestrian agent's observation (`CrowdParallelEnv`, Observation Space)."""
STATE_ROBOT_DIM = 8
"""Robot part of `CrowdParallelEnv.state()`: x, y (m), cos θ, sin θ, v (m/s), ω (rad/s), goal x, y (m)."""
STATE_HUMAN_DIM = 7
"""Per pedestrian slot of `CrowdParallelEnv.state()`: x, y (m), v_x, v_y (m/s), destination x, y (m), in scene."""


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


def collision_with(events, b: int) -> str | None:
    """What env b's robot collided with at this step: "human", "obstacle" (the robot's disc on an edge) or None;
    "human" when both happened."""
    if not events.collision[b]:
        return None
    return "human" if events.collision_human[b] else "obstacle"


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


# ---------------------------------------------------------------------------------------------------------- spaces
def _speed_bounds(robot) -> tuple[float, float]:
    """Range of the robot's forward speed v (m/s) as observed: the limits, and 0 (at rest after a reset)."""
    return min(robot.v_min, 0.0), max(robot.v_max, 0.0)


def uses_scan(options) -> bool:
    """Whether an env with these `EnvOptions` observes the range scan: its dataset has maps
    (`crowdzoo.scenarios.MAP_DATASETS`), or with explicit `episodes`, the first of them has a map."""
    from crowdzoo.scenarios import has_map

    if options.episodes is not None:
        eps = options.episodes
        return bool(len(eps)) and bool(len(getattr(eps[0], "obstacles", ())))
    return has_map(options.dataset)


def robot_observation_space(config, scan: bool = False) -> spaces.Box:
    """The robot's observation Box (layout of `crowdzoo.core.observation`), float32, length 6 + 5K, and with
    `scan` (map datasets) 6 + 5K + S, the S = `WorldConfig.scan_beams` ranges in [0, r_obs] m.

    Finite where the quantity is bounded: v in [v_min, v_max] m/s (and 0), ω in [−ω_max, ω_max] rad/s, cos θ and
    sin θ in [−1, 1], each pedestrian slot's robot-frame position in [−r_obs, r_obs] m (only pedestrians within
    r_obs are observed; padding is 0), the mask in [0, 1]. Unbounded: the goal (m, robot frame) and the
    pedestrians' velocities (m/s; recorded tracks bound them by nothing).
    """
    K = config.world.max_humans_observed
    r, ro = config.robot, config.world.observation_radius
    S = config.world.scan_beams if scan else 0
    D = observation_dim(K, S)
    low = np.full(D, -np.inf, np.float32)
    high = np.full(D, np.inf, np.float32)
    v_lo, v_hi = _speed_bounds(r)
    low[:4] = (v_lo, -r.omega_max, -1.0, -1.0)
    high[:4] = (v_hi, r.omega_max, 1.0, 1.0)
    pos = (ROBOT_DIM + HUMAN_DIM * np.arange(K)[:, None] + np.arange(2)).ravel()  # p_x, p_y of every slot
    low[pos], high[pos] = -ro, ro
    end = ROBOT_DIM + (HUMAN_DIM + 1) * K
    low[ROBOT_DIM + HUMAN_DIM * K : end], high[ROBOT_DIM + HUMAN_DIM * K : end] = 0.0, 1.0
    low[end:], high[end:] = 0.0, ro
    return spaces.Box(low, high, dtype=np.float32)


def robot_action_space(config) -> spaces.Box:
    """Box([v_min, −ω_max], [v_max, ω_max]) float32: (v m/s, ω rad/s)."""
    r = config.robot
    return spaces.Box(np.array([r.v_min, -r.omega_max], np.float32), np.array([r.v_max, r.omega_max], np.float32))


def human_observation_space(config) -> spaces.Box:
    """A pedestrian agent's observation Box (11,) float32: unbounded positions and velocities (world frame), the
    robot's velocity within its speed limit per axis, the in-scene flag in [0, 1]."""
    low = np.full(HUMAN_OBS_DIM, -np.inf, np.float32)
    high = np.full(HUMAN_OBS_DIM, np.inf, np.float32)
    vr = max(abs(b) for b in _speed_bounds(config.robot))
    low[8:10], high[8:10] = -vr, vr
    low[10], high[10] = 0.0, 1.0
    return spaces.Box(low, high, dtype=np.float32)


def human_action_space(config) -> spaces.Box:
    """Box(−v_h, v_h, (2,)) float32: a preferred velocity (m/s, world frame), v_h the largest ORCA speed."""
    vh = max(config.orca.max_speed, config.orca.eth_ucy_max_speed)
    return spaces.Box(-vh, vh, (2,), np.float32)


def state_space(config, max_humans: int) -> spaces.Box:
    """`CrowdParallelEnv.state()`'s Box, float32, length 8 + 7·max_humans (`STATE_ROBOT_DIM`, `STATE_HUMAN_DIM`)."""
    D = STATE_ROBOT_DIM + STATE_HUMAN_DIM * max_humans
    low = np.full(D, -np.inf, np.float32)
    high = np.full(D, np.inf, np.float32)
    v_lo, v_hi = _speed_bounds(config.robot)
    low[2:6] = (-1.0, -1.0, v_lo, -config.robot.omega_max)
    high[2:6] = (1.0, 1.0, v_hi, config.robot.omega_max)
    flags = STATE_ROBOT_DIM + STATE_HUMAN_DIM * np.arange(max_humans) + STATE_HUMAN_DIM - 1
    low[flags], high[flags] = 0.0, 1.0
    return spaces.Box(low, high, dtype=np.float32)


class CrowdParallelEnv(ParallelEnv):
    """A robot navigating through a crowd, in which every pedestrian in the scene is an agent.

    ## Description
    The robot (`robot_0`, a unicycle) must reach its goal through a crowd of pedestrians (`human_<k>`, pedestrian
    k of the episode). Episodes come from the synthetic two-flow dataset, from ETH-UCY, or from a map scenario
    (`corridor`, `doorway`, `junction`, `room`: static obstacles, `crowdzoo.scenarios.maps`). Pedestrians follow ORCA
    (`human_policy="orca"`, HiCrowd's online setting: they react to each other and to the robot) or replay their
    tracks (`"replay"`, the offline setting). A pedestrian that is given no action follows that built-in
    behaviour, so `env.step({"robot_0": a})` is a valid step.

    Agents. `possible_agents` is the capacity: `robot_0` and `human_0` … `human_{max_humans−1}`. `agents` holds
    the robot and the pedestrians in the scene now: a pedestrian joins `agents` at the step it enters (its first
    observation comes in that step's dicts, with reward 0 and no termination) and leaves when it exits, never
    to come back. `observation_spaces` / `action_spaces` map every possible agent to its space (one space
    object for the robot, one shared by all pedestrians), and `observation_space(a)` / `action_space(a)` read
    them; an agent that is not a possible agent raises KeyError. `observe(a)` answers for every possible agent
    (an absent one observes zeros), and so does the AEC form's `observe` (`crowdzoo.env`, `CrowdAECEnv`).
    `state()` is the global state (`state_space`).

    ## Action Space
    - `robot_0`: Box([0, −3.14], [1, 3.14]): (v m/s, ω rad/s). Out-of-range values are clipped to the limits.
    - `human_<k>`: Box(−v_max, v_max, (2,)): a preferred velocity (m/s, world frame). With ORCA it replaces the
      pedestrian's preferred velocity for that step (ORCA still avoids collisions); with replay it overrides the
      replay for that step (the pedestrian moves by action·dt, then returns to its track).
    Actions for possible agents that are not in `agents` (not entered yet, already gone) are ignored, as
    PettingZoo's `aec_to_parallel` ignores them, so a learner may send every possible agent's action. A NaN, inf
    or wrongly shaped action for an agent in `agents`, or an action for a name that is not a possible agent,
    raises ValueError naming it (and the env does not step).

    ## Observation Space
    - `robot_0`: Box of length 6 + 5K, float32: speed, turn rate, heading (cos, sin), the goal in the robot
      frame, then the K nearest pedestrians within r_obs as (p, v) in the robot frame and a mask
      (`crowdzoo.core.observation` documents the layout; padding is zero with mask 0). Bounds
      (`robot_observation_space`): v in [v_min, v_max], ω in [−ω_max, ω_max], cos/sin in [−1, 1], pedestrian
      positions in [−r_obs, r_obs], mask in [0, 1]; goal and pedestrian velocities unbounded. On the map
      datasets (corridor, doorway, junction, room) the range scan follows: length 6 + 5K + S, S =
      `WorldConfig.scan_beams` (72) ranges in [0, r_obs] m, beam k at 2πk/S from the heading; the obstacle-free
      datasets have none, so their observation is unchanged.
    - `human_<k>`: Box of length 11, float32, world frame: own position (2), velocity (2), destination (2), robot
      position relative to it (2), robot velocity (2, within ±v_max), and 1.0 when in the scene, else 0.0
      (the observation of its exit step has 0.0; an absent pedestrian observes zeros).
    - `state()`: Box of length 8 + 7·max_humans, float32, world frame: robot x, y (m), cos θ, sin θ, v (m/s),
      ω (rad/s), goal x, y (m); then per pedestrian slot k: x, y (m), v_x, v_y (m/s), destination x, y (m), 1.0
      when in the scene (a slot not in the scene is all zeros).

    ## Rewards
    `robot_0`: λ_d · goal progress (m) per step, plus `RewardConfig.goal_reward` on the goal and
    `RewardConfig.collision_penalty` on a collision. Pedestrians: 0. (HiCrowd's decision-level reward with the
    crowd-following term lives in `crowdzoo.envs.hicrowd`.)

    ## Starting State
    `reset(seed=s)` draws an episode from the set (`dataset`, `split`) with a generator seeded by s;
    `reset(options={"episode": i})` starts episode i. The robot starts at the episode's start facing the goal,
    at rest; pedestrians start where their tracks start, and `agents` holds those in the scene at t = 0.

    ## Episode End
    The robot *terminates* on reaching the goal or on a collision (centre distance < d_c = 0.5 m; with
    `backend="mujoco"`, a robot–pedestrian contact, reported in `info` as `contact_force` (N) and
    `contact_humans`) or, on a map, the robot's disc touching an obstacle edge; a collision ends the episode,
    unlike the public HiCrowd code. It is *truncated* at the
    time limit (3× the straight-line time). When the robot is done, every pedestrian in the scene ends with the
    robot's flags (terminated with it on goal or collision, truncated with it at the time limit), so all agents
    of the last step agree, and `agents` empties. A pedestrian that leaves the scene earlier (end of its track,
    or arrival at its destination under ORCA) terminates.
    `infos["robot_0"]` carries what the metrics need: `collision`, `collision_with` ("human", "obstacle" or None;
    "human" when both at one step), `goal`, `timeout`, `speed` (m/s), `time` (s),
    `episode_id` (the episode's name, a str) and `episode_index` (its index in the set); per step,
    `path_length` (m travelled in the step) and `min_distance` (m, robot–pedestrian centre distance after the
    step, inf with nobody in the scene); over the episode so far, `episode_path_length` (m, the sum of the
    steps') and `episode_min_distance` (m, the smallest since the reset, the reset state included). At the
    episode's end the `episode_*` values are `crowdzoo eval`'s PL and MP of the episode, bit for bit.

    ## Arguments
    `crowdzoo.parallel_env(**options)`; options (see `crowdzoo.envs.options.EnvOptions`):
    `dataset="synthetic"`, `human_policy="orca"`, `backend="kinematic"`, `max_humans_observed=10`,
    `max_humans=200` (the capacity of `possible_agents`), `render_mode=None`, `split="train"`, `data_dir=None`,
    `episodes=None`, `config=crowdzoo.config.DEFAULT`. An unknown option raises TypeError listing the valid ones.
    The env pickles with the standard library (both backends), and a copy goes on as the original would.

    ## Version History
    - v1: pedestrians are in `agents` only while in the scene (they join when they enter); actions for absent
      possible agents are ignored; at the robot's end the pedestrians share its terminated/truncated flags;
      `observation_spaces`, `action_spaces`, `state()`, `state_space`, `observe()`; finite observation bounds;
      `observation_space` of a name that is not a possible agent raises KeyError; the robot's info key
      `episode` is now `episode_id` (`episode` is reserved by Gymnasium's and SB3's episode statistics), with
      `episode_index`, `episode_path_length` and `episode_min_distance` added; the env pickles (MuJoCo too) and
      no cache keeps it alive. Rewards, the robot's observations and the dynamics are unchanged. Later, without
      a version change for the existing datasets: the map datasets (range scan appended to the robot's
      observation, obstacle collisions) and the robot info's `collision_with`.
    - v0: initial release.
    """

    metadata = {"name": "crowdzoo_v1", "render_modes": ["rgb_array", "human"], "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, **options: Any):
        self.options = EnvOptions.from_kwargs(options)
        self.render_mode = self.options.render_mode
        self.config = self.options.resolved_config
        self._episodes = self.options.episode_set()
        self.world = self.options.make_world(1)
        self.scan = uses_scan(self.options)
        """Whether the robot observes the range scan (the map datasets; `uses_scan`)."""
        self.world.scan = self.scan
        self._rng = np.random.default_rng()
        self.possible_agents = [ROBOT] + [human_agent(k) for k in range(self.options.max_humans)]
        self._slot = {a: i - 1 for i, a in enumerate(self.possible_agents)}  # robot_0: -1, human_k: k
        robot_obs, robot_act = robot_observation_space(self.config, self.scan), robot_action_space(self.config)
        human_obs, human_act = human_observation_space(self.config), human_action_space(self.config)
        self.observation_spaces = {a: human_obs for a in self.possible_agents[1:]}
        self.observation_spaces[ROBOT] = robot_obs
        self.action_spaces = {a: human_act for a in self.possible_agents[1:]}
        self.action_spaces[ROBOT] = robot_act
        self.state_space = state_space(self.config, self.options.max_humans)
        self.agents = []
        self.episode = None
        self.episode_index = -1
        self._trail: list[np.ndarray] = []
        self._human_trail: list[np.ndarray] = []
        self._fig = None

    @property
    def episodes(self):
        """The episode set `reset` draws from (a sequence of `crowdzoo.core.episode.Episode`)."""
        return self._episodes

    # ------------------------------------------------------------------ spaces
    def _not_possible(self, agent: Any) -> str:
        return (f"{agent!r} is not a possible agent of this env (robot_0, human_0 … "
                f"human_{self.options.max_humans - 1})")

    def observation_space(self, agent: str) -> spaces.Space:
        try:
            return self.observation_spaces[agent]
        except (KeyError, TypeError):
            raise KeyError(self._not_possible(agent)) from None

    def action_space(self, agent: str) -> spaces.Space:
        try:
            return self.action_spaces[agent]
        except (KeyError, TypeError):
            raise KeyError(self._not_possible(agent)) from None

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
        episode = self._episodes[index]
        n = episode.num_humans
        if n > self.options.max_humans:
            raise ValueError(f"episode {episode.name!r} has {n} pedestrians, more than max_humans="
                             f"{self.options.max_humans}; pass a larger max_humans")
        self.world.reset([episode])
        self.episode, self.episode_index = episode, index
        w = self.world
        active = w.human_active[0, :n]
        self._joined = active.copy()
        self._set_agents(np.flatnonzero(active))
        self._path_total = 0.0
        self._min_total = float(w.min_human_distance()[0])
        self._trail = [w.robot_pose[0, :2].copy()]
        self._human_trail = [np.where(active[:, None], w.human_pos[0, :n], np.nan)]
        obs = self._observations(self._live_slots)
        infos = {a: {} for a in self.agents}
        infos[ROBOT] = self._robot_info(None)
        return obs, infos

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        slot = self._slot
        unknown = sorted(str(a) for a in actions if not isinstance(a, str) or a not in slot)
        if unknown:
            raise ValueError(f"actions given for agents that are not possible agents of this env: {unknown} "
                             f"(robot_0, human_0 … human_{self.options.max_humans - 1})")
        live = self.agents
        if live is not self._agents_list:  # someone replaced `agents`: read the slots from the names
            self._live_slots = np.array(sorted(slot[a] for a in live if a != ROBOT), np.int64)
            self._agents_list = live
        live_slots = self._live_slots
        w = self.world
        robot_action = np.zeros((1, 2))
        if actions.get(ROBOT) is not None:
            robot_action[0] = check_action(ROBOT, actions[ROBOT], (2,))
        pref = override = None
        if len(actions) > (ROBOT in actions):
            in_scene = set(live)
            human_actions = [(a, u) for a, u in actions.items() if a != ROBOT and u is not None and a in in_scene]
            if human_actions:
                pref = np.zeros((1, w.N, 2))
                override = np.zeros((1, w.N), bool)
                for agent, u in human_actions:
                    k = slot[agent]
                    pref[0, k] = check_action(agent, u, (2,))
                    override[0, k] = True
        events = w.step(robot_action, pref, override)
        n = self.episode.num_humans
        active = w.human_active[0, :n]
        self._trail.append(w.robot_pose[0, :2].copy())
        self._human_trail.append(np.where(active[:, None], w.human_pos[0, :n], np.nan))
        self._path_total += float(events.path_length[0])
        self._min_total = min(self._min_total, float(events.min_distance[0]))

        collision, goal, timeout = bool(events.collision[0]), bool(events.goal[0]), bool(events.timeout[0])
        robot_term, robot_trunc = collision or goal, timeout
        names = self.possible_agents
        entered: list[str] = []
        if robot_term or robot_trunc:  # every pedestrian in the scene ends with the robot's flags
            terminations = dict.fromkeys(live, robot_term)
            truncations = dict.fromkeys(live, robot_trunc)
            terminations[ROBOT], truncations[ROBOT] = robot_term, robot_trunc
            out_slots = live_slots
            stay_slots = None
        else:
            terminations = dict.fromkeys(live, False)
            truncations = dict.fromkeys(live, False)
            still = active[live_slots]
            stay_slots = live_slots
            if not still.all():
                for k in live_slots[~still].tolist():
                    terminations[names[k + 1]] = True  # left the scene
                stay_slots = live_slots[still]
            new = np.flatnonzero(active & ~self._joined)
            self._joined |= active
            out_slots = live_slots
            if new.size:
                entered = [names[k + 1] for k in new.tolist()]
                terminations.update(dict.fromkeys(entered, False))
                truncations.update(dict.fromkeys(entered, False))
                out_slots = np.concatenate([live_slots, new])
                stay_slots = np.sort(np.concatenate([stay_slots, new]))
        out = live + entered
        obs = self._observations(out_slots)
        rewards = dict.fromkeys(out, 0.0)
        rc = self.config.reward
        # navigation_reward of this one env, in Python floats (the same IEEE operations in the same order)
        rewards[ROBOT] = (rc.lambda_dist * float(events.progress[0]) + rc.goal_reward * float(goal)
                          + rc.collision_penalty * float(collision))
        infos = {a: {} for a in out}
        infos[ROBOT] = self._robot_info(events)
        if stay_slots is None:
            self.agents = []
            self._agents_list = self.agents
            self._live_slots = stay_slots = np.zeros(0, np.int64)
        else:
            self._set_agents(stay_slots)
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _set_agents(self, human_slots: np.ndarray) -> None:
        """`agents` = the robot and the pedestrians of `human_slots` (ascending), remembered with their slots."""
        names = self.possible_agents
        self._live_slots = np.asarray(human_slots, np.int64)
        self.agents = [ROBOT] + [names[k + 1] for k in self._live_slots.tolist()]
        self._agents_list = self.agents

    def observe(self, agent: str) -> np.ndarray:
        """The current observation of any possible agent (a new array). A pedestrian that is not in `agents`
        (not entered yet, gone, or beyond this episode's crowd) observes zeros; a name that is not a possible
        agent raises KeyError."""
        if not isinstance(agent, str) or agent not in self._slot:
            raise KeyError(self._not_possible(agent))
        if self.episode is None:
            raise RuntimeError("observe() called before reset()")
        k = self._slot[agent]
        if k < 0:
            return self.world.observe()[0][0]
        if agent not in self.agents:
            return np.zeros(HUMAN_OBS_DIM, np.float32)
        return self._human_observations(np.array([k]))[0]

    def state(self) -> np.ndarray:
        """The global state (`state_space`; layout in the class docstring, Observation Space). Shape:
        (8 + 7·max_humans,), float32, world frame."""
        if self.episode is None:
            raise RuntimeError("state() called before reset()")
        w = self.world
        s = np.zeros(self.state_space.shape, np.float32)
        th = w.robot_pose[0, 2]
        s[:STATE_ROBOT_DIM] = (*w.robot_pose[0, :2], np.cos(th), np.sin(th), *w.robot_control[0], *w.robot_goal[0])
        n = self.episode.num_humans
        act = w.human_active[0, :n]
        rows = s[STATE_ROBOT_DIM:].reshape(self.options.max_humans, STATE_HUMAN_DIM)
        rows[:n, 0:2] = w.human_pos[0, :n]
        rows[:n, 2:4] = w.human_vel[0, :n]
        rows[:n, 4:6] = w.human_goal[0, :n]
        rows[:n, 6] = 1.0
        rows[:n][~act] = 0.0
        return s

    # ------------------------------------------------------------------ helpers
    def _human_observations(self, ks: np.ndarray) -> np.ndarray:
        """Observations of pedestrians `ks` (M,) (slots of this episode's crowd) in the current state. Shape:
        (M, 11), float32."""
        w = self.world
        ks = np.ascontiguousarray(ks, dtype=np.int64)
        h = np.empty((len(ks), HUMAN_OBS_DIM), np.float32)
        human_observation_rows(w.human_pos[0], w.human_vel[0], w.human_goal[0], w.human_active[0],
                               w.robot_pose[0], w.robot_velocity()[0], ks, h)
        return h

    def _observations(self, human_slots: np.ndarray) -> dict[str, np.ndarray]:
        """The robot's and the pedestrians' of `human_slots` observations, keyed robot first, then in slot order
        as given."""
        robot_obs, self._observed_index = self.world.observe()
        obs = {ROBOT: robot_obs[0]}
        if len(human_slots):
            names = self.possible_agents
            obs.update(zip([names[k + 1] for k in human_slots.tolist()], self._human_observations(human_slots)))
        return obs

    def _robot_info(self, events) -> dict[str, Any]:
        w = self.world
        info = {
            "episode_id": self.episode.name,
            "episode_index": self.episode_index,
            "time": float(w.t[0] * self.config.world.dt),
            "speed": float(w.robot_control[0, 0]),
            # right after a step, the events' min_distance is the world's min_human_distance()
            "min_distance": float((w.min_human_distance() if events is None else events.min_distance)[0]),
            "collision": False,
            "collision_with": None,
            "goal": False,
            "timeout": False,
            "path_length": 0.0,
            "episode_path_length": self._path_total,
            "episode_min_distance": self._min_total,
        }
        if hasattr(w, "contact_info"):  # physics backend: the contact behind a collision
            info.update(w.contact_info(0))
        if events is not None:
            info.update(
                collision=bool(events.collision[0]),
                collision_with=collision_with(events, 0),
                goal=bool(events.goal[0]),
                timeout=bool(events.timeout[0]),
                path_length=float(events.path_length[0]),
                min_distance=float(events.min_distance[0]),
            )
        return info

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_fig"] = None  # a window does not travel
        state.pop("_img", None)
        return state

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
            obstacles=self.episode.obstacles,
            scan=w.range_scan()[0] if self.scan else None,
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



class CrowdAECEnv(parallel_to_aec_wrapper):
    """The AEC form of `CrowdParallelEnv`: PettingZoo's `parallel_to_aec_wrapper`, whose `observe` also answers
    for a possible agent that is not in the scene (zeros, `CrowdParallelEnv.observe`) where PettingZoo's raises
    KeyError."""

    def observe(self, agent):
        obs = getattr(self, "_observations", {})
        return obs[agent] if agent in obs else self.env.observe(agent)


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
    obstacles = getattr(episode, "obstacles", ())
    if len(obstacles):  # a map: the window takes in the whole map (a doorway's two rooms, not only the paths)
        pts = np.concatenate([np.asarray(p, dtype=np.float64) for p in obstacles])
        lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))
    lo, hi = lo - margin, hi + margin
    c, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
    return (c[0] - half, c[0] + half, c[1] - half, c[1] + half)

"""Matched workloads for crowdzoo and its pip-installable peers (navground, navground-learning, ir-sim, pyrvo).

Used by benchmarks/env.py, benchmarks/orca.py and benchmarks/scaling.py. Every peer import is optional: a missing
peer makes its timer return None and its row print ``NOT_INSTALLED``.

The scene (`crowd_episode`): 1 robot + n pedestrians at 0.3 agents/m², every pedestrian walking at 1 m/s towards a
destination 50 m away in a random direction (so none arrives within the 10 s episode), the robot starting in the
middle with its goal 50 m ahead and driven by the constant command (v, ω) = (0.02 m/s, 0). Radius 0.25 m for every
agent; ORCA with time horizon 5 s, 10 neighbours, neighbour distance 10 m; dt 0.1 s; episodes of 100 steps, reset
when they end, resets inside the timed loop. The peers get the same start positions and goals from the same
Episode object, and the crowd sees the robot in every simulator (one ORCA agent among the pedestrians' neighbours).

Observations: crowdzoo's envs build the robot observation (the 10 nearest pedestrians within 5 m in the robot
frame, with velocities, plus the goal and the robot's own control); navground-learning's envs are given the
matching sensor (`DiscsStateEstimation`, range 5 m, 10 discs with positions, velocities and radii) and the ego
velocity, angular speed, target direction and distance. `World.step` rows call `World.observe()` after each step;
navground's raw world (`World.run`) and ir-sim compute no observation (see `WORKLOAD_DIFFERENCES`).

Each timer builds its env outside the clock and returns a callable ``run(seconds) -> env-steps/s`` (over all envs
of a batch), which the callers interleave round by round.
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
import time
import warnings
from typing import Callable

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

import crowdzoo
from crowdzoo.config import DEFAULT
from crowdzoo.core.episode import Episode, finite_difference_velocities

NOT_INSTALLED = 'not installed (pip install "crowdzoo[bench]")'

DT = DEFAULT.world.dt  # 0.1 s
RADIUS = DEFAULT.world.human_radius  # 0.25 m, = DEFAULT.robot.radius
TIME_HORIZON = DEFAULT.orca.time_horizon  # 5 s
MAX_NEIGHBORS = DEFAULT.orca.max_neighbors  # 10
NEIGHBOR_DIST = DEFAULT.orca.neighbor_dist  # 10 m
MAX_SPEED = DEFAULT.orca.max_speed  # 1 m/s
OBS_RADIUS = DEFAULT.world.observation_radius  # 5 m
OBS_HUMANS = DEFAULT.world.max_humans_observed  # 10
STEPS = 100  # per episode
ROBOT_ACTION = (0.02, 0.0)  # (v m/s, ω rad/s)

# What still differs between the workloads (printed under the tables, copied into docs/speed.md).
WORKLOAD_DIFFERENCES = """\
- Precision: crowdzoo float64; navground 0.7 wheels float32 (`sim.uses_doubles()` is False); pyrvo float32.
- The robot: crowdzoo's is a unicycle integrated on its exact arc; in navground's raw world the robot is a
  2WDiff agent running its own ORCA (nothing commands it); in navground-learning's envs the policy's action drives
  the 2WDiff robot; in ir-sim the robot is an omni member of the pedestrians' ORCA group given the velocity
  (0.02, 0) as its action. The crowd avoids the robot as one more ORCA agent in the peers; crowdzoo's ORCA does the
  same with the robot at its own radius.
- Observations: crowdzoo's envs and World.step rows compute the robot observation every step; navground's raw
  world (World.run, the C++ loop) and ir-sim compute none; navground-learning computes its Discs sensor and ego
  fields for the robot only. crowdzoo's PettingZoo env makes every pedestrian an agent with an observation (21
  observations at 20 pedestrians); navground-learning's PettingZoo env has only the robot as agent.
- Neighbour search: crowdzoo's ORCA takes the 10 nearest within 10 m; navground takes its Bounded state
  estimation's neighbours within 10 m and ORCA keeps 10; pyrvo (RVO2) builds a k-d tree each step.
- Collisions: crowdzoo checks robot–pedestrian distance each step and ends the episode on contact (resets are
  counted); navground and ir-sim only record or log collisions, their episodes end on the 10 s limit.
- Resets: crowdzoo resets an env from a prepared Episode; navground re-runs Scenario.init_world (positions from
  sequence samplers); ir-sim's env.reset() restores the initial states.
- Rewards: crowdzoo's envs compute the navigation reward; navground-learning's envs their default reward."""


# --------------------------------------------------------------------------- the scene
def crowd_episode(n: int, seed: int, steps: int = STEPS) -> Episode:
    """n pedestrians at 0.3 agents/m², each walking at 1 m/s towards a far destination in a random direction, so
    all n stay in the scene for the whole 10 s episode; the robot starts in the middle. Envs reset when the
    episode ends (time limit or collision), and resets count in the rate, as in training."""
    rng = np.random.default_rng(seed)
    side = np.sqrt(n / 0.3)
    T = steps + 1
    start = rng.uniform(0, side, (n, 2))
    start = start[np.hypot(*(start - side / 2).T) > 1.0][: n]
    while len(start) < n:
        p = rng.uniform(0, side, 2)
        if np.hypot(*(p - side / 2)) > 1.0:
            start = np.vstack([start, p])
    ang = rng.uniform(-np.pi, np.pi, n)
    goal = start + 50.0 * np.stack([np.cos(ang), np.sin(ang)], 1)
    pos = np.broadcast_to(start, (T, n, 2)).copy()
    active = np.ones((T, n), bool)
    return Episode(
        name=f"bench/{n}", dataset="synthetic", scene="bench", seed=seed, dt=DT,
        robot_start=np.array([side / 2, side / 2]), robot_goal=np.array([side / 2 + 50.0, side / 2]), robot_heading=0.0,
        time_limit=steps * DT, human_positions=pos, human_velocities=finite_difference_velocities(pos, active, DT),
        human_active=active, human_goals=goal, human_pref_speed=np.full(n, MAX_SPEED),
    )


def _loop(step: Callable[[], None], seconds: float, per_call: int) -> float:
    """Calls `step` in chunks of 20 for at least `seconds`; env-steps/s = calls * per_call / time."""
    calls, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(20):
            step()
        calls += 20
    return calls * per_call / (time.perf_counter() - t0)


# --------------------------------------------------------------------------- crowdzoo
def crowdzoo_world(n: int, B: int = 1):
    """`World.step` + `World.observe` for B envs; finished envs are reset from their Episode."""
    eps = [crowd_episode(n, s) for s in range(B)]
    env = crowdzoo.vector_env(num_envs=B, episodes=eps, human_policy="orca")
    env.reset(seed=0)
    world = env.world
    a = np.tile([ROBOT_ACTION], (B, 1))

    def step():
        ev = world.step(a)
        if ev.done.any():
            ids = np.flatnonzero(ev.done)
            world.reset([eps[i] for i in ids], ids)
        world.observe()

    for _ in range(20):
        step()
    return lambda seconds: _loop(step, seconds, B)


def crowdzoo_vector(n: int, B: int = 1):
    """`crowdzoo.vector_env` (robot-only Gymnasium VectorEnv, same-step autoreset)."""
    return vector_timer([crowd_episode(n, s) for s in range(B)], "orca")


def vector_timer(episodes: list, human_policy: str):
    """A timer of `crowdzoo.vector_env` with one env per episode of `episodes`, stepping `ROBOT_ACTION`."""
    B = len(episodes)
    env = crowdzoo.vector_env(num_envs=B, episodes=episodes, human_policy=human_policy)
    env.reset(seed=0)
    a = np.tile([ROBOT_ACTION], (B, 1))
    step = lambda: env.step(a)  # noqa: E731
    for _ in range(20):
        step()
    return lambda seconds: _loop(step, seconds, B)


def crowdzoo_parallel(n: int):
    """`crowdzoo.parallel_env` stepping only the robot (every pedestrian is still an agent with an observation)."""
    env = crowdzoo.parallel_env(episodes=[crowd_episode(n, 0)], human_policy="orca")
    env.reset(seed=0)
    act = {"robot_0": np.array(ROBOT_ACTION)}

    def step():
        if not env.agents:
            env.reset()
        env.step(act)

    for _ in range(20):
        step()
    return lambda seconds: _loop(step, seconds, 1)


# --------------------------------------------------------------------------- navground
def _navground():
    try:
        import navground.sim as sim  # noqa: F401
        return sim
    except ImportError:
        return None


def _navground_learning():
    if _navground() is None:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import navground.learning as nl
            import navground.learning.env  # noqa: F401
            import navground.learning.parallel_env  # noqa: F401
        return nl
    except ImportError:
        return None


def navground_scenario(n: int, seed: int = 0):
    """The crowd_episode scene as a navground Scenario (sequence samplers give each agent its start and goal)."""
    import yaml

    sim = _navground()
    ep = crowd_episode(n, seed)
    orca = {"type": "ORCA", "time_horizon": TIME_HORIZON, "max_neighbors": MAX_NEIGHBORS,
            "optimal_speed": MAX_SPEED, "safety_margin": 0.0}
    se = {"type": "Bounded", "range": NEIGHBOR_DIST}
    gx, gy = (float(v) for v in ep.robot_goal)
    doc = {"groups": [
        {"number": 1, "radius": RADIUS, "position": [float(v) for v in ep.robot_start], "orientation": 0.0,
         "kinematics": {"type": "2WDiff", "max_speed": MAX_SPEED, "wheel_axis": 0.5},
         "behavior": dict(orca), "state_estimation": dict(se),
         "task": {"type": "Waypoints", "waypoints": [[gx, gy]], "tolerance": 0.3}},
        {"number": n, "radius": RADIUS,
         "position": {"sampler": "sequence", "values": ep.human_positions[0].tolist()},
         "kinematics": {"type": "Omni", "max_speed": MAX_SPEED},
         "behavior": dict(orca), "state_estimation": dict(se),
         "task": {"type": "Waypoints", "tolerance": 0.3,
                  "waypoints": {"sampler": "sequence", "values": [[g] for g in ep.human_goals.tolist()]}}},
    ]}
    return sim.load_scenario(yaml.safe_dump(doc))


def navground_world(n: int):
    """navground's raw world: `World.run(100, dt)` (the C++ loop) per episode, then `Scenario.init_world`."""
    sim = _navground()
    if sim is None:
        return None
    scenario = navground_scenario(n)
    state = {"world": None}

    def episode():
        w = sim.World()
        scenario.init_world(w, seed=0)
        w.run(STEPS, DT)
        state["world"] = w

    episode()

    def run(seconds: float) -> float:
        eps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            episode()
            eps += 1
        return eps * STEPS / (time.perf_counter() - t0)

    return run


def _navground_configs(nl):
    sim = _navground()
    sensor = sim.state_estimations.DiscsStateEstimation(
        range=OBS_RADIUS, number=OBS_HUMANS, max_speed=MAX_SPEED, max_radius=RADIUS, include_valid=True)
    w_max = 2 * MAX_SPEED / 0.5
    obs = nl.DefaultObservationConfig(
        include_velocity=True, include_angular_speed=True, include_target_direction=True,
        include_target_distance=True, max_speed=MAX_SPEED, max_angular_speed=w_max, max_target_distance=60.0)
    act = nl.ControlActionConfig(max_speed=MAX_SPEED, max_angular_speed=w_max)
    # normalised action in [-1, 1]²: (0.02 m/s, 0) at max_speed 1
    return sensor, obs, act, np.array([ROBOT_ACTION[0] / MAX_SPEED, 0.0], np.float32)


def _navground_gym(nl, n: int):
    sensor, obs, act, a = _navground_configs(nl)
    env = nl.env.NavgroundEnv(scenario=navground_scenario(n), sensor=sensor, action=act, observation=obs,
                              time_step=DT, max_duration=STEPS * DT)
    return env, a


def navground_gym(n: int):
    """navground-learning's Gymnasium env (`NavgroundEnv`) controlling the robot; reset on termination/truncation."""
    nl = _navground_learning()
    if nl is None:
        return None
    env, a = _navground_gym(nl, n)
    env.reset(seed=0)

    def step():
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()

    for _ in range(20):
        step()
    return lambda seconds: _loop(step, seconds, 1)


def navground_parallel(n: int):
    """navground-learning's PettingZoo parallel env with the robot as its only agent."""
    nl = _navground_learning()
    if nl is None:
        return None
    sensor, obs, act, a = _navground_configs(nl)
    env = nl.parallel_env.parallel_env(
        scenario=navground_scenario(n), groups=[nl.GroupConfig(indices=[0], sensor=sensor, action=act, observation=obs)],
        time_step=DT, max_duration=STEPS * DT)
    env.reset(seed=0)

    def step():
        if not env.agents:
            env.reset()
        env.step({ag: a for ag in env.agents})

    for _ in range(20):
        step()
    return lambda seconds: _loop(step, seconds, 1)


def navground_vector(n: int, B: int):
    """A `gymnasium.vector.SyncVectorEnv` of B navground-learning Gymnasium envs (same-step autoreset)."""
    nl = _navground_learning()
    if nl is None:
        return None
    import gymnasium as gym

    *_, a = _navground_configs(nl)
    env = gym.vector.SyncVectorEnv([lambda: _navground_gym(nl, n)[0] for _ in range(B)],
                                   autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    env.reset(seed=0)
    acts = np.tile(a, (B, 1))
    step = lambda: env.step(acts)  # noqa: E731
    for _ in range(20):
        step()
    return lambda seconds: _loop(step, seconds, B)


# --------------------------------------------------------------------------- ir-sim
def _irsim():
    try:
        import pyrvo  # noqa: F401
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            import irsim
        return irsim
    except ImportError:
        return None


def irsim_env(n: int):
    """ir-sim 2.x: the robot and n pedestrians as one omni group with its ORCA group behaviour (pyrvo), headless;
    the robot (object 0) gets the velocity action, `env.reset()` every 100 steps."""
    irsim = _irsim()
    if irsim is None:
        return None
    import yaml

    ep = crowd_episode(n, 0)
    st = [[*map(float, ep.robot_start), 0.0]] + [[float(x), float(y), 0.0] for x, y in ep.human_positions[0]]
    gl = [[*map(float, ep.robot_goal), 0.0]] + [[float(x), float(y), 0.0] for x, y in ep.human_goals]
    span = float(np.sqrt(n / 0.3)) + 120.0
    doc = {"world": {"height": span, "width": span, "offset": [-60.0, -60.0], "step_time": DT, "sample_time": DT,
                     "collision_mode": "unobstructed", "control_mode": "auto"},
           "robot": [{"number": n + 1, "distribution": {"name": "manual"}, "kinematics": {"name": "omni"},
                      "shape": {"name": "circle", "radius": RADIUS}, "vel_max": [MAX_SPEED, MAX_SPEED],
                      "state": st, "goal": gl,
                      "group_behavior": {"name": "orca", "neighborDist": NEIGHBOR_DIST, "maxNeighbors": MAX_NEIGHBORS,
                                         "timeHorizon": TIME_HORIZON, "timeHorizonObst": TIME_HORIZON,
                                         "safe_radius": 0.0}}]}
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
        yaml.safe_dump(doc, f)
    try:
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            env = irsim.make(f.name, display=False, disable_all_plot=True, log_level="ERROR")
    finally:
        os.unlink(f.name)
    action = [np.array([[ROBOT_ACTION[0]], [0.0]])]
    state = {"t": 0}

    def step():
        env.step(action=action, action_id=0)
        state["t"] += 1
        if state["t"] == STEPS:
            env.reset()
            state["t"] = 0

    for _ in range(20):
        step()
    return lambda seconds: _loop(step, seconds, 1)


# --------------------------------------------------------------------------- pyrvo (RVO2 2.0.3, float32)
def pyrvo_module():
    try:
        import pyrvo
        return pyrvo
    except ImportError:
        return None


def stamp() -> str:
    """Date, commit (with '+changes' when the working tree differs) and the peers' versions, for the headers."""
    import datetime
    import subprocess
    from importlib import metadata

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                              timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "crowdzoo"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        commit = head + ("+changes" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        commit = "?"
    vers = []
    for dist in ("navground", "navground-learning", "ir-sim", "pyrvo"):
        try:
            vers.append(f"{dist} {metadata.version(dist)}")
        except metadata.PackageNotFoundError:
            vers.append(f"{dist} -")
    return f"{datetime.date.today()}, crowdzoo {commit}, {', '.join(vers)}, {os.cpu_count()} cores"


def interleave(timers: dict[str, Callable[[float], float] | None], seconds: float, rounds: int) -> dict[str, list]:
    """Runs every timer once per round, in the same order each round; returns the rates per name."""
    rates: dict[str, list] = {k: [] for k, v in timers.items() if v is not None}
    for _ in range(rounds):
        for k in rates:
            rates[k].append(timers[k](seconds))
    return rates

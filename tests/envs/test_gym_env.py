"""The registered single-agent Gymnasium env (``crowdzoo/Crowd-v0``) and the envs in common RL tooling:
Gymnasium's and SB3's env checkers, SB3's DummyVecEnv and Monitor, RecordEpisodeStatistics, pickling (MuJoCo too)."""

from __future__ import annotations

import copy
import importlib.util
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import crowdzoo
from crowdzoo.envs.gym_env import ENV_ID, CrowdGymEnv

_MUJOCO_SPEC = importlib.util.find_spec("mujoco")
HAVE_MUJOCO = _MUJOCO_SPEC is not None and _MUJOCO_SPEC.origin is not None  # not the tests/mujoco/ folder
BACKENDS = ["kinematic", pytest.param("mujoco", marks=pytest.mark.skipif(not HAVE_MUJOCO, reason="no mujoco"))]


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return a == b or (a != a and b != b)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("setting", ["online", "offline"])
def test_make_passes_check_env(setting, backend):
    """`gymnasium.make("crowdzoo/Crowd-v0", ...)` passes Gymnasium's checker, render check included (it makes the
    env again for each render mode). Its only warnings are about the unbounded goal/velocity entries and the
    physical (not normalised) action range."""
    env = gym.make(ENV_ID, dataset="synthetic", setting=setting, backend=backend, split="test")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    messages = {str(w.message) for w in caught}
    allowed = ("infinity", "symmetric and normalized")
    assert all(any(s in m for s in allowed) for m in messages), messages
    env.close()


def test_make_by_module_path_and_arguments():
    env = gym.make("crowdzoo:crowdzoo/Crowd-v0", split="test", max_humans_observed=4)
    assert env.observation_space.shape == (6 + 5 * 4,)
    assert isinstance(env.unwrapped, CrowdGymEnv) and env.unwrapped.setting == "online"
    assert env.unwrapped.parallel_env.options.human_policy == "orca"
    assert gym.make(ENV_ID, setting="offline").unwrapped.parallel_env.options.human_policy == "replay"
    with pytest.raises(TypeError, match="pass setting="):
        gym.make(ENV_ID, human_policy="orca")
    with pytest.raises(ValueError, match="valid settings"):
        gym.make(ENV_ID, setting="sometimes")
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['colour'\]"):
        gym.make(ENV_ID, colour="red")


@pytest.mark.parametrize("setting", ["online", "offline"])
def test_gym_env_is_the_parallel_envs_robot(setting):
    """Same seed, same episodes and the same robot rollout as `crowdzoo.parallel_env` driven by the robot alone,
    across resets."""
    from crowdzoo.humans import SETTINGS

    genv = gym.make(ENV_ID, setting=setting, split="test")
    penv = crowdzoo.parallel_env(human_policy=SETTINGS[setting], split="test")
    go, gi = genv.reset(seed=9)
    po, pi = (x["robot_0"] for x in penv.reset(seed=9))
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(300):
        assert _same(go, po) and _same(gi, pi)
        if not penv.agents:
            go, gi = genv.reset()
            po, pi = (x["robot_0"] for x in penv.reset())
            resets += 1
            continue
        a = rng.uniform([0, -2], [1, 2]).astype(np.float32)
        go, gr, gt, gu, gi = genv.step(a)
        po, pr, pt, pu, pi = (x["robot_0"] for x in penv.step({"robot_0": a}))
        assert (gr, gt, gu) == (pr, pt, pu)
    assert resets > 0


def test_stable_baselines3_checker_dummy_vec_env_and_monitor():
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the action-range advice
        sb3_check_env(gym.make(ENV_ID, split="test").unwrapped)
    venv = DummyVecEnv([lambda i=i: Monitor(gym.make(ENV_ID, split="test")) for i in range(2)])
    venv.seed(0)
    venv.reset()
    episodes = []
    for _ in range(400):
        _, _, dones, infos = venv.step(np.tile([[1.0, 0.0]], (2, 1)))
        episodes += [info["episode"] for info, d in zip(infos, dones) if d]
        if len(episodes) >= 2:
            break
    assert len(episodes) >= 2 and all(set(e) >= {"r", "l", "t"} for e in episodes)
    assert sb3.__version__


def test_record_episode_statistics():
    env = gym.wrappers.RecordEpisodeStatistics(gym.make(ENV_ID, split="test"))
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        steps += 1
        if term or trunc:
            break
    assert info["episode"]["l"] == steps and isinstance(info["episode_id"], str)


@pytest.mark.skipif(not HAVE_MUJOCO, reason="no mujoco")
@pytest.mark.parametrize("make", ["parallel", "vector", "gym"])
def test_mujoco_envs_pickle_and_go_on_identically(make):
    """The MuJoCo envs pickle with the standard library (the sims' module and renderers are left behind and
    restored), and the copies go on bit for bit."""
    if make == "parallel":
        env = crowdzoo.parallel_env(backend="mujoco", human_policy="orca", split="test")
        env.reset(seed=4)
        step = lambda e, a: e.step({"robot_0": a})  # noqa: E731
    elif make == "vector":
        env = crowdzoo.vector_env(2, backend="mujoco", human_policy="orca", split="test")
        env.reset(seed=4)
        step = lambda e, a: e.step(np.tile(a, (2, 1)))  # noqa: E731
    else:
        env = gym.make(ENV_ID, backend="mujoco", split="test").unwrapped
        env.reset(seed=4)
        step = lambda e, a: e.step(a)  # noqa: E731
    for _ in range(10):
        step(env, [0.8, 0.2])
    world = env.parallel_env.world if make == "gym" else env.world
    try:
        world.render(0, width=64, height=48)  # a renderer (GL context) is part of the sim now
    except Exception as exc:  # headless without EGL/OSMesa: pickling is still tested
        warnings.warn(f"no MuJoCo rendering here: {exc}")
    twins = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    for t in twins:
        tw = t.parallel_env.world if make == "gym" else t.world
        assert tw.sims[0] is tw._sim_cache[0][tw.capacity_for(int(tw.num_humans[0]))]  # one sim, not two copies
    for k in range(40):
        a = [0.5 + 0.01 * k, -0.3]
        ref = step(env, a)
        for t in twins:
            assert _same(step(t, a), ref)

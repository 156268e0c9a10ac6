"""The map scenarios in every env: PettingZoo's API, AEC and seed tests on each map × setting (kinematic),
determinism, the grown observation space, collision_with in the infos, the vector and Gymnasium envs."""

from __future__ import annotations

import dataclasses
import warnings

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test

import crowdzoo
from crowdzoo.config import DEFAULT
from crowdzoo.core.observation import observation_dim, split_observation
from crowdzoo.scenarios import DATASETS, MAP_DATASETS

K = DEFAULT.world.max_humans_observed
S = DEFAULT.world.scan_beams
SETTINGS = ["orca", "replay"]


def test_map_datasets_are_registered():
    assert set(MAP_DATASETS) <= set(DATASETS) and set(MAP_DATASETS) == {"corridor", "doorway", "junction", "room"}


@pytest.mark.parametrize("human_policy", SETTINGS)
@pytest.mark.parametrize("dataset", MAP_DATASETS)
def test_map_parallel_aec_and_seed_tests(dataset, human_policy):
    kw = dict(dataset=dataset, human_policy=human_policy, split="test")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parallel_api_test(crowdzoo.parallel_env(**kw), num_cycles=40)
        api_test(crowdzoo.env(**kw), num_cycles=15)
        seed_test(lambda: crowdzoo.env(**kw), num_cycles=15)
        parallel_seed_test(lambda: crowdzoo.parallel_env(**kw), num_cycles=15)


def _rollout(env, seed, steps):
    rng = np.random.default_rng(0)
    out = [env.reset(seed=seed)]
    for _ in range(steps):
        if not env.agents:
            out.append(env.reset())
            continue
        actions = {"robot_0": rng.uniform([0, -1], [1, 1])}
        for a in env.agents[1:3]:
            actions[a] = rng.uniform(-0.5, 0.5, 2)
        out.append(env.step(actions))
    return out


def _same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _same(x, y)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    else:
        assert a == b or (a != a and b != b)


@pytest.mark.parametrize("human_policy", SETTINGS)
@pytest.mark.parametrize("dataset", MAP_DATASETS)
def test_map_multistep_determinism_and_observation(dataset, human_policy):
    mk = lambda: crowdzoo.parallel_env(dataset=dataset, human_policy=human_policy, split="test")  # noqa: E731
    a = _rollout(mk(), 3, 80)
    _same(a, _rollout(mk(), 3, 80))
    env = mk()
    space = env.observation_space("robot_0")
    assert space.shape == (observation_dim(K, S),)
    for item in a:
        obs = item[0]["robot_0"]
        assert space.contains(obs), dataset
        scan = split_observation(obs).scan
        assert scan.shape == (S,) and scan.min() < DEFAULT.world.observation_radius  # a wall within r_obs
    info = a[-1][-1]["robot_0"]
    assert "collision_with" in info


def test_obstacle_free_observation_is_unchanged():
    env = crowdzoo.parallel_env(split="test")
    assert env.observation_space("robot_0").shape == (observation_dim(K),)
    obs, infos = env.reset(seed=0)
    assert obs["robot_0"].shape == (observation_dim(K),) and infos["robot_0"]["collision_with"] is None


def _wall_episode():
    from crowdzoo.core.geometry import rectangle
    from crowdzoo.scenarios.synthetic import generate_episode

    T = 100
    return dataclasses.replace(
        generate_episode("test", 0), name="wall", robot_start=np.zeros(2), robot_goal=np.array([4.0, 0.0]),
        robot_heading=0.0, time_limit=(T - 1) * 0.1, human_positions=np.zeros((T, 0, 2)),
        human_velocities=np.zeros((T, 0, 2)), human_active=np.zeros((T, 0), bool), human_goals=np.zeros((0, 2)),
        human_pref_speed=np.zeros(0), obstacles=(rectangle(2.0, -1.0, 2.2, 1.0),))


@pytest.mark.parametrize("make", [crowdzoo.parallel_env, lambda **kw: gym.make("crowdzoo/Crowd-v0", **kw)])
def test_env_info_says_obstacle_collision(make):
    env = make(episodes=[_wall_episode()])
    out = env.reset(seed=0)
    parallel = isinstance(out[0], dict)
    for _ in range(40):
        if parallel:
            _, rew, term, trunc, infos = env.step({"robot_0": np.array([1.0, 0.0])})
            rew, term, info = rew["robot_0"], term["robot_0"], infos["robot_0"]
        else:
            _, rew, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        if term:
            break
    assert term and info["collision"] and info["collision_with"] == "obstacle" and not info["goal"]
    assert rew < 0  # the collision penalty


@pytest.mark.parametrize("human_policy", SETTINGS)
def test_map_vector_env(human_policy):
    env = crowdzoo.vector_env(num_envs=3, dataset="doorway", human_policy=human_policy, split="test")
    obs, infos = env.reset(seed=2)
    assert obs.shape == (3, observation_dim(K, S)) and env.single_observation_space.shape == (observation_dim(K, S),)
    for _ in range(30):
        obs, r, term, trunc, infos = env.step(np.tile([1.0, 0.0], (3, 1)))
        assert {"collision_human", "collision_obstacle"} <= set(infos)
        assert np.array_equal(infos["collision"], infos["collision_human"] | infos["collision_obstacle"])
    again = crowdzoo.vector_env(num_envs=3, dataset="doorway", human_policy=human_policy, split="test")
    o2, _ = again.reset(seed=2)
    env.reset(seed=2)
    assert np.array_equal(env.world.observe()[0], o2)


@pytest.mark.parametrize("setting", ["online", "offline"])
def test_map_gymnasium_env(setting):
    env = gym.make("crowdzoo/Crowd-v0", dataset="junction", setting=setting, split="test")
    obs, info = env.reset(seed=0)
    assert obs.shape == (observation_dim(K, S),) and env.observation_space.contains(obs)
    for _ in range(20):
        obs, r, term, trunc, info = env.step(np.array([0.5, 0.0], np.float32))
        if term or trunc:
            break
    assert "collision_with" in info

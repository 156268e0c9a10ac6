"""The PettingZoo env and the vector env: API conformance, determinism, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, render_test

import crowdzoo

SETTINGS = ["orca", "replay"]


@pytest.mark.parametrize("human_policy", SETTINGS)
def test_parallel_api(human_policy):
    env = crowdzoo.parallel_env(human_policy=human_policy, split="test")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parallel_api_test(env, num_cycles=400)


@pytest.mark.parametrize("human_policy", SETTINGS)
def test_aec_api(human_policy):
    api_test(crowdzoo.env(human_policy=human_policy, split="test"), num_cycles=50)


def test_render():
    render_test(lambda render_mode=None: crowdzoo.env(render_mode=render_mode, split="test"))
    env = crowdzoo.parallel_env(render_mode="rgb_array", split="test")
    env.reset(seed=3)
    env.step({"robot_0": [1.0, 0.5]})
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something is drawn


def rollout(env, seed, steps, policy_seed=0):
    """Robot and human actions from a seeded generator; returns everything the env produced."""
    rng = np.random.default_rng(policy_seed)
    obs, infos = env.reset(seed=seed)
    out = [(obs, infos)]
    for _ in range(steps):
        if not env.agents:
            obs, infos = env.reset()
            out.append((obs, infos))
            continue
        actions = {"robot_0": rng.uniform([0, -3], [1, 3])}
        for a in env.agents[1:4]:  # a few humans act, the rest follow their behaviour
            actions[a] = rng.uniform(-0.5, 0.5, 2)
        out.append(env.step(actions))
    return out


def assert_same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            assert_same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same(x, y)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    else:
        assert a == b or (a != a and b != b)


@pytest.mark.parametrize("human_policy", SETTINGS)
def test_multistep_determinism(human_policy):
    """Same seed, same 400-step rollout (resets included), bit for bit; another seed differs."""
    mk = lambda: crowdzoo.parallel_env(human_policy=human_policy, split="train")  # noqa: E731
    a = rollout(mk(), seed=7, steps=400)
    b = rollout(mk(), seed=7, steps=400)
    assert_same(a, b)
    c = rollout(mk(), seed=8, steps=400)
    with pytest.raises(AssertionError):
        assert_same(a, c)


def test_robot_only_step_and_human_override():
    env = crowdzoo.parallel_env(human_policy="replay", split="test")
    env.reset(seed=0, options={"episode": 5})
    k = int(np.flatnonzero(env.world.human_active[0])[0])
    before = env.world.human_pos[0, k].copy()
    env.step({"robot_0": [0.5, 0.0], f"human_{k}": [0.3, -0.4]})
    np.testing.assert_allclose(env.world.human_pos[0, k], before + 0.1 * np.array([0.3, -0.4]))
    env.step({"robot_0": [0.5, 0.0]})  # back on the recorded track
    t = env.world.t[0]
    np.testing.assert_array_equal(env.world.human_pos[0, k], env.episode.human_positions[t, k])


def test_collision_terminates():
    env = crowdzoo.parallel_env(human_policy="replay", split="test")
    hits = 0
    for ep in range(40):
        env.reset(options={"episode": ep})
        while env.agents:
            _, rew, term, trunc, info = env.step({"robot_0": [1.0, 0.0]})
        if info["robot_0"]["collision"]:
            hits += 1
            assert term["robot_0"] and not trunc["robot_0"]
            assert rew["robot_0"] <= env.config.reward.collision_penalty + 1.0
            assert info["robot_0"]["min_distance"] < env.config.world.collision_distance
    assert hits > 0  # driving blind through the offline crowd does collide


@pytest.mark.parametrize(
    "action, match",
    [([np.nan, 0.0], "robot_0.*NaN"), ([1.0, np.inf], "robot_0.*NaN or inf"), ([1.0, 0.0, 0.0], "robot_0.*shape"),
     ("fast", "robot_0.*not numeric")],
)
def test_bad_robot_action(action, match):
    env = crowdzoo.parallel_env(split="test")
    env.reset(seed=0)
    t = env.world.t.copy()
    with pytest.raises(ValueError, match=match):
        env.step({"robot_0": action})
    assert env.world.t[0] == t[0]  # nothing happened
    env.step({"robot_0": [0.5, 0.0]})  # and the env still works


def test_bad_human_action_names_agent():
    env = crowdzoo.parallel_env(split="test")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="human_1.*NaN"):
        env.step({"robot_0": [0.5, 0.0], "human_1": [np.nan, 0.0]})
    with pytest.raises(ValueError, match="not in the episode"):
        env.step({"robot_0": [0.5, 0.0], "human_9999": [0.0, 0.0]})


def test_out_of_range_action_is_clipped():
    env = crowdzoo.parallel_env(split="test")
    env.reset(seed=0)
    _, _, _, _, info = env.step({"robot_0": [5.0, -10.0]})
    np.testing.assert_allclose(env.world.robot_control[0], [1.0, -3.14])
    assert info["robot_0"]["speed"] == 1.0


def test_unknown_option_lists_valid():
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['colour'\].*human_policy"):
        crowdzoo.parallel_env(colour="red")
    with pytest.raises(ValueError, match="valid values are.*replay"):
        crowdzoo.parallel_env(human_policy="social_force")
    with pytest.raises(ValueError, match="valid values are.*eth_ucy"):
        crowdzoo.vector_env(2, dataset="sdd")


# ---------------------------------------------------------------- vector env
def test_vector_env_autoreset_and_determinism():
    def run(seed):
        env = crowdzoo.vector_env(num_envs=4, split="test")
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        trace, finals = [obs], 0
        for _ in range(320):
            obs, r, term, trunc, info = env.step(rng.uniform([0, -1], [1, 1], (4, 2)))
            trace.append((obs, r, term, trunc))
            if "final_obs" in info:
                finals += 1
                assert info["_final_obs"].tolist() == (term | trunc).tolist()
        return trace, finals

    a, finals = run(3)
    b, _ = run(3)
    assert_same(a, b)
    assert finals > 0  # episodes ended and were reset within the run


def test_vector_env_spaces_and_errors():
    env = crowdzoo.vector_env(num_envs=3, split="test", max_humans_observed=6)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3, 6 + 5 * 6) and obs.dtype == np.float32
    assert env.single_action_space.shape == (2,)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((2, 2)))
    bad = np.zeros((3, 2))
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"env\(s\) \[1\]"):
        env.step(bad)


def test_vector_env_matches_parallel_env():
    """The vector env's robot sees exactly what the PettingZoo env's robot sees on the same episode."""
    venv = crowdzoo.vector_env(num_envs=1, split="test")
    penv = crowdzoo.parallel_env(split="test")
    vo, _ = venv.reset(options={"episodes": [11]})
    po, _ = penv.reset(options={"episode": 11})
    for _ in range(50):
        assert np.array_equal(vo[0], po["robot_0"])
        vo, *_ = venv.step(np.array([[0.6, 0.2]]))
        po, *_ = penv.step({"robot_0": [0.6, 0.2]})


# ---------------------------------------------------------------- ETH-UCY in every API
@pytest.mark.parametrize("human_policy", SETTINGS)
def test_eth_ucy_parallel_api_and_determinism(eth_ucy_dir, human_policy):
    mk = lambda: crowdzoo.parallel_env(dataset="eth_ucy", human_policy=human_policy, split="test",  # noqa: E731
                                       data_dir=str(eth_ucy_dir))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parallel_api_test(mk(), num_cycles=150)
    a = rollout(mk(), seed=11, steps=320)
    b = rollout(mk(), seed=11, steps=320)
    assert_same(a, b)


def test_eth_ucy_aec_api(eth_ucy_dir):
    api_test(crowdzoo.env(dataset="eth_ucy", human_policy="replay", split="test", data_dir=str(eth_ucy_dir)),
             num_cycles=30)


@pytest.mark.parametrize("human_policy", SETTINGS)
def test_eth_ucy_vector_env(eth_ucy_dir, human_policy):
    env = crowdzoo.vector_env(num_envs=4, dataset="eth_ucy", human_policy=human_policy, split="train",
                              data_dir=str(eth_ucy_dir))
    obs, _ = env.reset(seed=0)
    for _ in range(60):
        obs, r, term, trunc, info = env.step(np.tile([[0.8, 0.0]], (4, 1)))
    assert obs.shape == (4, env.single_observation_space.shape[0]) and np.isfinite(obs).all()


def test_eth_ucy_replay_follows_the_recording(eth_ucy_dir):
    env = crowdzoo.parallel_env(dataset="eth_ucy", human_policy="replay", split="test", data_dir=str(eth_ucy_dir))
    env.reset(options={"episode": 150})
    ep = env.episode
    for _ in range(30):
        if not env.agents:
            break
        env.step({"robot_0": [0.0, 0.0]})
        t = env.world.t[0]
        on = ep.human_active[t]
        np.testing.assert_array_equal(env.world.human_active[0, : ep.num_humans], on)
        np.testing.assert_array_equal(env.world.human_pos[0, : ep.num_humans][on], ep.human_positions[t][on])


def test_eth_ucy_online_humans_react(eth_ucy_dir):
    """Online pedestrians leave their recorded path to avoid a robot that stands in it."""
    from crowdzoo.scenarios import get_episodes

    eps = get_episodes("eth_ucy", "test", data_dir=str(eth_ucy_dir))
    env = crowdzoo.parallel_env(dataset="eth_ucy", human_policy="orca", split="test", data_dir=str(eth_ucy_dir))
    deviated = 0
    for i in range(0, 500, 50):
        env.reset(options={"episode": i})
        ep = eps[i]
        for _ in range(40):
            if not env.agents:
                break
            env.step({"robot_0": [0.0, 0.0]})
        t = env.world.t[0]
        both = env.world.human_active[0, : ep.num_humans] & ep.human_active[t]
        if both.any():
            d = np.linalg.norm(env.world.human_pos[0, : ep.num_humans][both] - ep.human_positions[t][both], axis=1)
            deviated += d.max() > 0.05
    assert deviated > 0

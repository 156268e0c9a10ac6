"""The PettingZoo env and the vector env: API conformance, determinism, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test, seed_test
from pettingzoo.test.state_test import state_test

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


@pytest.mark.parametrize("human_policy", SETTINGS)
def test_pettingzoo_seed_and_state_tests(human_policy):
    kw = dict(human_policy=human_policy, split="test")
    seed_test(lambda: crowdzoo.env(**kw), num_cycles=60)
    parallel_seed_test(lambda: crowdzoo.parallel_env(**kw), num_cycles=60)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        state_test(crowdzoo.env(**kw), crowdzoo.parallel_env(**kw), num_cycles=60)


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
    live = env.agents[1]
    with pytest.raises(ValueError, match=f"{live}.*NaN"):
        env.step({"robot_0": [0.5, 0.0], live: [np.nan, 0.0]})
    with pytest.raises(ValueError, match=r"not possible agents.*human_9999"):
        env.step({"robot_0": [0.5, 0.0], "human_9999": [0.0, 0.0]})
    assert env.world.t[0] == 0  # neither stepped


def test_actions_for_absent_agents_are_ignored():
    """TorchRL and skrl send an action for every possible agent: the absent ones' (even NaN) are ignored, as
    PettingZoo's aec_to_parallel ignores them, so the rollout is the one with the live agents' actions only."""
    def run(all_agents: bool):
        env = crowdzoo.parallel_env(dataset="synthetic", human_policy="orca", split="test")
        env.reset(options={"episode": 3})
        rng = np.random.default_rng(0)
        out = []
        for _ in range(40):
            acts = {a: rng.uniform(-0.5, 0.5, 2) for a in env.possible_agents[1:]}
            acts["robot_0"] = rng.uniform([0, -1], [1, 1])
            live = acts if all_agents else {a: u for a, u in acts.items() if a in env.agents}
            if all_agents:
                live.update({a: np.full(2, np.nan) for a in env.possible_agents[1:] if a not in env.agents})
            out.append(env.step(live))
        return out

    assert_same(run(False), run(True))


def test_agents_join_and_leave_with_the_scene(eth_ucy_dir):
    """A pedestrian is in `agents` exactly while it is in the scene; it joins with its first observation, leaves
    terminated, never returns; observe() and AEC observe() of an absent slot give zeros instead of raising."""
    env = crowdzoo.parallel_env(dataset="eth_ucy", human_policy="replay", split="test", data_dir=str(eth_ucy_dir))
    obs, _ = env.reset(options={"episode": 240})  # 93 pedestrians, 36 of them enter after t = 0
    ep, n = env.episode, env.episode.num_humans

    def in_scene():
        return {f"human_{k}" for k in np.flatnonzero(env.world.human_active[0, :n])}

    assert set(env.agents) == {"robot_0"} | in_scene() and set(obs) == set(env.agents)
    assert len(env.agents) - 1 < ep.humans_per_episode()  # some pedestrians enter later
    gone, joined = set(), 0
    while env.agents:
        before = set(env.agents)
        obs, rew, term, trunc, info = env.step({"robot_0": [0.0, 0.0]})
        new = set(obs) - before
        joined += len(new)
        assert set(rew) == set(term) == set(trunc) == set(info) == before | new
        assert all(not term[a] and not trunc[a] and rew[a] == 0.0 and obs[a][10] == 1.0 for a in new)
        if env.agents:
            assert set(env.agents) == {"robot_0"} | in_scene()
        left = {a for a in before - {"robot_0"} if term[a] or trunc[a]}
        assert not (set(env.agents) & gone)
        gone |= left
        for a in left - set(env.agents):
            np.testing.assert_array_equal(env.observe(a), np.zeros(11, np.float32))
    assert joined > 0 and gone
    absent = f"human_{n + 5}"
    np.testing.assert_array_equal(env.observe(absent), np.zeros(11, np.float32))
    aec = crowdzoo.env(dataset="eth_ucy", human_policy="replay", split="test", data_dir=str(eth_ucy_dir))
    aec.reset(options={"episode": 240})
    np.testing.assert_array_equal(aec.observe(absent), np.zeros(11, np.float32))
    assert aec.observation_space(absent).contains(aec.observe(absent))


def test_spaces_dicts_state_and_unknown_agents():
    env = crowdzoo.parallel_env(split="test", max_humans=30)
    assert set(env.observation_spaces) == set(env.action_spaces) == set(env.possible_agents)
    for a in env.possible_agents:
        assert env.observation_space(a) is env.observation_spaces[a] and env.action_space(a) is env.action_spaces[a]
    for bad in ("not_an_agent", "human_30", 3):
        with pytest.raises(KeyError, match="not a possible agent"):
            env.observation_space(bad)
        with pytest.raises(KeyError, match="not a possible agent"):
            env.action_space(bad)
        with pytest.raises(KeyError, match="not a possible agent"):
            env.observe(bad)
    space = env.observation_space("robot_0")
    assert np.isfinite(space.low[:4]).all() and np.isfinite(space.high[:4]).all()  # v, ω, cos, sin
    env.reset(seed=1)
    w, n = env.world, env.episode.num_humans
    for _ in range(30):
        s = env.state()
        assert s in env.state_space
        np.testing.assert_array_equal(s[:2], w.robot_pose[0, :2].astype(np.float32))
        rows = s[8:].reshape(30, 7)
        act = w.human_active[0, :n]
        np.testing.assert_array_equal(rows[:n, 6], act.astype(np.float32))
        np.testing.assert_array_equal(rows[:n][act, :2], w.human_pos[0, :n][act].astype(np.float32))
        assert not rows[:n][~act].any() and not rows[n:].any()
        env.step({"robot_0": [0.7, 0.3]})
    aec = crowdzoo.env(split="test")
    aec.reset(seed=0)
    assert aec.state() in aec.state_space


@pytest.mark.parametrize("human_policy", SETTINGS)
def test_all_agents_end_as_the_robot_does(human_policy):
    """At the robot's last step every agent in the scene carries its flags, so RLlib's ``__all__`` (all
    terminated or all truncated) and SuperSuit's black_death see the episode end."""
    env = crowdzoo.parallel_env(human_policy=human_policy, split="test")
    kinds = set()
    for ep in range(12):
        env.reset(options={"episode": ep})
        while env.agents:
            act = [1.0, 0.0] if ep % 2 else [0.0, 0.0]  # drive (goal or collision) or stand (time limit)
            _, _, term, trunc, info = env.step({"robot_0": act})
        assert len(term) > 1, "no pedestrian in the scene at the end"
        assert all(term[a] == term["robot_0"] and trunc[a] == trunc["robot_0"] for a in term)
        assert all(term.values()) != all(trunc.values())
        kinds.add("terminated" if term["robot_0"] else "truncated")
    assert kinds == {"terminated", "truncated"}


def test_robot_info_keys_and_episode_totals():
    """No ``episode`` key (Gymnasium's and SB3's episode statistics write theirs there); the episode totals at the
    end are crowdzoo eval's path length and minimum distance, bit for bit."""
    from crowdzoo import make_policy
    from crowdzoo.eval.runner import evaluate
    from crowdzoo.scenarios import get_episodes

    eps = get_episodes("synthetic", "test")[:3]
    res = evaluate(make_policy("straight"), eps, human_policy="orca", num_envs=1)
    env = crowdzoo.parallel_env(human_policy="orca", split="test")
    pol = make_policy("straight")
    for k, rec in enumerate(res.records):
        obs, info = env.reset(options={"episode": k})
        assert "episode" not in info["robot_0"]
        assert info["robot_0"]["episode_id"] == rec.episode and info["robot_0"]["episode_index"] == k
        assert info["robot_0"]["episode_path_length"] == 0.0
        total = 0.0
        while env.agents:
            obs, _, _, _, info = env.step({"robot_0": pol.act(obs["robot_0"][None])[0]})
            total += info["robot_0"]["path_length"]
            assert info["robot_0"]["episode_path_length"] == total
            assert info["robot_0"]["episode_min_distance"] <= info["robot_0"]["min_distance"]
        assert info["robot_0"]["episode_path_length"] == rec.path_length
        assert info["robot_0"]["episode_min_distance"] == rec.min_distance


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


def test_vector_env_autoreset_modes():
    """NEXT_STEP is SAME_STEP with one extra step per episode end: the finishing step returns the final observation,
    the next one the new episode's first (its action ignored, even NaN; reward 0, not done); each env meets the
    same episodes and, under a policy of the observation, the same observations."""
    from gymnasium.vector import AutoresetMode

    from crowdzoo.envs.vector import parse_autoreset_mode

    def policy(obs):
        turn = np.clip(np.arctan2(obs[:, 5], obs[:, 4]), -1.0, 1.0)
        return np.stack([np.full(len(obs), 0.9), turn], axis=1)

    def run(mode, steps=250):
        env = crowdzoo.vector_env(num_envs=3, split="test", autoreset_mode=mode)
        mode = parse_autoreset_mode(mode)
        assert env.autoreset_mode is env.metadata["autoreset_mode"] is mode
        obs, info = env.reset(seed=5)
        pending = np.zeros(3, bool)
        rows = [[(obs[b], info["episode_index"][b])] for b in range(3)]
        ends = 0
        for _ in range(steps):
            a = policy(obs)
            a[pending] = np.nan
            obs, r, term, trunc, info = env.step(a)
            for b in range(3):
                if pending[b]:
                    assert r[b] == 0.0 and not term[b] and not trunc[b] and info["path_length"][b] == 0.0
                    assert info["episode_path_length"][b] == 0.0
                if not (mode is AutoresetMode.NEXT_STEP and (term[b] or trunc[b])):  # not a final observation
                    rows[b].append((obs[b], info["episode_index"][b]))
            ends += int((term | trunc).sum())
            pending = (term | trunc) if mode is AutoresetMode.NEXT_STEP else np.zeros(3, bool)
        assert ends > 0  # episodes ended within the run
        return rows

    same, nxt = run(AutoresetMode.SAME_STEP), run("next_step")
    for b in range(3):
        k = len(nxt[b])  # NEXT_STEP spent some steps on resets: compare what it reached
        assert k > 150
        assert all(np.array_equal(x[0], y[0]) and x[1] == y[1] for x, y in zip(nxt[b], same[b][:k]))
    with pytest.raises(ValueError, match="autoreset_mode must be one of"):
        crowdzoo.vector_env(2, autoreset_mode="disabled")


def test_vector_env_gymnasium_wrappers_and_refusals():
    from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics

    from crowdzoo.envs.hicrowd import make_hicrowd_env

    env = NormalizeObservation(crowdzoo.vector_env(2, split="test", autoreset_mode="next_step"))
    env.reset(seed=0)
    env.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="NEXT_STEP"):  # Gymnasium's observation wrappers refuse SAME_STEP
        NormalizeObservation(crowdzoo.vector_env(2, split="test"))
    stats = RecordEpisodeStatistics(crowdzoo.vector_env(2, split="test"))
    stats.reset(seed=0)
    for _ in range(400):
        *_, info = stats.step(np.tile([[1.0, 0.0]], (2, 1)))
        if "episode" in info:
            break
    assert "episode" in info and info["episode"]["l"].max() > 0
    with pytest.raises(ValueError, match="render_mode must be None"):
        crowdzoo.vector_env(2, render_mode="rgb_array")
    with pytest.raises(ValueError, match="only AutoresetMode.SAME_STEP"):
        make_hicrowd_env(1, setting="offline", autoreset_mode="next_step")


def test_vector_env_episode_totals_match_eval():
    from crowdzoo import make_policy
    from crowdzoo.eval.runner import evaluate
    from crowdzoo.scenarios import get_episodes

    eps = get_episodes("synthetic", "test")[:2]
    res = evaluate(make_policy("straight"), eps, human_policy="replay", num_envs=2)
    env = crowdzoo.vector_env(2, human_policy="replay", split="test")
    pol = make_policy("straight")
    obs, _ = env.reset(options={"episodes": [0, 1]})
    found = {}
    while len(found) < 2:
        obs, _, term, trunc, info = env.step(pol.act(obs))
        for b in np.flatnonzero(term | trunc):
            found.setdefault(int(b), (info["final_info"]["episode_path_length"][b],
                                      info["final_info"]["episode_min_distance"][b]))
            assert info["episode_path_length"][b] == info["final_info"]["episode_path_length"][b]
    for b, rec in enumerate(res.records):
        assert found[b] == (rec.path_length, rec.min_distance)


def test_observations_stay_in_their_bounds(eth_ucy_dir):
    env = crowdzoo.vector_env(8, dataset="eth_ucy", human_policy="orca", split="test", data_dir=str(eth_ucy_dir))
    space = env.single_observation_space
    assert np.isfinite(space.low).sum() > 0.5 * space.shape[0]
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(300):
        assert all(space.contains(o) for o in obs)
        obs, *_ = env.step(rng.uniform([0, -3.14], [1, 3.14], (8, 2)))


@pytest.mark.parametrize("make", ["parallel", "vector", "gym"])
def test_envs_pickle_and_go_on_identically(make):
    import copy
    import pickle

    import gymnasium as gym

    if make == "parallel":
        env = crowdzoo.parallel_env(split="test")
        env.reset(seed=4)
        step = lambda e, a: e.step({"robot_0": a})  # noqa: E731
    elif make == "vector":
        env = crowdzoo.vector_env(2, split="test")
        env.reset(seed=4)
        step = lambda e, a: e.step(np.tile(a, (2, 1)))  # noqa: E731
    else:
        env = gym.make("crowdzoo/Crowd-v0", split="test").unwrapped
        env.reset(seed=4)
        step = lambda e, a: e.step(a)  # noqa: E731
    for _ in range(10):
        step(env, [0.8, 0.2])
    twins = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    for k in range(40):
        a = [0.5 + 0.01 * k, -0.3]
        ref = step(env, a)
        for t in twins:
            assert_same(step(t, a), ref)


def test_deleted_envs_are_freed():
    """Creating, resetting and deleting 100 envs (their spaces asked for every possible agent) frees them: no cache
    keeps an env alive, and memory grows by less than 2 MB (tracemalloc: 0.01 MB; 49 MB when `observation_space` carried
    an lru_cache)."""
    import gc
    import tracemalloc
    import weakref

    def one():
        env = crowdzoo.parallel_env(split="test")
        env.reset(seed=0)
        for a in env.possible_agents:
            env.observation_space(a), env.action_space(a)
        env.step({"robot_0": [0.5, 0.0]})
        env.close()
        return weakref.ref(env)

    for _ in range(3):
        one()  # warm caches that are meant to stay (episode set, numba)
    gc.collect()
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        refs = [one() for _ in range(100)]
        gc.collect()
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert all(r() is None for r in refs)
    assert grown < 2 * 2**20, f"{grown / 2**20:.1f} MB retained by 100 deleted envs"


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

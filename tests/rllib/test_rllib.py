"""crowdzoo under RLlib 2.61's new API stack: the adapter (`crowdzoo.envs.rllib.CrowdRLlibEnv`) on its own, then
docs/rllib.md's three snippets as written (PPO, two tiny iterations each), checked on what they leave behind."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray.rllib", reason='needs the rllib extra: pip install "crowdzoo[rllib]"')

from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.rllib.utils.pre_checks.env import check_multiagent_environments

import crowdzoo
from crowdzoo.envs.crowd_env import ROBOT
from crowdzoo.envs.rllib import CrowdRLlibEnv

DOC = Path(__file__).resolve().parents[2] / "docs" / "rllib.md"
BLOCKS = re.findall(r"^```python[ \t]*\n(.*?)^```[ \t]*$", DOC.read_text(), flags=re.S | re.M)
MAX_HUMANS = 40
"""A smaller `possible_agents` for the adapter tests (the synthetic episodes have fewer pedestrians)."""


def _pz(**kw):
    return crowdzoo.parallel_env(human_policy="orca", split="train", max_humans=MAX_HUMANS, **kw)


def _rollout(env, act, seed: int, steps: int):
    """Step `env` with `act(obs)` from `reset(seed=seed)`; the dicts of every step, the reset's first."""
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, rew, term, trunc, info = env.step(act(obs))
        out.append(obs)
        if term.get("__all__", term.get(ROBOT)) or trunc.get("__all__", trunc.get(ROBOT)):
            break
    return out


def test_rllibs_own_wrapper_still_freezes_the_agents():
    """Why `CrowdRLlibEnv` exists: RLlib's `ParallelPettingZooEnv` takes the agents of one reset for all the agents
    there will ever be. When this fails, RLlib has fixed it, and the adapter can shrink."""
    pz = _pz()
    pz.reset(seed=0)  # seeds the draw of the episode that ParallelPettingZooEnv's own reset meets
    env = ParallelPettingZooEnv(pz)
    assert len(env.possible_agents) < len(pz.possible_agents)
    with pytest.raises(ValueError, match="not the names of the agents in the env"):
        check_multiagent_environments(env)


@pytest.mark.parametrize("pedestrians", ["builtin", "agents"])
def test_adapter_passes_rllibs_env_check_and_knows_every_agent(pedestrians):
    env = CrowdRLlibEnv(_pz(), pedestrians=pedestrians)
    check_multiagent_environments(env)
    names = [ROBOT] + ([f"human_{k}" for k in range(MAX_HUMANS)] if pedestrians == "agents" else [])
    assert env.possible_agents == names
    assert set(env.observation_spaces) == set(env.action_spaces) == set(names)
    assert env.get_observation_space(ROBOT).shape == (56,) and env.get_action_space(ROBOT).shape == (2,)
    if pedestrians == "agents":
        assert env.get_observation_space("human_7").shape == (11,) and env.get_action_space("human_7").shape == (2,)
    with pytest.raises(ValueError, match="unknown pedestrians"):
        CrowdRLlibEnv(_pz(), pedestrians="orca")


def test_builtin_pedestrians_walk_as_in_crowdzoo_without_rllib():
    """pedestrians="builtin": RLlib sees robot_0 alone, and the world moves as `parallel_env` stepped with the
    robot's action only."""
    act = {ROBOT: np.array([0.7, 0.2])}
    ours = _rollout(CrowdRLlibEnv(_pz()), lambda obs: dict(act), seed=3, steps=60)
    ref = _rollout(_pz(), lambda obs: dict(act), seed=3, steps=60)
    assert len(ours) == len(ref)
    for a, b in zip(ours, ref):
        assert list(a) == [ROBOT]
        np.testing.assert_array_equal(a[ROBOT], b[ROBOT])


def test_agent_pedestrians_join_act_and_leave():
    """pedestrians="agents": pedestrians enter the dicts mid-episode with spaces RLlib knows, their actions move
    them off ORCA, and a pedestrian that has left never comes back."""
    env = CrowdRLlibEnv(_pz(), pedestrians="agents")
    obs, _ = env.reset(seed=0)
    first, seen, done = set(obs), set(obs), set()
    ref = _pz()
    ref.reset(seed=0)
    for t in range(300):
        actions = {a: np.full(2, 0.3 if a == ROBOT else 0.5, np.float32) for a in obs}
        obs, rew, term, trunc, info = env.step(actions)
        if t == 0:  # the same step without the pedestrians' actions: ORCA moves them elsewhere
            ref_obs, *_ = ref.step({ROBOT: actions[ROBOT]})
            assert any(not np.allclose(o, ref_obs[a]) for a, o in obs.items() if a != ROBOT)
        assert not (set(obs) & done), "an agent came back after it was done"
        assert set(rew) == set(term) - {"__all__"} == set(obs) and env.agents == list(obs)
        assert all(env.get_observation_space(a).contains(o) for a, o in obs.items() if a != ROBOT)
        assert all(rew[a] == 0.0 for a in rew if a != ROBOT)
        seen |= set(obs)
        done |= {a for a in obs if term[a] or trunc[a]}
        if term["__all__"] or trunc["__all__"]:
            assert term[ROBOT] or trunc[ROBOT]
            break
    assert seen - first, "no pedestrian entered during the episode"


@pytest.fixture
def snippet(ray_cluster):
    """Run docs/rllib.md's python block i as written (in this process, on the session's Ray cluster); its names."""

    def run(i: int) -> dict:
        ns: dict = {"__name__": f"docs_rllib_{i}"}
        exec(compile(BLOCKS[i], f"docs/rllib.md block {i}", "exec"), ns)
        return ns

    return run


def test_doc_has_three_snippets():
    assert len(BLOCKS) == 3


def test_single_agent_ppo_on_the_registered_id(snippet):
    ns = snippet(0)
    r = ns["result"]
    assert r["env_runners"]["num_env_steps_sampled_lifetime"] >= 400
    assert r["learners"]["default_policy"]["num_module_steps_trained"] > 0
    assert np.isfinite(r["learners"]["default_policy"]["policy_loss"])


def test_multi_agent_robot_learns_with_the_builtin_crowd(snippet):
    ns = snippet(1)
    r = ns["result"]
    assert set(r["env_runners"]["agent_steps"]) == {ROBOT}
    assert set(r["env_runners"]["module_episode_returns_mean"]) == {"robot"}
    assert r["learners"]["robot"]["num_module_steps_trained"] > 0


def test_multi_agent_pedestrians_learn_one_shared_policy(snippet):
    ns = snippet(2)
    r = ns["result"]
    agents = set(r["env_runners"]["agent_steps"])
    assert ROBOT in agents and len(agents) > 10 and all(a == ROBOT or a.startswith("human_") for a in agents)
    assert r["env_runners"]["module_episode_returns_mean"]["pedestrian"] == 0.0
    assert r["learners"]["robot"]["num_module_steps_trained"] > 0
    assert r["learners"]["pedestrian"]["num_module_steps_trained"] > 0


def test_registered_id_builds_on_a_remote_env_runner(ray_cluster):
    """A Ray worker has not imported crowdzoo: the "crowdzoo:" prefix of the id imports it there (without it the
    worker dies with an IndexError inside RLlib's env-runner validation)."""
    from ray.rllib.algorithms.ppo import PPOConfig

    config = (
        PPOConfig()
        .environment("crowdzoo:crowdzoo/Crowd-v0", env_config={"setting": "offline", "split": "train"})
        .env_runners(num_env_runners=1, num_cpus_per_env_runner=1)
        .training(train_batch_size_per_learner=100, minibatch_size=100, num_epochs=1)
        .rl_module(model_config={"fcnet_hiddens": [16]})
    )
    algo = config.build_algo()
    try:
        result = algo.train()
    finally:
        algo.stop()
    assert result["env_runners"]["num_env_steps_sampled_lifetime"] >= 100

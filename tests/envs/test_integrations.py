"""docs/integrations.md's library snippets run (a block is skipped only when a library it imports is missing),
and the fixed-slot view they rely on (`crowdzoo.envs.wrappers.FixedAgentsParallelEnv`) keeps its promises."""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import crowdzoo
from crowdzoo.envs.crowd_env import HUMAN_OBS_DIM, ROBOT
from crowdzoo.envs.wrappers import FixedAgentsParallelEnv, numeric_info

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass

REPO = Path(__file__).resolve().parents[2]
PAGE = REPO / "docs" / "integrations.md"
SNIPPET_TIMEOUT_S = 240


def python_blocks(text: str) -> list[tuple[str, str]]:
    """(section title, code) of every fenced ```python block, in order; the title is the nearest heading above."""
    blocks, title = [], ""
    for m in re.finditer(r"^(#{2,3}) ([^\n]+)$|^```python[ \t]*\n(.*?)^```[ \t]*$", text, flags=re.S | re.M):
        if m.group(2):
            title = m.group(2).strip()
        else:
            blocks.append((title, m.group(3)))
    return blocks


BLOCKS = python_blocks(PAGE.read_text())


def imported_libraries(code: str) -> list[str]:
    """The top-level modules `code` imports, less the standard library and crowdzoo."""
    names = set()
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return sorted(n for n in names if n not in sys.stdlib_module_names and n != "crowdzoo")


def test_every_library_has_a_snippet():
    titles = [t for t, _ in BLOCKS]
    for lib in ("Gymnasium wrappers", "Stable-Baselines3", "rsl-rl", "skrl", "TorchRL", "SuperSuit"):
        assert lib in titles, f"docs/integrations.md has no python block under '### {lib}'"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")  # torch on 2 shared cores (see conftest)
    env.setdefault("MUJOCO_GL", "egl")
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


@pytest.mark.parametrize("index", range(len(BLOCKS)), ids=lambda i: re.sub(r"\W+", "-", BLOCKS[i][0]).strip("-"))
def test_snippet_runs(index, tmp_path):
    """Each block runs in a fresh interpreter, as the README's do: the libraries leave process-wide state behind
    (`import torchrl.envs` imports mujoco before crowdzoo can pick its headless GL back end, and MuJoCo rendering
    later in the same process aborts), so running them in the test's process would break other tests."""
    title, code = BLOCKS[index]
    for lib in imported_libraries(code):
        if importlib.util.find_spec(lib) is None:
            pytest.skip(f"{lib} is not installed (docs/integrations.md, '{title}')")
    script = tmp_path / f"integrations_block{index + 1}.py"
    script.write_text(code)
    # in a scratch folder: whatever a library writes (logs, runs/) stays out of the repository
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=_env(), capture_output=True, text=True,
                          timeout=SNIPPET_TIMEOUT_S)
    assert proc.returncode == 0, (f"docs/integrations.md block {index + 1} ('{title}') exited {proc.returncode}:\n"
                                  f"{code}\n--- stderr ---\n{proc.stderr[-4000:]}")


# ------------------------------------------------------------------------------------------- the fixed-slot view
def test_fixed_view_keeps_every_slot_until_the_robot_ends():
    env = FixedAgentsParallelEnv(crowdzoo.parallel_env(max_humans=40))
    inner = env.env
    slots = env.possible_agents
    assert slots == inner.possible_agents[:41]
    rng = np.random.default_rng(0)
    obs, infos = env.reset(seed=0)
    ends = most = 0
    for _ in range(400):
        assert set(obs) == set(infos) == set(slots) and env.agents == slots
        assert "episode_id" not in infos[ROBOT] and "episode_index" in infos[ROBOT]
        before = set(inner.agents)
        actions = {a: env.action_space(a).sample() for a in slots}
        actions[ROBOT] = rng.uniform([0.5, -0.5], [1.0, 0.5])
        obs, rewards, terms, truncs, infos = env.step(actions)
        assert set(obs) == set(rewards) == set(terms) == set(truncs) == set(infos) == set(slots)
        assert len({(terms[a], truncs[a]) for a in slots}) == 1, "every slot ends with the robot, and only then"
        ended = terms[ROBOT] or truncs[ROBOT]
        for a in slots[1:]:
            assert obs[a].shape == (HUMAN_OBS_DIM,)
            assert ended or obs[a][10] == float(a in inner.agents)  # the in-scene flag
            if a not in before and a not in inner.agents:  # an empty slot: the env's masked zeros, reward 0
                assert not obs[a].any() and rewards[a] == 0.0 and infos[a] == {}
        most = max(most, len(inner.agents) - 1)
        if ended:
            ends += 1
            assert env.agents == [] and inner.agents == []
            obs, infos = env.reset()
    assert ends >= 1 and most >= 1


def test_fixed_view_is_the_env_for_the_agents_in_the_scene():
    """Same seed and actions: the view's robot and present pedestrians see what the env's do."""
    env = FixedAgentsParallelEnv(crowdzoo.parallel_env(max_humans=40))
    ref = crowdzoo.parallel_env(max_humans=40)
    robot_actions = np.random.default_rng(1).uniform([0.3, -0.5], [1.0, 0.5], (120, 2))
    obs, _ = env.reset(seed=3)
    ref_obs, _ = ref.reset(seed=3)
    for a in robot_actions:
        if not ref.agents:
            break
        obs, rew, term, trunc, _ = env.step({ROBOT: a, "human_39": np.zeros(2)})  # absent slots' actions: dropped
        ref_obs, ref_rew, ref_term, ref_trunc, _ = ref.step({ROBOT: a})
        for agent in ref_obs:
            np.testing.assert_array_equal(obs[agent], ref_obs[agent])
        assert rew[ROBOT] == ref_rew[ROBOT] and term[ROBOT] == ref_term[ROBOT] and trunc[ROBOT] == ref_trunc[ROBOT]


def test_robot_only_view():
    env = FixedAgentsParallelEnv(crowdzoo.parallel_env(), agents=[ROBOT])
    obs, infos = env.reset(seed=0)
    assert list(obs) == [ROBOT] == env.agents and env.observation_space(ROBOT).shape == (56,)
    assert env.unwrapped is env  # libraries that read unwrapped.possible_agents (skrl) see the slots
    for _ in range(400):
        obs, rewards, terms, truncs, infos = env.step({ROBOT: np.array([1.0, 0.0])})
        assert list(obs) == list(rewards) == [ROBOT]
        if terms[ROBOT] or truncs[ROBOT]:
            break
    assert terms[ROBOT] or truncs[ROBOT]
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({ROBOT: np.zeros(2)})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not slots"):
        env.step({ROBOT: np.zeros(2), "human_0": np.zeros(2)})
    with pytest.raises(ValueError, match="robot_0"):
        FixedAgentsParallelEnv(crowdzoo.parallel_env(), agents=["human_0"])
    with pytest.raises(KeyError, match="not a possible agent"):
        FixedAgentsParallelEnv(crowdzoo.parallel_env(max_humans=5), agents=[ROBOT, "human_7"])


def test_fixed_view_passes_pettingzoos_parallel_api_test():
    from pettingzoo.test import parallel_api_test

    parallel_api_test(FixedAgentsParallelEnv(crowdzoo.parallel_env(max_humans=40)), num_cycles=200)


def test_fixed_view_pickles():
    import pickle

    env = FixedAgentsParallelEnv(crowdzoo.parallel_env(max_humans=40))
    env.reset(seed=0)
    copy = pickle.loads(pickle.dumps(env))
    a = {ROBOT: np.array([0.8, 0.1])}
    o1 = env.step(a)[0]
    o2 = copy.step(a)[0]
    for k in o1:
        np.testing.assert_array_equal(o1[k], o2[k])


def test_numeric_info():
    info = {"episode_id": "synthetic/train/3", "episode_index": 3, "goal": False, "speed": 0.5,
            "flags": np.zeros(2, bool), "names": np.array(["a"])}
    assert numeric_info(info).keys() == {"episode_index", "goal", "speed", "flags"}


def test_gym_env_rejects_an_unknown_option_in_pythons_words():
    """TorchRL's GymEnv passes `frameskip` and retries without it only on Python's own wording."""
    import gymnasium as gym

    with pytest.raises(TypeError, match=r"unexpected keyword argument 'frameskip'.*unknown option\(s\)"):
        gym.make("crowdzoo/Crowd-v0", frameskip=1)

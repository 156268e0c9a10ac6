"""One MPC policy over two typed axes (where it aims × its safety cost), and the one table of policy names."""

from __future__ import annotations

import numpy as np
import pytest

import crowdzoo
from crowdzoo.config import FOLLOW_POINTS, MPC_COSTS, MPCCost, mpc_cost
from crowdzoo.envs.vector import CrowdVectorEnv
from crowdzoo.policies.base import POLICIES, make_policy, policy_names, register
from crowdzoo.scenarios import get_episodes

PRESETS = {
    "mpc": ("goal", "paper"),
    "mpc-nearest": ("goal", "nearest"),
    "mpc-carrot": ("carrot", "nearest"),
    "mpc-margin": ("carrot", "margin"),
    "mpc-lookahead": ("carrot", "lookahead"),
    "mpc-plan": ("plan", "lookahead"),
}


def _observations(n_steps: int = 6) -> np.ndarray:
    """Robot observations of 4 synthetic test episodes over a few steps of straight driving (crowds near)."""
    venv = CrowdVectorEnv(4, episodes=get_episodes("synthetic", "test")[:4])
    obs, _ = venv.reset(seed=0)
    out = [obs]
    for _ in range(n_steps):
        obs, *_ = venv.step(np.tile([[0.8, 0.1]], (4, 1)))
        out.append(obs)
    return np.concatenate(out)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_each_named_mpc_is_its_composition(name):
    follow, cost = PRESETS[name]
    named = make_policy(name)
    composed = crowdzoo.make_policy("mpc", follow=follow, cost=cost)
    assert (named.follow, named.cost) == (follow, MPC_COSTS[cost])
    obs = _observations()
    assert np.array_equal(named.act(obs), composed.act(obs))


def test_cost_presets_hold_the_documented_values():
    assert MPC_COSTS["paper"] == MPCCost()
    assert MPC_COSTS["nearest"].to_dict() == {"safety": "nearest", "safety_weight": 1.0, "margin": 0.0,
                                              "margin_weight": 0.0, "lookahead": 0.0, "lookahead_weight": 1.0}
    assert (MPC_COSTS["margin"].safety_weight, MPC_COSTS["margin"].margin, MPC_COSTS["margin"].margin_weight) == (
        0.1, 0.6, 20.0)
    assert MPC_COSTS["lookahead"] == MPC_COSTS["margin"].replace(margin=0.65, lookahead=2.0)
    assert mpc_cost("margin", lookahead=2.0).preset is None
    assert mpc_cost({"safety": "nearest"}).preset == "nearest"  # an old checkpoint's mpc_options


@pytest.mark.parametrize("follow", FOLLOW_POINTS)
@pytest.mark.parametrize("cost", sorted(MPC_COSTS))
def test_every_combination_drives(follow, cost):
    policy = make_policy("mpc", follow=follow, cost=cost)
    a = policy.act(_observations(1))
    assert a.shape == (8, 2) and np.all(np.isfinite(a))


def test_the_follow_points_differ_where_they_should():
    obs = _observations(0)
    goal = make_policy("mpc").follow_points(obs)
    assert np.array_equal(goal, obs[:, 4:6])  # the paper's MPC aims at the goal itself
    carrot = make_policy("mpc-carrot").follow_points(obs)
    dist = np.linalg.norm(carrot, axis=1)
    assert np.all(dist <= 4.0 + 1e-9) and np.all(dist >= min(1.0, 4.0) - 1e-9)


def test_bad_options_name_the_valid_ones():
    with pytest.raises(ValueError, match="valid follow points"):
        make_policy("mpc", follow="north")
    with pytest.raises(ValueError, match="valid costs"):
        make_policy("mpc", cost="cheap")
    with pytest.raises(TypeError, match="valid options"):
        mpc_cost("margin", width=2.0)
    with pytest.raises(ValueError, match="planner applies"):
        make_policy("mpc", follow="goal", planner=object())
    with pytest.raises(ValueError, match="valid policies"):
        make_policy("nope")


def test_one_table_of_names_and_registering_one_of_your_own():
    assert set(POLICIES) <= set(policy_names())
    with pytest.raises(ValueError, match="built in"):
        register("mpc", lambda **kw: None)

    class Still:
        name = "still"

        def __init__(self, speed=0.0):
            self.speed = speed

        def reset(self, env_ids=None):
            pass

        def act(self, obs):
            return np.tile([[self.speed, 0.0]], (len(obs), 1))

    register("test-still", Still, speed=0.1)
    assert "test-still" in policy_names()
    p = make_policy("test-still")
    assert p.speed == 0.1 and make_policy("test-still", speed=0.2).speed == 0.2


def test_eval_runs_an_unnamed_combination(tmp_path, capsys):
    """`crowdzoo eval --policy mpc --follow goal --cost margin`: an MPC that has no preset name."""
    import json

    from crowdzoo.cli import main

    out = tmp_path / "r.json"
    assert main(["eval", "--policy", "mpc", "--follow", "goal", "--cost", "margin", "--episodes", "2",
                 "--num-envs", "2", "--quiet", "--json", str(out)]) == 0
    assert len(json.loads(out.read_text())["records"]) == 2
    assert main(["eval", "--policy", "orca", "--cost", "margin", "--episodes", "1", "--quiet"]) == 2
    assert "takes no cost" in capsys.readouterr().err

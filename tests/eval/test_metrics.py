"""Metrics definitions and the evaluation harness."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowdzoo.config import MPC_COSTS
from crowdzoo.eval.metrics import EpisodeRecord, aggregate, format_table
from crowdzoo.eval.runner import evaluate
from crowdzoo.policies.base import make_policy, policy_names
from crowdzoo.scenarios import get_episodes


def rec(outcome, time, length, mind, steps, stopped):
    return EpisodeRecord("e", outcome, time, length, mind, steps, stopped)


def test_aggregate_definitions():
    records = [
        rec("success", 10.0, 9.0, 0.8, 100, 0),
        rec("success", 14.0, 11.0, 1.2, 140, 14),
        rec("collision", 3.0, 2.0, 0.4, 30, 0),
        rec("timeout", 30.0, 5.0, math.inf, 300, 36),
    ]
    m = aggregate(records)
    assert (m["SR"], m["CR"], m["TR"]) == (0.5, 0.25, 0.25)
    assert m["NT"] == pytest.approx(12.0)  # successes only
    assert m["PL"] == pytest.approx((9 + 11) / 2)  # successes only, as NT
    assert m["MP"] == pytest.approx((0.8 + 1.2 + 0.4) / 3)  # episodes that saw someone
    assert m["FF"] == pytest.approx(50 / 570)  # pooled control steps


def test_aggregate_edge_cases():
    m = aggregate([rec("collision", 1.0, 1.0, 0.3, 10, 0)])
    assert math.isnan(m["NT"]) and math.isnan(m["PL"])
    with pytest.raises(ValueError):
        aggregate([])
    table = format_table({"x": m})
    assert "| x | 0.000 | 1.000 | 0.000 | – | – | 0.30 | 0.000 |" in table


def test_policies_registered():
    assert {"straight", "orca", "mpc", "mpc-nearest", "mpc-carrot", "mpc-margin", "mpc-lookahead",
            "mpc-plan"} <= set(policy_names())
    with pytest.raises(ValueError, match="valid policies"):
        make_policy("teleport")


@pytest.mark.parametrize("name", ["orca", "mpc", "mpc-plan"])
def test_evaluation_independent_of_batch_size(name):
    eps = get_episodes("synthetic", "test")[:6]
    one = evaluate(make_policy(name), eps, human_policy="orca", num_envs=1)
    many = evaluate(make_policy(name), eps, human_policy="orca", num_envs=4)
    assert [r.to_json() for r in one.records] == [r.to_json() for r in many.records]


def test_evaluation_records_match_a_manual_rollout():
    import crowdzoo

    eps = get_episodes("synthetic", "test")
    res = evaluate(make_policy("straight"), eps[:3], human_policy="replay", num_envs=2)
    env = crowdzoo.parallel_env(human_policy="replay", split="test")
    pol = make_policy("straight")
    for k in range(3):
        obs, _ = env.reset(options={"episode": k})
        length, steps, mind = 0.0, 0, math.inf
        while env.agents:
            obs, _, _, _, info = env.step({"robot_0": pol.act(obs["robot_0"][None])[0]})
            length += info["robot_0"]["path_length"]
            mind = min(mind, info["robot_0"]["min_distance"])
            steps += 1
        r = res.records[k]
        assert r.steps == steps and r.path_length == pytest.approx(length)
        assert r.min_distance <= mind + 1e-12
        want = "collision" if info["robot_0"]["collision"] else ("success" if info["robot_0"]["goal"] else "timeout")
        assert r.outcome == want


def test_mpc_carrot_aims_past_a_near_goal_and_at_a_middle_one():
    """`mpc-carrot` is `mpc-nearest` with the carrot prior's follow point: the goal itself when it lies 1-4 m away,
    1 m ahead towards it when it is nearer."""
    from crowdzoo.core.observation import split_observation
    from crowdzoo.envs.vector import CrowdVectorEnv

    venv = CrowdVectorEnv(2, episodes=get_episodes("synthetic", "test"))
    obs, _ = venv.reset(seed=0)
    obs = np.asarray(obs, np.float64).copy()
    g = split_observation(obs).goal
    carrot, nearest = make_policy("mpc-carrot"), make_policy("mpc-nearest")
    for dist, same in ((2.5, True), (0.5, False)):
        obs[:, 4:6] = g / np.linalg.norm(g, axis=1, keepdims=True) * dist
        a, b = carrot.act(obs), nearest.act(obs)
        assert np.array_equal(a, b) == same, dist


def test_mpc_lookahead_is_caught_from_behind_less_often_on_eth(eth_ucy_dir):
    """`mpc-lookahead` is `mpc-margin` with m = 0.65 and the 2 s lookahead (cost preset "lookahead"). On the 100 offline ETH
    test episodes, where replayed pedestrians walk faster than the robot and never give way, it collides less
    often than `mpc-margin` and succeeds more often."""
    policy = make_policy("mpc-lookahead")
    assert (policy.mpc.margin, policy.mpc.lookahead, policy.mpc.lookahead_weight) == (0.65, 2.0, 1.0)
    assert policy.cost == MPC_COSTS["lookahead"] and policy.follow == "carrot"
    eps = [e for e in get_episodes("eth_ucy", "test", data_dir=str(eth_ucy_dir)) if e.scene == "eth"]
    assert len(eps) == 100
    look = evaluate(policy, eps, human_policy="replay", num_envs=16).metrics
    margin = evaluate(make_policy("mpc-margin"), eps, human_policy="replay", num_envs=16).metrics
    assert look["CR"] < margin["CR"] and look["SR"] > margin["SR"], (look, margin)


def test_mpc_plan_waits_for_gaps_in_eths_streams(eth_ucy_dir):
    """`mpc-plan` is `mpc-lookahead` aimed at the space-time planner's point (1 s along a path that stays clear of
    3 s of constant-velocity predictions). On the 100 offline ETH test episodes, the fast streams that carry the
    carrot-aimed MPC along, it collides clearly less often than `mpc-lookahead` (measured: 10 against 18)."""
    policy = make_policy("mpc-plan")
    assert policy.planner.config.follow_time == 1.0 and policy.mpc.lookahead == 2.0
    eps = [e for e in get_episodes("eth_ucy", "test", data_dir=str(eth_ucy_dir)) if e.scene == "eth"]
    plan = evaluate(policy, eps, human_policy="replay", num_envs=16).metrics
    look = evaluate(make_policy("mpc-lookahead"), eps, human_policy="replay", num_envs=16).metrics
    assert plan["CR"] < look["CR"] - 0.04 and plan["SR"] > look["SR"], (plan, look)

def test_mpc_margin_is_mpc_carrot_with_the_margin_cost_and_crosses_faster():
    """`mpc-margin` plans with the "margin" cost; on synthetic test episodes (online) it reaches the goal at least as
    often as `mpc-carrot`, the paper's soft cost with the same follow point, and clearly sooner."""
    policy = make_policy("mpc-margin")
    assert (policy.mpc.safety, policy.mpc.safety_weight, policy.mpc.margin, policy.mpc.margin_weight) == (
        "nearest", 0.1, 0.6, 20.0)
    eps = get_episodes("synthetic", "test")[:24]
    margin = evaluate(policy, eps, human_policy="orca", num_envs=8).metrics
    carrot = evaluate(make_policy("mpc-carrot"), eps, human_policy="orca", num_envs=8).metrics
    assert margin["SR"] >= carrot["SR"]
    assert margin["NT"] < 0.85 * carrot["NT"], (margin, carrot)

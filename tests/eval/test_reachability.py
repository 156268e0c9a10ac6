"""The offline reachability ceiling: what no robot with v <= v_max can solve against recorded pedestrians."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowdzoo.config import DEFAULT
from crowdzoo.eval.reachability import offline_reachability, reachability_summary
from crowdzoo.eval.runner import evaluate
from crowdzoo.policies.base import make_policy
from crowdzoo.scenarios import get_episodes
from crowdzoo.core.episode import Episode

DT = DEFAULT.world.dt
V = DEFAULT.robot.v_max


def static_episode(humans, start=(0.0, 0.0), goal=(6.0, 0.0), limit=None, moving=None) -> Episode:
    """Pedestrians standing at `humans` (N, 2), or walking from there at `moving` (N, 2) m/s."""
    pos = np.asarray(humans, float).reshape(-1, 2)
    vel = np.zeros_like(pos) if moving is None else np.asarray(moving, float).reshape(-1, 2)
    limit = limit or 3.0 * math.dist(start, goal) / V
    T = int(round(limit / DT)) + 1
    t = np.arange(T)[:, None, None] * DT
    return Episode(
        name="reach", dataset="test", scene="test", seed=0, dt=DT, robot_start=np.array(start, float),
        robot_goal=np.array(goal, float), robot_heading=0.0, time_limit=float(limit),
        human_positions=pos[None] + vel[None] * t, human_velocities=np.broadcast_to(vel, (T, len(pos), 2)).copy(),
        human_active=np.ones((T, len(pos)), bool), human_goals=pos + vel * limit,
        human_pref_speed=np.linalg.norm(vel, axis=-1),
    )


def ring(center, radius, n):
    a = np.arange(n) * 2 * np.pi / n
    return np.stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)], 1)


def test_empty_scene_arrives_as_fast_as_v_max_allows():
    ep = static_episode(np.zeros((0, 2)))
    steps = math.floor((6.0 - DEFAULT.world.goal_radius) / (V * DT)) + 1  # first step strictly inside the radius
    est = offline_reachability(ep, bound=False, resolution=0.02)
    assert est.solvable and abs(est.arrival_step - steps) <= 1
    # the bound's relaxed robot is faster (√2·h per step), never slower
    for h in (0.02, 0.05, 0.1):
        b = offline_reachability(ep, resolution=h)
        assert b.solvable and b.arrival_step <= steps
        assert b.arrival_step >= math.floor((6.0 - DEFAULT.world.goal_radius - h) / (V * DT + math.sqrt(2) * h))


def test_a_closed_ring_around_the_goal_is_unsolvable_and_a_gap_opens_it():
    wall = ring((6.0, 0.0), 1.5, 40)  # 0.24 m apart: no gap wider than d_c
    r = offline_reachability(static_episode(wall))
    assert not r.solvable and r.arrival_step is None and r.emptied_at is None  # free space remains, goal shut
    gap = wall[np.abs(np.arctan2(wall[:, 1], wall[:, 0] - 6.0) - np.pi) > 0.6]  # open the side facing the start
    assert offline_reachability(static_episode(gap), bound=False).solvable


def test_a_closing_crowd_catches_the_robot_wherever_it_goes():
    start = np.array([0.0, 0.0])
    pos = ring(start, 4.0, 80)
    inward = -(pos - start) / 4.0 * 1.5  # 1.5 m/s towards the start, faster than the robot can leave
    r = offline_reachability(static_episode(pos, moving=inward, goal=(6.0, 0.0)))
    assert not r.solvable and r.emptied_at is not None
    # the ring reaches d_c of the start after (4 - 0.5) / 1.5 s; the set empties about then
    assert r.emptied_at <= math.ceil((4.0 - DEFAULT.world.collision_distance) / 1.5 / DT) + 1


def test_every_episode_a_policy_solved_offline_is_reachable_no_later():
    """Soundness against the world itself: the bound may never call an episode a policy solved unsolvable."""
    eps = get_episodes("synthetic", "test")
    eps = [eps[i] for i in range(40)]
    ceiling = reachability_summary(eps)
    solved = 0
    for name in ("straight", "mpc"):
        res = evaluate(make_policy(name), eps, human_policy="replay", num_envs=8)
        for rec, reach in zip(res.records, ceiling["per_episode"]):
            assert rec.episode == reach["name"]
            if rec.outcome == "success":
                solved += 1
                assert reach["solvable"] and reach["arrival_step"] <= rec.steps, rec.episode
    assert solved >= 20
    assert 0.0 <= ceiling["solvable"] <= 1.0 and ceiling["episodes"] == 40


def test_bad_resolution_is_refused():
    ep = static_episode(np.zeros((0, 2)))
    for h in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="resolution"):
            offline_reachability(ep, resolution=h)

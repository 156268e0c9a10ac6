"""The social-navigation metrics (crowdzoo.eval.social): every metric on hand-made trajectories with known answers,
the robot-free counterfactual against a fresh simulation, exact zero impact of a far-away robot, and invariance to
the batch size and padding."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from crowdzoo.config import DEFAULT
from crowdzoo.control.grouping import group_humans_batch, group_labels_batch
from crowdzoo.core.episode import Episode
from crowdzoo.core.world import World
from crowdzoo.eval.metrics import METRICS, EpisodeRecord, aggregate
from crowdzoo.eval.runner import evaluate
from crowdzoo.eval.social import (IMPACT_METRICS, OFFLINE_NOTE, SOCIAL_METRICS, SocialMetrics, aggregate_social,
                                  format_social_table, in_group_space, metric_label, time_to_collision)
from crowdzoo.eval.stats import _Columns, confidence_intervals
from crowdzoo.humans import make_behaviour
from crowdzoo.policies.base import make_policy
from crowdzoo.scenarios import get_episodes

DT = DEFAULT.world.dt


# ----------------------------------------------------------------------------------- hand-made trajectories


class FakeWorld:
    """The state a recorder reads, set by hand (one env, N pedestrians of radius 0.25 m, replayed)."""

    def __init__(self, n: int, config=DEFAULT):
        self.num_envs, self.N, self.config = 1, n, config
        self.humans = SimpleNamespace(name="replay")
        self.robot_pose, self.robot_control, self.robot_goal = np.zeros((1, 3)), np.zeros((1, 2)), np.zeros((1, 2))
        self.human_pos, self.human_vel = np.zeros((1, n, 2)), np.zeros((1, n, 2))
        self.human_active = np.zeros((1, n), bool)
        self.human_radius = np.full((1, n), config.world.human_radius)
        self.t = np.zeros(1, np.int64)

    def set(self, t, pose, control, hpos, hvel):
        self.t[0] = t
        self.robot_pose[0], self.robot_control[0] = pose, control
        self.human_pos[0], self.human_vel[0] = hpos, hvel
        self.human_active[0] = True


def run(poses, controls, goal, humans=None, human_vel=None, outcome=None):
    """The social values of one hand-made episode: robot poses (T+1, 3) and controls (T+1, 2) (row 0: the reset,
    at rest), pedestrians (T+1, N, 2) with velocities, the goal (2,)."""
    poses, controls = np.asarray(poses, float), np.asarray(controls, float)
    T = len(poses) - 1
    humans = np.zeros((T + 1, 0, 2)) if humans is None else np.asarray(humans, float)
    human_vel = np.zeros_like(humans) if human_vel is None else np.asarray(human_vel, float)
    world = FakeWorld(humans.shape[1])
    world.robot_goal[0] = goal
    rec = SocialMetrics()
    world.set(0, poses[0], controls[0], humans[0], human_vel[0])
    rec.begin(world, 0, 0, SimpleNamespace(robot_start=poses[0, :2], num_humans=humans.shape[1]))
    for t in range(1, T + 1):
        world.set(t, poses[t], controls[t], humans[t], human_vel[t])
        rec.step_batch(world, np.array([True]), np.array([0]), None)
    step = np.diff(poses[:, :2], axis=0)
    path = float(np.hypot(step[:, 0], step[:, 1]).sum())
    if outcome is None:
        outcome = "success" if np.hypot(*(goal - poses[-1, :2])) < DEFAULT.world.goal_radius else "timeout"
    d = np.hypot(*(humans - poses[:, None, :2]).transpose(2, 0, 1)) if humans.shape[1] else np.full((T + 1, 1), np.inf)
    record = EpisodeRecord("e", outcome, T * DT, path, float(d.min()), T,
                           int((controls[1:, 0] < DEFAULT.world.stop_speed).sum()))
    rec.end(world, 0, 0, record)
    return rec.values[0]


def line(speeds, y=0.0, heading=0.0):
    """Poses and controls of a robot driving along a straight line from (0, y) at the given speed per step."""
    speeds = np.r_[0.0, np.asarray(speeds, float)]
    x = np.cumsum(speeds * DT)
    poses = np.stack([x * math.cos(heading), y + x * math.sin(heading), np.full_like(x, heading)], axis=1)
    return poses, np.stack([speeds, np.zeros_like(speeds)], axis=1)


def test_a_straight_run():
    poses, controls = line(np.ones(48))
    v = run(poses, controls, goal=(5.0, 0.0))
    assert v["SPL"] == 1.0  # 4.8 m driven (then within the 0.3 m goal radius) of a 5 m straight line
    assert v["accel_max"] == pytest.approx(10.0) and v["accel_mean"] == pytest.approx(10.0 / 48)  # from rest
    assert v["jerk_max"] == pytest.approx(100.0) and v["jerk"] == pytest.approx(200.0 / 48)  # +100 then -100
    assert v["ang_accel_max"] == v["ang_accel_mean"] == 0.0
    assert v["path_irregularity"] == 0.0 and v["time_stalled"] == 0.0 and v["failure_to_progress"] == 0
    assert v["intimate_space_time"] == v["personal_space_time"] == 0.0 and v["group_intrusions"] == 0
    assert v["min_ttc"] is None and v["mean_min_distance"] is None  # nobody there
    assert v["ped_impact"] is None and v["ped_impact_note"] == OFFLINE_NOTE


def test_spl_of_a_detour_and_of_a_failure():
    poses, controls = line(np.ones(47))
    v = run(poses, controls, goal=(4.0, 0.0), outcome="success")  # 4.7 m for a 4 m line
    assert v["SPL"] == pytest.approx(4.0 / 4.7)
    assert run(poses, controls, goal=(9.0, 0.0))["SPL"] == 0.0  # a timeout scores 0


@pytest.mark.parametrize("stop, stuck", [(60, 1), (40, 0)])
def test_stop_and_go(stop, stuck):
    speeds = np.r_[np.ones(10), np.zeros(stop), np.ones(10)]
    poses, controls = line(speeds)
    v = run(poses, controls, goal=(10.0, 0.0))
    T = speeds.size
    assert v["time_stalled"] == pytest.approx(stop * DT)
    assert v["failure_to_progress"] == stuck  # a 6 s stop is longer than the 5 s window, a 4 s stop is not
    assert v["accel_max"] == pytest.approx(10.0) and v["accel_mean"] == pytest.approx(30.0 / T)  # go, stop, go
    assert v["jerk_max"] == pytest.approx(100.0) and v["jerk"] == pytest.approx(600.0 / T)
    assert v["path_irregularity"] == 0.0


def test_a_circle():
    R, T = 1.0, 63  # v = 1 m/s, ω = 1 rad/s: a full circle in 6.3 s
    theta = np.arange(T + 1) * DT
    poses = np.stack([R * np.sin(theta), R * (1 - np.cos(theta)), theta], axis=1)
    controls = np.r_[[[0.0, 0.0]], np.tile([1.0, 1.0], (T, 1))]
    v = run(poses, controls, goal=(100.0, 0.0))  # straight ahead: the straight line needs no turn
    path = T * 2 * R * math.sin(DT / 2)  # the chords
    assert v["path_irregularity"] == pytest.approx(T * DT / path, rel=1e-12)  # ≈ 1/R rad/m
    assert v["ang_accel_max"] == pytest.approx(10.0) and v["ang_accel_mean"] == pytest.approx(10.0 / T)
    assert v["SPL"] == 0.0
    # Facing away from the goal, the turn the straight line needs (π) is not irregular.
    away = run(poses, controls, goal=(-100.0, 0.0))
    assert away["path_irregularity"] == pytest.approx((T * DT - math.pi) / path, rel=1e-12)


def test_a_pass_inside_the_personal_zone():
    poses, controls = line(np.ones(100))
    ped = np.tile([[5.0, 0.9]], (101, 1, 1))  # stands 0.9 m beside the line (centres): 0.4 m between bodies
    v = run(poses, controls, goal=(10.0, 0.0), humans=ped)
    x = poses[1:, 0]
    centre = np.hypot(x - 5.0, 0.9)
    edge = centre - 0.5
    assert v["personal_space_time"] == pytest.approx(DT * np.sum(edge < 1.2)) == pytest.approx(2.9)  # 36 ≤ t ≤ 64
    assert v["intimate_space_time"] == pytest.approx(DT * np.sum(edge < 0.45)) == pytest.approx(0.7)  # 47 ≤ t ≤ 53
    assert v["mean_min_distance"] == pytest.approx(centre.mean(), rel=1e-12)
    assert v["min_ttc"] is None  # it passes 0.9 m wide of d_c = 0.5 m: never on a collision course


def test_a_head_on_approach_with_a_known_ttc():
    T = 5
    poses, controls = line(np.ones(T))
    ped = np.stack([5.0 - np.arange(T + 1) * DT, np.zeros(T + 1)], axis=1)[:, None]
    vel = np.tile([[-1.0, 0.0]], (T + 1, 1, 1))
    v = run(poses, controls, goal=(20.0, 0.0), humans=ped, human_vel=vel)
    assert v["min_ttc"] == pytest.approx((5.0 - 2 * T * DT - 0.5) / 2.0)  # closing at 2 m/s to d_c: 1.75 s
    assert time_to_collision(np.array([5.0, 0.0]), np.array([-2.0, 0.0]), 0.5) == pytest.approx(2.25)
    assert time_to_collision(np.array([0.3, 0.0]), np.array([1.0, 0.0]), 0.5) == 0.0  # already in collision
    assert time_to_collision(np.array([5.0, 0.0]), np.array([2.0, 0.0]), 0.5) == math.inf  # separating
    assert time_to_collision(np.array([5.0, 1.0]), np.array([-2.0, 0.0]), 0.5) == math.inf  # passes wide
    assert time_to_collision(np.array([5.0, 0.0]), np.array([0.0, 0.0]), 0.5) == math.inf  # no relative motion
    # Crossing at right angles: the pedestrian walks from (3, -3) up at 1 m/s into the robot's line at 1 m/s.
    ttc = time_to_collision(np.array([3.0, -3.0]), np.array([-1.0, 1.0]), 0.5)
    assert ttc == pytest.approx((3.0 * math.sqrt(2) - 0.5) / math.sqrt(2))


def test_a_path_through_a_groups_hull():
    poses, controls = line(np.ones(100))
    group = np.array([[5.0, -0.9], [5.0, 0.9], [6.2, -0.9]])  # a standing group: the chain A-B, A-C (ε_p = 2 m)
    ped = np.tile(group, (101, 1, 1))
    v = run(poses, controls, goal=(10.0, 0.0), humans=ped)
    # Inside the triangle grown by 0.25 m along y = 0: from x = 4.75 to where the edge B-C is 0.25 m away.
    right = 5.6 + 0.25 * math.hypot(1.2, 1.8) / 1.8
    x = poses[1:, 0]
    assert v["group_intrusions"] == 1
    assert v["group_intrusion_time"] == pytest.approx(DT * np.sum((x >= 4.75) & (x <= right))) == pytest.approx(1.2)
    beside = run(*line(np.ones(100), y=3.0), goal=(10.0, 3.0), humans=ped)
    assert beside["group_intrusions"] == 0 and beside["group_intrusion_time"] == 0.0


def test_in_group_space_cases():
    r = DEFAULT.world.human_radius
    tri = np.array([[[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]]])
    one = np.array([[0, 0, 0]])
    assert in_group_space(np.array([[0.5, 0.5]]), tri, one, r)[0]  # inside
    assert in_group_space(np.array([[1.2, 1.0]]), tri, one, r)[0]  # outside, 0.14 m from the edge
    assert not in_group_space(np.array([[1.5, 1.5]]), tri, one, r)[0]  # 0.71 m out
    assert not in_group_space(np.array([[0.5, 0.5]]), tri, np.array([[0, 1, 2]]), r)[0]  # three singletons
    pair = np.array([[[0.0, 0.0], [1.0, 0.0], [9.0, 9.0]]])
    assert in_group_space(np.array([[0.5, 0.2]]), pair, np.array([[0, 0, -1]]), r)[0]  # between the two
    assert not in_group_space(np.array([[0.5, 0.4]]), pair, np.array([[0, 0, -1]]), r)[0]
    both = in_group_space(np.array([[0.5, 0.5], [1.5, 1.5]]), np.concatenate([tri, tri]), np.array([[0, 0, 0]] * 2), r)
    assert both.tolist() == [True, False]  # each env on its own


def test_group_labels_batch_is_group_humans_batch():
    rng = np.random.default_rng(3)
    for _ in range(50):
        B, K = int(rng.integers(1, 5)), int(rng.integers(0, 12))
        pos = rng.uniform(0, 6, (B, K, 2))
        vel = rng.normal(0, 1, (B, K, 2)) * (rng.random((B, K, 1)) > 0.3)
        mask = rng.random((B, K)) > 0.2
        np.testing.assert_array_equal(group_labels_batch(pos, vel, mask),
                                      group_humans_batch(pos, vel, mask, backend="components"))


# ----------------------------------------------------------------------------------- the counterfactual crowd


def _episodes(k: int, dataset: str = "synthetic"):
    eps = get_episodes(dataset, "test")
    return [eps[i] for i in range(k)]


def _fresh_robot_free(episode, steps: int):
    world = World(1, make_behaviour("orca"), robot_present=False)
    world.reset([episode])
    rng = np.random.default_rng(0)
    n = episode.num_humans
    pos, vel, on = [world.human_pos[0, :n].copy()], [world.human_vel[0, :n].copy()], [world.human_active[0, :n].copy()]
    for _ in range(steps):
        ev = world.step(rng.uniform(-1, 1, (1, 2)))  # no robot: whatever it is told, it is not there
        assert not ev.collision[0] and not ev.goal[0] and ev.min_distance[0] == math.inf
        pos.append(world.human_pos[0, :n].copy())
        vel.append(world.human_vel[0, :n].copy())
        on.append(world.human_active[0, :n].copy())
    np.testing.assert_array_equal(world.robot_pose[0], [*episode.robot_start, episode.robot_heading])
    return np.array(pos), np.array(vel), np.array(on)


def test_the_counterfactual_is_a_fresh_robot_free_simulation_bit_for_bit():
    eps = _episodes(5)
    rec = SocialMetrics(keep_counterfactual=True)
    result = evaluate(make_policy("mpc"), eps, human_policy="orca", num_envs=2, recorders=[rec])
    moved = False
    for k, ep in enumerate(eps):
        T = result.records[k].steps
        pos, vel, on = rec.counterfactual_tracks[k]
        assert pos.shape == (T + 1, ep.num_humans, 2)
        fresh = _fresh_robot_free(ep, T)
        for a, b in zip((pos, vel, on), fresh):
            np.testing.assert_array_equal(a, b)
        moved |= rec.values[k]["ped_impact"]["ped_yielded"] > 0
    assert moved  # the robot did change the crowd somewhere: the twin is not the world itself


def test_a_robot_that_never_comes_near_anyone_has_exactly_zero_impact():
    far = [dataclasses.replace(ep, robot_start=ep.robot_start + 1000.0, robot_goal=ep.robot_goal + 1000.0)
           for ep in _episodes(3)]
    result = evaluate(make_policy("straight"), far, human_policy="orca", num_envs=2, social=True)
    for r in result.records:
        impact = r.social["ped_impact"]
        assert impact["pedestrians"] > 0
        assert (impact["ped_extra_path"], impact["ped_extra_time"], impact["ped_speed_loss"],
                impact["ped_yielded"]) == (0.0, 0.0, 0.0, 0)
    near = evaluate(make_policy("straight"), _episodes(3), human_policy="orca", num_envs=2, social=True)
    assert any(r.social["ped_impact"]["ped_yielded"] > 0 for r in near.records)


class Stand:
    """A robot policy that stands still."""

    name = "stand"

    def reset(self, env_ids):
        pass

    def act(self, obs):
        return np.zeros((obs.shape[0], 2))


def _in_the_way(robot_y: float) -> Episode:
    """One pedestrian walking from (0, 0) to (10, 0) at 1 m/s; the robot stands at (5, robot_y)."""
    T = 200
    pos = np.stack([np.minimum(np.arange(T) * DT, 10.0), np.zeros(T)], axis=1)[:, None]
    vel = np.zeros_like(pos)
    vel[:-1] = np.diff(pos, axis=0) / DT
    return Episode(name="way", dataset="synthetic", scene="way", seed=0, dt=DT, robot_start=np.array([5.0, robot_y]),
                   robot_goal=np.array([5.0, robot_y + 5.0]), robot_heading=math.pi / 2, time_limit=15.0,
                   human_positions=pos, human_velocities=vel, human_active=np.ones((T, 1), bool),
                   human_goals=np.array([[10.0, 0.0]]), human_pref_speed=np.array([1.0]))


def test_a_robot_standing_in_the_way_costs_path_and_time():
    impact = {}
    for y in (0.0, 0.2, 0.45, 0.6):
        result = evaluate(Stand(), [_in_the_way(y)], human_policy="orca", num_envs=1, social=True)
        impact[y] = result.records[0].social["ped_impact"]
        assert impact[y]["pedestrians"] == 1
    path = [impact[y]["ped_extra_path"] for y in (0.0, 0.2, 0.45, 0.6)]
    time = [impact[y]["ped_extra_time"] for y in (0.0, 0.2, 0.45, 0.6)]
    assert path[0] > path[1] > path[2] > 0.0 and time[0] > time[1] > time[2] > 0.0  # the closer, the longer
    assert path[0] < time[0] * 1.0  # it walks further at most at its 1 m/s, and slows too
    assert impact[0.0]["ped_yielded"] == 1 and impact[0.2]["ped_yielded"] == 0  # head-on: > 0.1 m/s off
    # 0.6 m off its line, more than d_c: ORCA needs no change, and the impact is exactly zero.
    assert (path[3], time[3], impact[0.6]["ped_speed_loss"], impact[0.6]["ped_yielded"]) == (0.0, 0.0, 0.0, 0)


@pytest.mark.parametrize("human_policy", ["orca", "replay"])
def test_the_values_do_not_depend_on_batch_size_or_padding(human_policy):
    eps = _episodes(6)
    eps = [eps[i] for i in (3, 0, 5, 1, 4, 2)]
    one = evaluate(make_policy("orca"), eps, human_policy=human_policy, num_envs=1, social=True)
    many = evaluate(make_policy("orca"), eps, human_policy=human_policy, num_envs=4, social=True)
    alone = evaluate(make_policy("orca"), [eps[2]], human_policy=human_policy, num_envs=1, social=True)
    assert [r.social for r in one.records] == [r.social for r in many.records]
    assert alone.records[0].social == many.records[2].social
    assert one.metrics == many.metrics


def test_the_values_do_not_depend_on_padding_eth_ucy(eth_ucy_dir):
    eps = get_episodes("eth_ucy", "test", data_dir=eth_ucy_dir)
    chosen = [eps[i] for i in (0, 7, 13, 21)]  # crowds of different sizes: the small ones run padded
    many = evaluate(make_policy("straight"), chosen, human_policy="orca", num_envs=4, social=True)
    for k in (2, 3):  # the smallest crowd (11, padded to 43) and the largest
        alone = evaluate(make_policy("straight"), [chosen[k]], human_policy="orca", num_envs=1, social=True)
        assert alone.records[0].social == many.records[k].social


def test_social_keeps_the_records_and_the_papers_metrics():
    eps = _episodes(4)
    plain = evaluate(make_policy("mpc"), eps, human_policy="orca", num_envs=3)
    social = evaluate(make_policy("mpc"), eps, human_policy="orca", num_envs=3, social=True)
    assert all(r.social is None and "social" not in r.to_json() for r in plain.records)
    assert [{k: v for k, v in r.to_json().items() if k != "social"} for r in social.records] == \
        [r.to_json() for r in plain.records]
    assert set(plain.metrics) == set(METRICS)
    assert {k: social.metrics[k] for k in METRICS} == plain.metrics
    assert set(social.metrics) == set(METRICS) | {m.name for m in SOCIAL_METRICS}
    offline = evaluate(make_policy("mpc"), eps, human_policy="replay", num_envs=3, social=True)
    assert not set(IMPACT_METRICS) & set(offline.metrics)  # offline: no impact by construction
    assert all(r.social["ped_impact"] is None and r.social["ped_impact_note"] == OFFLINE_NOTE
               for r in offline.records)


# ----------------------------------------------------------------------------------- aggregates and intervals


def _records():
    out = []
    for i in range(12):
        social = {m.name: float(i % 4) for m in SOCIAL_METRICS if m.name not in IMPACT_METRICS}
        social["failure_to_progress"] = int(i % 3 == 0)
        social["min_ttc"] = None if i % 2 else 0.5 * i
        social["ped_impact"] = {"pedestrians": 5, "ped_extra_path": 0.1 * i, "ped_extra_time": -0.2 * i,
                                "ped_speed_loss": None if i == 0 else 0.01, "ped_yielded": i % 5}
        out.append(EpisodeRecord(f"e{i}", ("success", "collision", "timeout")[i % 3], 10.0 + i, 8.0 + 0.1 * i,
                                 0.6 + 0.05 * i, 100 + i, i, social=social))
    return out


def test_aggregates_are_means_over_the_episodes_that_define_them():
    recs = _records()
    agg = aggregate_social(recs)
    assert agg["min_ttc"] == pytest.approx(np.mean([0.5 * i for i in range(0, 12, 2)]))  # those with a course
    assert agg["ped_speed_loss"] == pytest.approx(0.01)  # the episode without one left out
    assert agg["failure_to_progress"] == pytest.approx(4 / 12)
    assert agg["ped_extra_time"] == pytest.approx(-0.2 * np.mean(range(12)))
    assert aggregate(recs) == {**aggregate([dataclasses.replace(r, social=None) for r in recs]), **agg}


def test_intervals_of_the_social_metrics():
    recs = _records()
    ci = confidence_intervals(recs)
    agg = aggregate(recs)
    assert set(ci) == set(agg)
    point = _Columns(recs).metrics(np.arange(len(recs))[None])
    for k, v in agg.items():
        assert point[k][0] == pytest.approx(v, rel=1e-12), k
        assert ci[k][0] <= v <= ci[k][1], k
    assert confidence_intervals([r.to_json() for r in recs]) == ci  # from a results JSON
    from crowdzoo.eval.stats import wilson

    assert ci["failure_to_progress"] == list(wilson(4, 12))


def test_the_social_table_and_labels():
    recs = _records()
    agg = aggregate(recs)
    text = format_social_table({"m": agg}, "t", intervals={"m": confidence_intervals(recs)})
    assert "| SPL ↑ |  | 1.500 [" in text and "| ped_extra_time ↓ | s |" in text and "Wilson" in text
    assert format_social_table({"m": {"SPL": 0.5}}).count("\n") == 2  # only the metrics the methods have
    assert metric_label("personal_space_time") == "personal space time (s) ↓"
    assert metric_label("SR") == "SR ↑"
    with pytest.raises(ValueError, match="valid metrics"):
        metric_label("speed")

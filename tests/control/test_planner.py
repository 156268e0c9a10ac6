"""The space-time follow-point planner: collision-free against its predictions, waits for a stream, batch = single."""

import math

import numpy as np
import pytest

from crowdzoo.config import DEFAULT
from crowdzoo.control.planner import ARRIVING, BLOCKED, PLANNED, PlannerConfig, SpaceTimePlanner


def _plan(planner, goal, pos=(), vel=(), mask=None):
    pos = np.asarray(pos, np.float64).reshape(1, -1, 2)
    vel = np.asarray(vel, np.float64).reshape(1, -1, 2)
    if pos.shape[1] == 0:
        pos = vel = np.zeros((1, 1, 2))
        mask = np.zeros((1, 1))
    if mask is None:
        mask = np.ones(pos.shape[:2])
    points, status = planner.plan(np.asarray([goal], np.float64), pos, vel, np.asarray(mask).reshape(1, -1))
    return points[0], int(status[0])


def test_free_space_goes_straight_at_full_speed():
    planner = SpaceTimePlanner()
    c = planner.config
    p, s = _plan(planner, (6.0, 0.0))
    assert s == PLANNED
    np.testing.assert_allclose(p, [DEFAULT.robot.v_max * c.follow_time, 0.0], atol=c.cell + 1e-9)
    p, s = _plan(planner, (0.0, -6.0))  # the goal to the right: the plan turns there (holonomic relaxation)
    np.testing.assert_allclose(p, [0.0, -DEFAULT.robot.v_max * c.follow_time], atol=c.cell + 1e-9)


def test_goal_within_the_follow_time_is_arriving():
    p, s = _plan(SpaceTimePlanner(), (0.8, 0.3))
    assert s == ARRIVING


def test_surrounded_robot_is_blocked():
    ring = [(0.4 * math.cos(a), 0.4 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)]
    p, s = _plan(SpaceTimePlanner(), (5.0, 0.0), ring, np.zeros((12, 2)))
    assert s == BLOCKED
    np.testing.assert_array_equal(p, [0.0, 0.0])


def _stream(x=(1.6, 2.3), ys=np.arange(-8.0, 0.8, 0.7), speed=1.4):
    pos = np.array([(xx, y) for xx in x for y in ys])
    return pos, np.tile([0.0, speed], (len(pos), 1))


def test_waits_at_the_edge_of_a_stream_that_does_not_end():
    """A dense stream crosses the line to the goal for longer than the horizon: the plan holds back on the near
    side instead of entering it, and does not flee."""
    pos, vel = _stream()
    planner = SpaceTimePlanner()
    p, s = _plan(planner, (6.0, 0.0), pos, vel)
    assert s == PLANNED
    assert -0.5 < p[0] < 1.6 - planner.config.clearance, p
    # the carrot, 1 m ahead towards the goal, would sit at x = 1 m, right where the stream passes in ~0.2 s
    assert np.min(np.hypot(*(pos + vel * 0.2 - [1.0, 0.0]).T)) < planner.config.clearance


def test_crosses_once_the_stream_has_passed():
    """The same stream with its tail at y = −0.7: clear of the robot's path after about 1 s. Where the stream never
    ends the plan waits; here it goes."""
    planner = SpaceTimePlanner()
    wait, _ = _plan(planner, (6.0, 0.0), *_stream())
    go, s = _plan(planner, (6.0, 0.0), *_stream(ys=np.arange(-0.7, 3.0, 0.7)))
    assert s == PLANNED
    assert go[0] > wait[0] + 0.5, (go, wait)


def test_planned_points_keep_the_clearance_from_every_prediction():
    """Property over random crowds: a PLANNED point is reachable at v_max in follow_time and keeps at least
    r(t) = clearance + growth · t from every observed pedestrian's constant-velocity position at that time
    (the point lies on the collision-free plan); masked rows do not change anything."""
    rng = np.random.default_rng(3)
    cfg = PlannerConfig()
    planner = SpaceTimePlanner(cfg)
    B, K = 64, 10
    pos = rng.uniform(-5, 5, (B, K, 2))
    vel = rng.uniform(-1.5, 1.5, (B, K, 2))
    mask = rng.random((B, K)) < 0.7
    goal = rng.uniform(-8, 8, (B, 2))
    points, status = planner.plan(goal, pos, vel, mask)
    t = planner.follow_step * cfg.step
    planned = np.flatnonzero(status == PLANNED)
    assert planned.size > B // 2
    for b in planned:
        assert np.hypot(*points[b]) <= DEFAULT.robot.v_max * t + cfg.cell * math.sqrt(2) + 1e-9
        d = np.hypot(*(pos[b, mask[b]] + vel[b, mask[b]] * t - points[b]).T)
        assert np.all(d >= cfg.clearance + cfg.growth * t - 1e-9), (b, d.min())
    junk = np.where(mask[..., None], pos, 0.3)  # padding anywhere (even at the robot) is ignored
    again, again_status = planner.plan(goal, junk, np.where(mask[..., None], vel, 0.0), mask)
    np.testing.assert_array_equal(again, points)
    np.testing.assert_array_equal(again_status, status)


def test_a_batch_equals_single_calls():
    rng = np.random.default_rng(0)
    planner = SpaceTimePlanner()
    pos, vel = rng.uniform(-4, 4, (9, 6, 2)), rng.uniform(-1.4, 1.4, (9, 6, 2))
    mask, goal = np.ones((9, 6)), rng.uniform(-7, 7, (9, 2))
    points, status = planner.plan(goal, pos, vel, mask)
    for b in range(9):
        p, s = planner.plan(goal[b:b + 1], pos[b:b + 1], vel[b:b + 1], mask[b:b + 1])
        np.testing.assert_array_equal(p[0], points[b])
        assert s[0] == status[b]


def test_bad_input_and_options():
    planner = SpaceTimePlanner()
    with pytest.raises(ValueError, match=r"goal \(B, 2\)"):
        planner.plan(np.zeros((2, 2)), np.zeros((3, 4, 2)), np.zeros((3, 4, 2)), np.ones((3, 4)))
    nan = np.zeros((1, 2, 2))
    nan[0, 1, 0] = np.nan
    with pytest.raises(ValueError, match="positions contains NaN"):
        planner.plan(np.ones((1, 2)), nan, np.zeros((1, 2, 2)), np.ones((1, 2)))
    planner.plan(np.ones((1, 2)), nan, np.zeros((1, 2, 2)), np.array([[1, 0]]))  # a masked NaN row is padding
    with pytest.raises(ValueError, match="follow_time"):
        PlannerConfig(horizon=1.0, follow_time=2.0).check()
    with pytest.raises(ValueError, match="clearance"):
        SpaceTimePlanner(PlannerConfig(clearance=-0.1))
    with pytest.raises(TypeError, match="valid options"):
        PlannerConfig.make(horizn=3.0)

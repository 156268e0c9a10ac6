"""The MPC, the space-time planner and the MPC policies on maps: range-scan hits as static obstacles.

Observations are built by hand in the layout the world gives on a map (`crowdzoo.control.follow`, "Maps"): the
plain 6 + 5K entries, then a 72-beam scan of `crowdzoo.core.geometry.range_scan`. The robot is moved with the
exact unicycle arc, so these tests need no env.
"""

from __future__ import annotations

import numpy as np
import pytest

from crowdzoo.config import DEFAULT, MPC_COSTS
from crowdzoo.control.follow import scan_points, split_scan
from crowdzoo.control.mpc import SamplingMPC, unicycle_step
from crowdzoo.control.planner import PLANNED, SpaceTimePlanner
from crowdzoo.core.geometry import edge_distance, pack_edges, range_scan
from crowdzoo.core.observation import observation_dim
from crowdzoo.policies.base import make_policy

K = DEFAULT.world.max_humans_observed
BEAMS = 72
R_OBS = DEFAULT.world.observation_radius
RADIUS = DEFAULT.robot.radius
MPC_POLICIES = ("mpc", "mpc-nearest", "mpc-carrot", "mpc-margin", "mpc-lookahead", "mpc-plan")


def observe(pose, control, goal, edges, mask, humans=None):
    """(1, 6 + 5K + BEAMS) float32: the robot observation on a map, no pedestrians unless `humans` (M, 4)
    robot-frame rows are given."""
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    gx, gy = goal[0] - x, goal[1] - y
    obs = np.zeros((1, observation_dim(K) + BEAMS), np.float32)
    obs[0, :6] = (control[0], control[1], c, s, c * gx + s * gy, -s * gx + c * gy)
    if humans is not None:
        for k, row in enumerate(humans):
            obs[0, 6 + 4 * k: 10 + 4 * k] = row
            obs[0, 6 + 4 * K + k] = 1.0
    obs[0, observation_dim(K):] = range_scan(np.array([[x, y]]), np.array([th]), edges, mask, BEAMS, R_OBS)[0]
    return obs


def drive(policy, start, goal, walls, steps):
    """Closed loop of `policy` on the map `walls` (kinematic unicycle). Returns poses (T+1, 3) and the robot's
    distance to the nearest edge at each pose (T+1,)."""
    edges, mask = pack_edges([walls])
    pose = np.array(start, np.float64)
    control = np.zeros(2)
    poses = [pose.copy()]
    for _ in range(steps):
        u = policy.act(observe(pose, control, goal, edges, mask))[0]
        pose = unicycle_step(pose[None], u[None], DEFAULT.world.dt)[0]
        control = u
        poses.append(pose.copy())
        if np.hypot(*(pose[:2] - goal)) < DEFAULT.world.goal_radius:
            break
    poses = np.array(poses)
    dist = edge_distance(poses[:, :2].copy(), np.repeat(edges, len(poses), 0), np.repeat(mask, len(poses), 0))
    return poses, dist


WALL_ACROSS = [np.array([[1.0, -4.0], [1.0, 4.0]])]
"""A wall 1 m ahead of the robot, across its way to the goal (4, 0)."""


@pytest.mark.parametrize("name", MPC_POLICIES)
def test_every_mpc_preset_stops_at_a_wall_across_its_path(name):
    poses, dist = drive(make_policy(name), (0.0, 0.0, 0.0), np.array([4.0, 0.0]), WALL_ACROSS, 60)
    assert dist.min() > RADIUS, f"{name} touched the wall ({dist.min():.3f} m from it)"
    assert poses[:, 0].max() < 1.0  # never on the far side


@pytest.mark.parametrize("name", ("mpc-carrot", "mpc-lookahead", "mpc-plan"))
def test_mpc_drives_along_a_corridor_without_touching_its_walls(name):
    walls = [np.array([[-1.0, 1.0], [12.0, 1.0]]), np.array([[12.0, -1.0], [-1.0, -1.0]])]
    poses, dist = drive(make_policy(name), (0.0, 0.3, 0.3), np.array([8.0, -0.2]), walls, 150)
    assert dist.min() > RADIUS
    assert np.hypot(*(poses[-1, :2] - (8.0, -0.2))) < DEFAULT.world.goal_radius


def test_mpc_plan_goes_round_a_short_wall():
    walls = [np.array([[1.5, -1.0], [1.5, 1.0]])]
    goal = np.array([3.5, 0.0])
    poses, dist = drive(make_policy("mpc-plan"), (0.0, 0.0, 0.0), goal, walls, 200)
    assert dist.min() > RADIUS
    assert np.hypot(*(poses[-1, :2] - goal)) < DEFAULT.world.goal_radius


def test_planner_routes_round_a_wall_and_not_through_it():
    planner = SpaceTimePlanner()
    edges, mask = pack_edges([[np.array([[1.0, -0.8], [1.0, 3.0]])]])
    ranges = range_scan(np.zeros((1, 2)), np.zeros(1), edges, mask, BEAMS, R_OBS)
    pts, m = scan_points(ranges, R_OBS)
    goal = np.array([[3.0, 0.5]])
    none = np.zeros((1, 0, 2))
    free, s_free = planner.plan(goal, none, none, np.zeros((1, 0)))
    p, s = planner.plan(goal, none, none, np.zeros((1, 0)), obstacle_points=pts, obstacle_mask=m)
    assert s_free[0] == PLANNED and s[0] == PLANNED
    assert free[0, 1] > 0.0  # straight at the goal without the wall
    assert p[0, 1] < -0.8  # round the open (lower) end of the wall
    # every planned position keeps the planner's clearance from the hits
    assert np.min(np.hypot(*(pts[0][m[0]] - p[0]).T)) >= planner.obstacle_clearance - planner.config.cell


def test_without_scan_hits_everything_is_bit_identical():
    rng = np.random.default_rng(3)
    B = 4
    obs = np.zeros((B, observation_dim(K)), np.float32)
    obs[:, 0] = rng.uniform(0, 1, B)
    obs[:, 2] = 1.0
    obs[:, 4:6] = rng.uniform(-4, 4, (B, 2))
    obs[:, 6:6 + 4 * 3] = rng.uniform(-3, 3, (B, 12))
    obs[:, 6 + 4 * K: 6 + 4 * K + 3] = 1.0
    empty_scan = np.concatenate([obs, np.full((B, BEAMS), R_OBS, np.float32)], axis=1)
    for name in MPC_POLICIES:
        pol = make_policy(name)
        np.testing.assert_array_equal(pol.act(obs), pol.act(empty_scan), err_msg=name)
    mpc = SamplingMPC(cost=MPC_COSTS["lookahead"])
    hp = rng.uniform(-3, 3, (B, 3, 2))
    hv = rng.uniform(-1, 1, (B, 3, 2))
    hm = np.ones((B, 3), bool)
    f = rng.uniform(-3, 3, (B, 2))
    a = mpc.plan(f, hp, hv, hm, np.zeros((B, 2)))
    b = mpc.plan(f, hp, hv, hm, np.zeros((B, 2)), obstacle_points=np.ones((B, 5, 2)),
                 obstacle_mask=np.zeros((B, 5), bool))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_static_points_batch_equals_single_and_raise_the_cost_near_a_wall():
    mpc = SamplingMPC(cost=MPC_COSTS["margin"])
    edges, mask = pack_edges([WALL_ACROSS, [np.array([[0.0, 0.8], [5.0, 0.8]])]])
    ranges = range_scan(np.zeros((2, 2)), np.zeros(2), edges, mask, BEAMS, R_OBS)
    pts, m = scan_points(ranges, R_OBS)
    f = np.array([[4.0, 0.0], [4.0, 0.0]])
    none = np.zeros((2, 0, 2))
    batch = mpc.plan(f, none, none, np.zeros((2, 0), bool), obstacle_points=pts, obstacle_mask=m)
    for b in range(2):
        one = mpc.plan(f[b:b + 1], none[:1], none[:1], np.zeros((1, 0), bool), obstacle_points=pts[b:b + 1],
                       obstacle_mask=m[b:b + 1])
        for x, y in zip(batch, one):
            np.testing.assert_array_equal(x[b:b + 1], y)
    straight = np.tile(np.array([[1.0, 0.0]]), (2, 1, mpc.horizon, 1))
    free = mpc.evaluate(straight, f, none, none, np.zeros((2, 0), bool))
    walled = mpc.evaluate(straight, f, none, none, np.zeros((2, 0), bool), obstacle_points=pts, obstacle_mask=m)
    assert walled[0, 0] > free[0, 0] + 10.0  # straight into the wall: the hinge
    assert walled[1, 0] > free[1, 0]  # along a wall 0.8 m aside: a soft cost only
    assert walled[1, 0] < free[1, 0] + 1.0


def test_split_scan_and_scan_points():
    obs = np.zeros((2, observation_dim(K) + 4), np.float32)
    obs[:, observation_dim(K):] = [[1.0, 2.0, R_OBS, 0.5], [R_OBS] * 4]
    base, ranges = split_scan(obs, K)
    assert base.shape == (2, observation_dim(K)) and ranges.shape == (2, 4)
    assert split_scan(base, K)[1] is None
    pts, m = scan_points(ranges, R_OBS)
    np.testing.assert_array_equal(m, [[True, True, False, True], [False] * 4])
    np.testing.assert_allclose(pts[0, [0, 1, 3]], [[1.0, 0.0], [0.0, 2.0], [0.0, -0.5]], atol=1e-12)


def test_orca_robot_keeps_off_a_wall_and_walls_from_the_scan():
    from crowdzoo.policies.baselines import scan_walls

    pol = make_policy("orca")
    poses, dist = drive(pol, (0.0, 0.0, 0.0), np.array([4.0, 0.0]), WALL_ACROSS, 60)
    assert dist.min() > RADIUS
    walls = [np.array([[-1.0, 1.0], [12.0, 1.0]]), np.array([[12.0, -1.0], [-1.0, -1.0]])]
    poses, dist = drive(pol, (0.0, 0.3, 0.3), np.array([8.0, -0.2]), walls, 150)
    assert dist.min() > RADIUS
    assert np.hypot(*(poses[-1, :2] - (8.0, -0.2))) < DEFAULT.world.goal_radius
    # segments between neighbouring hits, a lone hit across its beam, nothing for no hit
    ranges = np.array([[1.0, 1.0, R_OBS, 2.0, R_OBS, R_OBS, R_OBS, R_OBS]])
    segs = scan_walls(ranges, R_OBS, 0.9)[0]
    assert len(segs) == 2
    np.testing.assert_allclose(segs[0], [[1.0, 0.0], [np.cos(np.pi / 4), np.sin(np.pi / 4)]], atol=1e-12)
    np.testing.assert_allclose(segs[1].mean(axis=0), 2.0 * np.array([-1.0, 1.0]) / np.sqrt(2.0), atol=1e-12)
    assert scan_walls(np.full((1, 8), R_OBS), R_OBS, 0.9) == [[]]
    # no scan hits: the obstacle-free step, bit for bit
    obs = observe((0.0, 0.0, 0.0), (0.5, 0.0), np.array([3.0, 1.0]), *pack_edges([[]]),
                  humans=[(1.5, 0.2, -0.5, 0.0)])
    np.testing.assert_array_equal(pol.act(obs), pol.act(obs[:, :observation_dim(K)]))


def test_mpc_control_reads_the_scan_without_being_told_the_world():
    from crowdzoo.control.follow import mpc_control

    edges, mask = pack_edges([WALL_ACROSS])
    obs = observe((0.3, 0.0, 0.0), (1.0, 0.0), np.array([4.0, 0.0]), edges, mask)
    mpc = SamplingMPC()
    f = obs[:, 4:6].astype(np.float64)
    told = mpc_control(mpc, obs, f, world=DEFAULT.world)
    np.testing.assert_array_equal(mpc_control(mpc, obs, f), told)
    blind = mpc_control(mpc, obs[:, :observation_dim(K)], f)
    assert not np.array_equal(told, blind)  # the wall changed the control


@pytest.mark.parametrize("cost", sorted(MPC_COSTS))
def test_leaving_out_far_scan_points_changes_no_plan(cost):
    """Only points that can be nearest to a reachable position are scored; the plan equals scoring them all."""
    rng = np.random.default_rng(7)
    B = 6
    mpc = SamplingMPC(cost=MPC_COSTS[cost])
    full = SamplingMPC(cost=MPC_COSTS[cost])
    full._static = full._static.copy()
    full._static[3] = np.inf
    ang = 2 * np.pi * np.arange(BEAMS) / BEAMS
    r = rng.uniform(0.6, R_OBS, (B, BEAMS))
    pts = np.stack([r * np.cos(ang), r * np.sin(ang)], -1)
    m = rng.random((B, BEAMS)) < 0.7
    f = rng.uniform(-4, 4, (B, 2))
    hp = rng.uniform(-3, 3, (B, 2, 2))
    hv = rng.uniform(-1, 1, (B, 2, 2))
    hm = np.ones((B, 2), bool)
    prev = rng.uniform(0, 1, (B, 2))
    a = mpc.plan(f, hp, hv, hm, prev, obstacle_points=pts, obstacle_mask=m)
    b = full.plan(f, hp, hv, hm, prev, obstacle_points=pts, obstacle_mask=m)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)

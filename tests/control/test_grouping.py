"""DBSCAN crowd grouping and the crowd-following score of HiCrowd (crowdzoo.control.grouping)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowdzoo.config import DEFAULT
from crowdzoo.control.grouping import (
    follow_reward,
    follow_reward_batch,
    follow_scores,
    goal_compatibility,
    group_hulls,
    group_humans,
    group_humans_batch,
    neighbour_matrix,
)

CFG = DEFAULT.grouping
BACKENDS = ["dbscan", "components"]


def walkers(angles, speeds):
    angles = np.asarray(angles, float)
    speeds = np.broadcast_to(np.asarray(speeds, float), angles.shape)
    return np.stack([speeds * np.cos(angles), speeds * np.sin(angles)], axis=-1)


def same_group(labels, i, j):
    return labels[i] == labels[j] and labels[i] >= 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_opposing_flows_give_two_groups(backend):
    pos = np.array([[0.0, 0.0], [1.0, 0.1], [2.0, -0.1], [0.0, 1.0], [1.0, 1.1], [2.0, 0.9]])
    vel = walkers([0, 0.05, -0.05, math.pi, math.pi - 0.05, -math.pi + 0.05], 1.0)
    labels = group_humans(pos, vel, backend=backend)
    assert len(set(labels)) == 2
    assert same_group(labels, 0, 1) and same_group(labels, 1, 2)
    assert same_group(labels, 3, 4) and same_group(labels, 4, 5)
    assert not same_group(labels, 0, 3)
    assert list(labels) == [0, 0, 0, 1, 1, 1]  # numbered by lowest member


def pair(dx=1.0, dtheta=0.0, speeds=(1.0, 1.0), theta0=0.0):
    pos = np.array([[0.0, 0.0], [dx, 0.0]])
    vel = walkers([theta0, theta0 + dtheta], speeds)
    return pos, vel


@pytest.mark.parametrize("backend", BACKENDS)
def test_each_threshold_splits_a_group(backend):
    eps = 1e-3
    together = lambda *a, **k: same_group(group_humans(*pair(*a, **k), backend=backend), 0, 1)  # noqa: E731
    assert together()
    # position
    assert together(dx=CFG.eps_position - eps)
    assert not together(dx=CFG.eps_position + eps)
    # heading
    assert together(dtheta=CFG.eps_heading - eps)
    assert not together(dtheta=CFG.eps_heading + eps)
    assert not together(dtheta=-(CFG.eps_heading + eps))
    # heading across ±π: π − 0.1 and −π + 0.1 differ by 0.2 rad only
    assert together(theta0=math.pi - 0.1, dtheta=0.2)
    assert not together(theta0=math.pi - 0.1, dtheta=0.2 + CFG.eps_heading)
    # speed
    assert together(speeds=(0.5, 0.5 + CFG.eps_speed - eps))
    assert not together(speeds=(0.5, 0.5 + CFG.eps_speed + eps))


@pytest.mark.parametrize("backend", BACKENDS)
def test_static_humans_group_only_with_static_humans(backend):
    slow = 0.5 * CFG.static_speed
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [1.5, 0.5], [8.0, 0.0], [8.5, 0.0]])
    # 0, 1 static with arbitrary (noisy) headings; 2 moving, close to 1; 3 static far away; 4 moving, same
    # "heading" as 3's noise and a small speed difference: still not a neighbour of the static 3.
    vel = np.array(
        [walkers(0.0, slow), walkers(2.5, slow), walkers(0.0, 1.0), walkers(1.0, slow), walkers(1.0, 2 * CFG.static_speed)]
    )
    labels = group_humans(pos, vel, backend=backend)
    assert same_group(labels, 0, 1)  # headings differ by 2.5 rad, but both are static
    assert not same_group(labels, 1, 2)
    assert not same_group(labels, 0, 3)  # static, but too far
    assert not same_group(labels, 3, 4)
    nb = neighbour_matrix(pos, vel)
    assert nb[0, 1] and not nb[1, 2] and not nb[3, 4]


@pytest.mark.parametrize("backend", BACKENDS)
def test_chaining_through_neighbours_makes_one_group(backend):
    # A ~ B and B ~ C but A ≁ C (3 m apart): DBSCAN (min_samples = 1) chains them into one group.
    pos = np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0]])
    vel = walkers([0.0, 0.0, 0.0], 1.0)
    nb = neighbour_matrix(pos, vel)
    assert nb[0, 1] and nb[1, 2] and not nb[0, 2]
    assert list(group_humans(pos, vel, backend=backend)) == [0, 0, 0]


@pytest.mark.parametrize("backend", BACKENDS)
def test_masked_humans_are_excluded(backend):
    pos = np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0], [0.0, 0.0]])
    vel = walkers([0.0, 0.0, 0.0, 0.0], 1.0)
    vel[3] = np.nan  # padding may hold anything
    mask = np.array([1, 0, 1, 0], np.float32)
    labels = group_humans(pos, vel, mask, backend=backend)
    assert labels[1] == -1 and labels[3] == -1
    assert not same_group(labels, 0, 2)  # the masked middle human no longer chains them
    assert np.all(group_humans(pos, vel, np.zeros(4), backend=backend) == -1)


def test_backends_agree_and_batch_equals_single():
    rng = np.random.default_rng(0)
    B, K = 20, 10
    pos = rng.uniform(-4, 4, (B, K, 2))
    heading = rng.choice([0.0, math.pi / 2, math.pi], size=(B, K)) + rng.normal(0, 0.2, (B, K))
    speed = rng.choice([0.0, 0.05, 0.8, 1.3], size=(B, K))
    vel = np.stack([speed * np.cos(heading), speed * np.sin(heading)], -1)
    mask = rng.random((B, K)) < 0.85
    a = group_humans_batch(pos, vel, mask, backend="dbscan")
    b = group_humans_batch(pos, vel, mask, backend="components")
    assert np.array_equal(a, b)
    assert len(np.unique(a)) > 3
    for i in range(B):
        assert np.array_equal(a[i], group_humans(pos[i], vel[i], mask[i]))


def test_grouping_validation():
    with pytest.raises(ValueError, match="pos"):
        group_humans(np.zeros((3, 3)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="vel"):
        group_humans(np.zeros((3, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="mask"):
        group_humans(np.zeros((3, 2)), np.zeros((3, 2)), np.ones(2))
    with pytest.raises(ValueError, match="NaN"):
        group_humans(np.array([[np.nan, 0.0]]), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="backend"):
        group_humans(np.zeros((1, 2)), np.zeros((1, 2)), backend="kmeans")
    with pytest.raises(TypeError, match="cfg"):
        group_humans(np.zeros((1, 2)), np.zeros((1, 2)), cfg=DEFAULT.mpc)


# ---------------------------------------------------------------------------------------------- follow score


def flow(heading=0.3, speed=0.9, at=(0.0, 0.0)):
    pos = np.array(at, float) + np.array([[0.0, 0.0], [0.8, 0.3], [1.5, -0.2]])
    vel = walkers([heading, heading + 0.05, heading - 0.05], [speed, speed + 0.05, speed - 0.05])
    return pos, vel, group_humans(pos, vel)


def test_follow_reward_is_one_when_moving_with_the_group():
    pos, vel, labels = flow()
    mean = vel.mean(axis=0)
    mean_speed = np.linalg.norm(vel, axis=1).mean()
    robot_vel = mean_speed * mean / np.linalg.norm(mean)
    r, g = follow_reward(robot_vel, pos, vel, labels, robot_pos=pos[1])
    assert r == pytest.approx(1.0, abs=1e-12)
    assert g == labels[0]


def test_follow_reward_decreases_in_each_factor():
    pos, vel, labels = flow(heading=0.0, speed=1.0)
    pos = pos + [0.0, 0.0]
    base = dict(robot_pos=np.array([0.0, 0.0]))
    speed = np.linalg.norm(vel, axis=1).mean()

    def score(v, theta, rp):
        return follow_reward(walkers(theta, v), pos, vel, labels, robot_pos=np.asarray(rp, float))[0]

    best = score(speed, 0.0, base["robot_pos"])
    # speed
    s = [score(speed - dv, 0.0, [0, 0]) for dv in (0.0, 0.2, 0.5, 0.9)]
    assert all(a > b for a, b in zip(s, s[1:]))
    assert s[2] == pytest.approx(best * math.exp(-(0.5**2) / (2 * CFG.sigma_speed**2)), rel=1e-9)
    # angle, both sides, and across ±π for a flow heading ≈ π
    a = [score(speed, th, [0, 0]) for th in (0.0, 0.1, 0.3, 0.8)]
    assert all(x > y for x, y in zip(a, a[1:]))
    assert score(speed, -0.3, [0, 0]) == pytest.approx(a[2], rel=0.05)
    # distance to the nearest member
    d = [score(speed, 0.0, [0.0, -y]) for y in (0.0, 0.5, 1.5, 4.0)]
    assert all(x > y for x, y in zip(d, d[1:]))
    assert d[2] / d[0] == pytest.approx(math.exp(-(1.5**2) / (2 * CFG.eps_position**2)), rel=1e-9)
    # robot heading passed explicitly (world frame) overrides the velocity direction
    r_exp = follow_reward(walkers(0.0, speed), pos, vel, labels, robot_pos=np.zeros(2), robot_heading=0.8)[0]
    assert r_exp == pytest.approx(a[3])

    back_pos, back_vel, back_labels = flow(heading=math.pi - 0.02, speed=1.0)
    r1 = follow_reward(walkers(-math.pi + 0.02, 1.0), back_pos, back_vel, back_labels, robot_pos=back_pos[0])[0]
    assert r1 > 0.8  # 0.04 rad apart across the ±π cut


def test_follow_reward_picks_the_best_group_and_ignores_static_and_masked():
    p1, v1, _ = flow(heading=0.0, at=(0.0, 0.0))
    p2, v2, _ = flow(heading=math.pi / 2, at=(0.0, 6.0))
    pst = np.array([[0.2, -0.3], [0.4, -0.6]])
    vst = np.zeros((2, 2))
    pos = np.concatenate([p1, p2, pst])
    vel = np.concatenate([v1, v2, vst])
    labels = group_humans(pos, vel)
    assert len(set(labels)) == 3
    # Moving up (+y) near group 2: group 2 wins even though group 1 is also in view.
    r, g = follow_reward(np.array([0.0, 0.9]), pos, vel, labels, robot_pos=np.array([0.0, 5.5]))
    assert g == labels[3] and r > 0.5
    # Standing still right at the static group: static groups give nothing, the moving ones little.
    r_static, g_static = follow_reward(np.zeros(2), pos, vel, labels, robot_pos=pst[0])
    assert g_static == labels[0] and r_static < 0.25
    # No groups at all.
    assert follow_reward(np.array([1.0, 0.0]), pos, vel, np.full(len(pos), -1)) == (0.0, -1)
    assert follow_reward(np.array([1.0, 0.0]), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, int)) == (0.0, -1)
    # Masked (−1) members are ignored even if they sit on the robot.
    mask = np.ones(len(pos), bool)
    mask[:3] = False
    lab = group_humans(pos, vel, mask)
    r_m, g_m = follow_reward(np.array([0.9, 0.0]), pos, vel, lab, robot_pos=p1[0])
    assert g_m == lab[3] and r_m < 0.01  # only the far group 2 is left


def test_follow_reward_batch_matches_single():
    rng = np.random.default_rng(1)
    B, K = 6, 8
    pos = rng.uniform(-3, 3, (B, K, 2))
    vel = walkers(rng.choice([0.0, 2.0], (B, K)), 1.0) + rng.normal(0, 0.05, (B, K, 2))
    labels = group_humans_batch(pos, vel)
    rv = walkers(rng.uniform(-1, 1, B), 0.9)
    r, g = follow_reward_batch(rv, pos, vel, labels)
    for b in range(B):
        assert (r[b], g[b]) == follow_reward(rv[b], pos[b], vel[b], labels[b])
    assert np.all((r >= 0) & (r <= 1)) and np.any(r > 0)


def test_group_hulls():
    pos = np.array([[0, 0], [2, 0], [0, 2], [0.5, 0.5], [5, 5], [7, 7], [8, 8], [6, 6], [10, 0], [11, 0], [3, 3]], float)
    labels = np.array([0, 0, 0, 0, 1, 1, 1, 1, 2, 2, -1])
    hulls = group_hulls(pos, labels)
    assert set(hulls) == {0, 1, 2}
    tri = hulls[0]
    assert tri.shape == (3, 2) and {tuple(p) for p in tri} == {(0, 0), (2, 0), (0, 2)}
    x, y = tri[:, 0], tri[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0  # counter-clockwise
    assert {tuple(p) for p in hulls[1]} == {(5, 5), (8, 8)}  # collinear: the segment's ends
    assert {tuple(p) for p in hulls[2]} == {(10, 0), (11, 0)}
    single = group_hulls(np.array([[1.0, 2.0], [1.0, 2.0]]), np.array([0, 0]))
    assert single[0].shape == (1, 2)


# ------------------------------------------------------------------------------------------ batched scores
def random_crowds(rng, B, K):
    pos = rng.uniform(-5, 5, (B, K, 2))
    ang = rng.choice([0.0, math.pi], (B, K)) + rng.normal(0, 0.3, (B, K))
    speed = rng.uniform(0, 1.8, (B, K)) * (rng.random((B, K)) > 0.15)  # some stand still
    return pos, walkers(ang, speed), rng.random((B, K)) > 0.3


@pytest.mark.parametrize("seed", range(5))
def test_batched_follow_scores_equal_dbscan_groups_and_follow_reward(seed):
    rng = np.random.default_rng(seed)
    B, K = 16, 12
    pos, vel, mask = random_crowds(rng, B, K)
    v = rng.uniform(0, 1, B)
    labels = group_humans_batch(pos, vel, mask, backend="dbscan")
    want, _ = follow_reward_batch(np.stack([v, np.zeros(B)], -1), pos, vel, labels, robot_heading=np.zeros(B))
    np.testing.assert_allclose(follow_scores(v, pos, vel, mask), want, rtol=0, atol=1e-12)
    assert np.any(want > 0.05)
    # nothing observed, and no pedestrians at all
    np.testing.assert_array_equal(follow_scores(v, pos, vel, np.zeros((B, K), bool)), 0.0)
    np.testing.assert_array_equal(follow_scores(v, np.zeros((B, 0, 2)), np.zeros((B, 0, 2)), np.zeros((B, 0), bool)), 0.0)


def test_goal_compatibility_keeps_flows_towards_the_goal_only():
    pos = np.array([[[1.0, 0.0], [1.5, 0.2]]])
    vel = walkers([[0.0, 0.0]], 1.0)  # a pair walking along +x, next to the robot
    mask = np.ones((1, 2), bool)
    free = follow_scores(np.array([1.0]), pos, vel, mask)[0]
    assert free > 0.5
    at = lambda goal_heading: follow_scores(np.array([1.0]), pos, vel, mask, goal_heading=np.array([goal_heading]))[0]
    assert at(0.0) == pytest.approx(free)  # the goal lies along the flow: fully compatible
    assert at(math.pi / 3) == pytest.approx(free * 0.5)
    assert at(math.pi / 2) == pytest.approx(0.0, abs=1e-12)  # crossing flow
    assert at(math.pi) == 0.0  # the flow leads away from the goal
    np.testing.assert_allclose(goal_compatibility(np.array([0.0, 1.0, 3.0]), np.array([0.0, 1.0 - math.pi, 0.0])),
                               [1.0, 0.0, 0.0])

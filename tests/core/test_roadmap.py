"""The visibility roadmap: nodes off the corners, sight lines, routes round walls, RVO2's waypoint rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowdzoo.core.geometry import point_in_obstacle, rectangle
from crowdzoo.core.roadmap import Roadmap, corner_nodes, next_waypoints

WALL = np.array([[0.0, -2.0], [0.0, 2.0]])
R = 0.3


def test_nodes_sit_inflation_off_both_edges_of_each_corner():
    nodes = corner_nodes([rectangle(0, 0, 2, 1)], R)
    np.testing.assert_allclose(nodes, [[-R, -R], [2 + R, -R], [2 + R, 1 + R], [-R, 1 + R]])
    # a wall's ends get two nodes each, beside the tip
    got = corner_nodes([WALL], R)
    expect = np.array([[-R, -2 - R], [R, -2 - R], [R, 2 + R], [-R, 2 + R]])
    np.testing.assert_allclose(got[np.lexsort(got.T)], expect[np.lexsort(expect.T)])
    # a sharp corner (a thin triangle) gets two bevel nodes, none far out on the spike
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 0.5]])
    nodes = corner_nodes([tri], R)
    assert len(nodes) == 1 + 2 + 2
    assert np.all(np.linalg.norm(nodes - [4.0, 0.0], axis=1).min() < 2 * R)
    # reflex vertices get none: the notch of a U
    u = np.array([[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3]], dtype=float)
    assert len(corner_nodes([u], R)) == 6


def test_roadmap_routes_round_a_wall():
    rm = Roadmap.build([WALL], R)
    assert rm.num_nodes == 4
    path = rm.path([-1.0, 0.0], [1.0, 0.0])
    assert path is not None and len(path) == 4  # start, two nodes past one tip, goal
    np.testing.assert_allclose(path[0], [-1, 0]) and np.testing.assert_allclose(path[-1], [1, 0])
    assert abs(path[1, 1]) == pytest.approx(2 + R) and path[1, 1] == path[2, 1]  # both on the same tip
    expect = 2 * math.hypot(1 - R, 2 + R) + 2 * R
    assert rm.path_length([-1.0, 0.0], [1.0, 0.0]) == pytest.approx(expect)
    # a goal in plain sight: the straight line
    np.testing.assert_allclose(rm.path([-1.0, 0.0], [-1.0, 1.5]), [[-1, 0], [-1, 1.5]])
    # the route keeps the inflation from the wall along its whole length
    s = np.linspace(0, 1, 200)[:, None]
    pts = np.concatenate([a + s * (b - a) for a, b in zip(path[:-1], path[1:])])
    assert not point_in_obstacle(pts, [WALL], R - 1e-6).any()


def test_distances_to_and_the_waypoint_rule():
    rm = Roadmap.build([WALL], R)
    goals = np.array([[1.0, 0.0], [1.0, 1.8]])
    d = rm.distances_to(goals)
    assert d.shape == (2, 4)
    for k, g in enumerate(goals):
        for j, n in enumerate(rm.nodes):
            assert d[k, j] == pytest.approx(rm.path_length(n, g)), (k, j)
    pos = np.array([[-1.0, 0.0], [-1.0, 1.8], [0.5, 0.0]])
    way = next_waypoints(pos, np.array([0, 1, 0]), goals, rm.nodes, d, rm.edges, R)
    assert way.shape == (3, 2)
    # agent 1 is near the top: it goes over the top tip, through the node on its own side
    np.testing.assert_allclose(way[1], [-R, 2 + R])
    # agent 0 at the middle: either tip is as short; the node is one on its own side
    assert way[0, 0] == pytest.approx(-R) and abs(way[0, 1]) == pytest.approx(2 + R)
    # agent 2 sees its goal
    np.testing.assert_allclose(way[2], goals[0])
    np.testing.assert_array_equal(rm.waypoints(pos[[1, 2]], goals[[1, 0]]), way[[1, 2]])


def test_unreachable_goal_falls_back_to_the_goal():
    box = [np.array([[-3.0, -3.0], [3.0, -3.0]]), np.array([[3.0, -3.0], [3.0, 3.0]]),
           np.array([[3.0, 3.0], [-3.0, 3.0]]), np.array([[-3.0, 3.0], [-3.0, -3.0]])]
    rm = Roadmap.build(box, R)
    goal = np.array([[10.0, 0.0]])
    assert not rm.reachable([0.0, 0.0], goal[0]) and rm.path([0.0, 0.0], goal[0]) is None
    assert rm.path_length([0.0, 0.0], goal[0]) == math.inf
    np.testing.assert_array_equal(rm.waypoints(np.zeros((1, 2)), goal), goal)
    assert rm.reachable([0.0, 0.0], [2.0, 2.0])


def test_gap_narrower_than_two_inflations_is_closed():
    # two slabs with a 0.5 m gap: closed for an inflation of 0.3, open for 0.2
    slabs = [rectangle(-0.5, -5.0, 0.5, -0.25), rectangle(-0.5, 0.25, 0.5, 5.0)]
    start, goal = np.array([-2.0, 0.0]), np.array([2.0, 0.0])
    wide = Roadmap.build(slabs, 0.2)
    np.testing.assert_allclose(wide.path(start, goal), [start, goal])
    narrow = Roadmap.build(slabs, 0.3)
    assert narrow.path_length(start, goal) > 10.0  # round the slabs' far ends


def test_empty_map_and_bad_inflation():
    rm = Roadmap.build([], R)
    assert rm.num_nodes == 0 and rm.distances_to(np.zeros((3, 2))).shape == (3, 0)
    np.testing.assert_allclose(rm.waypoints(np.zeros((1, 2)), [[4.0, 4.0]]), [[4.0, 4.0]])
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="inflation"):
            Roadmap.build([WALL], bad)


def test_batched_waypoints_equal_each_env_alone():
    from crowdzoo.core.roadmap import next_waypoints_batch, pack_roadmaps

    rng = np.random.default_rng(3)
    maps = [[WALL], [rectangle(-1, -1, 1, 1), rectangle(2, -3, 3, 3)], [], [WALL + [2.0, 0.0], rectangle(-4, 1, -3, 2)]]
    rms = [Roadmap.build(m, R if b != 1 else 0.4) for b, m in enumerate(maps)]
    goals = [rng.uniform(-5, 5, (k, 2)) for k in (2, 5, 1, 3)]
    goals = [g[~point_in_obstacle(g, m, 0.5)] for g, m in zip(goals, maps)]
    N = 6
    pos = rng.uniform(-5, 5, (4, N, 2))
    gi = np.stack([rng.integers(0, len(g), N) for g in goals])
    packed = pack_roadmaps(rms, goals)
    out = next_waypoints_batch(pos, gi, *packed)
    assert out.shape == (4, N, 2)
    for b, rm in enumerate(rms):
        alone = next_waypoints(pos[b], gi[b], goals[b], rm.nodes, rm.distances_to(goals[b]), rm.edges, rm.inflation)
        np.testing.assert_array_equal(out[b], alone)


def test_agent_nearer_a_wall_than_the_inflation_still_sees_the_way():
    rm = Roadmap.build([WALL], R)
    goal = np.array([[1.0, 0.0]])
    pos = np.array([[-0.27, 1.0], [-0.27, -1.9]])  # 0.27 m from the wall: inside the inflation, outside the radius
    way = rm.waypoints(pos, np.repeat(goal, 2, 0))
    np.testing.assert_allclose(way, [[-R, 2 + R], [-R, -2 - R]])

"""Obstacle geometry: map validation, packed edges, robot–edge collision, the range scan, start/goal checks."""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

from crowdzoo.config import DEFAULT
from crowdzoo.core.geometry import (
    as_polygons,
    check_clear,
    disc_hits_edges,
    edge_distance,
    edges_array,
    obstacle_at,
    pack_edges,
    point_in_obstacle,
    range_scan,
    rectangle,
)

SQUARE = rectangle(-1.0, -1.0, 1.0, 1.0)
WALL = np.array([[0.0, -1.0], [0.0, 1.0]])


# ----------------------------------------------------------------------------------------------- as_polygons


def test_as_polygons_returns_float64_contiguous_read_only_copies_checked_once():
    src = [np.asfortranarray(np.array([[0, 0], [2, 0], [1, 1]], dtype=np.int32)), WALL[:, ::-1][:, ::-1]]
    out = as_polygons(src)
    assert isinstance(out, tuple) and len(out) == 2
    for a, b in zip(out, src):
        assert a.dtype == np.float64 and a.flags.c_contiguous and a.shape == b.shape
        assert not np.shares_memory(a, b) and not a.flags.writeable
        np.testing.assert_array_equal(a, b)
        with pytest.raises(ValueError, match="read-only"):
            a[0, 0] = 5.0
    assert as_polygons([]) == ()
    assert as_polygons(out) is out  # a checked map comes back as it is
    for copied in (pickle.loads(pickle.dumps(out)), copy.deepcopy(out)):
        assert type(copied) is type(out) and not any(v.flags.writeable for v in copied)
    again = as_polygons(tuple(out))  # a plain tuple of the same arrays is checked and copied
    assert again is not out and again[0] is not out[0]
    clockwise = tuple(np.array(v[::-1]) for v in as_polygons([SQUARE]))
    with pytest.raises(ValueError, match="clockwise"):
        as_polygons(clockwise)  # a plain tuple is never trusted


@pytest.mark.parametrize("bad, words", [
    ([SQUARE, np.zeros((3, 3))], ["obstacle 1", "shape (M, 2)", "(3, 3)"]),
    ([np.zeros(4)], ["obstacle 0", "shape (M, 2)"]),
    ([[[0.0, 0.0]]], ["obstacle 0", "has 1 vertices", "at least 2"]),
    ([np.zeros((0, 2))], ["obstacle 0", "at least 2"]),
    ([SQUARE, SQUARE, np.array([[0, 0], [1, 0], [0, np.nan]])], ["obstacle 2", "vertex 2", "not finite"]),
    ([np.array([[0, 0], [np.inf, 0]])], ["obstacle 0", "vertex 1", "not finite"]),
    ([SQUARE[::-1]], ["obstacle 0", "clockwise", "counterclockwise", "RVO2"]),
    ([np.array([[0, 0], [1, 1], [1, 0], [0, 1]])], ["obstacle 0", "self-intersecting"]),
    ([np.array([[0, 0], [2, 0], [1, 0]])], ["obstacle 0", "self-intersecting"]),  # folds back on itself
    ([np.array([[0, 0], [4, 0], [4, 2], [2, 0.0], [0, 2]])], ["obstacle 0", "self-intersecting"]),  # touches
    ([np.array([[0, 0], [1, 0], [1, 0], [0, 1]])], ["obstacle 0", "vertices 1 and 2 repeat"]),
    ([np.array([[0, 0], [1, 0], [1, 1], [0, 0]])], ["obstacle 0", "vertices 3 and 0 repeat"]),  # closed by hand
    ([np.array([[1, 1], [1, 1]])], ["obstacle 0", "repeat"]),
    ([np.array([[0, 0], [1, 1], [2, 2]])], ["obstacle 0", "self-intersecting"]),  # collinear: folds back
    ([np.array([[0, 0], [1, 0], [0.5, 1e-12]])], ["obstacle 0", "zero area"]),
])
def test_as_polygons_rejects(bad, words):
    with pytest.raises(ValueError) as err:
        as_polygons(bad)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_as_polygons_rejects_a_bare_array():
    with pytest.raises(ValueError, match="sequence of"):
        as_polygons(SQUARE)


def test_collinear_vertex_is_allowed():
    (v,) = as_polygons([np.array([[0, 0], [1, 0], [2, 0], [2, 1], [0, 1]])])
    assert v.shape == (5, 2)


# ----------------------------------------------------------------------------------------------- edges


def test_edges_array_and_pack_edges():
    tri = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 1.0]])
    e = edges_array([tri, WALL])
    assert e.shape == (4, 4) and e.dtype == np.float64
    np.testing.assert_array_equal(e[0], [0, 0, 2, 0])
    np.testing.assert_array_equal(e[2], [1, 1, 0, 0])  # closing edge
    np.testing.assert_array_equal(e[3], [0, -1, 0, 1])  # the wall: one edge
    assert edges_array([]).shape == (0, 4)
    edges, mask = pack_edges([[tri, WALL], [], [SQUARE]])
    assert edges.shape == (3, 4, 4) and mask.shape == (3, 4)
    assert mask.sum(axis=1).tolist() == [4, 0, 4]
    assert not edges[1].any()
    edges, mask = pack_edges([[], []])
    assert edges.shape == (2, 0, 4) and mask.shape == (2, 0)
    with pytest.raises(ValueError, match="obstacle 0"):
        pack_edges([[SQUARE], [SQUARE[::-1]]])


# ----------------------------------------------------------------------------------------------- collision


def _hits(points, polygons, radius=0.25):
    pts = np.asarray(points, dtype=np.float64)
    edges, mask = pack_edges([polygons] * len(pts))
    return disc_hits_edges(pts, radius, edges, mask), edge_distance(pts, edges, mask)


def test_disc_hits_edges_corner_edge_and_clear():
    d = 0.25 / math.sqrt(2)
    hit, dist = _hits([
        [1.0 + 0.9 * d, 1.0 + 0.9 * d],  # near the corner, diagonal distance 0.225
        [1.0 + 1.1 * d, 1.0 + 1.1 * d],  # diagonally clear of the corner, though within 0.25 in x and in y
        [1.2, 0.3],  # 0.2 from the right edge's interior
        [0.0, -1.3],  # 0.3 below the bottom edge
        [1.25, 0.0],  # exactly touching: not a hit (strict, like d_c)
    ], [SQUARE])
    assert hit.tolist() == [True, False, True, False, False]
    np.testing.assert_allclose(dist, [0.225, 0.275, 0.2, 0.3, 0.25], atol=1e-12)


def test_wall_segment_hits_from_both_sides_and_past_its_ends():
    hit, dist = _hits([[-0.2, 0.0], [0.2, 0.5], [0.0, 1.2], [0.0, -1.3], [0.3, 0.0], [-0.1, 1.2]], [WALL])
    assert hit.tolist() == [True, True, True, False, False, True]
    np.testing.assert_allclose(dist, [0.2, 0.2, 0.2, 0.3, 0.3, math.hypot(0.1, 0.2)], atol=1e-12)


def test_padding_is_no_wall_and_envs_are_independent():
    edges, mask = pack_edges([[SQUARE], []])
    pos = np.array([[1.1, 0.0], [1.1, 0.0]])
    assert disc_hits_edges(pos, 0.25, edges, mask).tolist() == [True, False]
    assert np.isinf(edge_distance(pos, edges, mask)[1])
    # the padded zeros lie at the origin: an env with fewer edges must not hit them
    edges, mask = pack_edges([[SQUARE, WALL], [rectangle(5, 5, 6, 6)]])
    assert disc_hits_edges(np.zeros((2, 2)), 0.25, edges, mask).tolist() == [True, False]


def test_kernels_reject_mismatched_batches():
    edges, mask = pack_edges([[SQUARE]])
    with pytest.raises(ValueError, match="must agree"):
        disc_hits_edges(np.zeros((2, 2)), 0.25, edges, mask)
    with pytest.raises(ValueError, match="must agree"):
        range_scan(np.zeros((2, 2)), np.zeros(2), edges, mask)


def test_point_in_obstacle_and_obstacle_at():
    polys = [SQUARE, WALL + [5.0, 0.0]]
    pts = np.array([[0.0, 0.0], [0.99, 0.99], [1.2, 0.0], [1.4, 0.0], [5.0, 0.0], [5.2, 0.5], [3.0, 3.0]])
    assert point_in_obstacle(pts, polys).tolist() == [True, True, False, False, True, False, False]
    assert point_in_obstacle(pts, polys, 0.3).tolist() == [True, True, True, False, True, True, False]
    assert obstacle_at(pts, polys, 0.3).tolist() == [0, 0, 0, -1, 1, 1, -1]
    assert point_in_obstacle(pts, []).tolist() == [False] * len(pts)
    # non-convex: the notch of a U is outside
    u = np.array([[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3]], dtype=float)
    assert point_in_obstacle(np.array([[1.5, 2.0], [1.5, 0.5], [0.5, 2.0]]), [u]).tolist() == [False, True, True]


def test_check_clear_messages():
    polys = [rectangle(10, 10, 11, 11), rectangle(20, 20, 21, 21), SQUARE]
    check_clear([3.0, 0.0], polys, 0.3, "the robot goal")
    with pytest.raises(ValueError, match=r"^the robot goal \(0\.50, -0\.20\) is inside obstacle 2$"):
        check_clear(np.array([0.5, -0.2]), polys, 0.3, "the robot goal")
    with pytest.raises(ValueError, match=r"^pedestrian 4's start \(1\.20, 0\.00\) is within 0\.3 m of obstacle 2$"):
        check_clear([1.2, 0.0], polys, 0.3, "pedestrian 4's start")


# ----------------------------------------------------------------------------------------------- range scan


def test_scan_in_a_square_room_matches_the_analytic_ranges():
    # a 4 m × 4 m room of four thin walls (two segments, two solid slabs) around a robot at its centre
    walls = [np.array([[-2.0, -2.0], [2.0, -2.0]]), np.array([[2.0, 2.0], [-2.0, 2.0]]),
             rectangle(-2.1, -2.0, -2.0, 2.0), rectangle(2.0, -2.0, 2.1, 2.0)]
    edges, mask = pack_edges([walls, walls, walls])
    heading = np.array([0.0, 0.3, -2.0])
    pos = np.zeros((3, 2))
    n = 72
    ranges = range_scan(pos, heading, edges, mask, n, 5.0)
    assert ranges.shape == (3, n) and ranges.dtype == np.float64
    beam = 2 * np.pi * np.arange(n) / n
    for b in range(3):
        a = heading[b] + beam  # world-frame beam angles
        expect = 2.0 / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a)))  # distance to the square of half-width 2
        np.testing.assert_allclose(ranges[b], expect, rtol=1e-12, atol=1e-12)
    # beam 0 points along the heading
    assert ranges[0, 0] == pytest.approx(2.0)
    # off centre: the range along +x from (1, 0.5) is 1 m
    r = range_scan(np.array([[1.0, 0.5]]), np.zeros(1), edges[:1], mask[:1], 4, 5.0)
    np.testing.assert_allclose(r[0], [1.0, 1.5, 3.0, 2.5])


def test_scan_defaults_misses_and_padding():
    edges, mask = pack_edges([[rectangle(3.0, -1.0, 4.0, 1.0)], [], [rectangle(30.0, -1.0, 31.0, 1.0)]])
    r = range_scan(np.zeros((3, 2)), np.zeros(3), edges, mask)
    assert r.shape == (3, 72)
    r_obs = DEFAULT.world.observation_radius
    assert r[0, 0] == pytest.approx(3.0) and r[0, 36] == r_obs
    assert np.all(r[1] == r_obs) and np.all(r[2] == r_obs)  # nothing, or only beyond r_max


def test_scan_sees_a_wall_from_both_sides():
    edges, mask = pack_edges([[WALL], [WALL]])
    r = range_scan(np.array([[-1.0, 0.0], [1.0, 0.0]]), np.array([0.0, np.pi]), edges, mask, 4, 5.0)
    np.testing.assert_allclose(r[:, 0], [1.0, 1.0])
    np.testing.assert_allclose(r[:, 2], [5.0, 5.0])


def test_scan_is_batch_invariant():
    rng = np.random.default_rng(0)
    maps = []
    for _ in range(5):
        (x0, x1), (y0, y1) = np.sort(rng.uniform(-4, 4, 2)), np.sort(rng.uniform(-4, 4, 2))
        maps.append([rectangle(x0, y0, x1, y1), WALL * 3])
    maps[2] = []
    edges, mask = pack_edges(maps)
    pos = rng.uniform(-5, 5, (5, 2))
    heading = rng.uniform(-np.pi, np.pi, 5)
    full = range_scan(pos, heading, edges, mask, 36, 5.0)
    for b in range(5):
        e1, m1 = pack_edges([maps[b]])
        np.testing.assert_array_equal(full[b], range_scan(pos[b:b + 1], heading[b:b + 1], e1, m1, 36, 5.0)[0])


def test_scan_equals_a_brute_force_cast():
    rng = np.random.default_rng(1)
    polys = [rectangle(-6, -6.2, 6, -6), rectangle(6, -6, 6.2, 6), np.array([[0.0, 0.0], [2.0, 0.5], [0.5, 2.0]]),
             np.array([[-3.0, 1.0], [-1.0, 4.0]]), rectangle(-4, -4, -2, -3)]
    edges = edges_array(polys)
    pos = rng.uniform(-5, 5, (20, 2))
    pos = pos[~point_in_obstacle(pos, polys, 0.01)]
    heading = rng.uniform(-np.pi, np.pi, len(pos))
    n, r_max = 90, 4.0
    e, m = pack_edges([polys] * len(pos))
    got = range_scan(pos, heading, e, m, n, r_max)
    a = heading[:, None] + 2 * np.pi * np.arange(n) / n  # (B, n)
    d = np.stack([np.cos(a), np.sin(a)], -1)[:, :, None, :]  # (B, n, 1, 2)
    p0, ev = edges[None, None, :, :2], edges[None, None, :, 2:] - edges[None, None, :, :2]
    w = p0 - pos[:, None, None, :]
    den = d[..., 0] * ev[..., 1] - d[..., 1] * ev[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * ev[..., 1] - w[..., 1] * ev[..., 0]) / den
        s = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
    t = np.where((den != 0) & (t >= 0) & (s >= 0) & (s <= 1), t, np.inf)
    np.testing.assert_allclose(got, np.minimum(t.min(-1), r_max), rtol=1e-12, atol=1e-12)

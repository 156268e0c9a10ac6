"""Obstacle geometry: map validation, packed edges, robot–edge collision, the range scan, start/goal checks."""

from __future__ import annotations

import math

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


def test_as_polygons_returns_float64_contiguous_copies():
    src = [np.asfortranarray(np.array([[0, 0], [2, 0], [1, 1]], dtype=np.int32)), WALL[:, ::-1][:, ::-1]]
    out = as_polygons(src)
    assert isinstance(out, tuple) and len(out) == 2
    for a, b in zip(out, src):
        assert a.dtype == np.float64 and a.flags.c_contiguous and a.shape == b.shape
        assert not np.shares_memory(a, b)
        np.testing.assert_array_equal(a, b)
    assert as_polygons([]) == ()
    assert as_polygons(out)[0] is not out[0]  # always a copy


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

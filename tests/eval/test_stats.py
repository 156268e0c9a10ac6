"""Intervals and paired tests of crowdzoo.eval.stats."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowdzoo.eval.metrics import METRICS, EpisodeRecord, aggregate
from crowdzoo.eval.stats import (_Columns, confidence_intervals, format_comparison, mcnemar_exact, paired_comparison,
                                 wilson)


def records(outcomes, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i, o in enumerate(outcomes):
        steps = int(rng.integers(50, 200))
        out.append(EpisodeRecord(episode=f"e{i}", outcome=o, time=steps * 0.1, path_length=float(rng.uniform(4, 9)),
                                 min_distance=float(rng.uniform(0.5, 3)) if i % 7 else math.inf, steps=steps,
                                 stopped_steps=int(rng.integers(0, 10))))
    return out


def test_wilson_matches_known_intervals():
    lo, hi = wilson(475, 500)  # the 0.927-0.966 for 475 of 500
    assert (round(lo, 3), round(hi, 3)) == (0.927, 0.966)
    assert wilson(0, 10)[0] == pytest.approx(0.0, abs=1e-12) and wilson(10, 10)[1] == pytest.approx(1.0)
    assert wilson(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)  # the textbook value for 0 of 10
    with pytest.raises(ValueError):
        wilson(3, 0)


def test_point_metrics_of_the_columns_equal_aggregate():
    recs = records(["success"] * 30 + ["collision"] * 5 + ["timeout"] * 5)
    point = _Columns(recs).metrics(np.arange(len(recs))[None])
    agg = aggregate(recs)
    for k in METRICS:
        assert point[k][0] == pytest.approx(agg[k], rel=1e-12), k


def test_intervals_contain_the_estimate_and_are_reproducible():
    recs = records(["success"] * 40 + ["collision"] * 6 + ["timeout"] * 4)
    ci = confidence_intervals(recs)
    agg = aggregate(recs)
    for k in METRICS:
        assert ci[k][0] <= agg[k] <= ci[k][1], k
    assert ci == confidence_intervals(recs)
    assert confidence_intervals([r.to_json() for r in recs]) == ci  # records from a results JSON
    assert confidence_intervals(records(["collision"] * 3))["NT"] is None  # no success: NT undefined


def test_mcnemar_exact_on_hand_counts():
    a = np.array([True] * 10 + [False] * 6)
    b = np.array([True] * 16)
    m = mcnemar_exact(a, b)
    assert (m["a_only"], m["b_only"]) == (0, 6) and m["p"] == pytest.approx(2 * 0.5**6)
    assert mcnemar_exact(a, a)["p"] == 1.0


def test_a_run_against_itself_differs_by_nothing():
    recs = records(["success"] * 20 + ["timeout"] * 3)
    c = paired_comparison(recs, recs)
    for k in METRICS:
        assert c[k]["diff"] == 0.0 and c[k]["p"] == 1.0, k
    assert "McNemar" in format_comparison(c, "a", "b")


def test_paired_comparison_sees_a_clear_difference_and_refuses_other_episodes():
    a = records(["success"] * 30 + ["collision"] * 30, seed=1)
    b = records(["success"] * 60, seed=1)
    c = paired_comparison(a, b)
    assert c["SR"]["diff"] == 0.5 and c["SR"]["p"] < 1e-6
    assert c["CR"]["ci95"][1] < 0
    with pytest.raises(ValueError, match="same episodes"):
        paired_comparison(a, b[:-1])
    renamed = [EpisodeRecord(**{**r.__dict__, "episode": "x" + r.episode}) for r in b]
    with pytest.raises(ValueError, match="differ at record 0"):
        paired_comparison(a, renamed)

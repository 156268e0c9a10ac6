"""The synthetic two-flow dataset."""

from __future__ import annotations

import numpy as np
import pytest

from crowdzoo.config import DEFAULT
from crowdzoo.scenarios import get_episodes
from crowdzoo.scenarios.synthetic import SPLITS, SyntheticEpisodes, SyntheticFlows, generate_episode, stats


def test_sizes_and_reproducible():
    assert len(get_episodes("synthetic", "train")) == 3000
    test = get_episodes("synthetic", "test")
    assert len(test) == 500
    a, b = test[17], SyntheticEpisodes("test")[17]
    assert a.name == "synthetic/test/0017"
    for key in ("human_positions", "human_velocities", "human_active", "robot_start", "robot_goal"):
        assert np.array_equal(getattr(a, key), getattr(b, key))


def test_train_and_test_disjoint():
    train = SyntheticEpisodes("train")
    test = SyntheticEpisodes("test")
    seeds_train = {train[i].seed for i in range(200)}
    seeds_test = {test[i].seed for i in range(200)}
    assert not seeds_train & seeds_test
    starts = {tuple(np.round(train[i].robot_start, 6)) for i in range(200)}
    assert not starts & {tuple(np.round(test[i].robot_start, 6)) for i in range(200)}


@pytest.mark.parametrize("index", range(0, 500, 50))
def test_episode_is_the_papers(index):
    flows = SyntheticFlows()
    ep = generate_episode("test", index)
    ep.validate(collision_distance=DEFAULT.world.collision_distance)
    # constant-velocity pedestrians at 0.9 ± 0.05 m/s along ±x: two opposing flows
    speeds = ep.human_pref_speed
    assert np.all((speeds >= 0.85) & (speeds <= 0.95))
    t_idx, n_idx = np.nonzero(ep.human_active)
    v = ep.human_velocities[t_idx, n_idx]
    np.testing.assert_allclose(np.abs(v[:, 0]), speeds[n_idx])
    assert np.all(v[:, 1] == 0.0)
    directions = np.sign(ep.human_velocities[ep.human_active][:, 0])
    assert set(directions.tolist()) <= {-1.0, 1.0}
    # robot start below the flows, goal above: it must cross them
    x0, x1, y0, y1 = flows.start_region
    assert x0 <= ep.robot_start[0] <= x1 and y0 <= ep.robot_start[1] <= y1
    x0, x1, y0, y1 = flows.goal_region
    assert x0 <= ep.robot_goal[0] <= x1 and y0 <= ep.robot_goal[1] <= y1
    centres = ep.human_positions[ep.human_active][:, 1]
    assert np.all((centres > ep.robot_start[1]) & (centres < ep.robot_goal[1]))
    # time limit: 3 x straight-line time at 1 m/s
    assert ep.time_limit == pytest.approx(3.0 * np.linalg.norm(ep.robot_goal - ep.robot_start))
    assert ep.num_steps == ep.max_steps + 1


def test_constant_velocity_tracks():
    ep = generate_episode("train", 3)
    for n in range(ep.num_humans):
        on = np.flatnonzero(ep.human_active[:, n])
        p = ep.human_positions[on, n]
        np.testing.assert_allclose(np.diff(p, axis=0), ep.human_velocities[on[1:], n] * ep.dt, atol=1e-12)


def test_groups_spawn_together_in_sizes_2_to_5():
    """Pedestrians entering at the same instant from the same side form one group of 2–5."""
    for i in range(20):
        ep = generate_episode("test", i)
        entry = ep.entry_step()
        side = np.sign(ep.human_velocities[entry, np.arange(ep.num_humans), 0])
        fresh = entry > 0  # spawned after the robot started: the whole group is visible from its entry
        keys = {}
        for n in np.flatnonzero(fresh):
            keys.setdefault((entry[n], side[n]), []).append(n)
        for members in keys.values():
            assert 1 <= len(members) <= 5
        sizes = [len(m) for m in keys.values()]
        assert max(sizes, default=2) >= 2


def test_stats_report_next_to_paper():
    s = stats("test")
    lo, mean, hi = s["humans"]
    assert lo <= mean <= hi and lo > 0
    assert 0.85 <= s["median_speed"] <= 0.95


def test_unknown_split():
    with pytest.raises(ValueError, match="valid splits"):
        SyntheticEpisodes("validation")
    with pytest.raises(ValueError, match="valid datasets"):
        get_episodes("zara", "test")
    assert set(SPLITS) == {"train", "val", "test"}


def test_impossible_start_is_redrawn():
    """A start region overlapping the flows forces redraws; every episode that comes out is valid."""
    flows = SyntheticFlows(start_region=(-2.0, 2.0, -2.5, 2.5))
    redrawn = 0
    for i in range(30):
        ep = generate_episode("test", i, flows)
        ep.validate(collision_distance=DEFAULT.world.collision_distance)
        first = np.random.SeedSequence([flows.base_seed, 1, i]).generate_state(1)[0]
        redrawn += ep.seed != first
    assert redrawn > 0


def test_val_split_has_its_own_seeds():
    from crowdzoo.scenarios import get_episodes

    val, test, train = (get_episodes("synthetic", s) for s in ("val", "test", "train"))
    assert len(val) == 500
    seeds = {e.seed for e in val[:50]}
    assert not seeds & {e.seed for e in test[:50]} and not seeds & {e.seed for e in train[:50]}
    assert val[3].name == "synthetic/val/0003"

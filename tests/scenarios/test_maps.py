"""The map scenarios: determinism, disjoint splits, clear starts and goals, reachable goals, each map's shape."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from crowdzoo.config import DEFAULT
from crowdzoo.core.episode import Episode
from crowdzoo.core.geometry import as_polygons, pack_edges, disc_hits_edges, point_in_obstacle, rectangle, signed_area
from crowdzoo.scenarios.maps import (
    MAP_SCENARIOS,
    SPLITS,
    Doorway,
    MapEpisodes,
    episodes,
    generate_episode,
    human_inflation,
    roadmaps,
    robot_inflation,
)
from crowdzoo.scenarios.synthetic import generate_episode as synthetic_episode

NAMES = sorted(MAP_SCENARIOS)
INDICES = (0, 7, 123)


@pytest.fixture(scope="module")
def eps():
    return {(n, s, i): generate_episode(n, s, i) for n in NAMES for s in ("test", "val") for i in INDICES}


def _arrays(ep: Episode):
    return {k: getattr(ep, k) for k in ("robot_start", "robot_goal", "human_positions", "human_velocities",
                                        "human_active", "human_goals", "human_pref_speed")}


@pytest.mark.parametrize("name", NAMES)
def test_sizes_names_and_determinism(name, eps):
    for split, (_, n) in SPLITS.items():
        assert len(MapEpisodes(name, split)) == n
    assert (len(episodes(name, "test")), len(episodes(name, "val")), len(episodes(name, "train"))) == (500, 500, 3000)
    a = eps[(name, "test", 7)]
    b = MapEpisodes(name, "test")[7]
    assert a.name == f"{name}/test/0007" and a.dataset == name
    for k, v in _arrays(a).items():
        assert np.array_equal(v, getattr(b, k)), k
    assert a.seed == b.seed and a.time_limit == b.time_limit and a.robot_heading == b.robot_heading
    assert len(a.obstacles) == len(b.obstacles) and all(np.array_equal(p, q) for p, q in zip(a.obstacles, b.obstacles))
    assert MapEpisodes(name, "test")[-1].name == f"{name}/test/0499"
    with pytest.raises(IndexError):
        MapEpisodes(name, "test")[500]


@pytest.mark.parametrize("name", NAMES)
def test_splits_disjoint(name):
    seeds = {s: {generate_episode(name, s, i).seed for i in range(4)} for s in SPLITS}
    assert not seeds["train"] & seeds["val"] and not seeds["train"] & seeds["test"] and not seeds["val"] & seeds["test"]
    other = {generate_episode(n, "test", 0).seed for n in NAMES}
    assert len(other) == len(NAMES)  # each scenario has its own seeds


@pytest.mark.parametrize("name", NAMES)
def test_starts_goals_clear_and_reachable(name, eps):
    for (n, split, i), ep in eps.items():
        if n != name:
            continue
        ep.validate(collision_distance=DEFAULT.world.collision_distance)
        polys = ep.obstacles
        assert polys and as_polygons(polys)
        robot_map, human_map = roadmaps(polys)
        pts = np.stack([ep.robot_start, ep.robot_goal])
        assert not point_in_obstacle(pts, polys, robot_inflation() - 1e-9).any(), ep.name
        assert robot_map.reachable(ep.robot_start, ep.robot_goal), ep.name
        # the time limit is 3x the robot's shortest route, at least the straight line's
        length = robot_map.path_length(ep.robot_start, ep.robot_goal)
        assert ep.time_limit == pytest.approx(DEFAULT.world.timeout_factor * length / DEFAULT.robot.v_max)
        assert length >= np.linalg.norm(ep.robot_goal - ep.robot_start) - 1e-9
        first = ep.human_positions[ep.entry_step(), np.arange(ep.num_humans)]
        assert not point_in_obstacle(first, polys, human_inflation() - 1e-6).any(), ep.name
        assert not point_in_obstacle(ep.human_goals, polys, human_inflation() - 1e-6).any(), ep.name
        for k in range(0, ep.num_humans, 5):
            assert human_map.reachable(first[k], ep.human_goals[k]), (ep.name, k)
        # every nominal track keeps the pedestrians' radius from every wall
        act = ep.human_active
        pos = ep.human_positions[act]
        edges, mask = pack_edges([polys])
        hit = disc_hits_edges(pos, DEFAULT.world.human_radius, np.repeat(edges, len(pos), 0),
                              np.repeat(mask, len(pos), 0))
        assert not hit.any() and not point_in_obstacle(pos, polys).any(), ep.name
        assert ep.humans_per_episode() >= 3 and act[0].sum() >= 1, ep.name
        # the robot faces the first waypoint of its route
        route = robot_map.path(ep.robot_start, ep.robot_goal)
        d = route[1] - route[0]
        assert ep.robot_heading == pytest.approx(np.arctan2(d[1], d[0]))


def test_corridor_shape(eps):
    for i in INDICES:
        ep = eps[("corridor", "test", i)]
        lo, hi = ep.obstacles
        width = hi[:, 1].min() - lo[:, 1].max()
        assert 3.0 <= width <= 4.0
        assert np.ptp(hi[:, 0]) == pytest.approx(20.0)
        # the robot travels along the corridor, from one end to the other
        assert abs(ep.robot_goal[0] - ep.robot_start[0]) >= 14.0
        v = ep.human_velocities[ep.human_active]
        assert (v[:, 0] > 0.3).any() and (v[:, 0] < -0.3).any()  # both ways


def test_doorway_shape(eps):
    for i in INDICES:
        ep = eps[("doorway", "test", i)]
        door = [p for p in ep.obstacles if np.ptp(p[:, 0]) < 0.3 and abs(p[:, 0].mean()) < 1e-9]
        assert len(door) == 2
        gap = max(p[:, 1].min() for p in door) - min(p[:, 1].max() for p in door)
        assert 1.0 <= gap <= 1.2
        assert np.sign(ep.robot_start[0]) == -np.sign(ep.robot_goal[0])  # different rooms
        v = ep.human_velocities[ep.human_active]
        assert (v[:, 0] > 0.3).any() and (v[:, 0] < -0.3).any()


def test_junction_and_room_shapes(eps):
    for i in INDICES:
        ep = eps[("junction", "test", i)]
        assert len(ep.obstacles) == 4
        # the robot goes from one arm to another
        arm = lambda p: int(np.argmax([p[0], p[1], -p[0], -p[1]]))  # noqa: E731
        assert arm(ep.robot_start) != arm(ep.robot_goal)
        ep = eps[("room", "test", i)]
        walls, furniture = ep.obstacles[:4], ep.obstacles[4:]
        assert 3 <= len(furniture) <= 6
        for p in furniture:
            assert signed_area(p) > 0
            e = np.roll(p, -1, 0) - p
            turn = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
            assert np.all(turn > 0)  # convex


def test_custom_parameters_and_errors():
    ep = generate_episode("doorway", "test", 3, scenario=Doorway(door=(1.6, 1.6)))
    door = [p for p in ep.obstacles if np.ptp(p[:, 0]) < 0.3 and abs(p[:, 0].mean()) < 1e-9]
    assert max(p[:, 1].min() for p in door) - min(p[:, 1].max() for p in door) == pytest.approx(1.6)
    with pytest.raises(ValueError, match="unknown map scenario 'maze'"):
        MapEpisodes("maze")
    with pytest.raises(ValueError, match="unknown split"):
        generate_episode("room", "dev", 0)


def test_episode_obstacles_field():
    ep = synthetic_episode("test", 0)
    assert ep.obstacles == ()
    box = rectangle(20.0, 20.0, 21.0, 21.0)
    with_map = dataclasses.replace(ep, obstacles=[box.tolist()])
    assert isinstance(with_map.obstacles, tuple) and with_map.obstacles[0].dtype == np.float64
    with pytest.raises(ValueError, match=r"episode 'synthetic/test/0000': obstacles: obstacle 0: .*clockwise"):
        dataclasses.replace(ep, obstacles=[box[::-1]])


# ------------------------------------------------------------------------------------------------ the disk cache


def _same_episode(a: Episode, b: Episode) -> None:
    for f in dataclasses.fields(Episode):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "obstacles":
            assert len(x) == len(y) and all(p.dtype == q.dtype and np.array_equal(p, q) for p, q in zip(x, y))
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), f.name
        else:
            assert type(x) is type(y) and x == y, f.name


@pytest.fixture
def disk_cache(tmp_path, monkeypatch):
    """An empty cache root, and the in-memory caches emptied before and after."""
    from crowdzoo.scenarios import maps

    monkeypatch.setenv("CROWDZOO_CACHE", str(tmp_path / "cache"))
    maps._RECORDED.clear()
    maps._FOLDERS.clear()
    yield tmp_path / "cache" / "maps"
    maps._RECORDED.clear()
    maps._FOLDERS.clear()


def test_recorded_episodes_come_back_from_disk_bit_for_bit(disk_cache, monkeypatch):
    from crowdzoo.scenarios import maps

    made = maps.recorded_episode("doorway", "val", 5)
    (file,) = disk_cache.glob("*/doorway-val-0005-*.npz")
    maps._RECORDED.clear()

    def fail(*a, **k):
        raise AssertionError("recorded again instead of read from the cache")

    monkeypatch.setattr(maps, "record_tracks", fail)
    _same_episode(made, maps.recorded_episode("doorway", "val", 5))
    assert made.obstacles and made.num_humans > 0
    # another configuration is another file
    other = dataclasses.replace(DEFAULT, world=dataclasses.replace(DEFAULT.world, timeout_factor=2.0))
    monkeypatch.undo()
    monkeypatch.setenv("CROWDZOO_CACHE", str(disk_cache.parent))
    maps.recorded_episode("doorway", "val", 5, config=other)
    assert len(list(disk_cache.glob("*/doorway-val-0005-*.npz"))) == 2 and file.is_file()


def test_damaged_cache_file_is_made_again_and_train_is_not_cached(disk_cache):
    from crowdzoo.scenarios import maps

    made = maps.recorded_episode("room", "test", 2)
    (file,) = disk_cache.glob("*/room-test-0002-*.npz")
    whole = file.read_bytes()
    mid = len(whole) // 2
    # not a zip; a zip cut short; a zip whose directory is whole but one member's bytes are not
    for damaged in (b"not an npz", whole[:mid], whole[:mid] + bytes(64) + whole[mid + 64:]):
        file.write_bytes(damaged)
        maps._RECORDED.clear()
        with pytest.warns(UserWarning, match="unreadable cache file"):
            again = maps.recorded_episode("room", "test", 2)
        _same_episode(made, again)
    maps._RECORDED.clear()
    _same_episode(made, maps.recorded_episode("room", "test", 2))  # the rewritten file reads back
    maps.recorded_episode("room", "train", 2)
    assert not list(disk_cache.glob("*/room-train-*"))


def test_cache_off_writes_nothing_and_old_versions_are_pruned(disk_cache, monkeypatch):
    import os

    from crowdzoo import cache
    from crowdzoo.scenarios import maps

    monkeypatch.setenv("CROWDZOO_CACHE", "off")
    assert cache.cache_root() is None
    maps.recorded_episode("corridor", "val", 0)
    assert not disk_cache.exists()
    old = disk_cache / "parent"
    for k in range(cache.KEEP_VERSIONS + 2):
        (old / f"v{k}").mkdir(parents=True)
        os.utime(old / f"v{k}", (k, k))
    cache.prune(old)
    assert sorted(p.name for p in old.iterdir()) == [f"v{k}" for k in range(2, cache.KEEP_VERSIONS + 2)]

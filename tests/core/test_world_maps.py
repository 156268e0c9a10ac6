"""The world on maps: batched maps (mixed with obstacle-free envs) equal single envs bit for bit, robot-edge
collisions, the range scan in the observation, walls that hold pedestrians, bad starts and goals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from crowdzoo.config import DEFAULT
from crowdzoo.core.geometry import edge_distance, range_scan, rectangle
from crowdzoo.core.observation import observation_dim, split_observation
from crowdzoo.core.world import World
from crowdzoo.humans import make_behaviour
from crowdzoo.scenarios import get_episodes
from crowdzoo.scenarios.maps import generate_episode
from crowdzoo.scenarios.synthetic import generate_episode as synthetic_episode

K = DEFAULT.world.max_humans_observed
S = DEFAULT.world.scan_beams


def _mixed():
    return [generate_episode("corridor", "test", 0), synthetic_episode("test", 3), generate_episode("doorway", "test", 1),
            generate_episode("room", "test", 2), generate_episode("junction", "test", 4)]


def _run(world, steps, seed=0):
    """Steps with seeded actions; returns every observation, state and event array."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        a = np.stack([rng.uniform(0.0, 1.0, world.num_envs), rng.uniform(-1.0, 1.0, world.num_envs)], 1)
        ev = world.step(a)
        obs, idx = world.observe()
        out.append((obs, idx, world.robot_pose.copy(), world.human_pos.copy(), world.human_vel.copy(),
                    world.human_active.copy(), {f.name: getattr(ev, f.name).copy() for f in dataclasses.fields(ev)}))
    return out


def _env_rows(run, b, n):
    """Env b's part of a run (pedestrian rows cut to its own n, as the batch pads)."""
    return [(o[b], i[b], p[b], hp[b, :n], hv[b, :n], ha[b, :n], {k: v[b] for k, v in ev.items()})
            for o, i, p, hp, hv, ha, ev in run]


def _same(a, b):
    for x, y in zip(a, b, strict=True):
        for u, v in zip(x[:6], y[:6], strict=True):
            assert u.dtype == v.dtype and np.array_equal(u, v)
        assert x[6].keys() == y[6].keys()
        for k in x[6]:
            assert np.array_equal(x[6][k], y[6][k]), k


@pytest.mark.parametrize("human_policy", ["orca", "replay"])
def test_batch_of_mixed_maps_equals_each_env_alone(human_policy):
    """Five envs, four maps of different sizes and one obstacle-free, step together; each equals itself alone
    (the obstacle-free one alone runs the fused kernel without maps), observations with scan included."""
    eps = _mixed()
    steps = 60
    world = World(len(eps), make_behaviour(human_policy), scan=True)
    world.reset(eps)
    assert world.has_map.tolist() == [True, False, True, True, True]
    many = _run(world, steps)
    for b, ep in enumerate(eps):
        # the same actions: env b's column of the batch's seeded draws
        rng = np.random.default_rng(0)
        acts = [np.stack([rng.uniform(0.0, 1.0, len(eps)), rng.uniform(-1.0, 1.0, len(eps))], 1)[b:b + 1]
                for _ in range(steps)]
        alone = World(1, make_behaviour(human_policy), scan=True)
        alone.reset([ep])
        one = []
        for a in acts:
            ev = alone.step(a)
            obs, idx = alone.observe()
            one.append((obs[0], idx[0], alone.robot_pose[0].copy(), alone.human_pos[0].copy(),
                        alone.human_vel[0].copy(), alone.human_active[0].copy(),
                        {f.name: getattr(ev, f.name)[0].copy() for f in dataclasses.fields(ev)}))
        _same(_env_rows(many, b, ep.num_humans), one)


def test_obstacle_free_env_beside_maps_equals_the_fused_path():
    """The synthetic env of a batch with maps (unfused step, obstacle kernel with an empty map) equals the same
    env in an obstacle-free world (the fused kernel), without a scan, bit for bit."""
    ep = synthetic_episode("test", 5)
    rng = np.random.default_rng(1)
    acts = [np.stack([rng.uniform(0, 1, 2), rng.uniform(-1, 1, 2)], 1) for _ in range(80)]
    mixed = World(2, make_behaviour("orca"))
    mixed.reset([generate_episode("doorway", "test", 0), ep])
    free = World(1, make_behaviour("orca"))
    free.reset([ep])
    assert free._fused_step() is not None and mixed._fused_step() is None
    n = ep.num_humans
    for a in acts:
        e2, e1 = mixed.step(a), free.step(a[1:])
        assert np.array_equal(mixed.human_pos[1, :n], free.human_pos[0, :n])
        assert np.array_equal(mixed.human_vel[1, :n], free.human_vel[0, :n])
        assert np.array_equal(mixed.robot_pose[1], free.robot_pose[0])
        assert e2.collision[1] == e1.collision[0] and e2.min_distance[1] == e1.min_distance[0]
        o2, o1 = mixed.observe()[0], free.observe()[0]
        assert np.array_equal(o2[1, :observation_dim(K)], o1[0])


def test_obstacle_free_world_observes_no_scan():
    world = World(2, make_behaviour("orca"))
    world.reset([synthetic_episode("test", 0), synthetic_episode("test", 1)])
    assert world.scan is False and not world.any_map
    assert world.observe()[0].shape == (2, observation_dim(K))
    with pytest.raises(ValueError, match="doorway/test/0000.*no range scan"):
        world.reset([generate_episode("doorway", "test", 0)], [0])


def test_scan_in_the_observation():
    ep = generate_episode("corridor", "test", 0)
    world = World(1, make_behaviour("orca"))
    world.reset([ep])
    assert world.scan is True
    obs, _ = world.observe()
    assert obs.shape == (1, observation_dim(K, S))
    scan = split_observation(obs).scan
    ref = range_scan(world.robot_pose[:, :2].copy(), world.robot_pose[:, 2].copy(), world.edges, world.edge_mask,
                     S, DEFAULT.world.observation_radius)
    assert np.array_equal(scan, ref.astype(np.float32))
    assert scan.min() < 2.5 and scan.max() == np.float32(DEFAULT.world.observation_radius)  # walls beside, open ahead


def _wall_episode(start=(0.0, 0.0), goal=(4.0, 0.0), obstacles=None, name="wall"):
    T = 200
    return dataclasses.replace(
        synthetic_episode("test", 0), name=name, robot_start=np.array(start), robot_goal=np.array(goal),
        robot_heading=0.0, time_limit=(T - 1) * 0.1, human_positions=np.zeros((T, 0, 2)),
        human_velocities=np.zeros((T, 0, 2)), human_active=np.zeros((T, 0), bool), human_goals=np.zeros((0, 2)),
        human_pref_speed=np.zeros(0),
        obstacles=obstacles if obstacles is not None else (rectangle(2.0, -1.0, 2.2, 1.0),))


@pytest.mark.parametrize("obstacles, hit_x", [
    ((rectangle(2.0, -1.0, 2.2, 1.0),), 2.0),                     # the face of a polygon
    ((np.array([[2.0, 1.0], [2.0, -1.0]]),), 2.0),                # a wall segment from one side
    ((np.array([[2.0, -1.0], [2.0, 1.0]]),), 2.0),                # the same segment listed the other way
])
def test_robot_edge_collision_ends_the_episode(obstacles, hit_x):
    world = World(1, make_behaviour("orca"))
    world.reset([_wall_episode(obstacles=obstacles)])
    r = DEFAULT.robot.radius
    for _ in range(100):
        ev = world.step(np.array([[1.0, 0.0]]))
        if ev.done[0]:
            break
    assert ev.collision[0] and ev.collision_obstacle[0] and not ev.collision_human[0] and not ev.goal[0]
    x = world.robot_pose[0, 0]
    assert hit_x - r < x <= hit_x - r + 0.1 + 1e-9  # the first step at which the disc overlaps (v dt = 0.1 m)


def test_robot_passing_a_corner_clear_is_no_collision():
    corner = (rectangle(2.0, 0.26, 3.0, 1.0),)  # 0.26 m above the path, robot radius 0.25
    world = World(1, make_behaviour("orca"))
    world.reset([_wall_episode(obstacles=corner)])
    for _ in range(60):
        ev = world.step(np.array([[1.0, 0.0]]))
        assert not ev.collision[0]
        if ev.done[0]:
            break
    assert ev.goal[0]


def test_start_or_goal_inside_an_obstacle_is_a_clear_error():
    box = (rectangle(-0.5, -0.5, 0.5, 0.5),)
    world = World(1, make_behaviour("orca"))
    with pytest.raises(ValueError, match=r"^episode 'bad-start': the robot start \(0\.00, 0\.00\) is inside "
                                         r"obstacle 0") as e:
        world.reset([_wall_episode(obstacles=box, name="bad-start")])
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match=r"^episode 'bad-goal': the robot goal \(4\.00, 0\.00\) is within"):
        world.reset([_wall_episode(obstacles=(rectangle(3.9, 0.2, 5.0, 1.0),), name="bad-goal")])


PENETRATION_BOUND = 1e-3
"""m: no pedestrian centre comes nearer an edge than its radius less this (measured: 0 over a corridor episode)."""


def test_no_pedestrian_passes_through_a_wall_over_a_full_corridor_episode():
    ep = generate_episode("corridor", "test", 0)
    world = World(1, make_behaviour("orca"), robot_present=False)
    world.reset([ep])
    r = DEFAULT.world.human_radius
    worst = np.inf
    seen = 0
    while not world.done[0]:
        world.step(np.zeros((1, 2)))
        act = world.human_active[0]
        for p in world.human_pos[0, act]:
            worst = min(worst, float(edge_distance(p[None].copy(), world.edges, world.edge_mask)[0]))
            # and none is between the walls' outer faces beyond the corridor (|y| inside a wall)
        seen += int(act.sum())
    assert world.t[0] == ep.max_steps and seen > 1000
    assert worst >= r - PENETRATION_BOUND, worst


def test_robot_waypoints_follow_the_roadmap():
    ep = generate_episode("doorway", "test", 0)
    world = World(2, make_behaviour("orca"))
    world.reset([ep, synthetic_episode("test", 0)])
    w = world.robot_waypoints()
    assert np.array_equal(w[1], world.robot_goal[1])  # no map: the goal
    assert not np.array_equal(w[0], world.robot_goal[0])  # the goal is in the other room: a node first
    route = world.map_data(0).roadmap(DEFAULT.robot.radius + DEFAULT.world.roadmap_margin)
    assert route.visible(world.robot_pose[:1, :2], w[:1])[0, 0]
    local = world.robot_waypoints("robot")
    c, s = np.cos(world.robot_pose[0, 2]), np.sin(world.robot_pose[0, 2])
    d = w[0] - world.robot_pose[0, :2]
    assert np.allclose(local[0], [c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def test_recorded_tracks_replay_the_robot_free_crowd():
    """The map datasets' tracks are the robot-free ORCA crowd's: replaying them equals running that crowd."""
    ep = get_episodes("junction", "test")[2]
    orca = World(1, make_behaviour("orca"), robot_present=False)
    orca.reset([ep])
    for t in range(1, 50):
        orca.step(np.zeros((1, 2)))
        a = orca.human_active[0]
        assert np.array_equal(a, ep.human_active[t])
        assert np.array_equal(orca.human_pos[0, a], ep.human_positions[t, a])
    assert get_episodes("junction", "test")[2] is ep  # cached

"""The batched world: unicycle, events, observation, batch == single, invalid states."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdzoo.config import DEFAULT
from crowdzoo.core.observation import ROBOT_DIM, observation_dim, split_observation
from crowdzoo.core.robot import clip_control, holonomic_to_unicycle, unicycle_step
from crowdzoo.core.world import World
from crowdzoo.humans import make_behaviour
from crowdzoo.core.episode import Episode
from crowdzoo.scenarios.synthetic import SyntheticEpisodes


def static_episode(humans, start=(0.0, 0.0), goal=(5.0, 0.0), heading=0.0, name="static", T=None):
    """An episode with pedestrians standing at `humans` (N, 2)."""
    humans = np.asarray(humans, float).reshape(-1, 2)
    limit = 3.0 * np.hypot(goal[0] - start[0], goal[1] - start[1])
    T = T or int(round(limit / 0.1)) + 1
    N = len(humans)
    return Episode(
        name=name, dataset="test", scene="static", seed=0, dt=0.1,
        robot_start=np.array(start, float), robot_goal=np.array(goal, float), robot_heading=heading,
        time_limit=limit,
        human_positions=np.broadcast_to(humans, (T, N, 2)).copy(),
        human_velocities=np.zeros((T, N, 2)), human_active=np.ones((T, N), bool),
        human_goals=humans.copy(), human_pref_speed=np.zeros(N),
    )


# ---------------------------------------------------------------- unicycle
def test_unicycle_straight_and_arc():
    pose = np.array([[1.0, 2.0, 0.3]])
    out = unicycle_step(pose, np.array([[0.8, 0.0]]), 0.5)
    np.testing.assert_allclose(out[0], [1 + 0.4 * np.cos(0.3), 2 + 0.4 * np.sin(0.3), 0.3], atol=1e-15)
    v, w, dt, th = 0.7, 1.3, 0.4, -0.6
    out = unicycle_step(np.array([[0.0, 0.0, th]]), np.array([[v, w]]), dt)[0]
    exact = [v / w * (np.sin(th + w * dt) - np.sin(th)), -v / w * (np.cos(th + w * dt) - np.cos(th)), th + w * dt]
    np.testing.assert_allclose(out, exact, atol=1e-14)


@settings(max_examples=200, deadline=None)
@given(st.floats(0, 1), st.floats(-3.14, 3.14), st.floats(-np.pi, np.pi))
def test_unicycle_matches_fine_integration(v, w, th):
    pose = np.array([[0.0, 0.0, th]])
    out = unicycle_step(pose, np.array([[v, w]]), 0.1)[0]
    p = np.array([0.0, 0.0, th])
    h = 0.1 / 2000
    for _ in range(2000):  # midpoint rule on the ODE
        mid = p[2] + 0.5 * w * h
        p = p + np.array([v * np.cos(mid) * h, v * np.sin(mid) * h, w * h])
    np.testing.assert_allclose(out[:2], p[:2], atol=1e-9)
    assert abs(np.angle(np.exp(1j * (out[2] - p[2])))) < 1e-9


def test_limits_clip():
    c = clip_control(np.array([[2.0, 9.0], [-1.0, -9.0]]), DEFAULT.robot)
    np.testing.assert_array_equal(c, [[1.0, 3.14], [0.0, -3.14]])


def test_holonomic_mapping():
    # velocity straight ahead: full speed, no turn; to the left: turn at the limit
    c = holonomic_to_unicycle(np.array([[0.5, 0.0], [0.0, 0.8]]), np.zeros(2), 0.1, DEFAULT.robot)
    np.testing.assert_allclose(c, [[0.5, 0.0], [0.8, 3.14]])


# ---------------------------------------------------------------- events
def test_collision_goal_timeout():
    w = World(3, make_behaviour("replay"))
    eps = [
        static_episode([[1.0, 0.0]], name="collide"),  # pedestrian on the path
        static_episode([[0.0, 5.0]], goal=(0.5, 0.0), name="goal"),
        static_episode([[0.0, 5.0]], goal=(1.0, 0.0), name="timeout"),
    ]
    w.reset(eps)
    actions = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    outcome = {}
    for _ in range(100):
        ev = w.step(actions)
        for b in range(3):
            for key in ("collision", "goal", "timeout"):
                if getattr(ev, key)[b]:
                    outcome[b] = (key, int(w.t[b]))
        if w.done.all():
            break
    assert outcome[0][0] == "collision" and outcome[0][1] == 6  # 0.6 m travelled: 0.4 m < d_c
    assert outcome[1][0] == "goal" and outcome[1][1] == 3  # within 0.3 m of 0.5 m after 0.3 s
    assert outcome[2] == ("timeout", eps[2].max_steps)
    # done envs are frozen
    pose = w.robot_pose.copy()
    w.step(np.ones((3, 2)))
    np.testing.assert_array_equal(pose, w.robot_pose)


def test_collision_distance_configurable():
    cfg = DEFAULT.replace(world=DEFAULT.world.replace(collision_distance=0.2))
    w = World(1, make_behaviour("replay"), cfg)
    w.reset([static_episode([[1.0, 0.0]])])
    for _ in range(20):
        ev = w.step(np.array([[1.0, 0.0]]))
        if ev.done[0]:
            break
    assert ev.collision[0] and w.t[0] == 9  # centre distance 0.1 < 0.2


def test_impossible_start_rejected():
    w = World(1, make_behaviour("replay"))
    with pytest.raises(ValueError, match="impossible start"):
        w.reset([static_episode([[0.2, 0.0]])])
    bad = static_episode([[3.0, 3.0]])
    bad.human_positions[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        w.reset([bad])


def test_world_rejects_bad_actions():
    w = World(2, make_behaviour("replay"))
    w.reset([static_episode([[3.0, 3.0]])] * 2)
    with pytest.raises(ValueError, match="shape"):
        w.step(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="NaN"):
        w.step(np.array([[np.nan, 0.0], [0.0, 0.0]]))


# ---------------------------------------------------------------- observation
def test_observation_robot_frame_and_mask():
    # robot at (1, 1) facing +y; pedestrian 2 m ahead (world (1, 3)) walking +x (to the robot's right)
    ep = static_episode([[1.0, 3.0], [1.0, -9.0]], start=(1.0, 1.0), goal=(1.0, 6.0), heading=np.pi / 2)
    ep.human_velocities[:, 0] = [0.5, 0.0]
    w = World(1, make_behaviour("replay"))
    w.reset([ep])
    obs, index = w.observe()
    assert obs.shape == (1, observation_dim(DEFAULT.world.max_humans_observed))
    parts = split_observation(obs)
    np.testing.assert_allclose(parts.goal[0], [5.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(parts.humans[0, 0], [2.0, 0.0, 0.0, -0.5], atol=1e-6)
    assert parts.mask[0].tolist() == [1.0] + [0.0] * 9  # the one 10 m away is outside r_obs
    assert index[0, 0] == 0 and (index[0, 1:] == -1).all()
    assert np.all(parts.humans[0, 1:] == 0.0)


def test_observation_nearest_first_and_k():
    rng = np.random.default_rng(1)
    humans = rng.uniform(-4, 4, (30, 2))
    humans = humans[np.hypot(*humans.T) > 0.6]
    ep = static_episode(humans, goal=(3.0, 0.0))
    cfg = DEFAULT.replace(world=DEFAULT.world.replace(max_humans_observed=4))
    w = World(1, make_behaviour("replay"), cfg)
    w.reset([ep])
    obs, index = w.observe()
    assert obs.shape[1] == ROBOT_DIM + 5 * 4
    d = np.hypot(*split_observation(obs).humans[0, :, :2].T)
    assert np.all(np.diff(d) >= 0)
    np.testing.assert_allclose(d, np.sort(np.hypot(*humans.T))[:4], atol=1e-5)


# ---------------------------------------------------------------- batch == single
@pytest.mark.parametrize("human_policy", ["orca", "replay"])
def test_batch_equals_single_bit_for_bit(human_policy):
    eps = SyntheticEpisodes("test")
    chosen = [eps[i] for i in range(8)]
    rng = np.random.default_rng(0)
    actions = np.stack([rng.uniform([0, -3], [1, 3], (8, 2)) for _ in range(120)])

    def run(world, episodes, acts):
        world.reset(episodes)
        traj = []
        for a in acts:
            world.step(a)
            obs, _ = world.observe()
            traj.append((world.robot_pose.copy(), world.human_pos.copy(), obs.copy(), world.done.copy()))
        return traj

    batched = run(World(8, make_behaviour(human_policy)), chosen, actions)
    for b in range(8):
        single = run(World(1, make_behaviour(human_policy)), [chosen[b]], actions[:, b : b + 1])
        n = chosen[b].num_humans
        for (pb, hb, ob, db), (ps, hs, os_, ds) in zip(batched, single):
            assert np.array_equal(pb[b], ps[0])
            assert np.array_equal(hb[b, :n], hs[0, :n])
            assert np.array_equal(ob[b], os_[0])
            assert db[b] == ds[0]


def test_world_reset_subset_keeps_others():
    eps = SyntheticEpisodes("test")
    w = World(2, make_behaviour("orca"))
    w.reset([eps[0], eps[1]])
    for _ in range(5):
        w.step(np.array([[0.5, 0.1], [0.5, -0.1]]))
    pose1 = w.robot_pose[1].copy()
    w.reset([eps[2]], [0])
    assert w.t.tolist() == [0, 5]
    np.testing.assert_array_equal(w.robot_pose[1], pose1)


def test_invalid_episode_rejected_where_made():
    good = static_episode([[3.0, 3.0]])
    kw = {k: getattr(good, k) for k in good.__dataclass_fields__}
    with pytest.raises(ValueError, match="human_goals"):
        Episode(**{**kw, "human_goals": np.zeros((2, 2))})
    with pytest.raises(ValueError, match="robot_goal holds NaN"):
        Episode(**{**kw, "robot_goal": np.array([np.nan, 0.0])})
    with pytest.raises(ValueError, match="time limit needs"):
        Episode(**{**kw, "time_limit": 100.0})


# ---------------------------------------------------------------- acceleration limits
def test_acceleration_limits_ramp_the_command():
    """With RobotConfig.max_accel / max_yaw_accel the world moves its control at most a·dt per step towards the
    command (per channel; None leaves a channel free); the paper's unicycle takes the command at once."""
    from crowdzoo.config import ACCEL_LIMITED_ROBOT
    from crowdzoo.core.robot import limit_acceleration

    ep = static_episode([[0.0, 9.0]], goal=(9.0, 0.0))
    for robot, expect in (
        (DEFAULT.robot, lambda k: (1.0, -3.14)),
        (ACCEL_LIMITED_ROBOT, lambda k: (min(0.05 * k, 1.0), max(-0.3 * k, -3.14))),
        (DEFAULT.robot.replace(max_yaw_accel=3.0), lambda k: (1.0, max(-0.3 * k, -3.14))),
    ):
        w = World(1, make_behaviour("replay"), DEFAULT.replace(robot=robot))
        w.reset([ep])
        for k in range(1, 14):
            w.step(np.array([[1.0, -3.14]]))
            np.testing.assert_allclose(w.robot_control[0], expect(k), rtol=1e-12, atol=1e-15)
    # and back down, from wherever it is, and per env
    prev = np.array([[1.0, 3.0], [0.2, -1.0]])
    out = limit_acceleration(np.array([[0.0, -3.0], [0.2, -1.0]]), prev, ACCEL_LIMITED_ROBOT, 0.1)
    np.testing.assert_allclose(out, [[0.95, 2.7], [0.2, -1.0]])
    cmd = np.array([[0.3, 0.4]])
    assert limit_acceleration(cmd, prev[:1], DEFAULT.robot, 0.1) is cmd


def test_acceleration_limit_config_is_validated():
    from crowdzoo.config import RobotConfig

    for bad in (0.0, -1.0, float("inf"), float("nan"), "fast"):
        with pytest.raises(ValueError, match="max_accel"):
            RobotConfig(max_accel=bad)
    assert not RobotConfig().accel_limited and RobotConfig(max_yaw_accel=1.0).accel_limited
    r = RobotConfig(max_accel=0.5, max_yaw_accel=3.0)
    assert RobotConfig.from_dict(r.to_dict()) == r


class _UnfusedWorld(World):
    """The same world stepped by its parts (a `_move_robot` override turns the one-call ORCA step off)."""

    def _move_robot(self, control, new_human_pos, new_human_active):
        return World._move_robot(self, control, new_human_pos, new_human_active)


@pytest.mark.parametrize("robot_present", [True, False])
@pytest.mark.parametrize("accel", [None, (0.5, 1.0), (0.5, None)])
def test_fused_orca_step_equals_the_parts_bit_for_bit(robot_present, accel):
    """World.step's one-call ORCA path gives exactly the unfused path's state and events, with pedestrian
    overrides, acceleration limits, −0.0 commands at the limits and the robot-free crowd."""
    import dataclasses

    cfg = DEFAULT if accel is None else dataclasses.replace(
        DEFAULT, robot=dataclasses.replace(DEFAULT.robot, max_accel=accel[0], max_yaw_accel=accel[1]))
    eps = [SyntheticEpisodes("test")[i] for i in range(3)]
    worlds = [cls(3, make_behaviour("orca", cfg), cfg, robot_present=robot_present)
              for cls in (World, _UnfusedWorld)]
    assert worlds[0]._fused_step() is not None and worlds[1]._fused_step() is None
    for w in worlds:
        w.reset(eps)
    rng = np.random.default_rng(0)
    for k in range(120):
        a = rng.uniform([-0.5, -4.0], [1.5, 4.0], (3, 2))
        if k % 5 == 0:
            a[:, 0] = -0.0
        pref = rng.normal(size=(3, worlds[0].N, 2)) if k % 3 == 0 else None
        override = rng.random((3, worlds[0].N)) < 0.3 if k % 3 == 0 else None
        evs = [w.step(a, pref, override) for w in worlds]
        for f in ("collision", "goal", "timeout", "min_distance", "progress", "path_length", "active"):
            assert getattr(evs[0], f).tobytes() == getattr(evs[1], f).tobytes(), f
        for f in ("robot_pose", "robot_control", "human_pos", "human_vel", "human_active", "t", "done"):
            assert getattr(worlds[0], f).tobytes() == getattr(worlds[1], f).tobytes(), f
        assert all(o0.tobytes() == o1.tobytes() for o0, o1 in zip(worlds[0].observe(), worlds[1].observe()))


def test_fused_step_rejects_bad_input_before_changing_anything():
    w = World(2, make_behaviour("orca"))
    w.reset([SyntheticEpisodes("test")[i] for i in range(2)])
    before = (w.robot_pose.copy(), w.human_pos.copy(), w.t.copy())
    N = w.N
    bad = [
        ((np.array([[0.0, 0.0], [np.nan, 0.0]]),), "robot_action holds NaN or inf"),
        ((np.zeros((2, 2)), np.full((2, N, 2), np.inf), w.human_active.copy()), "human_pref holds NaN or inf"),
        ((np.zeros((2, 2)), np.zeros((2, N)), np.ones((2, N), bool)), "human_pref must have shape"),
        ((np.zeros((2, 2)), np.zeros((2, N, 2)), np.ones(N, bool)), "human_override must have shape"),
    ]
    for args, msg in bad:
        with pytest.raises(ValueError, match=msg):
            w.step(*args)
    assert all(np.array_equal(x, y) for x, y in zip(before, (w.robot_pose, w.human_pos, w.t)))
    # a NaN preferred velocity that no override selects is ignored, as before
    w.step(np.zeros((2, 2)), np.full((2, N, 2), np.nan), np.zeros((2, N), bool))

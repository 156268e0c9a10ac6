"""The map in the MuJoCo backend: static boxes on the obstacles' edges, robot–obstacle contact as the obstacle
collision (`StepResult.collision_obstacle`, the world's `StepEvents.collision_obstacle`)."""

from __future__ import annotations

import numpy as np
import pytest

from crowdzoo.config import DEFAULT
from crowdzoo.core.episode import Episode
from crowdzoo.core.geometry import rectangle

mujoco = pytest.importorskip("mujoco")
from crowdzoo.mujoco import constants as C  # noqa: E402
from crowdzoo.mujoco.scene import build_scene, obstacle_boxes  # noqa: E402
from crowdzoo.mujoco.sim import MujocoCrowdSim  # noqa: E402

RADIUS = DEFAULT.robot.radius
BLOCK = rectangle(1.0, -1.0, 2.0, 1.0)
WALL = np.array([[1.0, -1.0], [1.0, 1.0]])
FAR = np.array([[6.0, 6.0]])
ON = np.array([True])


def _drive(obstacles, heading=0.0, steps=30, v=1.0):
    sim = MujocoCrowdSim(1, obstacles=obstacles)
    sim.reset(np.array([0.0, 0.0, heading]), FAR, ON)
    for _ in range(steps):
        before = sim.pose
        r = sim.step(v, 0.0, FAR, ON)
        if r.collision_obstacle:
            return r, before
    return r, before


@pytest.mark.parametrize("obstacle, face", [(BLOCK, 1.0), (WALL, 1.0 - 0.5 * C.OBSTACLE_THICKNESS)])
def test_robot_driven_into_an_obstacle_collides_there(obstacle, face):
    r, before = _drive([obstacle])
    assert r.collision_obstacle and not r.collided and r.obstacle_force > 0.0
    # first contact within the step in which the chassis reached the face
    assert before[0] + RADIUS <= face + 1e-3
    assert r.pose[0] + RADIUS >= face - 1e-3


def test_wall_segment_blocks_from_both_sides_and_a_miss_is_no_collision():
    sim = MujocoCrowdSim(1, obstacles=[WALL])
    sim.reset(np.array([2.0, 0.0, np.pi]), FAR, ON)
    hit = any(sim.step(1.0, 0.0, FAR, ON).collision_obstacle for _ in range(20))
    assert hit
    sim.reset(np.array([0.0, 1.0 + RADIUS + 0.05, 0.0]), FAR, ON)  # passes 5 cm beside the wall's end
    assert not any(sim.step(1.0, 0.0, FAR, ON).collision_obstacle for _ in range(30))


def test_boxes_lie_on_the_edges_and_touch_only_the_chassis():
    boxes = obstacle_boxes([BLOCK, WALL])
    assert len(boxes) == 5
    k, e, centre, half, yaw = boxes[0]  # edge (1, -1) -> (2, -1): inside the block, outer face on y = -1
    np.testing.assert_allclose(centre[:2], [1.5, -1.0 + 0.5 * C.OBSTACLE_THICKNESS])
    np.testing.assert_allclose(half, [0.5, 0.5 * C.OBSTACLE_THICKNESS, 0.5 * C.OBSTACLE_HEIGHT])
    np.testing.assert_allclose(boxes[4][2][:2], [1.0, 0.0])  # the wall's box is centred on it
    m = build_scene(1, obstacles=[BLOCK])
    g = m.geom(C.obstacle_geom(0, 2))
    assert (int(g.contype[0]), int(g.conaffinity[0])) == (C.OBSTACLE_CONTYPE, C.OBSTACLE_CONAFFINITY)
    # a pedestrian standing in the block touches nothing; the scene without a map has no obstacle body
    sim = MujocoCrowdSim(1, obstacles=[BLOCK])
    sim.reset(np.zeros(3), np.array([[1.5, 0.0]]), ON)
    r = sim.step(0.0, 0.0, np.array([[1.5, 0.0]]), ON)
    assert not r.collided and not r.collision_obstacle
    assert not MujocoCrowdSim(1).has_obstacles and sim.has_obstacles
    assert mujoco.mj_name2id(build_scene(1), mujoco.mjtObj.mjOBJ_BODY, C.OBSTACLE_BODY) < 0


def _episode(obstacles):
    T = 80
    track = np.tile(np.array([[[6.0, 6.0]]]), (T, 1, 1))
    return Episode(
        name="test/wall", dataset="maps", scene="test", seed=0, dt=DEFAULT.world.dt,
        robot_start=np.zeros(2), robot_goal=np.array([4.0, 0.0]), robot_heading=0.0,
        time_limit=(T - 1) * DEFAULT.world.dt, human_positions=track, human_velocities=np.zeros_like(track),
        human_active=np.ones((T, 1), bool), human_goals=track[-1], human_pref_speed=np.ones(1),
        obstacles=obstacles,
    )


def test_mujoco_world_ends_in_an_obstacle_collision():
    from crowdzoo.humans import make_behaviour
    from crowdzoo.mujoco.world import MujocoWorld

    world = MujocoWorld(2, make_behaviour("replay"))
    world.reset([_episode([rectangle(1.0, -3.0, 1.5, 3.0)]), _episode(())])
    ends = [None, None]
    for _ in range(60):
        ev = world.step(np.tile([[1.0, 0.0]], (2, 1)))
        for b in range(2):
            if ends[b] is None and ev.active[b] and (ev.collision[b] or ev.goal[b]):
                ends[b] = (bool(ev.collision[b]), bool(np.asarray(ev.collision_obstacle)[b]),
                           bool(np.asarray(ev.collision_human)[b]), float(world.robot_pose[b, 0]))
        if all(e is not None for e in ends):
            break
    assert ends[0][:3] == (True, True, False)  # the wall ends env 0 as an obstacle collision
    assert 1.0 - RADIUS - 0.11 < ends[0][3] < 1.0 - RADIUS + 0.05  # at the wall (the step ends past first contact)
    assert ends[1][:2] == (False, False)  # env 1 has no map: it reaches its goal
    assert not world.last_obstacle_contact[1]

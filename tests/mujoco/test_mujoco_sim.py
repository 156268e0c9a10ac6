"""The MuJoCo backend: robot dynamics against the documented limits, arc tracking, contacts, filtering,
determinism, names and rendering."""

from __future__ import annotations

import math

import numpy as np
import pytest

try:
    from crowdzoo.mujoco.scene import import_mujoco

    mujoco = import_mujoco()  # headless: selects MUJOCO_GL=egl unless set, before mujoco's first import
except ImportError:
    pytest.skip("mujoco is not installed", allow_module_level=True)

from crowdzoo.config import DEFAULT, RobotConfig, WorldConfig  # noqa: E402
from crowdzoo.core.robot import unicycle_step, wrap_angle  # noqa: E402
from crowdzoo.mujoco import constants as C  # noqa: E402
from crowdzoo.mujoco.scene import build_scene  # noqa: E402
from crowdzoo.mujoco.sim import MujocoCrowdSim, StepResult  # noqa: E402

ROBOT = DEFAULT.robot
WORLD = DEFAULT.world
NO_HUMANS = (np.zeros((0, 2)), np.zeros(0, dtype=bool))


def _drive(sim: MujocoCrowdSim, v: float, omega: float, steps: int) -> list[StepResult]:
    pos, act = NO_HUMANS
    return [sim.step(v, omega, pos, act) for _ in range(steps)]


@pytest.fixture(scope="module")
def empty_sim() -> MujocoCrowdSim:
    return MujocoCrowdSim(0)


# --------------------------------------------------------------------------------------------- dynamics
@pytest.mark.parametrize(
    "v, omega, index, settle",
    [
        (ROBOT.v_max, 0.0, 0, C.SPEED_UP_TIME_V),
        (0.0, ROBOT.omega_max, 1, C.SPEED_UP_TIME_OMEGA),
        (0.0, -ROBOT.omega_max, 1, C.SPEED_UP_TIME_OMEGA),
    ],
)
def test_reaches_limits_within_documented_time(empty_sim, v, omega, index, settle):
    """From rest the measured v (ω) enters the 2 % band around v_max (ω_max) by the documented time and stays."""
    empty_sim.reset(np.zeros(3), *NO_HUMANS)
    results = _drive(empty_sim, v, omega, 30)
    measured = np.array([r.velocity for r in results])  # (30, 2), sample k is at t = (k + 1) dt
    target = (v, omega)[index]
    first = math.ceil(settle / WORLD.dt - 1e-9) - 1
    np.testing.assert_allclose(measured[first:, index], target, rtol=0.02)
    # before that it was still speeding up: the robot is acceleration-limited, not ideal
    assert abs(measured[0, index]) < 0.5 * abs(target)
    # the other component stays ~0
    np.testing.assert_allclose(measured[:, 1 - index], 0.0, atol=1e-3)


def test_acceleration_within_documented_limits(empty_sim):
    """Velocity changes per control step stay within the torque-limited accelerations, and reach them."""
    for v, omega, index, limit in ((ROBOT.v_max, 0.0, 0, C.LINEAR_ACCEL_LIMIT),
                                   (0.0, ROBOT.omega_max, 1, C.YAW_ACCEL_LIMIT)):
        empty_sim.reset(np.zeros(3), *NO_HUMANS)
        measured = np.array([r.velocity[index] for r in _drive(empty_sim, v, omega, 10)])
        accel = np.diff(np.concatenate([[0.0], measured])) / WORLD.dt
        assert accel.max() <= 1.02 * limit
        assert accel.max() >= 0.9 * limit  # torque saturates at the start


def test_commands_are_clipped_to_robot_limits(empty_sim):
    empty_sim.reset(np.zeros(3), *NO_HUMANS)
    v, omega = _drive(empty_sim, 5.0 * ROBOT.v_max, 0.0, 20)[-1].velocity
    assert v == pytest.approx(ROBOT.v_max, rel=0.01)
    empty_sim.reset(np.zeros(3), *NO_HUMANS)
    v, omega = _drive(empty_sim, -1.0, 0.0, 10)[-1].velocity  # v_min = 0: no reversing
    assert abs(v) < 1e-3


@pytest.mark.parametrize(
    "v, omega",
    [(1.0, 0.0), (1.0, 3.14), (0.5, -1.0), (0.8, 2.0), (0.0, 3.14), (0.3, 0.5)],
)
def test_tracks_exact_unicycle_arc(empty_sim, v, omega):
    """After a 1 s transient, 3 s of constant (v, ω) follow the kinematic world's exact arc within 5 cm / 0.05 rad.

    The residual is the servos' lag in the first steps and their steady-state speed error (up to 0.2 %, at
    v_max and ω_max together, where the tyres slip a little under the centripetal load).
    """
    empty_sim.reset(np.array([0.3, -0.2, 0.7]), *NO_HUMANS)
    start = _drive(empty_sim, v, omega, round(1.0 / WORLD.dt))[-1].pose
    ref = start[None].copy()
    pos_err, head_err, path, turned = 0.0, 0.0, 0.0, 0.0
    prev = start
    for result in _drive(empty_sim, v, omega, round(3.0 / WORLD.dt)):
        ref = unicycle_step(ref, np.array([[v, omega]]), WORLD.dt)
        pos_err = max(pos_err, float(np.hypot(*(result.pose[:2] - ref[0, :2]))))
        head_err = max(head_err, abs(float(wrap_angle(result.pose[2] - ref[0, 2]))))
        path += float(np.hypot(*(result.pose[:2] - prev[:2])))
        turned += float(wrap_angle(result.pose[2] - prev[2]))
        prev = result.pose
    assert pos_err < 0.05
    assert head_err < 0.05
    # it really drove the arc (the error is not small because the robot stood still)
    assert path == pytest.approx(3.0 * v, abs=0.05)
    assert turned == pytest.approx(3.0 * omega, abs=0.05)


def test_reset_places_robot_at_rest(empty_sim):
    empty_sim.reset(np.array([1.5, -2.0, -2.5]), *NO_HUMANS)
    np.testing.assert_allclose(empty_sim.pose, [1.5, -2.0, -2.5], atol=1e-12)
    np.testing.assert_array_equal(empty_sim.velocity, [0.0, 0.0])
    result = _drive(empty_sim, 0.0, 0.0, 5)[-1]
    np.testing.assert_allclose(result.pose, [1.5, -2.0, -2.5], atol=1e-4)  # standing still stays put


# --------------------------------------------------------------------------------------------- contacts
def _cross(sim: MujocoCrowdSim, angle: float, offset: float, speed: float = 2.0, steps: int = 20) -> list[int]:
    """A pedestrian crosses the resting robot (at the origin) along direction `angle`, passing at lateral
    distance `offset`; returns the steps in which the sim reported a robot–pedestrian contact."""
    direction = np.array([math.cos(angle), math.sin(angle)])
    normal = np.array([-direction[1], direction[0]])
    start = offset * normal - 0.5 * speed * steps * WORLD.dt * direction
    active = np.ones(1, dtype=bool)
    sim.reset(np.zeros(3), start[None], active)
    hits, forces = [], []
    for k in range(steps):
        pos = start + speed * (k + 1) * WORLD.dt * direction
        result = sim.step(0.0, 0.0, pos[None], active)
        assert result.collided == bool(result.contact_humans)
        if result.collided:
            assert result.contact_humans == [0]
            assert result.contact_force >= 0.0  # 0 N is possible: a touching contact that is separating
            hits.append(k)
            forces.append(result.contact_force)
        else:
            assert result.contact_force == 0.0
    if hits:
        assert max(forces) > 0.0  # the pedestrian does push the robot
    return hits


@pytest.fixture(scope="module")
def one_human_sim() -> MujocoCrowdSim:
    return MujocoCrowdSim(1)


@pytest.mark.parametrize("angle", [0.0, 0.65, math.pi / 2, 3.5])
@pytest.mark.parametrize("offset", [0.0, 0.25, -0.4, 0.49])
def test_crossing_pedestrian_always_collides(one_human_sim, angle, offset):
    """2 m/s crossing (0.2 m per control step): the sub-stepped contact test never lets it tunnel through."""
    hits = _cross(one_human_sim, angle, offset)
    assert hits, f"no contact for offset {offset} m at angle {angle} rad"


@pytest.mark.parametrize("angle", [0.0, 2.0])
@pytest.mark.parametrize("offset", [0.51, -0.52, 0.8])
def test_pedestrian_just_missing_does_not_collide(one_human_sim, angle, offset):
    assert _cross(one_human_sim, angle, offset) == []


@pytest.mark.parametrize("offset, expected", [(0.0, True), (0.3, True), (-0.45, True), (0.55, False), (-0.6, False)])
def test_head_on_with_moving_robot(one_human_sim, offset, expected):
    """Robot at 1 m/s, pedestrian at 1 m/s towards it (2 m/s closing), passing at lateral `offset`."""
    sim = one_human_sim
    parked = (np.zeros((1, 2)), np.zeros(1, dtype=bool))
    sim.reset(np.zeros(3), *parked)
    for _ in range(10):  # reach 1 m/s with the pedestrian parked
        sim.step(ROBOT.v_max, 0.0, *parked)
    pos = np.array([[sim.pose[0] + 4.0, sim.pose[1] + offset]])  # it enters 4 m ahead
    active = np.ones(1, dtype=bool)
    collided = False
    for _ in range(30):
        pos[:, 0] -= 1.0 * WORLD.dt
        collided |= sim.step(ROBOT.v_max, 0.0, pos, active).collided
    assert collided is expected


def test_contact_matches_centre_distance(one_human_sim):
    """Statically, the sim reports contact exactly when the centre distance is below d_c (to 1 mm)."""
    d_c = WORLD.collision_distance
    active = np.ones(1, dtype=bool)
    for dist, expected in ((d_c - 0.002, True), (d_c + 0.002, False), (0.3, True), (1.0, False)):
        for angle in (0.0, 1.0, 2.5, -2.0):
            p = dist * np.array([[math.cos(angle), math.sin(angle)]])
            one_human_sim.reset(np.array([0.0, 0.0, 0.4]), p, active)
            assert one_human_sim.step(0.0, 0.0, p, active).collided is expected, (dist, angle)


def test_inactive_and_entering_pedestrians():
    sim = MujocoCrowdSim(3)
    on = np.array([False, True, False])
    here = np.zeros((3, 2))  # all on top of the robot
    sim.reset(np.zeros(3), here, np.zeros(3, dtype=bool))
    assert not sim.step(0.0, 0.0, here, np.zeros(3, dtype=bool)).collided  # inactive ones are parked
    result = sim.step(0.0, 0.0, here, on)  # pedestrian 1 enters on top of the robot
    assert result.contact_humans == [1]
    far = np.full((3, 2), 50.0)
    assert not sim.step(0.0, 0.0, far, np.zeros(3, dtype=bool)).collided  # leaving: parked at once
    nan_rows = np.full((3, 2), np.nan)  # rows of inactive pedestrians are ignored, NaN included
    assert not sim.step(0.0, 0.0, nan_rows, np.zeros(3, dtype=bool)).collided
    with pytest.raises(ValueError, match="finite"):
        sim.step(0.0, 0.0, nan_rows, on)


def test_contact_only_with_the_crossing_pedestrian():
    sim = MujocoCrowdSim(3)
    active = np.ones(3, dtype=bool)
    pos = np.array([[5.0, 5.0], [-1.5, 0.0], [0.0, -5.0]])
    sim.reset(np.zeros(3), pos, active)
    touched = set()
    for _ in range(15):
        pos[1, 0] += 2.0 * WORLD.dt
        touched.update(sim.step(0.0, 0.0, pos, active).contact_humans)
    assert touched == {1}


# --------------------------------------------------------------------------------------------- filtering
def _contact_pairs(sim: MujocoCrowdSim) -> set[tuple[str, str]]:
    m, d = sim.model, sim.data
    return {tuple(sorted((m.geom(c.geom1).name, m.geom(c.geom2).name))) for c in d.contact[: d.ncon]}


def test_collision_filtering():
    """Overlapping pedestrians, and pedestrians sunk into the floor, produce no contacts; the robot rolls on
    its wheels and casters only."""
    n = 6
    sim = MujocoCrowdSim(n)
    pos = np.array([[3.0, 3.0]] * 3 + [[3.2, 3.1], [-3.0, 0.0], [-3.1, 0.1]])  # heavy overlaps, away from robot
    active = np.ones(n, dtype=bool)
    sim.reset(np.zeros(3), pos, active)
    sim.step(0.5, 0.5, pos, active)
    sim.data.mocap_pos[:, 2] -= 0.2  # push every pedestrian 0.2 m into the floor
    mujoco.mj_forward(sim.model, sim.data)
    rolling = {C.LEFT_WHEEL_GEOM, C.RIGHT_WHEEL_GEOM, C.FRONT_CASTER_GEOM, C.REAR_CASTER_GEOM}
    expected = {tuple(sorted((C.FLOOR_GEOM, g))) for g in rolling}
    assert _contact_pairs(sim) == expected
    # now put them on the robot: only chassis–pedestrian contacts join (never wheels/casters–pedestrian)
    sim.data.mocap_pos[:, :2] = 0.0
    mujoco.mj_forward(sim.model, sim.data)
    pairs = _contact_pairs(sim) - expected
    assert pairs == {tuple(sorted((C.CHASSIS_GEOM, C.human_geom(i)))) for i in range(n)}


def test_contype_bits_from_constants():
    m = build_scene(2)

    def bits(name):
        g = m.geom(name)
        return int(g.contype[0]), int(g.conaffinity[0])
    assert bits(C.FLOOR_GEOM) == (C.FLOOR_CONTYPE, C.FLOOR_CONAFFINITY)
    assert bits(C.CHASSIS_GEOM) == (C.CHASSIS_CONTYPE, C.CHASSIS_CONAFFINITY)
    assert bits(C.human_geom(1)) == (C.HUMAN_CONTYPE, C.HUMAN_CONAFFINITY)
    for g in (C.LEFT_WHEEL_GEOM, C.RIGHT_WHEEL_GEOM, C.FRONT_CASTER_GEOM, C.REAR_CASTER_GEOM):
        assert bits(g) == (C.ROLLING_CONTYPE, C.ROLLING_CONAFFINITY)


# --------------------------------------------------------------------------------------------- determinism
def _rollout(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = 8
    sim = MujocoCrowdSim(n)
    pos = rng.uniform(-2.0, 2.0, (n, 2))
    pos[np.hypot(pos[:, 0], pos[:, 1]) < 0.6] += 1.0
    active = rng.random(n) < 0.8
    sim.reset(np.array([0.0, 0.0, 0.3]), pos, active)
    poses, collided = [], 0
    for k in range(40):
        # random walk with a pull towards the robot, so that some pedestrians run into it
        pos = pos + rng.normal(0.0, 0.1, (n, 2)) + 0.1 * (sim.pose[:2] - pos)
        if k % 10 == 9:
            active = rng.random(n) < 0.8
        r = sim.step(rng.uniform(0.0, 1.0), rng.uniform(-3.0, 3.0), pos, active)
        poses.append(np.concatenate([r.pose, r.velocity, [r.contact_force]]))
        collided += r.collided
    assert collided > 0  # the rollout exercises contacts
    return np.array(poses)


def test_deterministic_bit_for_bit():
    a, b = _rollout(3), _rollout(3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _rollout(4))


def test_reset_restores_determinism():
    sim = MujocoCrowdSim(1)
    pos, active = np.array([[0.6, 0.0]]), np.ones(1, dtype=bool)
    runs = []
    for _ in range(2):
        sim.reset(np.zeros(3), pos, active)
        runs.append(np.array([sim.step(1.0, 1.0, pos, active).pose for _ in range(10)]))
    np.testing.assert_array_equal(runs[0], runs[1])


# --------------------------------------------------------------------------------------------- names, config
def test_names_come_from_constants():
    n = 3
    m = build_scene(n)
    obj = mujoco.mjtObj
    names = {
        obj.mjOBJ_BODY: [C.ROBOT_BODY, C.LEFT_WHEEL_BODY, C.RIGHT_WHEEL_BODY] + [C.human_body(i) for i in range(n)],
        obj.mjOBJ_JOINT: [C.ROOT_JOINT, C.LEFT_WHEEL_JOINT, C.RIGHT_WHEEL_JOINT],
        obj.mjOBJ_GEOM: [C.CHASSIS_GEOM, C.LEFT_WHEEL_GEOM, C.RIGHT_WHEEL_GEOM, C.FRONT_CASTER_GEOM,
                         C.REAR_CASTER_GEOM, C.FLOOR_GEOM] + [C.human_geom(i) for i in range(n)],
        obj.mjOBJ_ACTUATOR: [C.LEFT_WHEEL_ACTUATOR, C.RIGHT_WHEEL_ACTUATOR],
        obj.mjOBJ_CAMERA: [C.TRACK_CAMERA, C.TOP_CAMERA],
        obj.mjOBJ_SENSOR: [C.human_contact_sensor(i) for i in range(n)],
    }
    for kind, ns in names.items():
        for name in ns:
            assert mujoco.mj_name2id(m, kind, name) >= 0, (kind, name)
    robot_xml = C.ROBOT_XML.read_text()
    for name in (C.ROBOT_BODY, C.ROOT_JOINT, C.CHASSIS_GEOM, C.LEFT_WHEEL_ACTUATOR, C.TRACK_CAMERA):
        assert f'name="{name}"' in robot_xml


def test_sizes_from_config():
    robot = RobotConfig(radius=0.3)
    world = WorldConfig(human_radius=0.2, collision_distance=0.5)
    m = build_scene(2, robot=robot, world=world)
    assert m.geom(C.CHASSIS_GEOM).size[0] == pytest.approx(0.3)
    assert m.geom(C.human_geom(1)).size[0] == pytest.approx(0.2)
    assert 2 * m.geom(C.human_geom(1)).size[1] == pytest.approx(C.HUMAN_HEIGHT)
    default = build_scene(1)
    assert default.geom(C.CHASSIS_GEOM).size[0] + default.geom(C.human_geom(0)).size[0] == pytest.approx(
        WORLD.collision_distance
    )
    # the documented mass and wheel geometry are what the compiled model has
    assert m.body_subtreemass[m.body(C.ROBOT_BODY).id] == pytest.approx(C.ROBOT_MASS)
    assert m.opt.timestep == C.PHYSICS_DT


def test_bad_input_raises():
    with pytest.raises(ValueError, match="collision_distance"):
        build_scene(1, robot=RobotConfig(radius=0.3))
    with pytest.raises(ValueError, match="num_humans"):
        build_scene(-1)
    with pytest.raises(ValueError, match="physics_dt"):
        MujocoCrowdSim(1, physics_dt=0.003)
    sim = MujocoCrowdSim(2)
    with pytest.raises(RuntimeError, match="reset"):
        sim.step(0.0, 0.0, np.zeros((2, 2)), np.ones(2, dtype=bool))
    with pytest.raises(ValueError, match="robot_pose"):
        sim.reset(np.zeros(2), np.zeros((2, 2)), np.ones(2, dtype=bool))
    with pytest.raises(ValueError, match="human_pos"):
        sim.reset(np.zeros(3), np.zeros((3, 2)), np.ones(2, dtype=bool))
    with pytest.raises(TypeError, match="human_active"):
        sim.reset(np.zeros(3), np.zeros((2, 2)), np.ones(2))
    sim.reset(np.zeros(3), np.full((2, 2), 9.0), np.ones(2, dtype=bool))
    with pytest.raises(ValueError, match="finite"):
        sim.step(float("nan"), 0.0, np.full((2, 2), 9.0), np.ones(2, dtype=bool))
    with pytest.raises(ValueError, match="camera"):
        sim.render("side")


# --------------------------------------------------------------------------------------------- rendering
@pytest.fixture(scope="module")
def render_sim():
    sim = MujocoCrowdSim(4)
    pos = np.array([[1.0, 0.5], [-1.0, 1.0], [2.0, -2.0], [0.0, 3.0]])
    sim.reset(np.array([0.0, 0.0, 0.5]), pos, np.ones(4, dtype=bool))
    try:
        sim.render("top", 64, 48)
    except Exception as exc:  # no usable OpenGL backend (EGL / OSMesa) on this machine
        pytest.skip(f"no offscreen OpenGL backend: {exc}")
    yield sim
    sim.close()


def test_render_cameras(render_sim):
    top = render_sim.render("top", 160, 120)
    track = render_sim.render("track", 160, 120)
    for img in (top, track):
        assert img.shape == (120, 160, 3) and img.dtype == np.uint8
        assert img.std() > 5.0  # not a blank frame
    assert not np.array_equal(top, track)
    # the pedestrians are drawn: moving them changes the top view
    render_sim.step(0.0, 0.0, np.array([[5.0, 5.0]] * 4), np.ones(4, dtype=bool))
    assert not np.array_equal(top, render_sim.render("top", 160, 120))

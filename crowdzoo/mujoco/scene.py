"""Build the MuJoCo scene of one episode: the robot of `assets/mjcf/robot.xml` among N kinematic pedestrians.

`build_scene` loads `assets/mjcf/scene.xml` (floor, light, top camera, and the robot through an include) into a
`mujoco.MjSpec` and then, from the configs:

* sets the chassis radius to ``RobotConfig.radius``, so the robot's footprint is the kinematic world's disc;
* adds one mocap body per pedestrian: an upright cylinder of radius ``WorldConfig.human_radius`` and height
  `constants.HUMAN_HEIGHT`, standing on the floor, parked below the floor until the simulation places it;
* adds one contact sensor per pedestrian between the robot chassis and that pedestrian's geom, reporting
  (found, normal force, two tangential forces) of the strongest contact, so the simulation reads every
  robot–pedestrian contact of a physics step without walking `data.contact` in Python;
* turns the episode's map (``obstacles``, `Episode.obstacles`) into static geoms of one jointless body
  (`constants.OBSTACLE_BODY`): one box of `constants.OBSTACLE_THICKNESS` and `constants.OBSTACLE_HEIGHT` per
  edge, lying inside its polygon with its outer face on the edge (a wall segment's box centred on it), plus one
  contact sensor between the chassis and that body, so a robot–obstacle contact is read as the pedestrians' are;
* sets the physics time step.

Collision filtering (contype/conaffinity, see `constants`): floor ↔ wheels/casters, chassis ↔ pedestrians and
chassis ↔ obstacles only. There are no pedestrian–pedestrian or pedestrian–floor contacts, and since the chassis stands 4 cm above
the floor and only the chassis touches pedestrians, robot–pedestrian contact means the centre distance is below
robot radius + human radius, which `build_scene` requires to equal d_c (``WorldConfig.collision_distance``).
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np

from crowdzoo.config import DEFAULT, RobotConfig, WorldConfig
from crowdzoo.mujoco import constants as C


class HeadlessGLError(RuntimeError):
    """MuJoCo found no usable OpenGL back end for offscreen rendering; the message names the setting
    (MUJOCO_GL) and the Debian/Ubuntu package to install."""


GL_PACKAGES = {"egl": "libegl1", "osmesa": "libosmesa6"}
"""MUJOCO_GL value -> the Debian/Ubuntu package with its library."""


def import_mujoco():
    """Import mujoco lazily. Headless (no DISPLAY) and with MUJOCO_GL unset, pick the EGL backend first, since
    MuJoCo reads MUJOCO_GL once, at import; set MUJOCO_GL=osmesa (or glfw) yourself to choose another.

    Raises `HeadlessGLError` when MUJOCO_GL names no back end MuJoCo knows (mujoco then fails to import)."""
    if "mujoco" not in sys.modules and "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError(
            'crowdzoo.mujoco needs the MuJoCo extra: pip install "crowdzoo[mujoco]"'
        ) from exc
    except RuntimeError as exc:
        if "MUJOCO_GL" not in str(exc):
            raise
        raise HeadlessGLError(
            f"MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} is not an OpenGL back end MuJoCo knows: set MUJOCO_GL=egl "
            f"(Debian/Ubuntu package {GL_PACKAGES['egl']}) or MUJOCO_GL=osmesa ({GL_PACKAGES['osmesa']}), or unset it"
        ) from None
    return mujoco


def gl_error(exc: BaseException) -> HeadlessGLError:
    """The one-line `HeadlessGLError` for `exc`, raised by MuJoCo when it could not open a rendering context."""
    gl = os.environ.get("MUJOCO_GL", "").lower().strip() or "glfw"
    first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
    if gl in GL_PACKAGES:
        other = "osmesa" if gl == "egl" else "egl"
        hint = (f"install the Debian/Ubuntu package {GL_PACKAGES[gl]}"
                + (" (and libgl1-mesa-dri for Mesa's software renderer)" if gl == "egl" else "")
                + f", or set MUJOCO_GL={other} ({GL_PACKAGES[other]})")
    else:
        hint = (f"MUJOCO_GL={gl} needs a display; headless, set MUJOCO_GL=egl ({GL_PACKAGES['egl']}) or "
                f"MUJOCO_GL=osmesa ({GL_PACKAGES['osmesa']}) before mujoco is imported")
    return HeadlessGLError(f"MuJoCo could not open an OpenGL context (MUJOCO_GL={gl}): {hint} [{type(exc).__name__}: "
                           f"{first}]")


PARK_DEPTH = 100.0
"""Inactive pedestrians are parked this far (m) below the floor, out of reach and out of view."""

CONTACT_SENSOR_DIM = 4
"""Values per contact sensor: found (number of matching contacts), then the strongest contact's force in the
contact frame (normal, tangent 1, tangent 2), N."""

HUMAN_RGBA = (0.25, 0.45, 0.85, 1.0)


def parked_positions(num_humans: int) -> np.ndarray:
    """Positions (N, 3) in m where inactive pedestrians' mocap bodies wait: below the floor, spread in x."""
    out = np.zeros((num_humans, 3))
    out[:, 0] = 2.0 * np.arange(num_humans)
    out[:, 2] = -PARK_DEPTH
    return out


def build_scene(
    num_humans: int,
    *,
    robot: RobotConfig = DEFAULT.robot,
    world: WorldConfig = DEFAULT.world,
    physics_dt: float = C.PHYSICS_DT,
    top_view_size: float = 20.0,
    obstacles=(),
) -> "mujoco.MjModel":  # noqa: F821
    """Compile the scene for a crowd of `num_humans` pedestrians.

    Args:
        num_humans: N ≥ 0, the number of pedestrian mocap bodies (the episode's crowd size; inactive ones are
            parked by the simulation).
        robot: chassis radius from ``robot.radius`` (m).
        world: pedestrian radius from ``world.human_radius`` (m); ``robot.radius + world.human_radius`` must
            equal ``world.collision_distance`` (d_c) so that a MuJoCo contact is exactly the kinematic world's
            collision.
        physics_dt: physics time step (s), > 0 and at most world.dt.
        top_view_size: height (m) of the floor area the orthographic top-down camera sees (its width follows the
            image's aspect ratio), centred on the origin.
        obstacles: the map (`Episode.obstacles`, RVO2's convention, `crowdzoo.core.geometry.as_polygons`): its
            edges become static boxes with a robot contact sensor (module docstring). Empty: the scene without a
            map, exactly as before.

    Returns:
        The compiled `mujoco.MjModel`.
    """
    mujoco = import_mujoco()
    if isinstance(num_humans, bool) or not isinstance(num_humans, (int, np.integer)) or num_humans < 0:
        raise ValueError(f"num_humans must be an integer >= 0, got {num_humans!r}")
    num_humans = int(num_humans)
    if not (robot.radius > 0.0):
        raise ValueError(f"robot.radius must be > 0 m, got {robot.radius}")
    if not (world.human_radius > 0.0):
        raise ValueError(f"world.human_radius must be > 0 m, got {world.human_radius}")
    if not math.isclose(robot.radius + world.human_radius, world.collision_distance, abs_tol=1e-9):
        raise ValueError(
            "robot.radius + world.human_radius must equal world.collision_distance (d_c) for the MuJoCo contact "
            f"test to match the kinematic world's; got {robot.radius} + {world.human_radius} != "
            f"{world.collision_distance}"
        )
    if not (0.0 < physics_dt <= world.dt):
        raise ValueError(f"physics_dt must be in (0, world.dt = {world.dt}] s, got {physics_dt}")
    if not (top_view_size > 0.0):
        raise ValueError(f"top_view_size must be > 0 m, got {top_view_size}")

    spec = mujoco.MjSpec.from_file(str(C.SCENE_XML))
    spec.option.timestep = physics_dt

    chassis = spec.geom(C.CHASSIS_GEOM)
    chassis.size = [robot.radius, chassis.size[1], chassis.size[2]]

    top = spec.camera(C.TOP_CAMERA)  # orthographic: fovy is the visible extent (m)
    top.fovy = top_view_size

    half_height = 0.5 * C.HUMAN_HEIGHT
    parked = parked_positions(num_humans)
    dataspec = (1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND)) | (
        1 << int(mujoco.mjtConDataField.mjCONDATA_FORCE)
    )
    maxforce = 2  # contact sensor reduce mode "maxforce": report the strongest matching contact
    for i in range(num_humans):
        body = spec.worldbody.add_body(name=C.human_body(i), mocap=True, pos=parked[i] + [0.0, 0.0, half_height])
        body.add_geom(
            name=C.human_geom(i),
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[world.human_radius, half_height, 0.0],
            contype=C.HUMAN_CONTYPE,
            conaffinity=C.HUMAN_CONAFFINITY,
            condim=3,
            group=1,
            rgba=HUMAN_RGBA,
        )
        spec.add_sensor(
            name=C.human_contact_sensor(i),
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_GEOM,
            objname=C.CHASSIS_GEOM,
            reftype=mujoco.mjtObj.mjOBJ_GEOM,
            refname=C.human_geom(i),
            intprm=[dataspec, maxforce, 1],
        )

    _add_obstacles(spec, mujoco, obstacles, dataspec, maxforce)
    model = spec.compile()
    _check_documented(model, mujoco)
    return model


OBSTACLE_RGBA = (0.55, 0.55, 0.6, 1.0)


def obstacle_boxes(obstacles) -> list[tuple[int, int, np.ndarray, np.ndarray, float]]:
    """The boxes of a map's edges: (obstacle k, edge e, centre (3,) m, half sizes (3,) m, yaw rad) each.

    Edge e of a counterclockwise polygon runs v_e → v_(e+1); its box is the edge's length long,
    `constants.OBSTACLE_THICKNESS` thick and lies on the edge's left (inside the polygon), so its outer face is
    the edge; a wall segment's box is centred on it. Heights span the floor to `constants.OBSTACLE_HEIGHT`.
    """
    from crowdzoo.core.geometry import as_polygons

    out = []
    t = C.OBSTACLE_THICKNESS
    hz = 0.5 * C.OBSTACLE_HEIGHT
    for k, v in enumerate(as_polygons(obstacles)):
        wall = v.shape[0] == 2
        for e in range(1 if wall else v.shape[0]):
            a, b = v[e], v[(e + 1) % v.shape[0]]
            d = b - a
            length = float(np.hypot(d[0], d[1]))
            left = np.array([-d[1], d[0]]) / length
            mid = 0.5 * (a + b) + (0.0 if wall else 0.5 * t) * left
            out.append((k, e, np.array([mid[0], mid[1], hz]), np.array([0.5 * length, 0.5 * t, hz]),
                        math.atan2(d[1], d[0])))
    return out


def _is_convex(v: np.ndarray) -> bool:
    """Whether the counterclockwise polygon v (M, 2) turns left (or goes straight) at every vertex."""
    d = np.roll(v, -1, axis=0) - v
    nxt = np.roll(d, -1, axis=0)
    return bool(np.all(d[:, 0] * nxt[:, 1] - d[:, 1] * nxt[:, 0] >= -1e-12))


def _add_obstacles(spec, mujoco, obstacles, dataspec, maxforce) -> None:
    from crowdzoo.core.geometry import as_polygons

    boxes = obstacle_boxes(obstacles)
    if not boxes:
        return
    body = spec.worldbody.add_body(name=C.OBSTACLE_BODY)
    # A convex polygon is drawn as its solid prism (a visual-only mesh: its convex hull), its collision boxes
    # hidden (geom group 3); walls and non-convex polygons show their boxes.
    solid = set()
    for k, v in enumerate(as_polygons(obstacles)):
        if v.shape[0] >= 3 and _is_convex(v):
            solid.add(k)
            verts = np.concatenate([np.c_[v, np.zeros(len(v))], np.c_[v, np.full(len(v), C.OBSTACLE_HEIGHT)]])
            spec.add_mesh(name=f"{C.OBSTACLE_BODY}_{k}_prism", uservert=verts.ravel().tolist())
            body.add_geom(name=f"{C.OBSTACLE_BODY}_{k}_solid", type=mujoco.mjtGeom.mjGEOM_MESH,
                          meshname=f"{C.OBSTACLE_BODY}_{k}_prism", contype=0, conaffinity=0, group=1,
                          rgba=OBSTACLE_RGBA)
    for k, e, centre, half, yaw in boxes:
        body.add_geom(
            name=C.obstacle_geom(k, e),
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=half.tolist(),
            pos=centre.tolist(),
            quat=[math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)],
            contype=C.OBSTACLE_CONTYPE,
            conaffinity=C.OBSTACLE_CONAFFINITY,
            condim=3,
            group=3 if k in solid else 1,
            rgba=OBSTACLE_RGBA,
        )
    spec.add_sensor(
        name=C.OBSTACLE_CONTACT_SENSOR,
        type=mujoco.mjtSensor.mjSENS_CONTACT,
        objtype=mujoco.mjtObj.mjOBJ_GEOM,
        objname=C.CHASSIS_GEOM,
        reftype=mujoco.mjtObj.mjOBJ_BODY,
        refname=C.OBSTACLE_BODY,
        intprm=[dataspec, maxforce, 1],
    )


def _check_documented(model, mujoco) -> None:
    """Fail loudly when robot.xml and the documented constants disagree."""
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, C.LEFT_WHEEL_GEOM)
    left = model.body(C.LEFT_WHEEL_BODY).pos
    right = model.body(C.RIGHT_WHEEL_BODY).pos
    checks = {
        "WHEEL_RADIUS": (model.geom_size[gid, 0], C.WHEEL_RADIUS),
        "TRACK_WIDTH": (left[1] - right[1], C.TRACK_WIDTH),
        "ROBOT_MASS": (model.body_subtreemass[model.body(C.ROBOT_BODY).id], C.ROBOT_MASS),
    }
    for name in (C.LEFT_WHEEL_ACTUATOR, C.RIGHT_WHEEL_ACTUATOR):
        act = model.actuator(name)
        checks[f"WHEEL_KV ({name})"] = (act.gainprm[0], C.WHEEL_KV)
        checks[f"WHEEL_TORQUE_LIMIT ({name})"] = (act.forcerange[1], C.WHEEL_TORQUE_LIMIT)
        checks[f"WHEEL_SPEED_LIMIT ({name})"] = (act.ctrlrange[1], C.WHEEL_SPEED_LIMIT)
    bad = {k: v for k, v in checks.items() if not math.isclose(float(v[0]), v[1], rel_tol=1e-9, abs_tol=1e-12)}
    if bad:
        raise RuntimeError(f"assets/mjcf/robot.xml disagrees with crowdzoo.mujoco.constants: {bad}")

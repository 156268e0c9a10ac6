"""Names and physical parameters of crowdzoo's MuJoCo robot and scene, in one place.

Every MJCF body, joint, actuator, geom, camera and sensor name that Python code looks up is defined here (the
pattern of mujoco_playground's ``go1_constants.py``); `assets/mjcf/robot.xml` and `assets/mjcf/scene.xml` use
the same strings and the tests check that they agree.

The physical parameters below document the robot described in `assets/mjcf/robot.xml`. The XML is the source
of truth for the simulation; `crowdzoo.mujoco.scene.build_scene` checks at build time that the compiled model
carries these values, so this module and the asset cannot drift apart silently.

The robot is a small differential-drive service robot (the class of a Pioneer 3-DX / Clearpath Jackal):

============================  =========================  ==============================================
parameter                     value                      note
============================  =========================  ==============================================
chassis radius                RobotConfig.radius         set at build time (default 0.25 m), so that
                                                         robot radius + human radius = d_c = 0.5 m
chassis height                0.30 m                     from 0.04 m to 0.34 m above the floor
wheel radius r                0.08 m                     ``WHEEL_RADIUS``
track width b                 0.40 m                     wheel-centre to wheel-centre, ``TRACK_WIDTH``
mass                          20.2 kg                    chassis 18, wheels 2 × 1, casters 2 × 0.1
wheel actuators               velocity servos            torque = kv (ω_target − ω), clipped
kv                            3 N·m·s/rad                ``WHEEL_KV``
torque limit (forcerange)     ±2 N·m per wheel           ``WHEEL_TORQUE_LIMIT``
wheel-speed limit (ctrlrange) ±25 rad/s (≈ 240 rpm)      ``WHEEL_SPEED_LIMIT``; v_max + ω_max b/2 needs
                                                         20.4 rad/s on the outer wheel
motor armature                0.005 kg·m²                rotor inertia reflected through the gearbox
casters                       2 frictionless spheres     r = 0.03 m, condim 1, front and back
============================  =========================  ==============================================

With these numbers the torque limit caps the robot's acceleration (``LINEAR_ACCEL_LIMIT``,
``YAW_ACCEL_LIMIT``; both wheels saturated at ±2 N·m): from rest it reaches v_max = 1 m/s within
``SPEED_UP_TIME_V`` and ω_max = 3.14 rad/s within ``SPEED_UP_TIME_OMEGA`` (2 % band, overshoot under
0.1 %). In steady state the measured (v, ω) are within 0.2 % of the command (0.17 % at v_max and ω_max
together, where the tyres carry 3 m/s² of centripetal load); `tests/test_mujoco_sim.py` measures all of this.

Why kv = 3 and stiff tyre contacts: with MuJoCo's default contact softness the tyres sink 0.1 % of r and the
robot drives up to 0.7 % short in turns, a heading drift of degrees over a 20 s episode; the stiffer contact
(`robot.xml`) sinks 0.005 mm. A servo stiffer than kv = 3 saturates the torque limit on every small command
step, and the two wheels then lag unequally; kv = 2–3 kept the sim-to-sim error of the acceleration-limited
robot lowest (3.1 cm RMS against 6.0 cm at kv = 5; `benchmarks/sim2sim.py`).
"""

from __future__ import annotations

from pathlib import Path

ASSET_DIR = Path(__file__).resolve().parents[2] / "assets" / "mjcf"
"""Folder holding the MJCF files, found relative to the package."""
ROBOT_XML = ASSET_DIR / "robot.xml"
"""The differential-drive robot (chassis, two driven wheels, two casters, actuators, tracking camera)."""
SCENE_XML = ASSET_DIR / "scene.xml"
"""Floor, lights, sky and top-down camera; includes `ROBOT_XML`. Pedestrians are added by `build_scene`."""

# --- robot -----------------------------------------------------------------------------------------------
ROBOT_BODY = "robot"
"""The chassis body; its frame origin lies on the wheel axle, midway between the wheels (the unicycle point)."""
ROOT_JOINT = "robot_root"
"""The free joint of the chassis."""
CHASSIS_GEOM = "robot_chassis"
"""The cylinder footprint: the only robot geom that touches pedestrians."""
LEFT_WHEEL_BODY = "left_wheel"
RIGHT_WHEEL_BODY = "right_wheel"
LEFT_WHEEL_JOINT = "left_wheel"
RIGHT_WHEEL_JOINT = "right_wheel"
LEFT_WHEEL_GEOM = "left_wheel_tire"
"""Collision geom of the left wheel (a sphere of the wheel radius: one rolling contact point)."""
RIGHT_WHEEL_GEOM = "right_wheel_tire"
FRONT_CASTER_GEOM = "front_caster"
REAR_CASTER_GEOM = "rear_caster"
LEFT_WHEEL_ACTUATOR = "left_wheel_speed"
RIGHT_WHEEL_ACTUATOR = "right_wheel_speed"
TRACK_CAMERA = "track"
"""Camera that follows the robot (fixed orientation, position tracks the robot's centre of mass)."""
TOP_CAMERA = "top"
"""Top-down camera over the scene origin."""

# --- scene -----------------------------------------------------------------------------------------------
FLOOR_GEOM = "floor"


def human_body(i: int) -> str:
    """Name of pedestrian i's mocap body."""
    return f"human_{i}"


def human_geom(i: int) -> str:
    """Name of pedestrian i's cylinder geom."""
    return f"human_{i}_geom"


def human_contact_sensor(i: int) -> str:
    """Name of the contact sensor between the robot chassis and pedestrian i."""
    return f"robot_contact_human_{i}"


HUMAN_HEIGHT = 1.7
"""Pedestrian cylinder height (m), an adult's height."""

OBSTACLE_BODY = "obstacles"
"""The static body (no joint) that holds the map's geoms."""
OBSTACLE_CONTACT_SENSOR = "robot_contact_obstacles"
"""Name of the contact sensor between the robot chassis and any geom of `OBSTACLE_BODY`."""


def obstacle_geom(k: int, e: int) -> str:
    """Name of the box of edge e of obstacle k of the map."""
    return f"obstacle_{k}_edge_{e}"


OBSTACLE_HEIGHT = 1.0
"""Height (m) of the map's boxes, floor to top."""
OBSTACLE_THICKNESS = 0.01
"""Thickness (m) of the box of one edge: a polygon's box lies inside the polygon with its outer face on the edge
(exact), a wall segment's box is centred on the segment (so it is touched 5 mm early)."""

# --- collision filtering (contype / conaffinity bits) ----------------------------------------------------
# Two geoms collide when (contype_a & conaffinity_b) or (contype_b & conaffinity_a) is non-zero.
# floor ↔ wheels/casters, chassis ↔ pedestrians, chassis ↔ obstacles; nothing else (no pedestrian–pedestrian,
# pedestrian–floor, pedestrian–obstacle, chassis–floor or wheel–pedestrian contacts).
BIT_FLOOR = 1
BIT_ROLLING = 2
"""Wheels and casters."""
BIT_CHASSIS = 4
BIT_HUMAN = 8
FLOOR_CONTYPE, FLOOR_CONAFFINITY = BIT_FLOOR, BIT_ROLLING
ROLLING_CONTYPE, ROLLING_CONAFFINITY = BIT_ROLLING, BIT_FLOOR
CHASSIS_CONTYPE, CHASSIS_CONAFFINITY = BIT_CHASSIS, BIT_HUMAN
HUMAN_CONTYPE, HUMAN_CONAFFINITY = BIT_HUMAN, BIT_CHASSIS
BIT_OBSTACLE = 16
OBSTACLE_CONTYPE, OBSTACLE_CONAFFINITY = BIT_OBSTACLE, BIT_CHASSIS
"""The map's boxes touch the chassis only (chassis contype & their conaffinity): pedestrians pass through them in
MuJoCo, as ORCA already keeps them out, and the wheels never reach them."""

# --- documented physical parameters (checked against the compiled model by build_scene) -----------------
WHEEL_RADIUS = 0.08
"""r (m)."""
TRACK_WIDTH = 0.40
"""b (m): distance between the wheel centres."""
WHEEL_KV = 3.0
"""Velocity-servo gain kv (N·m·s/rad)."""
WHEEL_TORQUE_LIMIT = 2.0
"""Actuator forcerange (N·m) per wheel; caps the acceleration (see module docstring)."""
WHEEL_SPEED_LIMIT = 25.0
"""Actuator ctrlrange (rad/s) per wheel."""
ROBOT_MASS = 20.2
"""Total robot mass (kg)."""

PHYSICS_DT = 0.005
"""Default physics time step (s): 20 sub-steps per 0.1 s control step. See `crowdzoo.mujoco.sim`."""
LINEAR_ACCEL_LIMIT = 2.2
"""Forward acceleration (m/s²) with both wheels at the torque limit: 2 τ_max / (r (m + 2 I_w / r²)), with
I_w = 0.0082 kg·m² the wheel's spin inertia plus armature; 0→1 m/s takes ≈0.45 s."""
YAW_ACCEL_LIMIT = 13.3
"""Yaw acceleration (rad/s²) with the wheels at ∓τ_max: 2 (τ_max / r)(b / 2) / I_zz,eff, with
I_zz,eff ≈ 0.75 kg·m² (chassis, wheels, and the wheels' spin inertia reflected by (b / 2r)²)."""
SPEED_UP_TIME_V = 0.5
"""From rest, the measured forward speed is within 2 % of v_max = 1 m/s from this time (s) on."""
SPEED_UP_TIME_OMEGA = 0.3
"""From rest, the measured turn rate is within 2 % of ω_max = 3.14 rad/s from this time (s) on."""

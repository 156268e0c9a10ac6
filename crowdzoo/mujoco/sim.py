"""MuJoCo physics for one robot among kinematic pedestrians: the backend that replaces the kinematic world's
unicycle motion and centre-distance collision test.

`MujocoCrowdSim` is self-contained (it knows the configs and nothing of the env): per control step of
``WorldConfig.dt`` it takes the unicycle command (v, ω) and the pedestrians' next positions, and returns the
robot's simulated pose and velocity and the robot–pedestrian contacts of the step.

Control. (v, ω) is clipped to the unicycle limits of ``RobotConfig`` (as the kinematic world does) and mapped to
wheel-speed targets by differential-drive inverse kinematics::

    ω_left = (v − ω b/2) / r,   ω_right = (v + ω b/2) / r

(r wheel radius, b track width, `constants`), which the wheels' velocity servos track within their torque
limit; the measured (v, ω) therefore lag the command by the acceleration transient (≈0.5 s from rest to 1 m/s).

Physics sub-steps. The default physics step is `constants.PHYSICS_DT` = 5 ms, 20 sub-steps per 0.1 s control
step, with MuJoCo's implicitfast integrator (the wheel servos are stiff). 5 ms is 1/4 of the contact time
constant (MuJoCo's default solref 0.02 s), inside MuJoCo's stability rule of thumb (timestep ≤ timeconst / 2),
and keeps a pedestrian crossing the robot at 2 m/s to 1 cm per sub-step: a graze is missed only if its
penetration never exceeds 1 cm over one sub-step, i.e. a centre distance within 3e-5 m of d_c.

Pedestrians. Mocap bodies, moved kinematically: over sub-step k = 0 … n−1 of a step a pedestrian active before
and after it stands at p + (k / n)(p_next − p) (linear interpolation, evaluated with the robot's state at the
start of that sub-step), and at p_next when the step ends. A pedestrian that becomes active appears at p_next
for the whole step; one that becomes inactive is parked below the floor (`scene.PARK_DEPTH`) for the whole
step, out of reach and out of view.

Collision. Any robot–pedestrian contact in any sub-step of the step: one contact sensor per pedestrian
(`scene.build_scene`) reports it, so the collision test is the physics contact test of MuJoCo — the chassis
cylinder (radius ``RobotConfig.radius``) against a pedestrian cylinder (``WorldConfig.human_radius``), which
with the radii summing to d_c is the kinematic world's centre distance < d_c, tested every sub-step. Robot and
pedestrians touching at reset show up in the first step. On a map (``obstacles``) the chassis against the map's
static boxes (`crowdzoo.mujoco.scene.build_scene`) is read the same way, by one more contact sensor, and reported
as `StepResult.collision_obstacle`: the boxes' faces lie on the polygons' edges, so this is the kinematic world's
robot disc against an edge (a 2-vertex wall's box is 1 cm thick, touched 5 mm early).

Speed. Each sub-step is one ``mj_step`` call from Python (the pedestrians' interpolated positions are written
as one (N, 3) block, the contact sensors copied into a preallocated (n, nsensordata) buffer and analysed once
per step with numpy). Measured with `benchmarks/mujoco.py`, MuJoCo's own physics dominates (≈13–20 µs per
sub-step with 20 pedestrians) and the per-sub-step Python cost is a few µs, so stepping one by one needs no
chunking to stay well under the 1 ms per control step budget; it also keeps the collision test exact at every
sub-step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from crowdzoo.config import DEFAULT, RobotConfig, WorldConfig
from crowdzoo.mujoco import constants as C
from crowdzoo.mujoco.scene import CONTACT_SENSOR_DIM, build_scene, gl_error, import_mujoco, parked_positions


class StepResult(NamedTuple):
    """What one control step of `MujocoCrowdSim.step` reports."""

    pose: np.ndarray
    """(3,) x, y (m), yaw (rad, in (−π, π]) of the robot's body frame at the end of the step (axle midpoint)."""
    velocity: np.ndarray
    """(2,) measured forward speed v (m/s, along the robot's heading) and turn rate ω (rad/s) at the end."""
    collided: bool
    """True when the robot touched any active pedestrian in any physics sub-step of the step."""
    contact_force: float
    """Largest robot–pedestrian contact normal force (N) over the step's sub-steps; 0.0 without contact."""
    contact_humans: list[int]
    """Indices (ascending) of the pedestrians the robot touched during the step."""
    collision_obstacle: bool = False
    """True when the robot's chassis touched the map (a geom of `constants.OBSTACLE_BODY`) in any physics
    sub-step of the step: the world's `StepEvents.collision_obstacle`. Always False in a scene without a map."""
    obstacle_force: float = 0.0
    """Largest robot–obstacle contact normal force (N) over the step's sub-steps; 0.0 without contact."""


class MujocoCrowdSim:
    """One differential-drive robot (assets/mjcf/robot.xml) on wheel actuators among N kinematic pedestrians.

    Args:
        num_humans: N ≥ 0, the number of pedestrian slots (the episode's crowd size; masks say who is present).
        robot: limits (v_min, v_max, ω_max) for clipping commands and the chassis radius (m).
        world: control step dt (s), pedestrian radius (m) and d_c (m).
        physics_dt: physics time step (s); world.dt must be an integer multiple of it. Default 5 ms
            (20 sub-steps per 0.1 s step), see the module docstring.
        top_view_size: height (m) of the floor area the orthographic top-down camera sees.
        model: optional `mujoco.MjModel` compiled by `scene.build_scene` with the same arguments, to share one
            compiled model between several sims (each keeps its own `mujoco.MjData`; a model is read-only while
            stepping). Built here when None.
        obstacles: the episode's map (`Episode.obstacles`) for the scene built here; a given `model` carries its
            own map (`has_obstacles` tells).

    Example::

        sim = MujocoCrowdSim(20)
        sim.reset(np.array([0.0, 0.0, 0.0]), human_pos, human_active)
        result = sim.step(1.0, 0.0, human_pos_next, human_active)
    """

    def __init__(
        self,
        num_humans: int,
        *,
        robot: RobotConfig = DEFAULT.robot,
        world: WorldConfig = DEFAULT.world,
        physics_dt: float = C.PHYSICS_DT,
        top_view_size: float = 20.0,
        model=None,
        obstacles=(),
    ) -> None:
        mujoco = import_mujoco()
        self._mj = mujoco
        if model is None:
            model = build_scene(
                num_humans, robot=robot, world=world, physics_dt=physics_dt, top_view_size=top_view_size,
                obstacles=obstacles,
            )
        elif not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel from build_scene, got {type(model).__name__}")
        elif model.nmocap != num_humans or model.opt.timestep != physics_dt:
            raise ValueError(
                f"model has {model.nmocap} pedestrians and physics step {model.opt.timestep} s; this sim needs "
                f"num_humans = {num_humans} and physics_dt = {physics_dt} s (build it with build_scene)"
            )
        self.model = model
        self.data = mujoco.MjData(self.model)
        self.num_humans = int(num_humans)
        self.robot = robot
        self.world = world
        n_sub = world.dt / physics_dt
        if abs(n_sub - round(n_sub)) > 1e-6:
            raise ValueError(f"world.dt = {world.dt} s must be an integer multiple of physics_dt = {physics_dt} s")
        self.n_substeps = int(round(n_sub))
        """Physics sub-steps per control step."""
        self.physics_dt = physics_dt

        m = self.model
        obj = mujoco.mjtObj
        root = mujoco.mj_name2id(m, obj.mjOBJ_JOINT, C.ROOT_JOINT)
        self._qadr = int(m.jnt_qposadr[root])
        self._vadr = int(m.jnt_dofadr[root])
        self._z0 = float(m.qpos0[self._qadr + 2])
        self._act = np.array(
            [mujoco.mj_name2id(m, obj.mjOBJ_ACTUATOR, n) for n in (C.LEFT_WHEEL_ACTUATOR, C.RIGHT_WHEEL_ACTUATOR)]
        )
        N = self.num_humans
        mocap = np.array(
            [m.body_mocapid[mujoco.mj_name2id(m, obj.mjOBJ_BODY, C.human_body(i))] for i in range(N)], dtype=np.intp
        )
        # build_scene adds the pedestrians as the only mocap bodies, in order: write mocap_pos as one block.
        self._mocap_block = bool(m.nmocap == N and np.array_equal(mocap, np.arange(N)))
        self._mocap = mocap
        sadr = np.array(
            [m.sensor_adr[mujoco.mj_name2id(m, obj.mjOBJ_SENSOR, C.human_contact_sensor(i))] for i in range(N)],
            dtype=np.intp,
        )
        self._found_idx = sadr  # number of contacts found
        self._normal_idx = sadr + 1  # normal force of the strongest contact (contact frame, N)
        osid = mujoco.mj_name2id(m, obj.mjOBJ_SENSOR, C.OBSTACLE_CONTACT_SENSOR)
        self.has_obstacles = osid >= 0
        """Whether the scene holds a map (static boxes with a robot contact sensor)."""
        self._obstacle_idx = int(m.sensor_adr[osid]) if osid >= 0 else -1
        assert CONTACT_SENSOR_DIM == 4

        self._half_track = 0.5 * C.TRACK_WIDTH
        self._inv_r = 1.0 / C.WHEEL_RADIUS
        self._half_height = 0.5 * C.HUMAN_HEIGHT
        self._parked = parked_positions(N)
        # preallocated buffers
        self._frac = (np.arange(self.n_substeps) / self.n_substeps)[:, None, None]  # (n, 1, 1)
        self._traj = np.empty((self.n_substeps, N, 3))
        self._sens = np.zeros((self.n_substeps, m.nsensordata))
        self._delta = np.empty((N, 3))
        self._pos = np.empty((N, 3))
        self._pos_next = np.empty((N, 3))
        self._human_active = np.zeros(N, dtype=bool)
        self._renderers: dict[tuple[int, int], object] = {}
        self._is_reset = False

    def __getstate__(self) -> dict:
        """Pickle without the `mujoco` module and the GL renderers (neither pickles); MjModel and MjData do."""
        return {k: v for k, v in self.__dict__.items() if k not in ("_mj", "_renderers")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._mj = import_mujoco()
        self._renderers = {}  # made again on the next render

    # ------------------------------------------------------------------------------------------ validation

    def _check_humans(self, name_pos: str, pos, name_act: str, active) -> tuple[np.ndarray, np.ndarray]:
        N = self.num_humans
        pos = np.asarray(pos, dtype=np.float64)
        if pos.shape != (N, 2):
            raise ValueError(f"{name_pos} must have shape ({N}, 2) (m), got {pos.shape}")
        active = np.asarray(active)
        if active.shape != (N,):
            raise ValueError(f"{name_act} must have shape ({N},), got {active.shape}")
        if active.dtype != np.bool_:
            raise TypeError(f"{name_act} must be a bool array, got dtype {active.dtype}")
        if not np.isfinite(pos[active]).all():
            raise ValueError(f"{name_pos} must be finite for active pedestrians")
        return pos, active

    def _place(self, out: np.ndarray, xy: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Fill `out` (N, 3) with mocap positions: (x, y, h/2) for active pedestrians, parked otherwise."""
        out[:, :2] = xy
        out[:, 2] = self._half_height
        out[~active] = self._parked[~active]
        return out

    def _write_mocap(self, pos: np.ndarray) -> None:
        if self._mocap_block:
            self.data.mocap_pos[:] = pos
        else:
            self.data.mocap_pos[self._mocap] = pos

    # ------------------------------------------------------------------------------------------ API
    def reset(self, robot_pose, human_pos, human_active) -> None:
        """Start an episode: the robot at rest at `robot_pose`, pedestrians at `human_pos`.

        Args:
            robot_pose: (3,) x, y (m), yaw (rad).
            human_pos: (N, 2) pedestrian positions (m); rows of inactive pedestrians are ignored.
            human_active: (N,) bool, who is in the scene.
        """
        pose = np.asarray(robot_pose, dtype=np.float64)
        if pose.shape != (3,) or not np.isfinite(pose).all():
            raise ValueError(f"robot_pose must be a finite (3,) array (x m, y m, yaw rad), got {robot_pose!r}")
        human_pos, human_active = self._check_humans("human_pos", human_pos, "human_active", human_active)
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        q = self._qadr
        half = 0.5 * pose[2]
        d.qpos[q : q + 7] = (pose[0], pose[1], self._z0, math.cos(half), 0.0, 0.0, math.sin(half))
        self._human_active[:] = human_active
        self._write_mocap(self._place(self._pos, human_pos, human_active))
        mj.mj_forward(m, d)
        self._is_reset = True

    def step(self, v: float, omega: float, human_pos_next, human_active) -> StepResult:
        """Advance one control step of world.dt.

        Args:
            v: commanded forward speed (m/s), clipped to [v_min, v_max].
            omega: commanded turn rate (rad/s), clipped to [−ω_max, ω_max].
            human_pos_next: (N, 2) pedestrian positions (m) at the end of the step.
            human_active: (N,) bool, who is in the scene at the end of the step.

        Returns:
            `StepResult` (pose and velocity read from the simulation, the step's contacts).
        """
        if not self._is_reset:
            raise RuntimeError("call reset() before step()")
        v = float(v)
        omega = float(omega)
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"v and omega must be finite, got v={v}, omega={omega}")
        nxt, act = self._check_humans("human_pos_next", human_pos_next, "human_active", human_active)
        mj, m, d, rb = self._mj, self.model, self.data, self.robot
        v = min(max(v, rb.v_min), rb.v_max)
        omega = min(max(omega, -rb.omega_max), rb.omega_max)
        d.ctrl[self._act[0]] = (v - omega * self._half_track) * self._inv_r
        d.ctrl[self._act[1]] = (v + omega * self._half_track) * self._inv_r

        prev_act = self._human_active
        pos0 = self._pos
        pos1 = self._place(self._pos_next, nxt, act)
        # interpolate pedestrians present before and after; entering ones start at p_next, leaving ones parked
        pos0[:] = np.where((prev_act & act)[:, None], pos0, pos1)

        sens = self._sens
        traj = self._traj
        np.subtract(pos1, pos0, out=self._delta)
        np.multiply(self._frac, self._delta, out=traj)  # (n, N, 3) positions of sub-steps 0 … n−1
        traj += pos0
        write, step_fn = self._write_mocap, mj.mj_step
        for k in range(self.n_substeps):
            write(traj[k])
            step_fn(m, d)
            sens[k] = d.sensordata
        write(pos1)

        self._human_active[:] = act
        self._pos, self._pos_next = pos1, pos0  # pos1 is the next step's start

        found = sens[:, self._found_idx] > 0.0  # (n, N)
        touched = found.any(axis=0)
        humans = np.flatnonzero(touched).tolist()
        force = float(np.abs(sens[:, self._normal_idx][found]).max()) if humans else 0.0
        hit_obstacle, obstacle_force = False, 0.0
        if self._obstacle_idx >= 0:
            o_found = sens[:, self._obstacle_idx] > 0.0
            if o_found.any():
                hit_obstacle = True
                obstacle_force = float(np.abs(sens[o_found, self._obstacle_idx + 1]).max())
        pose, vel = self._measure()
        return StepResult(pose=pose, velocity=vel, collided=bool(humans), contact_force=force, contact_humans=humans,
                          collision_obstacle=hit_obstacle, obstacle_force=obstacle_force)

    def _measure(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose and (v, ω) from qpos/qvel (after mj_step, xpos/xmat still describe the sub-step's start)."""
        d, q, w = self.data, self._qadr, self._vadr
        qw, qx, qy, qz = d.qpos[q + 3], d.qpos[q + 4], d.qpos[q + 5], d.qpos[q + 6]
        # heading = body x axis in the world (first column of the rotation matrix), projected on the floor
        fx = 1.0 - 2.0 * (qy * qy + qz * qz)
        fy = 2.0 * (qx * qy + qw * qz)
        yaw = math.atan2(fy, fx)
        v = (fx * d.qvel[w] + fy * d.qvel[w + 1]) / math.hypot(fx, fy)  # free-joint linear velocity: world frame
        # free-joint angular velocity is in the body frame; world z component = third row of R times it
        r20 = 2.0 * (qx * qz - qw * qy)
        r21 = 2.0 * (qy * qz + qw * qx)
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        omega = r20 * d.qvel[w + 3] + r21 * d.qvel[w + 4] + r22 * d.qvel[w + 5]
        return np.array((d.qpos[q], d.qpos[q + 1], yaw)), np.array((v, omega))

    @property
    def pose(self) -> np.ndarray:
        """(3,) current robot x, y (m), yaw (rad)."""
        return self._measure()[0]

    @property
    def velocity(self) -> np.ndarray:
        """(2,) current measured v (m/s), ω (rad/s)."""
        return self._measure()[1]

    @property
    def human_active(self) -> np.ndarray:
        """(N,) bool copy: who is in the scene now."""
        return self._human_active.copy()

    # ------------------------------------------------------------------------------------------ rendering
    def render(self, camera: str = "track", width: int = 640, height: int = 480, goal=None) -> np.ndarray:
        """Render the current state offscreen.

        Args:
            camera: "track" (follows the robot) or "top" (top-down over the origin).
            width, height: image size in pixels (at most 1920 × 1080, the scene's offscreen buffer).
            goal: optional (2,) robot goal (m), drawn as a green disc of ``WorldConfig.goal_radius`` with a pole
                (visual only: not part of the model, so it changes nothing in the simulation).

        Returns:
            (height, width, 3) uint8 RGB image.

        Needs an OpenGL backend: headless Linux uses EGL (MUJOCO_GL=egl, packages libegl1 + libgl1-mesa-dri for
        Mesa's software renderer) or OSMesa (MUJOCO_GL=osmesa, package libosmesa6); MUJOCO_GL is read when
        mujoco is first imported. Without them it raises `crowdzoo.mujoco.scene.HeadlessGLError`, one line
        naming the package.
        """
        names = {"track": C.TRACK_CAMERA, "top": C.TOP_CAMERA}
        if camera not in names:
            raise ValueError(f"camera must be one of {sorted(names)}, got {camera!r}")
        for name, val in (("width", width), ("height", height)):
            if not isinstance(val, (int, np.integer)) or val <= 0:
                raise ValueError(f"{name} must be a positive integer, got {val!r}")
        if width > self.model.vis.global_.offwidth or height > self.model.vis.global_.offheight:
            raise ValueError(
                f"width x height must be at most {self.model.vis.global_.offwidth} x "
                f"{self.model.vis.global_.offheight}, got {width} x {height}"
            )
        key = (int(width), int(height))
        renderer = self._renderers.get(key)
        if renderer is None:
            try:
                renderer = self._mj.Renderer(self.model, height=key[1], width=key[0])
            except (ValueError, TypeError):
                raise
            except Exception as exc:  # no GL library or device: ImportError, RuntimeError, OpenGL's errors
                raise gl_error(exc) from None
            self._renderers[key] = renderer
        renderer.update_scene(self.data, camera=names[camera])
        if goal is not None:
            g = np.asarray(goal, dtype=np.float64)
            if g.shape != (2,) or not np.isfinite(g).all():
                raise ValueError(f"goal must be a finite (2,) position (m), got {goal!r}")
            self._add_goal_marker(renderer.scene, g)
        return renderer.render().copy()

    def _add_goal_marker(self, scene, goal: np.ndarray) -> None:
        """Append a disc (goal radius) and a thin pole at `goal` to an mjvScene."""
        mj = self._mj
        cyl = mj.mjtGeom.mjGEOM_CYLINDER
        rgba = np.array([0.15, 0.75, 0.3, 0.65], dtype=np.float32)
        pole_h = 0.5 * C.HUMAN_HEIGHT
        for size, z in (((self.world.goal_radius, 0.004, 0.0), 0.004), ((0.03, 0.5 * pole_h, 0.0), 0.5 * pole_h)):
            if scene.ngeom >= scene.maxgeom:
                return
            mj.mjv_initGeom(scene.geoms[scene.ngeom], cyl, np.array(size), np.array([goal[0], goal[1], z]),
                            np.eye(3).ravel(), rgba)
            scene.ngeom += 1

    def close(self) -> None:
        """Free the renderers' GL contexts."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

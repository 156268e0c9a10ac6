"""`MujocoWorld`: the batched crowd world with the robot simulated in MuJoCo (``backend="mujoco"``).

It is `crowdzoo.core.world.World` (same state arrays, agents, spaces, observation, rewards and episode logic)
with two things replaced, through the world's physics hook `World._move_robot`:

* **Robot motion.** Each env owns one `crowdzoo.mujoco.sim.MujocoCrowdSim`: the clipped (v, ω) command drives
  the two wheel servos for one control step (20 physics sub-steps of 5 ms by default) and the robot's next pose
  is read from the simulation. The robot therefore accelerates within its torque limits (≈0.5 s from rest to
  1 m/s) instead of following the exact unicycle arc. With `RobotConfig.max_accel` / ``max_yaw_accel`` set, the
  command is first limited exactly as in the kinematic world (`crowdzoo.core.robot.limit_acceleration`).
* **Collision test.** A robot–pedestrian contact in any physics sub-step of the step is the collision event
  (the chassis cylinder against a pedestrian cylinder; their radii sum to d_c, so this is the kinematic
  world's ``centre distance < d_c`` tested at every sub-step, without tunnelling). On a map, the episode's
  obstacles are static boxes of the env's scene (`crowdzoo.mujoco.scene.build_scene`) and a chassis–obstacle
  contact in any sub-step is the obstacle collision (`StepEvents.collision_obstacle`, through the world's
  `_obstacle_contact` hook; `last_obstacle_contact` keeps it), in place of the kinematic disc–edge test.

Pedestrians are computed exactly as in the kinematic world, by the same human behaviour (ORCA in the online
setting, replay in the offline one), and placed kinematically in the simulation (mocap bodies, linearly
interpolated over the sub-steps). ORCA pedestrians react to the robot's *simulated* pose, since the world's
state holds that pose; they see the robot's velocity as its commanded (v, ω), which `robot_control` keeps as in
the kinematic world (the observation's v, ω too). The velocity measured in the simulation is kept beside it in
`measured_control`.

Crowd sizes. On reset each env gets a sim with room for the episode's pedestrians, rounded up to a multiple of
`capacity_step` (and with the episode's map); sims and compiled models are cached and reused when an episode of
the same size class and map comes back (the most recent `MODEL_CACHE` models and `SIM_CACHE` sims per env). Spare slots stay parked below the floor, which changes no result bit (MuJoCo's result for the robot does
not depend on parked bodies), so a run is a function of its episodes and actions only: the same seed gives the
same rollout, and a batch gives the answers of single envs, bit for bit.

Contacts of the last step, per env: `last_contact_force` (B,) (N, the largest normal force over the step's
sub-steps) and `last_contact_humans` (B lists of pedestrian indices, i.e. `human_<k>` agents). The env adapters
report them through `contact_info(b)` (one env: the PettingZoo robot's info) and `contact_infos()` (per-env
arrays: the vector env's infos).

Requires the ``mujoco`` extra (``pip install "crowdzoo[mujoco]"``); importing this module does not import
mujoco, constructing a `MujocoWorld` does (and raises ImportError with that hint when it is missing).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from crowdzoo.config import DEFAULT, Config
from crowdzoo.core.world import HumanBehaviour, World
from crowdzoo.mujoco import constants as C
from crowdzoo.core.episode import Episode

__all__ = ["MujocoWorld", "CONTACT_INFO_KEYS"]

CONTACT_INFO_KEYS = ("contact_force", "contact_humans")
"""Info keys `MujocoWorld.contact_info` / `contact_infos` fill."""

MODEL_CACHE = 32
"""Compiled models kept (by pedestrian capacity and map), oldest dropped: a map dataset's episodes may each have
their own map."""
SIM_CACHE = 8
"""Sims kept per env (by pedestrian capacity and map), oldest dropped."""


def _map_key(obstacles) -> tuple:
    return tuple((np.asarray(v).shape, np.asarray(v, np.float64).tobytes()) for v in obstacles)


def _put(cache: dict, key, value, limit: int) -> None:
    if len(cache) >= limit:
        cache.pop(next(iter(cache)))
    cache[key] = value


class MujocoWorld(World):
    """B envs of the crowd world with MuJoCo robot physics and contact collisions.

    Args:
        num_envs: B ≥ 1.
        humans: the pedestrian behaviour (`crowdzoo.humans.make_behaviour`), as for `World`.
        config: all constants; the robot's limits and radius, the pedestrian radius, d_c and dt come from here
            (robot radius + pedestrian radius must equal d_c, see `crowdzoo.mujoco.scene.build_scene`).
        physics_dt: MuJoCo time step (s); config.world.dt must be an integer multiple of it.
        capacity_step: sims hold room for a multiple of this many pedestrians (≥ 1); larger steps rebuild less
            often and step a little slower (parked bodies still take part in MuJoCo's broad phase).

    Attributes (besides `World`'s):
        sims: (B,) the `MujocoCrowdSim` each env steps now (None before its first reset).
        measured_control: (B, 2) forward speed (m/s) and turn rate (rad/s) measured in the simulation at the
            end of the last step (0 at reset).
        last_contact_force: (B,) largest robot–pedestrian contact normal force (N) in the last step, 0 without
            contact (or when the env was not stepped).
        last_contact_humans: B lists of the pedestrian indices the robot touched in the last step (ascending).
        last_obstacle_contact: (B,) bool, whether the robot touched the env's map in the last step.
    """

    def __init__(
        self,
        num_envs: int,
        humans: HumanBehaviour,
        config: Config = DEFAULT,
        *,
        physics_dt: float = C.PHYSICS_DT,
        capacity_step: int = 8,
    ):
        from crowdzoo.mujoco.scene import import_mujoco

        import_mujoco()  # fail here, with the install hint, when the extra is missing
        if isinstance(capacity_step, bool) or not isinstance(capacity_step, (int, np.integer)) or capacity_step < 1:
            raise ValueError(f"capacity_step must be a positive integer, got {capacity_step!r}")
        n_sub = config.world.dt / physics_dt if physics_dt > 0 else float("nan")
        if not (physics_dt > 0 and abs(n_sub - round(n_sub)) < 1e-6 and physics_dt <= config.world.dt):
            raise ValueError(
                f"physics_dt must be > 0 s and divide config.world.dt = {config.world.dt} s, got {physics_dt}"
            )
        super().__init__(num_envs, humans, config)
        self.physics_dt = float(physics_dt)
        self.capacity_step = int(capacity_step)
        B = self.num_envs
        self.sims: list = [None] * B
        self._models: dict[tuple, object] = {}
        self._sim_cache: list[dict[tuple, object]] = [{} for _ in range(B)]
        self.last_obstacle_contact = np.zeros(B, bool)
        self.measured_control = np.zeros((B, 2))
        self.last_contact_force = np.zeros(B)
        self.last_contact_humans: list[list[int]] = [[] for _ in range(B)]

    # ------------------------------------------------------------------ sims
    def capacity_for(self, num_humans: int) -> int:
        """Pedestrian slots of the sim that runs an episode of `num_humans` pedestrians."""
        step = self.capacity_step
        return -(-int(num_humans) // step) * step

    def _sim(self, b: int, num_humans: int, obstacles=()):
        from crowdzoo.mujoco.scene import build_scene
        from crowdzoo.mujoco.sim import MujocoCrowdSim

        cap = self.capacity_for(num_humans)
        key = (cap, _map_key(obstacles)) if len(obstacles) else cap
        sim = self._sim_cache[b].get(key)
        if sim is None:
            cfg = self.config
            model = self._models.get(key)
            if model is None:
                model = build_scene(cap, robot=cfg.robot, world=cfg.world, physics_dt=self.physics_dt,
                                    obstacles=obstacles)
                _put(self._models, key, model, MODEL_CACHE)
            sim = MujocoCrowdSim(cap, robot=cfg.robot, world=cfg.world, physics_dt=self.physics_dt, model=model)
            cache = self._sim_cache[b]
            if len(cache) >= SIM_CACHE:
                old = cache.pop(next(iter(cache)))
                if old is not self.sims[b]:
                    old.close()
            cache[key] = sim
        return sim

    def _humans_of(self, b: int, sim, pos: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Env b's pedestrians (M, 2) m and (M,) bool for a sim of M slots, from world arrays (B, N, 2), (B, N)."""
        M, N = sim.num_humans, pos.shape[1]
        if M == N:
            return pos[b], active[b]
        if M > N:
            p = np.zeros((M, 2))
            a = np.zeros(M, bool)
            p[:N] = pos[b]
            a[:N] = active[b]
            return p, a
        if active[b, M:].any():  # cannot happen: slots past the episode's crowd are never active
            raise RuntimeError(f"env {b}: pedestrians beyond the episode's {self.num_humans[b]} are active")
        return pos[b, :M], active[b, :M]

    # ------------------------------------------------------------------ world hooks
    def reset(self, episodes: Sequence[Episode], env_ids: Sequence[int] | np.ndarray | None = None) -> None:
        """`World.reset`, then each reset env's sim: robot at rest at its start pose, pedestrians placed."""
        super().reset(episodes, env_ids)
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids, dtype=np.int64).reshape(-1)
        for b in ids.tolist():
            sim = self._sim(b, int(self.num_humans[b]), self.episodes[b].obstacles)
            self.sims[b] = sim
            pos, act = self._humans_of(b, sim, self.human_pos, self.human_active)
            sim.reset(self.robot_pose[b], pos, act)
            self.measured_control[b] = 0.0
            self.last_contact_force[b] = 0.0
            self.last_contact_humans[b] = []
            self.last_obstacle_contact[b] = False

    def _move_robot(self, control: np.ndarray, new_human_pos: np.ndarray, new_human_active: np.ndarray):
        """Step every live env's sim one control step.

        Args:
            control: (B, 2) clipped (v m/s, ω rad/s).
            new_human_pos: (B, N, 2) pedestrian positions at the end of the step (m).
            new_human_active: (B, N) bool, who is in the scene at the end of the step.

        Returns:
            new_pose (B, 3) read from the simulation (x m, y m, yaw rad; done envs keep theirs) and the per-env
            robot–pedestrian contact flags (B,) bool, the collision events.
        """
        B = self.num_envs
        new_pose = self.robot_pose.copy()
        contact = np.zeros(B, bool)
        self.last_contact_force[:] = 0.0
        self.last_obstacle_contact[:] = False
        for b in range(B):
            self.last_contact_humans[b] = []
            if self.done[b]:
                continue
            sim = self.sims[b]
            pos, act = self._humans_of(b, sim, new_human_pos, new_human_active)
            r = sim.step(control[b, 0], control[b, 1], pos, act)
            new_pose[b] = r.pose
            self.measured_control[b] = r.velocity
            contact[b] = r.collided
            self.last_contact_force[b] = r.contact_force
            self.last_contact_humans[b] = r.contact_humans
            self.last_obstacle_contact[b] = r.collision_obstacle
        return new_pose, contact

    def _obstacle_contact(self, new_pose: np.ndarray) -> np.ndarray:
        """The obstacle collisions of the last step (B,) bool: the sims' chassis–map contacts (`_move_robot`
        just read them), instead of the kinematic world's disc–edge test."""
        return self.last_obstacle_contact.copy()

    # ------------------------------------------------------------------ reporting
    def contact_info(self, b: int = 0) -> dict:
        """Env b's contacts of the last step, for an agent's info dict:
        ``{"contact_force": float N, "contact_humans": list of pedestrian indices}``."""
        return {"contact_force": float(self.last_contact_force[b]),
                "contact_humans": list(self.last_contact_humans[b])}

    def contact_infos(self) -> dict[str, np.ndarray]:
        """All envs' contacts of the last step, for a vector env's infos: ``contact_force`` (B,) float64 N and
        ``contact_humans`` (B,) object array, each entry a tuple of pedestrian indices."""
        humans = np.empty(self.num_envs, dtype=object)
        for b in range(self.num_envs):
            humans[b] = tuple(self.last_contact_humans[b])
        return {"contact_force": self.last_contact_force.copy(), "contact_humans": humans}

    def render(self, b: int = 0, camera: str = "track", width: int = 640, height: int = 480) -> np.ndarray:
        """Env b's current state rendered offscreen by MuJoCo: (height, width, 3) uint8 RGB.

        `camera` "track" follows the robot, "top" looks down on the origin; see `MujocoCrowdSim.render` for the
        OpenGL back ends (MUJOCO_GL=egl or osmesa on a headless machine).
        """
        if not 0 <= int(b) < self.num_envs:
            raise ValueError(f"b must lie in [0, {self.num_envs}), got {b!r}")
        sim = self.sims[int(b)]
        if sim is None:
            raise RuntimeError(f"env {b} has not been reset yet")
        return sim.render(camera, width, height)

    def close(self) -> None:
        """Free the sims' renderers (GL contexts)."""
        for cache in self._sim_cache:
            for sim in cache.values():
                sim.close()

"""The batched kinematic crowd world: B envs × N pedestrians, one code path for B = 1 and B > 1.

The world knows no dataset and no RL library. It holds the state as arrays with a leading batch dimension,
moves the robot with the exact unicycle arc (`crowdzoo.core.robot`), asks a *human behaviour* (replay, ORCA;
see `crowdzoo.humans`) for the pedestrians' next state, and reports the events: collision, goal, timeout.

Every quantity of env b is computed from env b's rows only, so a batch of 8 envs equals 8 runs of one env,
bit for bit. Crowd sizes vary by episode: N is the largest crowd in the batch and absent pedestrians carry
``human_active = False`` (they are nobody's neighbour and are never observed).

Order of one step (all envs together, done envs frozen):
    1. the robot's (v, ω) is clipped to the limits and the humans' next state is computed from the state at t
       (humans react to the robot's pose and velocity at t, as in a simultaneous update);
    2. robot and humans move;
    3. events: collision (centre distance < d_c to an active pedestrian, or the robot's disc of
       `RobotConfig.radius` overlapping an obstacle edge), goal (within the goal radius), timeout (t ≥ max_steps,
       a truncation). A collision at the same step as the goal counts as a collision.

**Maps.** An episode with `Episode.obstacles` puts its map into its env: the world holds every env's edges
padded with a mask (``edges`` (B, E, 4) m, ``edge_mask`` (B, E), `crowdzoo.core.geometry.pack_edges`' form), set
at reset, so envs with different maps (or none) step together and env b is still computed from env b's rows only
(``any_map``: some env has a map). Each map's arrays and roadmaps are built once and cached by its vertices
(`map_data`), where a human behaviour keeps its own per-map structure too (ORCA: RVO2's processed obstacles,
`crowdzoo.humans.obstacles`, packed per env by `crowdzoo.humans.reactive.OrcaHumans` at reset). The robot's
disc against an edge is a collision (`StepEvents.collision_obstacle`); the robot observes the map only through
its range scan (`scan`, `crowdzoo.core.observation`). A batch in which no env has a map takes exactly the
obstacle-free code path (the fused kernel of `crowdzoo.humans.reactive`), so its results are unchanged bit for
bit.

A world made with ``robot_present=False`` holds the same crowd without the robot: the behaviour does not see it
(ORCA leaves it out of every neighbour set), the robot stays parked at its start and no robot event fires, so each
env runs to its time limit. `crowdzoo.eval.social` steps such a world beside the real one as the *counterfactual*
crowd that measures the robot's impact on the pedestrians.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Protocol, Sequence

import numpy as np
from numba import njit

from crowdzoo.config import DEFAULT, Config
from crowdzoo.core.geometry import check_clear, disc_hits_edges, edges_array, range_scan
from crowdzoo.core.observation import ROBOT_DIM, HUMAN_DIM, _observe_kernel, observation_dim
from crowdzoo.core.roadmap import Roadmap, next_waypoints
from crowdzoo.core.robot import arc_batch, clip_control, limit_acceleration
from crowdzoo.core.episode import Episode


_NO_CONTACT = np.zeros(0, bool)
_F64 = np.dtype(np.float64)
_FUSED_ERRORS = {1: "robot_action holds NaN or inf",
                 2: "human_pref holds NaN or inf for a pedestrian in the scene that human_override selects"}


class HumanBehaviour(Protocol):
    """How pedestrians move. Implementations live in `crowdzoo.humans`."""

    name: str

    def reset(self, world: "World", env_ids: np.ndarray) -> None:
        """Set `world.human_pos/vel/active` (and any own state) of `env_ids` for step 0."""

    def step(
        self, world: "World", pref_override: np.ndarray | None, override: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Next (human_pos (B,N,2), human_vel (B,N,2), human_active (B,N)) from the state at `world.t`.

        `pref_override` (B, N, 2) holds preferred velocities given as actions, used where `override` (B, N) is
        True; elsewhere the behaviour's own rule applies.
        """


class MapData:
    """One map's per-step arrays, built once (`map_data` caches them by the map's vertices).

    polygons: the map (`crowdzoo.core.geometry.as_polygons`' tuple); edges: (E, 4) m; `roadmap(inflation)`: its
    visibility roadmap (`crowdzoo.core.roadmap.Roadmap`) for agents of that inflation (m), built on first use;
    `cached(key, build)`: any other structure of the map, ``build(polygons)`` on first use (a human behaviour's).
    """

    def __init__(self, polygons: tuple[np.ndarray, ...]):
        self.polygons = polygons
        self.edges = edges_array(polygons)
        self._roadmaps: dict[float, Roadmap] = {}
        self._cached: dict = {}

    def cached(self, key, build):
        """``build(polygons)``, computed once per map and `key`."""
        if key not in self._cached:
            self._cached[key] = build(self.polygons)
        return self._cached[key]

    def roadmap(self, inflation: float) -> Roadmap:
        key = round(float(inflation), 12)
        if key not in self._roadmaps:
            self._roadmaps[key] = Roadmap.build(self.polygons, float(inflation))
        return self._roadmaps[key]


_MAP_CACHE: dict = {}
_MAP_CACHE_SIZE = 64


def map_data(polygons: tuple[np.ndarray, ...]) -> MapData:
    """The cached `MapData` of a map (as `Episode.obstacles` holds it), keyed by its vertices: the episodes of
    one layout share one (oldest dropped beyond 64 maps)."""
    key = tuple((v.shape, v.tobytes()) for v in polygons)
    data = _MAP_CACHE.get(key)
    if data is None:
        if len(_MAP_CACHE) >= _MAP_CACHE_SIZE:
            _MAP_CACHE.pop(next(iter(_MAP_CACHE)))
        data = _MAP_CACHE[key] = MapData(polygons)
    return data


@dataclass
class StepEvents:
    """What happened in one world step. All arrays (B,)."""

    collision: np.ndarray
    """A collision (terminates): `collision_human` or `collision_obstacle`."""
    goal: np.ndarray
    """The robot reached its goal (terminates)."""
    timeout: np.ndarray
    """The time limit passed without goal or collision (truncates)."""
    min_distance: np.ndarray
    """Smallest robot–pedestrian centre distance after the step (m); inf with nobody present."""
    progress: np.ndarray
    """Decrease of the robot's distance to its goal over the step (m)."""
    path_length: np.ndarray
    """Distance the robot travelled in the step (m)."""
    active: np.ndarray
    """Envs that were stepped (not already done before the step)."""
    collision_human: np.ndarray | None = None
    """Robot–pedestrian centre distance fell below d_c (with the MuJoCo backend: a robot–pedestrian contact).
    Defaults to `collision` (a world without maps)."""
    collision_obstacle: np.ndarray | None = None
    """The robot's disc (`RobotConfig.radius`) overlapped an obstacle edge. Defaults to all False. Both causes can
    hold at one step."""

    def __post_init__(self):
        if self.collision_human is None:
            self.collision_human = self.collision
        if self.collision_obstacle is None:
            self.collision_obstacle = np.zeros_like(self.collision)

    @property
    def terminated(self) -> np.ndarray:
        return self.collision | self.goal

    @property
    def done(self) -> np.ndarray:
        return self.collision | self.goal | self.timeout


class World:
    """B envs of the kinematic crowd world.

    Attributes (state, batch first):
        robot_pose (B, 3) m, m, rad · robot_control (B, 2) m/s, rad/s · robot_goal (B, 2) m
        human_pos (B, N, 2) m · human_vel (B, N, 2) m/s · human_goal (B, N, 2) m · human_active (B, N) bool
        human_radius (B, N) m (ORCA radii) · human_pref_speed (B, N) m/s
        track_pos (B, T, N, 2), track_vel (B, T, N, 2), track_active (B, T, N): the episodes' recorded tracks
        t (B,) steps taken · max_steps (B,) · done (B,) bool
        robot_present: bool, False for a robot-free crowd (module docstring)
        has_map (B,) bool · any_map bool · edges (B, E, 4) m · edge_mask (B, E) bool: the envs' maps (module
        docstring); maps: each env's `Episode.obstacles`
        scan: whether `observe` appends the range scan (True / False, or None until the first reset decides:
        True when one of its episodes has a map)
    """

    def __init__(self, num_envs: int, humans: HumanBehaviour, config: Config = DEFAULT, *,
                 robot_present: bool = True, scan: bool | None = None):
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if not isinstance(robot_present, (bool, np.bool_)):
            raise TypeError(f"robot_present must be a bool, got {type(robot_present).__name__}")
        self.config = config
        self.robot_present = bool(robot_present)
        """False: a crowd without the robot. The human behaviour must leave the robot out (ORCA does); the robot
        stays at its start whatever the action, there is no collision or goal event (every env ends at its time
        limit) and `StepEvents.min_distance` / `min_human_distance` are inf."""
        self.humans = humans
        self.num_envs = int(num_envs)
        self.episodes: list[Episode | None] = [None] * self.num_envs
        self.scan = scan
        """Whether `observe` appends the range scan of `WorldConfig.scan_beams` beams (`scan_beams`). None: the
        first reset sets it, True when one of its episodes has a map. The envs set it from their dataset."""
        B = self.num_envs
        self.maps: list[tuple] = [()] * B
        self._map_data: list[MapData | None] = [None] * B
        self.has_map = np.zeros(B, bool)
        self.edges = np.zeros((B, 0, 4))
        self.edge_mask = np.zeros((B, 0), bool)
        self.any_map = False
        self._robot_route: list = [None] * B
        self._allocate(0, 1)

    @property
    def scan_beams(self) -> int:
        """Beams of the range scan `observe` appends (S), 0 without a scan."""
        return int(self.config.world.scan_beams) if self.scan else 0

    def map_data(self, b: int) -> MapData | None:
        """Env b's map (`MapData`: edges, roadmaps, cached structures), None where it has none."""
        return self._map_data[b]

    def _pack_maps(self) -> None:
        """`edges`, `edge_mask`, `has_map` and `any_map` from every env's map."""
        B = self.num_envs
        data = self._map_data
        self.has_map = np.array([d is not None for d in data], bool)
        E = max((d.edges.shape[0] for d in data if d is not None), default=0)
        self.edges = np.zeros((B, E, 4))
        self.edge_mask = np.zeros((B, E), bool)
        for b, d in enumerate(data):
            if d is not None:
                self.edges[b, : d.edges.shape[0]] = d.edges
                self.edge_mask[b, : d.edges.shape[0]] = True
        self.any_map = bool(self.has_map.any())

    # ------------------------------------------------------------------ state
    def _allocate(self, N: int, T: int) -> None:
        B = self.num_envs
        self.N, self.T = N, T
        self.robot_pose = np.zeros((B, 3))
        self.robot_control = np.zeros((B, 2))
        self.robot_goal = np.zeros((B, 2))
        self.human_pos = np.zeros((B, N, 2))
        self.human_vel = np.zeros((B, N, 2))
        self.human_goal = np.zeros((B, N, 2))
        self.human_active = np.zeros((B, N), bool)
        self.human_radius = np.zeros((B, N))
        self.human_pref_speed = np.zeros((B, N))
        self.num_humans = np.zeros(B, np.int64)
        self.track_pos = np.zeros((B, T, N, 2))
        self.track_vel = np.zeros((B, T, N, 2))
        self.track_active = np.zeros((B, T, N), bool)
        self.t = np.zeros(B, np.int64)
        self.max_steps = np.ones(B, np.int64)
        self.done = np.ones(B, bool)

    def _grow(self, N: int, T: int) -> None:
        """Enlarge the human and track capacity, keeping every env's state (new rows are absent)."""
        N, T = max(N, self.N), max(T, self.T)
        if (N, T) == (self.N, self.T):
            return
        old = {k: getattr(self, k) for k in (
            "human_pos", "human_vel", "human_goal", "human_active", "human_radius", "human_pref_speed",
            "track_pos", "track_vel", "track_active")}
        keep = {k: getattr(self, k).copy() for k in (
            "robot_pose", "robot_control", "robot_goal", "num_humans", "t", "max_steps", "done")}
        n0, t0 = self.N, self.T
        self._allocate(N, T)
        for k, v in keep.items():
            setattr(self, k, v)
        for k, v in old.items():
            new = getattr(self, k)
            if k.startswith("track"):
                new[:, :t0, :n0] = v
            else:
                new[:, :n0] = v

    def reset(self, episodes: Sequence[Episode], env_ids: Sequence[int] | np.ndarray | None = None) -> None:
        """Start `episodes[i]` in env `env_ids[i]` (all envs, in order, by default).

        Invalid episodes are rejected here with a ValueError naming the episode (wrong shapes, NaN, an impossible
        start inside a pedestrian), before any state changes.
        """
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids, dtype=np.int64).reshape(-1)
        if len(episodes) != len(ids):
            raise ValueError(f"reset got {len(episodes)} episodes for {len(ids)} envs")
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_envs):
            raise ValueError(f"env ids must lie in [0, {self.num_envs}), got {ids.tolist()}")
        cfg = self.config
        for ep in episodes:
            if not isinstance(ep, Episode):
                raise TypeError(f"reset expects Episode objects, got {type(ep).__name__}")
            ep.validate(collision_distance=cfg.world.collision_distance)
            if abs(ep.dt - cfg.world.dt) > 1e-12:
                raise ValueError(f"episode {ep.name!r} has dt={ep.dt}, the world runs at dt={cfg.world.dt}")
            if len(ep.obstacles):
                for what, p in (("the robot start", ep.robot_start), ("the robot goal", ep.robot_goal)):
                    try:
                        check_clear(p, ep.obstacles, cfg.robot.radius, what, validate=False)
                    except ValueError as err:
                        raise ValueError(f"episode {ep.name!r}: {err} (robot radius {cfg.robot.radius} m)"
                                         ) from None
                if self.scan is False:
                    raise ValueError(f"episode {ep.name!r} has a map, but this world observes no range scan (it "
                                     f"was made for obstacle-free episodes); make the World with scan=True")
        if self.scan is None:
            self.scan = any(len(ep.obstacles) for ep in episodes)
        self._grow(max(ep.num_humans for ep in episodes), max(ep.num_steps for ep in episodes))
        for b, ep in zip(ids, episodes):
            n, T = ep.num_humans, ep.num_steps
            self.episodes[b] = ep
            self.track_pos[b] = 0.0
            self.track_vel[b] = 0.0
            self.track_active[b] = False
            self.track_pos[b, :T, :n] = ep.human_positions
            self.track_vel[b, :T, :n] = ep.human_velocities
            self.track_active[b, :T, :n] = ep.human_active
            self.human_goal[b] = 0.0
            self.human_goal[b, :n] = ep.human_goals
            self.human_pref_speed[b] = 0.0
            self.human_pref_speed[b, :n] = ep.human_pref_speed
            self.human_radius[b] = 0.0
            self.human_radius[b, :n] = cfg.world.human_radius
            self.num_humans[b] = n
            self.robot_pose[b] = (ep.robot_start[0], ep.robot_start[1], ep.robot_heading)
            self.robot_control[b] = 0.0
            self.robot_goal[b] = ep.robot_goal
            self.t[b] = 0
            self.max_steps[b] = ep.max_steps
            self.done[b] = False
            self.maps[b] = ep.obstacles
            self._map_data[b] = map_data(ep.obstacles) if len(ep.obstacles) else None
            self._robot_route[b] = None
        self._pack_maps()
        self.humans.reset(self, ids)

    # ------------------------------------------------------------------ dynamics
    def step(
        self,
        robot_action: np.ndarray,
        human_pref: np.ndarray | None = None,
        human_override: np.ndarray | None = None,
    ) -> StepEvents:
        """Advance every env that is not done by one control step.

        Args:
            robot_action: (B, 2) (v, ω); out-of-range values are clipped to the unicycle limits, and with
                `RobotConfig.max_accel` / `max_yaw_accel` set, to within one step's change of the current control.
            human_pref: (B, N, 2) preferred velocities given as human actions (m/s), optional.
            human_override: (B, N) bool, where `human_pref` replaces the behaviour's own choice.
        """
        cfg = self.config
        B = self.num_envs
        if type(robot_action) is not np.ndarray or robot_action.dtype is not _F64:
            robot_action = np.asarray(robot_action, dtype=np.float64)
        if robot_action.shape != (B, 2):
            raise ValueError(f"robot_action must have shape ({B}, 2), got {robot_action.shape}")
        live = ~self.done
        fused = self._fused_step()
        if fused is not None:
            # One compiled call for the whole step (the inputs are checked in it, before any state changes).
            ev_bool = np.zeros((5, B), bool)
            ev_float = np.zeros((3, B))
            code = fused(self, np.ascontiguousarray(robot_action), human_pref, human_override, ev_bool, ev_float)
            if code:
                raise ValueError(_FUSED_ERRORS[code])
            return StepEvents(
                collision=ev_bool[0], goal=ev_bool[1], timeout=ev_bool[2], min_distance=ev_float[0],
                progress=ev_float[1], path_length=ev_float[2], active=live, collision_human=ev_bool[3],
                collision_obstacle=ev_bool[4],
            )
        if not np.all(np.isfinite(robot_action)):
            raise ValueError("robot_action holds NaN or inf")
        control = limit_acceleration(clip_control(robot_action, cfg.robot), self.robot_control, cfg.robot, cfg.world.dt)
        if not self.robot_present:
            control = np.zeros_like(control)  # no robot: it stays parked where the episode put it
        new_pos, new_vel, new_active = self.humans.step(self, human_pref, human_override)
        new_pose, contact = self._move_robot(control, new_pos, new_active)
        obstacle_hit = self._obstacle_contact(new_pose)
        B = self.num_envs
        collision = np.zeros(B, bool)
        collision_human = np.zeros(B, bool)
        collision_obstacle = np.zeros(B, bool)
        goal = np.zeros(B, bool)
        timeout = np.zeros(B, bool)
        min_d = np.empty(B)
        progress = np.zeros(B)
        step_len = np.zeros(B)
        _advance(
            self.robot_pose, self.robot_control, self.robot_goal, self.human_pos, self.human_vel, self.human_active,
            self.t, self.max_steps, self.done, control, new_pose, contact, contact is not _NO_CONTACT,
            np.ascontiguousarray(new_pos, dtype=np.float64), np.ascontiguousarray(new_vel, dtype=np.float64),
            np.ascontiguousarray(new_active, dtype=np.bool_),
            cfg.world.dt, cfg.world.collision_distance, cfg.world.goal_radius, self.robot_present,
            collision, goal, timeout, min_d, progress, step_len, obstacle_hit, collision_human, collision_obstacle,
        )
        return StepEvents(
            collision=collision, goal=goal, timeout=timeout, min_distance=min_d,
            progress=progress, path_length=step_len, active=live, collision_human=collision_human,
            collision_obstacle=collision_obstacle,
        )

    def _fused_step(self):
        """The behaviour's one-call step (`OrcaHumans.fused_step`) when this world can use it: the kinematic
        robot (`_move_robot` not overridden by a physics backend) and no env with a map; else None, and `step`
        runs its parts."""
        if type(self)._move_robot is not World._move_robot or self.any_map:
            return None
        return getattr(self.humans, "fused_step", None)

    def _move_robot(self, control: np.ndarray, new_human_pos: np.ndarray, new_human_active: np.ndarray):
        """The robot's next pose (B, 3) under `control` (B, 2), and per-env contact flags (B,) bool.

        The kinematic world integrates the exact arc and reports no contacts (collisions are then decided by centre
        distance). A physics backend overrides this: it drives the robot and returns the pose read from the
        simulation and whether a robot–pedestrian contact happened, which then is the collision event.
        """
        out = np.empty_like(self.robot_pose)
        arc_batch(self.robot_pose, control, self.config.world.dt, out)
        return out, _NO_CONTACT

    def _obstacle_contact(self, new_pose: np.ndarray) -> np.ndarray:
        """Per-env (B,) bool: the robot's disc (`RobotConfig.radius`) at `new_pose` (B, 3) overlaps an edge of
        its env's map (`crowdzoo.core.geometry.disc_hits_edges`; False without a map or without the robot). A
        physics backend may override it with its robot–obstacle contacts."""
        if not self.any_map or not self.robot_present:
            return np.zeros(self.num_envs, bool)
        return disc_hits_edges(np.ascontiguousarray(new_pose[:, :2]), float(self.config.robot.radius),
                               self.edges, self.edge_mask)

    # ------------------------------------------------------------------ queries
    def min_human_distance(self) -> np.ndarray:
        """Smallest centre distance from the robot to an active pedestrian (m), inf if none. Shape: (B,)."""
        out = np.empty(self.num_envs)
        if not self.robot_present:
            out[:] = np.inf
            return out
        _min_distance_batch(self.robot_pose, self.human_pos, self.human_active, out)
        return out

    def robot_velocity(self) -> np.ndarray:
        """World-frame robot velocity v·(cos θ, sin θ). Shape: (B, 2), m/s."""
        v = self.robot_control[:, 0]
        th = self.robot_pose[:, 2]
        out = np.empty((self.num_envs, 2))
        np.multiply(v, np.cos(th), out=out[:, 0])
        np.multiply(v, np.sin(th), out=out[:, 1])
        return out

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """The robot observations (B, D) float32 and the observed pedestrian indices (B, K), -1 = padding."""
        # `build_observation` without its argument conversions: the state arrays are C-contiguous float64 / bool
        # by construction (`_allocate`).
        K = self.config.world.max_humans_observed
        S = self.scan_beams
        out = np.zeros((self.num_envs, observation_dim(K, S)), dtype=np.float32)
        index = np.full((self.num_envs, K), -1, dtype=np.int64)
        _observe_kernel(self.robot_pose, self.robot_control, self.robot_goal, self.human_pos, self.human_vel,
                        self.human_active, float(self.config.world.observation_radius) ** 2, out, index)
        if S:
            out[:, ROBOT_DIM + (HUMAN_DIM + 1) * K:] = self.range_scan()
        return out, index

    def range_scan(self) -> np.ndarray:
        """The robot's range scan of `WorldConfig.scan_beams` beams to r_obs (`crowdzoo.core.geometry.range_scan`,
        beam k at 2πk/S from the heading): (B, S) m, r_obs everywhere for an env without a map."""
        cfg = self.config.world
        return range_scan(np.ascontiguousarray(self.robot_pose[:, :2]), np.ascontiguousarray(self.robot_pose[:, 2]),
                          self.edges, self.edge_mask, int(cfg.scan_beams), float(cfg.observation_radius))

    def robot_waypoints(self, frame: str = "world") -> np.ndarray:
        """Where the robot's roadmap route heads now: (B, 2) m, in the world frame or (``frame="robot"``) the
        robot frame (x forward, as the observation's goal).

        On a map: RVO2's roadmap rule (`crowdzoo.core.roadmap.next_waypoints`) on the map's roadmap for the robot
        (inflation `RobotConfig.radius` + `WorldConfig.roadmap_margin`): the goal when the robot sees it, else
        the visible node on the shortest route. Without a map: the goal. This is the route the pedestrians
        follow on their own roadmap; the robot's ORCA baseline reads it (the route is map knowledge beyond the
        scan, as ORCA baselines have the full state).
        """
        if frame not in ("world", "robot"):
            raise ValueError(f"frame must be 'world' or 'robot', got {frame!r}")
        out = self.robot_goal.copy()
        infl = float(self.config.robot.radius + self.config.world.roadmap_margin)
        for b in np.flatnonzero(self.has_map).tolist():
            if self._robot_route[b] is None:
                rm = self._map_data[b].roadmap(infl)
                goal = np.ascontiguousarray(self.robot_goal[b : b + 1])
                self._robot_route[b] = (rm, goal, np.ascontiguousarray(rm.distances_to(goal)))
            rm, goal, dist = self._robot_route[b]
            out[b] = next_waypoints(np.ascontiguousarray(self.robot_pose[b : b + 1, :2]), np.zeros(1, np.int64),
                                    goal, rm.nodes, dist, rm.edges, rm.inflation)[0]
        if frame == "robot":
            d = out - self.robot_pose[:, :2]
            c, s_ = np.cos(self.robot_pose[:, 2]), np.sin(self.robot_pose[:, 2])
            out = np.stack([c * d[:, 0] + s_ * d[:, 1], -s_ * d[:, 0] + c * d[:, 1]], axis=1)
        return out


@njit(cache=True)
def _min_distance(pose, hpos, active):
    best = np.inf
    for n in range(active.shape[0]):
        if active[n]:
            dx = hpos[n, 0] - pose[0]
            dy = hpos[n, 1] - pose[1]
            d = math.sqrt(dx * dx + dy * dy)
            if d < best:
                best = d
    return best


@njit(cache=True)
def _min_distance_batch(pose, hpos, active, out):
    for b in range(pose.shape[0]):
        out[b] = _min_distance(pose[b], hpos[b], active[b])


@njit(cache=True)
def _advance(pose, control_state, goal, hpos, hvel, hactive, t, max_steps, done, control, new_pose, contact,
             use_contact, new_pos, new_vel, new_active, dt, dc, goal_r, robot_present,
             collision, goal_hit, timeout, min_d, progress, step_len, obstacle_hit, coll_human, coll_obstacle):
    """Move every live env by one step in place and record its events (see `World.step`); without the robot
    (`robot_present` False) only the time limit ends an env and min_d is inf. `obstacle_hit` (B,) bool: the
    robot's disc overlaps an obstacle edge after the move (a collision too)."""
    B, N = hactive.shape
    for b in range(B):
        if done[b]:
            min_d[b] = _min_distance(pose[b], hpos[b], hactive[b]) if robot_present else np.inf
            continue
        nxt = new_pose[b]
        gx0 = goal[b, 0] - pose[b, 0]
        gy0 = goal[b, 1] - pose[b, 1]
        gx1 = goal[b, 0] - nxt[0]
        gy1 = goal[b, 1] - nxt[1]
        d1 = math.sqrt(gx1 * gx1 + gy1 * gy1)
        progress[b] = math.sqrt(gx0 * gx0 + gy0 * gy0) - d1
        sx = nxt[0] - pose[b, 0]
        sy = nxt[1] - pose[b, 1]
        step_len[b] = math.sqrt(sx * sx + sy * sy)
        pose[b, 0] = nxt[0]
        pose[b, 1] = nxt[1]
        pose[b, 2] = nxt[2]
        control_state[b, 0] = control[b, 0]
        control_state[b, 1] = control[b, 1]
        for n in range(N):
            hpos[b, n, 0] = new_pos[b, n, 0]
            hpos[b, n, 1] = new_pos[b, n, 1]
            hvel[b, n, 0] = new_vel[b, n, 0]
            hvel[b, n, 1] = new_vel[b, n, 1]
            hactive[b, n] = new_active[b, n]
        t[b] += 1
        if not robot_present:
            min_d[b] = np.inf
            timeout[b] = t[b] >= max_steps[b]
            done[b] = timeout[b]
            continue
        m = _min_distance(pose[b], hpos[b], hactive[b])
        min_d[b] = m
        hit_human = contact[b] if use_contact else m < dc
        if hit_human or obstacle_hit[b]:
            collision[b] = True
            coll_human[b] = hit_human
            coll_obstacle[b] = obstacle_hit[b]
        elif d1 < goal_r:
            goal_hit[b] = True
        elif t[b] >= max_steps[b]:
            timeout[b] = True
        done[b] = collision[b] or goal_hit[b] or timeout[b]

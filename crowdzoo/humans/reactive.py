"""ORCA pedestrians (the *online* setting): they react to each other and to the robot.

Each pedestrian enters the scene when and where its track starts (for recorded data: when the recording brings
it in), then walks with ORCA (`crowdzoo.humans.orca`) towards its destination, the last position of its track,
at its preferred speed (the track's mean speed). It leaves the scene on arriving within
`OrcaConfig.goal_tolerance` of the destination.

Why the destination and not the recorded path as waypoints: ORCA pedestrians that must stay on a recorded path
cannot give way, which is what the online setting is meant to measure; a destination keeps the recorded flow
(entry point, direction, speed) while letting every pedestrian react. This is also how CrowdNav-style
simulators drive ORCA humans.

**The robot.** Pedestrians see the robot as one more ORCA agent with its current velocity and radius. The robot
does not run ORCA itself, so its own ORCA velocity is discarded; pedestrians keep ORCA's reciprocal share and
take half the responsibility for avoiding it, as CrowdNav's ORCA humans do. A robot that does not give way can
therefore still be hit: avoiding pedestrians is the robot's job. In a world made with ``robot_present=False``
(`crowdzoo.core.world.World`) the robot is no ORCA agent at all: the same crowd as if no robot were there.

Maximum speed: `OrcaConfig.max_speed` for synthetic crowds, `OrcaConfig.eth_ucy_max_speed` (HiCrowd: 1.75 m/s)
for ETH-UCY.

**Maps.** In an env with a map (`crowdzoo.core.world.World.has_map`) ORCA also avoids the static obstacles
(RVO2's obstacle ORCA lines, time horizon `OrcaConfig.time_horizon_obst`; RVO2's processed obstacles built once
per map, `crowdzoo.humans.obstacles.build_obstacles`, and packed per env at reset into ``OrcaHumans.obstacles``),
and since ORCA is local, each
pedestrian follows a global route: its preferred velocity points at its next roadmap waypoint (RVO2's
``examples/Roadmap.cpp`` rule, `crowdzoo.core.roadmap.next_waypoints`: the destination when it sees it, else
the visible roadmap node on the shortest route), at its preferred speed; only the last leg, to the destination
itself, slows down to arrive within a step as in open space. The roadmap is the map's for inflation human
radius + `WorldConfig.roadmap_margin`, built once per map (`crowdzoo.core.world.map_data`), with each
pedestrian's route lengths computed at reset. A batch in which no env has a map runs the obstacle-free fused
step, unchanged; envs without a map in a batch that has some head straight for their destinations as before,
bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from crowdzoo.core.world import _advance

from crowdzoo.config import DEFAULT, OrcaConfig
from crowdzoo.core.robot import arc_batch, clip_limits
from crowdzoo.core.roadmap import next_waypoints_batch
from crowdzoo.humans.obstacles import build_obstacles, pack_obstacles
from crowdzoo.humans.orca import _orca_batch_unchecked, orca_step


class OrcaHumans:
    """The `HumanBehaviour` that drives pedestrians with ORCA towards their recorded destinations."""

    name = "orca"

    def __init__(self, orca: OrcaConfig = DEFAULT.orca):
        self.orca = orca
        self.entry = np.zeros((1, 0), np.int64)
        self.max_speed = np.zeros((1, 0))
        self.obstacles = None
        """The envs' maps for ORCA (`crowdzoo.humans.obstacles.pack_obstacles`), None while no env has one."""

    def _ensure(self, world) -> None:
        if self.entry.shape != (world.num_envs, world.N):
            entry = np.full((world.num_envs, world.N), -1, np.int64)
            speed = np.zeros((world.num_envs, world.N))
            n = min(self.entry.shape[1], world.N)
            if self.entry.shape[0] == world.num_envs:
                entry[:, :n] = self.entry[:, :n]
                speed[:, :n] = self.max_speed[:, :n]
            self.entry, self.max_speed = entry, speed

    def _reset_routes(self, world, env_ids: np.ndarray) -> None:
        """Each env's roadmap and its pedestrians' route lengths (padded to every env's; see `_waypoints`)."""
        B, N = world.num_envs, world.N
        routes = getattr(self, "_routes", None)
        if routes is None or len(routes) != B:
            routes = self._routes = [None] * B
        infl = float(world.config.world.human_radius + world.config.world.roadmap_margin)
        for b in np.asarray(env_ids).tolist():
            data = world.map_data(b)
            if data is None:
                routes[b] = None
            else:
                rm = data.roadmap(infl)
                routes[b] = (rm, np.ascontiguousarray(rm.distances_to(world.human_goal[b])))
        self._route_key = None  # repack on the next step
        if getattr(world, "any_map", False):
            self.obstacles = pack_obstacles([
                None if world.map_data(b) is None else world.map_data(b).cached("rvo2_obstacles", build_obstacles)
                for b in range(B)])
        else:
            self.obstacles = None

    def _waypoints(self, world) -> np.ndarray:
        """Where each pedestrian heads this step: (B, N, 2) m (`next_waypoints_batch` over the envs' maps)."""
        B, N = world.num_envs, world.N
        key = (B, N, world.edges.shape[1])
        if self._route_key != key:
            routes = self._routes
            J = max((r[0].num_nodes for r in routes if r is not None), default=0)
            nodes = np.zeros((B, J, 2))
            count = np.zeros(B, np.int64)
            dist = np.full((B, N, J), np.inf)
            infl = np.ones(B)
            for b, r in enumerate(routes):
                if r is not None:
                    rm, d = r
                    nodes[b, : rm.num_nodes] = rm.nodes
                    count[b] = rm.num_nodes
                    dist[b, : d.shape[0], : rm.num_nodes] = d
                    infl[b] = rm.inflation
            self._packed_routes = (None, nodes, count, dist, infl)
            self._route_key = key
        _, nodes, count, dist, infl = self._packed_routes
        # only the pedestrians in the scene (each agent's waypoint depends on its own row alone): they are packed
        # first, the absent ones keep their destination (ORCA leaves them out)
        act = world.human_active
        out = world.human_goal.copy()
        M = int(act.sum(axis=1).max()) if N else 0
        if M == 0:
            return out
        order = np.ascontiguousarray(np.argsort(~act, axis=1, kind="stable")[:, :M])
        pos = np.ascontiguousarray(np.take_along_axis(world.human_pos, order[..., None], axis=1))
        wp = next_waypoints_batch(pos, order, world.human_goal, nodes, count, dist, world.edges, world.edge_mask,
                                  infl)
        keep = np.take_along_axis(act, order, axis=1)
        rows = np.broadcast_to(np.arange(B)[:, None], order.shape)
        out[rows[keep], order[keep]] = wp[keep]
        return out

    def reset(self, world, env_ids: np.ndarray) -> None:
        self._ensure(world)
        for b in env_ids:
            ep = world.episodes[b]
            ever = world.track_active[b].any(axis=0)
            self.entry[b] = np.where(ever, np.argmax(world.track_active[b], axis=0), -1)
            vmax = self.orca.eth_ucy_max_speed if ep.dataset == "eth_ucy" else self.orca.max_speed
            self.max_speed[b] = vmax
        world.human_pos[env_ids] = world.track_pos[env_ids, 0]
        world.human_vel[env_ids] = world.track_vel[env_ids, 0]
        world.human_active[env_ids] = world.track_active[env_ids, 0]
        self._reset_routes(world, env_ids)

    def step(self, world, pref_override, override):
        cfg = world.config
        dt = cfg.world.dt
        B, N = world.num_envs, world.N
        has_override = override is not None and pref_override is not None
        all_pos = np.empty((B, N + 1, 2))
        all_vel = np.empty((B, N + 1, 2))
        all_pref = np.empty((B, N + 1, 2))
        radius = np.empty((B, N + 1))
        vmax = np.empty((B, N + 1))
        mask = np.empty((B, N + 1), bool)
        on_map = self.obstacles is not None
        targets = self._waypoints(world) if on_map else world.human_goal
        pref_o = pref_override if has_override else np.zeros((B, N, 2))
        over = override if has_override else np.zeros((B, N), bool)
        _prepare(
            world.human_pos, world.human_vel, targets, world.human_pref_speed, world.human_active,
            world.robot_pose, world.robot_control, self.max_speed, world.human_radius, pref_o, over,
            dt, cfg.robot.radius, cfg.robot.v_max, world.robot_present,
            all_pos, all_vel, all_pref, radius, vmax, mask,
        )
        if on_map:
            _full_speed_legs(world.human_pos, targets, world.human_goal, world.human_pref_speed, over, all_pref)
        new_vel = orca_step(
            all_pos, all_vel, all_pref, radius, vmax,
            dt=dt, neighbor_dist=self.orca.neighbor_dist, max_neighbors=self.orca.max_neighbors,
            time_horizon=self.orca.time_horizon, mask=mask,
            obstacles=self.obstacles if on_map else None,
            time_horizon_obst=self.orca.time_horizon_obst if on_map else None,
        )
        new_pos = np.empty((B, N, 2))
        out_vel = np.empty((B, N, 2))
        new_active = np.empty((B, N), bool)
        _finish(
            world.human_pos, world.human_active, world.human_goal, new_vel, self.entry,
            world.track_pos, world.track_vel, world.t, dt, self.orca.goal_tolerance ** 2,
            new_pos, out_vel, new_active,
        )
        return new_pos, out_vel, new_active

    def fused_params(self, world) -> np.ndarray:
        """The scalars of `fused_step` as one float64 array (cached per config: one argument to dispatch)."""
        key = (world.config, self.orca)
        if getattr(self, "_params_key", None) != key:
            cfg, o = world.config, self.orca
            r = cfg.robot
            nan = math.nan
            self._params = np.array([
                r.v_min, r.v_max, r.omega_max,
                nan if r.max_accel is None else r.max_accel * cfg.world.dt,
                nan if r.max_yaw_accel is None else r.max_yaw_accel * cfg.world.dt,
                cfg.world.dt, r.radius, r.v_max, o.neighbor_dist, float(o.max_neighbors), o.time_horizon,
                o.goal_tolerance ** 2, cfg.world.collision_distance, cfg.world.goal_radius,
                1.0 if r.accel_limited else 0.0,
            ], np.float64)
            self._params_key = key
        return self._params

    def fused_step(self, world, action, pref_override, override, ev_bool, ev_float) -> int:
        """The whole `World.step` of the kinematic world in one compiled call: clip the action, ORCA, integrate,
        move the robot and record the events (into ev_bool (3, B): collision, goal, timeout; ev_float (3, B):
        min distance, progress, path length). The same operations, in the same order, as `step` followed by
        the world's own steps, so the results are bit for bit those of the unfused path. Returns 0, or before
        changing anything 1 for a non-finite action, 2 for a non-finite pedestrian action that applies."""
        has_override = override is not None and pref_override is not None
        if has_override:
            B, N = world.num_envs, world.N
            pref_override = np.ascontiguousarray(pref_override, dtype=np.float64)
            override = np.ascontiguousarray(override, dtype=np.bool_)
            if pref_override.shape != (B, N, 2):
                raise ValueError(f"human_pref must have shape ({B}, {N}, 2), got {pref_override.shape}")
            if override.shape != (B, N):
                raise ValueError(f"human_override must have shape ({B}, {N}), got {override.shape}")
        else:
            pref_override, override = _NO_PREF, _NO_OVERRIDE
        return _fused_step(
            action, self.fused_params(world), pref_override, override, has_override, world.robot_present,
            world.robot_pose, world.robot_control, world.robot_goal, world.human_pos, world.human_vel,
            world.human_goal, world.human_pref_speed, world.human_active, world.human_radius, self.max_speed,
            self.entry, world.track_pos, world.track_vel, world.t, world.max_steps, world.done, ev_bool, ev_float,
        )


_NO_PREF = np.zeros((1, 1, 2))
_NO_OVERRIDE = np.zeros((1, 1), np.bool_)


@njit(cache=True)
def _fused_step(action, params, pref_override, override, has_override, robot_present, pose, control_state, goal,
                hpos, hvel, hgoal, hpref_speed, hactive, hradius, max_speed, entry, track_pos, track_vel, t,
                max_steps, done, ev_bool, ev_float):
    B, N = hactive.shape
    for b in range(B):
        if not (math.isfinite(action[b, 0]) and math.isfinite(action[b, 1])):
            return 1
    if has_override:
        for b in range(B):
            for n in range(N):
                if override[b, n] and hactive[b, n] and not (
                        math.isfinite(pref_override[b, n, 0]) and math.isfinite(pref_override[b, n, 1])):
                    return 2
    dt = params[5]
    control = np.empty((B, 2))
    for b in range(B):
        if robot_present:
            v, w = clip_limits(action[b, 0], action[b, 1], control_state[b, 0], control_state[b, 1], params[0],
                               params[1], params[2], params[3], params[4], params[14] != 0.0)
            control[b, 0] = v
            control[b, 1] = w
        else:
            control[b, 0] = 0.0
            control[b, 1] = 0.0
    all_pos = np.empty((B, N + 1, 2))
    all_vel = np.empty((B, N + 1, 2))
    all_pref = np.empty((B, N + 1, 2))
    radius = np.empty((B, N + 1))
    vmax = np.empty((B, N + 1))
    mask = np.empty((B, N + 1), np.bool_)
    if has_override:
        _prepare(hpos, hvel, hgoal, hpref_speed, hactive, pose, control_state, max_speed, hradius, pref_override,
                 override, dt, params[6], params[7], robot_present, all_pos, all_vel, all_pref, radius, vmax, mask)
    else:
        _prepare(hpos, hvel, hgoal, hpref_speed, hactive, pose, control_state, max_speed, hradius,
                 np.zeros((B, N, 2)), np.zeros((B, N), np.bool_), dt, params[6], params[7], robot_present,
                 all_pos, all_vel, all_pref, radius, vmax, mask)
    orca_vel = np.empty((B, N + 1, 2))
    _orca_batch_unchecked(all_pos, all_vel, all_pref, radius, 0.0, vmax, 0.0, mask, True, dt, params[8],
                          int(params[9]), params[10], orca_vel)
    new_pos = np.empty((B, N, 2))
    new_vel = np.empty((B, N, 2))
    new_active = np.empty((B, N), np.bool_)
    _finish(hpos, hactive, hgoal, orca_vel, entry, track_pos, track_vel, t, dt, params[11], new_pos, new_vel,
            new_active)
    new_pose = np.empty((B, 3))
    arc_batch(pose, control, dt, new_pose)
    _advance(pose, control_state, goal, hpos, hvel, hactive, t, max_steps, done, control, new_pose, ev_bool[0],
             False, new_pos, new_vel, new_active, dt, params[12], params[13], robot_present, ev_bool[0],
             ev_bool[1], ev_bool[2], ev_float[0], ev_float[1], ev_float[2], np.zeros(B, np.bool_), ev_bool[3],
             ev_bool[4])
    return 0


@njit(cache=True)
def _prepare(pos, vel, goal, pref_speed, active, robot_pose, robot_control, max_speed, human_radius, pref_override,
             override, dt, robot_radius, robot_vmax, robot_present, all_pos, all_vel, all_pref, radius, vmax, mask):
    """ORCA inputs: the pedestrians (preferred velocity towards the destination, or the action given) and the
    robot as agent N with its current velocity (masked out, nobody's neighbour, when not `robot_present`)."""
    B, N = active.shape
    for b in range(B):
        for n in range(N):
            all_pos[b, n, 0] = pos[b, n, 0]
            all_pos[b, n, 1] = pos[b, n, 1]
            all_vel[b, n, 0] = vel[b, n, 0]
            all_vel[b, n, 1] = vel[b, n, 1]
            if override[b, n]:
                all_pref[b, n, 0] = pref_override[b, n, 0]
                all_pref[b, n, 1] = pref_override[b, n, 1]
            else:
                gx = goal[b, n, 0] - pos[b, n, 0]
                gy = goal[b, n, 1] - pos[b, n, 1]
                d = math.sqrt(gx * gx + gy * gy)
                s = 0.0
                if d > 0.0:
                    s = min(pref_speed[b, n], d / dt) / d
                all_pref[b, n, 0] = gx * s
                all_pref[b, n, 1] = gy * s
            radius[b, n] = human_radius[b, n]
            vmax[b, n] = max_speed[b, n]
            mask[b, n] = active[b, n]
        th = robot_pose[b, 2]
        v = robot_control[b, 0]
        all_pos[b, N, 0] = robot_pose[b, 0]
        all_pos[b, N, 1] = robot_pose[b, 1]
        all_vel[b, N, 0] = v * math.cos(th)
        all_vel[b, N, 1] = v * math.sin(th)
        all_pref[b, N, 0] = all_vel[b, N, 0]
        all_pref[b, N, 1] = all_vel[b, N, 1]
        radius[b, N] = robot_radius
        vmax[b, N] = robot_vmax
        mask[b, N] = robot_present


@njit(cache=True)
def _full_speed_legs(pos, targets, goal, pref_speed, override, all_pref):
    """Preferred velocities (B, N+1, 2) towards a roadmap node (a target that is not the destination) at the full
    preferred speed: only the last leg slows down to arrive within a step (`_prepare`)."""
    B, N = override.shape
    for b in range(B):
        for n in range(N):
            if override[b, n] or (targets[b, n, 0] == goal[b, n, 0] and targets[b, n, 1] == goal[b, n, 1]):
                continue
            dx = targets[b, n, 0] - pos[b, n, 0]
            dy = targets[b, n, 1] - pos[b, n, 1]
            d = math.sqrt(dx * dx + dy * dy)
            if d > 0.0:
                all_pref[b, n, 0] = dx * pref_speed[b, n] / d
                all_pref[b, n, 1] = dy * pref_speed[b, n] / d


@njit(cache=True)
def _finish(pos, active, goal, orca_vel, entry, track_pos, track_vel, t, dt, tol2, new_pos, new_vel, new_active):
    """Integrate, let arrivals leave, and bring in pedestrians whose tracks start at the next step."""
    B, N = active.shape
    T = track_pos.shape[1]
    for b in range(B):
        t1 = min(t[b] + 1, T - 1)
        for n in range(N):
            if active[b, n]:
                vx = orca_vel[b, n, 0]
                vy = orca_vel[b, n, 1]
                px = pos[b, n, 0] + vx * dt
                py = pos[b, n, 1] + vy * dt
                gx = goal[b, n, 0] - px
                gy = goal[b, n, 1] - py
                on = gx * gx + gy * gy >= tol2
            else:
                vx = 0.0
                vy = 0.0
                px = pos[b, n, 0]
                py = pos[b, n, 1]
                on = False
            if entry[b, n] == t1:
                px = track_pos[b, t1, n, 0]
                py = track_pos[b, t1, n, 1]
                vx = track_vel[b, t1, n, 0]
                vy = track_vel[b, t1, n, 1]
                on = True
            new_pos[b, n, 0] = px
            new_pos[b, n, 1] = py
            new_vel[b, n, 0] = vx
            new_vel[b, n, 1] = vy
            new_active[b, n] = on

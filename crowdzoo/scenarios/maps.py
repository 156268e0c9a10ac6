"""Map scenarios: a corridor, a doorway between two rooms, a four-way junction and a furnished room.

    from crowdzoo.scenarios.maps import MAP_SCENARIOS, MapEpisodes
    test = MapEpisodes("doorway", "test")      # 500 episodes, generated on access
    ep = test[17]                              # ep.obstacles: the map; ep.name == "doorway/test/0017"

Each scenario is a frozen dataclass of its parameters (m, s, m/s) with two methods: `layout(rng)` draws the map
(obstacles in RVO2's ``addObstacle`` convention, `crowdzoo.core.geometry.as_polygons`), the robot's start and goal
and the entrances; `pedestrians(rng, layout, time_limit)` draws each pedestrian's start, goal, preferred speed and
entry time. `generate_episode` turns a draw into an `Episode` like the synthetic dataset's:

- ``corridor`` (`Corridor`): a 20 m corridor 3–4 m wide (two thin walls), groups entering at both ends and
  walking to the far end; the robot travels along it, either way.
- ``doorway`` (`Doorway`): two 8 m × 8 m rooms joined by a 1.0–1.2 m door, each with an opening in its far wall;
  people walk from one opening to the other (through the door), both ways; the robot starts in one room and its
  goal is in the other.
- ``junction`` (`Junction`): two 3–4 m corridors crossing (four arms of 10 m between four solid blocks); groups
  walk from one arm's end to another's, straight on or turning; the robot goes from one arm to another.
- ``room`` (`Room`): a closed 12 m × 12 m room with 3–6 tables and pillars (random convex polygons), and
  pedestrians crossing it as in CrowdNav's circle crossing (Chen et al., "Crowd-robot interaction", ICRA 2019)
  among CrowdNav-HEIGHT's random obstacles (Liu et al., "HEIGHT", 2024): each walks from near the wall to near the
  opposite wall; some are there at t = 0, the others enter over the episode where they start.

Pedestrians spawn in groups (of `MapFlows.group_size`) at randomized intervals from `MapFlows.preroll` seconds
before t = 0, so the map is already populated when the robot starts; each draws its speed from 0.9 ± 0.05 m/s,
the synthetic dataset's. Its track in the episode is its *nominal route*: the shortest roadmap path
(`crowdzoo.core.roadmap`, inflation human radius + `margin`) from its start to its goal, walked at its preferred
speed from its entry time, ignoring everyone else. The online (ORCA) setting reads only where and when a track
starts, the goal and the speed; the nominal route is no recorded behaviour. The offline (replay) setting plays
tracks recorded from the ORCA-with-obstacles crowd without the robot instead (`record_tracks`,
`RecordedMapEpisodes`, the set ``crowdzoo.scenarios.get_episodes(name, split)`` returns for both settings).

Checks (a failed draw is redrawn, as in the synthetic dataset): every start and goal lies outside the obstacles
by its agent's inflation (`check_clear`), every goal is reachable on its agent's roadmap, and the robot does not
start within d_c of a pedestrian. The time limit is ``WorldConfig.timeout_factor`` (3×) the robot's shortest
route time at v_max (the straight line is no bound through a door); the robot faces its route's first waypoint.

Sets: 3,000 training, 500 validation and 500 test episodes per scenario. Episode i of a split comes from
``SeedSequence([base_seed, split_id, i])`` with the split ids of the synthetic dataset and a base seed of its
own per scenario, so splits (and scenarios) never share a seed.
"""

from __future__ import annotations

import hashlib
import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from crowdzoo.cache import cache_root, code_key, load_npz, prune, save_npz
from crowdzoo.config import DEFAULT, Config
from crowdzoo.core.episode import Episode, finite_difference_velocities
from crowdzoo.core.geometry import as_polygons, check_clear, obstacle_at, rectangle
from crowdzoo.core.roadmap import Roadmap
from crowdzoo.scenarios.lazy import LazyEpisodes

SPLITS = {"train": (0, 3000), "val": (2, 500), "test": (1, 500)}
"""split -> (split id used in the seed, number of episodes): the synthetic dataset's ids and sizes."""

WALL = 0.2
"""Thickness (m) of the thin rectangular walls."""


class Entrance(NamedTuple):
    """Where pedestrians enter or leave: the midpoint (2,) m of an opening, its inward unit normal (2,) and the
    half-width (m) over which starts and goals are spread along it."""

    centre: np.ndarray
    inward: np.ndarray
    half_width: float


class Layout(NamedTuple):
    """A drawn map: obstacles (RVO2 convention), the robot's start and goal (2,) m, and the entrances."""

    obstacles: tuple[np.ndarray, ...]
    robot_start: np.ndarray
    robot_goal: np.ndarray
    entrances: tuple[Entrance, ...] = ()


class Pedestrians(NamedTuple):
    """Drawn pedestrians: starts (N, 2) m, goals (N, 2) m, preferred speeds (N,) m/s, entry times (N,) s."""

    starts: np.ndarray
    goals: np.ndarray
    speeds: np.ndarray
    entry: np.ndarray


@dataclass(frozen=True)
class MapFlows:
    """How pedestrians arrive (m, s, m/s); the defaults are the synthetic dataset's where they apply."""

    group_size: tuple[int, int] = (1, 4)
    """Inclusive range of the group size."""
    spawn_interval: tuple[float, float] = (3.0, 6.0)
    """Time between group spawns, uniform (s)."""
    speed: tuple[float, float] = (0.85, 0.95)
    """Walking speed, uniform (m/s). HiCrowd's synthetic flows: 0.9 ± 0.05 m/s."""
    group_spread: float = 1.0
    """Members are placed within this radius (m) of the group centre."""
    member_spacing: float = 0.6
    """Minimum distance (m) between members of a group at spawn."""
    preroll: float = 15.0
    """Spawning starts this long (s) before the robot does."""


# ----------------------------------------------------------------------------------------------- helpers


def _group_offsets(rng: np.random.Generator, n: int, spread: float, spacing: float) -> np.ndarray:
    pts: list[np.ndarray] = []
    while len(pts) < n:
        r = spread * math.sqrt(rng.uniform())
        a = rng.uniform(-math.pi, math.pi)
        p = np.array([r * math.cos(a), r * math.sin(a)])
        if all(math.hypot(*(p - q)) >= spacing for q in pts):
            pts.append(p)
    return np.array(pts)


def _lateral(e: Entrance) -> np.ndarray:
    return np.array([-e.inward[1], e.inward[0]])


def _clear_point(rng, sample, obstacles, clearance, tries: int = 200) -> np.ndarray:
    """A point from `sample(rng)` clear of the obstacles (checked by `as_polygons`) by `clearance` (m); the last
    draw after `tries` (the episode's checks then reject it)."""
    for _ in range(tries):
        p = np.asarray(sample(rng), dtype=np.float64)
        if obstacle_at(p[None], obstacles, clearance, validate=False)[0] < 0:
            return p
    return p


def _flows(rng: np.random.Generator, layout: Layout, time_limit: float, flows: MapFlows, exits) -> Pedestrians:
    """Groups spawned at the entrances from -preroll to the time limit; `exits(rng, i)` picks a group's exit.

    Members queue behind the entrance (outside the map) and each walks to its own point of the exit opening.
    """
    starts, goals, speeds, entry = [], [], [], []
    E = layout.entrances
    t = -flows.preroll + rng.uniform(0.0, flows.spawn_interval[1])
    while t <= time_limit:
        i = int(rng.integers(len(E)))
        j = int(exits(rng, i))
        ei, ej = E[i], E[j]
        n = int(rng.integers(flows.group_size[0], flows.group_size[1] + 1))
        lat = rng.uniform(-ei.half_width, ei.half_width)
        offsets = _group_offsets(rng, n, flows.group_spread, flows.member_spacing)
        for off in offsets:
            along = float(np.clip(lat + off[0], -ei.half_width, ei.half_width))
            starts.append(ei.centre + along * _lateral(ei) - abs(off[1]) * ei.inward)
            goals.append(ej.centre + rng.uniform(-ej.half_width, ej.half_width) * _lateral(ej))
            speeds.append(rng.uniform(*flows.speed))
            entry.append(t)
        t += rng.uniform(*flows.spawn_interval)
    return Pedestrians(np.array(starts).reshape(-1, 2), np.array(goals).reshape(-1, 2), np.array(speeds),
                       np.array(entry))


def _other(rng: np.random.Generator, i: int, n: int) -> int:
    j = int(rng.integers(n - 1))
    return j + (j >= i)


# ----------------------------------------------------------------------------------------------- scenarios


@dataclass(frozen=True)
class Corridor:
    """A straight corridor along x, open at both ends, with groups entering at both ends (two opposing flows)."""

    length: float = 20.0
    """Corridor length (m): the walls run over |x| ≤ length / 2."""
    width: tuple[float, float] = (3.0, 4.0)
    """Clear width between the walls (m), uniform."""
    robot_end_offset: tuple[float, float] = (1.0, 2.0)
    """The robot starts and ends this far (m) inside the corridor's ends, uniform."""
    wall_clearance: float = 0.6
    """Robot start and goal keep this far (m) from the walls across the corridor."""
    flows: MapFlows = MapFlows(preroll=25.0)
    base_seed: int = 20261001

    def layout(self, rng: np.random.Generator) -> Layout:
        L = self.length / 2
        h = rng.uniform(*self.width) / 2
        walls = (rectangle(-L, -h - WALL, L, -h), rectangle(-L, h, L, h + WALL))
        side = 1.0 if rng.integers(2) else -1.0  # the robot travels towards +x or -x
        y_max = h - self.wall_clearance
        start = np.array([-side * (L - rng.uniform(*self.robot_end_offset)), rng.uniform(-y_max, y_max)])
        goal = np.array([side * (L - rng.uniform(*self.robot_end_offset)), rng.uniform(-y_max, y_max)])
        hw = h - 0.5
        ends = (Entrance(np.array([-L, 0.0]), np.array([1.0, 0.0]), hw),
                Entrance(np.array([L, 0.0]), np.array([-1.0, 0.0]), hw))
        return Layout(walls, start, goal, ends)

    def pedestrians(self, rng: np.random.Generator, layout: Layout, time_limit: float) -> Pedestrians:
        return _flows(rng, layout, time_limit, self.flows, lambda rng, i: 1 - i)


@dataclass(frozen=True)
class Doorway:
    """Two square rooms side by side (x < 0 and x > 0), a door in the wall between them and an opening in each
    far wall; pedestrians walk from one far opening to the other, both ways, through the door."""

    room: float = 8.0
    """Side of each room (m): the rooms span x ∈ [-room, 0] and [0, room], |y| ≤ room / 2."""
    door: tuple[float, float] = (1.0, 1.2)
    """Door width (m), uniform."""
    door_offset: float = 2.0
    """The door's centre is uniform in |y| ≤ this (m)."""
    opening: float = 2.0
    """Width (m) of the opening in each far wall, centred at y = 0."""
    robot_region: tuple[float, float] = (2.0, 6.5)
    """The robot's start and goal lie this far (m, uniform) from the door wall, in different rooms."""
    wall_clearance: float = 0.6
    """Robot start and goal keep this far (m) from the walls."""
    flows: MapFlows = MapFlows(group_size=(1, 3), spawn_interval=(4.0, 8.0), preroll=20.0)
    base_seed: int = 20261002

    def layout(self, rng: np.random.Generator) -> Layout:
        S, H, t = self.room, self.room / 2, WALL / 2
        d = rng.uniform(*self.door)
        yd = rng.uniform(-self.door_offset, self.door_offset)
        o = self.opening / 2
        walls = as_polygons((
            rectangle(-S, -H - WALL, S, -H),  # bottom
            rectangle(-S, H, S, H + WALL),  # top
            rectangle(-S - WALL, -H, -S, -o), rectangle(-S - WALL, o, -S, H),  # left far wall, its opening
            rectangle(S, -H, S + WALL, -o), rectangle(S, o, S + WALL, H),  # right far wall
            rectangle(-t, -H, t, yd - d / 2), rectangle(-t, yd + d / 2, t, H),  # the door wall
        ))
        side = 1.0 if rng.integers(2) else -1.0
        c = self.wall_clearance

        def point(sgn):
            return lambda rng: np.array([sgn * rng.uniform(*self.robot_region), rng.uniform(-H + c, H - c)])

        start = _clear_point(rng, point(-side), walls, c)
        goal = _clear_point(rng, point(side), walls, c)
        ends = (Entrance(np.array([-S, 0.0]), np.array([1.0, 0.0]), o - 0.5),
                Entrance(np.array([S, 0.0]), np.array([-1.0, 0.0]), o - 0.5))
        return Layout(walls, start, goal, ends)

    def pedestrians(self, rng: np.random.Generator, layout: Layout, time_limit: float) -> Pedestrians:
        return _flows(rng, layout, time_limit, self.flows, lambda rng, i: 1 - i)


@dataclass(frozen=True)
class Junction:
    """Two corridors crossing at the origin: four arms of `arm` m, open at their ends, between four solid corner
    blocks (buildings, so no route goes round the outside); groups walk from one arm's end to another's,
    straight on or turning."""

    arm: float = 10.0
    """Arm length (m) from the centre to its open end."""
    width: tuple[float, float] = (3.0, 4.0)
    """Clear width of the corridors (m), uniform (both the same)."""
    robot_end_offset: tuple[float, float] = (1.0, 2.0)
    """The robot starts and ends this far (m) inside an arm's end, uniform."""
    wall_clearance: float = 0.6
    """Robot start and goal keep this far (m) from the walls across the arm."""
    flows: MapFlows = MapFlows(group_size=(1, 3), spawn_interval=(2.0, 5.0), preroll=25.0)
    base_seed: int = 20261003

    def layout(self, rng: np.random.Generator) -> Layout:
        L = self.arm
        h = rng.uniform(*self.width) / 2
        walls = (rectangle(h, h, L, L), rectangle(-L, h, -h, L), rectangle(-L, -L, -h, -h), rectangle(h, -L, L, -h))
        dirs = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])  # the arms: +x, +y, -x, -y
        a = int(rng.integers(4))
        b = _other(rng, a, 4)
        y = h - self.wall_clearance

        def in_arm(k):
            u = dirs[k]
            return u * (L - rng.uniform(*self.robot_end_offset)) + np.array([-u[1], u[0]]) * rng.uniform(-y, y)

        ends = tuple(Entrance(u * L, -u, h - 0.5) for u in dirs)
        return Layout(walls, in_arm(a), in_arm(b), ends)

    def pedestrians(self, rng: np.random.Generator, layout: Layout, time_limit: float) -> Pedestrians:
        return _flows(rng, layout, time_limit, self.flows, lambda rng, i: _other(rng, i, 4))


def random_convex_polygon(rng: np.random.Generator, centre: np.ndarray, radius: tuple[float, float],
                          vertices: tuple[int, int] = (3, 6)) -> np.ndarray:
    """A random convex polygon, counterclockwise: `vertices` (inclusive range) points at sorted random angles on
    a circle of random radius (m) about `centre` (2,) m, angles at least 2π/(3n) apart. Shape: (M, 2) m."""
    n = int(rng.integers(vertices[0], vertices[1] + 1))
    r = rng.uniform(*radius)
    gaps = rng.uniform(1.0, 2.0, n)  # each gap ≥ half the mean: no sliver corners
    ang = np.cumsum(gaps / gaps.sum() * 2 * np.pi) + rng.uniform(0, 2 * np.pi)
    return np.ascontiguousarray(np.asarray(centre) + r * np.stack([np.cos(ang), np.sin(ang)], axis=1))


@dataclass(frozen=True)
class Room:
    """A closed square room with tables and pillars (random convex polygons); pedestrians cross it from near one
    wall to near the opposite one (circle crossing among static obstacles)."""

    size: float = 12.0
    """Inner side of the room (m): |x|, |y| ≤ size / 2."""
    num_obstacles: tuple[int, int] = (3, 6)
    """Tables and pillars, inclusive range."""
    obstacle_radius: tuple[float, float] = (0.3, 1.0)
    """Circumradius of each table or pillar (m), uniform."""
    obstacle_gap: float = 1.2
    """Least gap (m) between two obstacles' circumcircles, and between one and the walls."""
    obstacle_region: float = 3.5
    """Obstacle centres are uniform in |x|, |y| ≤ this (m)."""
    crossing_radius: float = 4.8
    """Starts and goals lie about this far (m) from the centre, goals opposite the starts."""
    crossing_jitter: float = 0.5
    """Goals are the point opposite the start, turned by ±this (rad), uniform."""
    initial_humans: tuple[int, int] = (5, 10)
    """Pedestrians in the room at t = 0, inclusive range."""
    spawn_interval: tuple[float, float] = (2.0, 5.0)
    """Time between later entries (s), uniform."""
    speed: tuple[float, float] = (0.85, 0.95)
    """Walking speed, uniform (m/s), as `MapFlows.speed`."""
    spacing: float = 0.8
    """Least distance (m) between pedestrians starting at t = 0, and from them to the robot's start."""
    base_seed: int = 20261004

    def layout(self, rng: np.random.Generator) -> Layout:
        H = self.size / 2
        walls = [rectangle(-H, -H - WALL, H, -H), rectangle(H, -H, H + WALL, H),
                 rectangle(-H, H, H, H + WALL), rectangle(-H - WALL, -H, -H, H)]
        n = int(rng.integers(self.num_obstacles[0], self.num_obstacles[1] + 1))
        placed: list[tuple[np.ndarray, float]] = []
        for _ in range(50 * n):
            if len(placed) == n:
                break
            c = rng.uniform(-self.obstacle_region, self.obstacle_region, 2)
            r = rng.uniform(*self.obstacle_radius)
            if all(np.hypot(*(c - c2)) >= r + r2 + self.obstacle_gap for c2, r2 in placed):
                placed.append((c, r))
        obstacles = as_polygons(walls + [random_convex_polygon(rng, c, (r, r)) for c, r in placed])
        a = rng.uniform(-np.pi, np.pi)
        start = self._rim(rng, a, obstacles)
        goal = self._rim(rng, a + np.pi + rng.uniform(-self.crossing_jitter, self.crossing_jitter), obstacles)
        return Layout(obstacles, start, goal)

    def _rim(self, rng, angle: float, obstacles) -> np.ndarray:
        """A clear point near the crossing circle at `angle` (rad), pulled in to stay inside the room; where a
        table stands there, the angle wanders further with each try (up to ±0.8 rad)."""
        H = self.size / 2 - 0.7
        tries = [0]

        def sample(rng):
            spread = 0.8 * min(1.0, tries[0] / 100)
            tries[0] += 1
            a = angle + rng.uniform(-spread, spread)
            p = (self.crossing_radius + rng.uniform(-0.3, 0.3)) * np.array([np.cos(a), np.sin(a)])
            return np.clip(p + rng.uniform(-0.2, 0.2, 2), -H, H)

        return _clear_point(rng, sample, obstacles, 0.6)

    def pedestrians(self, rng: np.random.Generator, layout: Layout, time_limit: float) -> Pedestrians:
        starts, goals, entry = [], [], []
        n0 = int(rng.integers(self.initial_humans[0], self.initial_humans[1] + 1))
        taken = [layout.robot_start]
        t = 0.0
        for k in range(10_000):
            if k >= n0:
                t += rng.uniform(*self.spawn_interval)
                if t > time_limit:
                    break
            for _ in range(50):
                a = rng.uniform(-np.pi, np.pi)
                s = self._rim(rng, a, layout.obstacles)
                if k >= n0 or all(np.hypot(*(s - q)) >= self.spacing for q in taken):
                    break
            else:
                continue
            taken.append(s)
            starts.append(s)
            goals.append(self._rim(rng, a + np.pi + rng.uniform(-self.crossing_jitter, self.crossing_jitter),
                                   layout.obstacles))
            entry.append(t if k >= n0 else 0.0)
        n = len(starts)
        return Pedestrians(np.array(starts).reshape(-1, 2), np.array(goals).reshape(-1, 2),
                           rng.uniform(*self.speed, n), np.array(entry))


MAP_SCENARIOS = {"corridor": Corridor(), "doorway": Doorway(), "junction": Junction(), "room": Room()}
"""Scenario name (the option ``dataset``) -> its default parameters."""

MARGIN = 0.1
"""Clearance (m) the routes keep beyond an agent's radius: roadmaps are built with inflation radius + MARGIN."""


# ----------------------------------------------------------------------------------------------- episodes


def _scenario(name: str, scenario=None):
    if scenario is not None:
        return scenario
    if name not in MAP_SCENARIOS:
        raise ValueError(f"unknown map scenario {name!r}; valid scenarios are {sorted(MAP_SCENARIOS)}")
    return MAP_SCENARIOS[name]


def robot_inflation(config: Config = DEFAULT) -> float:
    """Inflation (m) of the robot's roadmap: its radius + `MARGIN`."""
    return config.robot.radius + MARGIN


def human_inflation(config: Config = DEFAULT) -> float:
    """Inflation (m) of the pedestrians' roadmap: their ORCA radius + `MARGIN`."""
    return config.world.human_radius + MARGIN


def roadmaps(obstacles: Sequence, config: Config = DEFAULT) -> tuple[Roadmap, Roadmap]:
    """The (robot, pedestrian) roadmaps of a map; one object twice when the two inflations agree."""
    robot = Roadmap.build(obstacles, robot_inflation(config))
    same = abs(human_inflation(config) - robot.inflation) < 1e-12
    return robot, robot if same else Roadmap.build(obstacles, human_inflation(config))


def _polyline_tracks(route: np.ndarray, speed: float, t0: float, times: np.ndarray):
    """Positions (T, 2) m along `route` (P, 2) walked at `speed` from time t0, and where the walk is on (T,)."""
    seg = np.linalg.norm(np.diff(route, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = (times - t0) * speed
    on = (s >= 0.0) & (s <= cum[-1])
    pos = np.stack([np.interp(s, cum, route[:, 0]), np.interp(s, cum, route[:, 1])], axis=1)
    return pos, on


def generate_episode(name: str, split: str, index: int, scenario=None, config: Config = DEFAULT) -> Episode:
    """Episode `index` of map scenario `name` and `split` ("train", "val" or "test"), from its own seed.

    `scenario` replaces the registered parameters (``MAP_SCENARIOS[name]``). A draw that fails a check (module
    docstring) is redrawn from ``SeedSequence([base_seed, split_id, index, attempt])``, attempt = 1, 2, ...
    """
    scene = _scenario(name, scenario)
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid splits are {list(SPLITS)}")
    split_id, _ = SPLITS[split]
    last = None
    for attempt in range(100):
        key = [scene.base_seed, split_id, int(index)] + ([attempt] if attempt else [])
        try:
            return _draw_episode(name, split, index, np.random.SeedSequence(key), scene, config)
        except ValueError as err:
            last = err
    raise RuntimeError(f"{name}/{split}/{index}: no valid draw in 100 attempts; last: {last}")


def _draw_episode(name: str, split: str, index: int, seed_seq, scene, config: Config) -> Episode:
    rng = np.random.default_rng(seed_seq)
    dt = config.world.dt
    layout = scene.layout(rng)
    obstacles = as_polygons(layout.obstacles)
    robot_map, human_map = roadmaps(obstacles, config)
    check_clear(layout.robot_start, obstacles, robot_map.inflation, "the robot start", validate=False)
    check_clear(layout.robot_goal, obstacles, robot_map.inflation, "the robot goal", validate=False)
    route = robot_map.path(layout.robot_start, layout.robot_goal)
    if route is None:
        raise ValueError("the robot goal cannot be reached on the roadmap")
    length = float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum())
    time_limit = float(config.world.timeout_factor * length / config.robot.v_max)
    T = int(round(time_limit / dt)) + 1
    times = np.arange(T) * dt

    peds = scene.pedestrians(rng, layout, time_limit)
    pos_l, act_l, goals, speeds = [], [], [], []
    for n in range(peds.starts.shape[0]):
        s, g = peds.starts[n], peds.goals[n]
        check_clear(s, obstacles, human_map.inflation, f"pedestrian {n}'s start", validate=False)
        check_clear(g, obstacles, human_map.inflation, f"pedestrian {n}'s goal", validate=False)
        path = human_map.path(s, g)
        if path is None:
            raise ValueError(f"pedestrian {n}'s goal cannot be reached on the roadmap")
        p, on = _polyline_tracks(path, float(peds.speeds[n]), float(peds.entry[n]), times)
        if on.any():  # walks within the episode
            pos_l.append(np.where(on[:, None], p, 0.0))
            act_l.append(on)
            goals.append(g)
            speeds.append(peds.speeds[n])
    N = len(pos_l)
    pos = np.stack(pos_l, axis=1) if N else np.zeros((T, 0, 2))
    active = np.stack(act_l, axis=1) if N else np.zeros((T, 0), bool)
    ahead = route[1] - route[0]
    ep = Episode(
        name=f"{name}/{split}/{index:04d}",
        dataset=name,
        scene=name,
        seed=int(seed_seq.generate_state(1)[0]),
        dt=dt,
        robot_start=np.asarray(layout.robot_start, dtype=np.float64),
        robot_goal=np.asarray(layout.robot_goal, dtype=np.float64),
        robot_heading=float(np.arctan2(ahead[1], ahead[0])),
        time_limit=time_limit,
        human_positions=pos,
        human_velocities=finite_difference_velocities(pos, active, dt),
        human_active=active,
        human_goals=np.array(goals).reshape(N, 2),
        human_pref_speed=np.array(speeds, dtype=np.float64).reshape(N),
        obstacles=obstacles,
    )
    ep.validate(collision_distance=config.world.collision_distance)
    return ep


class MapEpisodes(LazyEpisodes):
    """The lazy episode set of one map scenario and split: episodes are generated on access, not held in memory."""

    def __init__(self, name: str, split: str = "test", scenario=None, config: Config = DEFAULT):
        self.scenario = _scenario(name, scenario)
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; valid splits are {list(SPLITS)}")
        self.name, self.split, self.config = name, split, config
        self.label = name
        self._n = SPLITS[split][1]

    def _episode(self, i: int) -> Episode:
        return generate_episode(self.name, self.split, i, self.scenario, self.config)


def episodes(name: str, split: str = "test", *, config: Config = DEFAULT) -> MapEpisodes:
    """The ``"train"``, ``"val"`` or ``"test"`` episodes of map scenario `name` (a key of `MAP_SCENARIOS`)."""
    return MapEpisodes(name, split, config=config)


# ----------------------------------------------------------------------------------------------- recorded crowds


def record_tracks(episode: Episode, config: Config = DEFAULT) -> Episode:
    """`episode` with its pedestrian tracks replaced by those of its ORCA-with-obstacles crowd *without the robot*.

    The crowd runs in a `crowdzoo.core.world.World` made with ``robot_present=False`` (`crowdzoo.humans.reactive`:
    ORCA with the map's obstacles, each pedestrian on its roadmap route) from the episode's own entries, goals and
    speeds, for the episode's time limit; positions, ORCA velocities and presence are stored at every step. These
    are the tracks the offline (replay) setting plays back. Deterministic: the same episode gives the same tracks.
    The online setting reads only where and when a track starts (the same in both) and the goals, so it runs the
    same either way.
    """
    from crowdzoo.core.world import World
    from crowdzoo.humans.reactive import OrcaHumans

    world = World(1, OrcaHumans(config.orca), config, robot_present=False, scan=bool(len(episode.obstacles)))
    world.reset([episode])
    n, T = episode.num_humans, episode.num_steps
    pos = np.zeros((T, n, 2))
    vel = np.zeros((T, n, 2))
    act = np.zeros((T, n), bool)
    still = np.zeros((1, 2))
    for t in range(episode.max_steps + 1):
        a = world.human_active[0, :n]
        pos[t] = np.where(a[:, None], world.human_pos[0, :n], 0.0)
        vel[t] = np.where(a[:, None], world.human_vel[0, :n], 0.0)
        act[t] = a
        if t < episode.max_steps:
            world.step(still)
    return Episode(
        name=episode.name, dataset=episode.dataset, scene=episode.scene, seed=episode.seed, dt=episode.dt,
        robot_start=episode.robot_start, robot_goal=episode.robot_goal, robot_heading=episode.robot_heading,
        time_limit=episode.time_limit, human_positions=pos, human_velocities=vel, human_active=act,
        human_goals=episode.human_goals, human_pref_speed=episode.human_pref_speed, start_frame=episode.start_frame,
        obstacles=episode.obstacles,
    )


_RECORDED: dict = {}
_RECORDED_SIZE = 128
"""Recorded episodes kept in memory (least recently used dropped): a few hundred kB each."""
DISK_SPLITS = ("val", "test")
"""Splits whose recorded episodes are also cached on disk (`crowdzoo.cache`): the fixed sets every evaluation
runs again. Training draws from thousands of train episodes and keeps only the in-memory cache."""
_CACHE_FORMAT = 1  # bump when the cached fields change


def recorded_episode(name: str, split: str, index: int, config: Config = DEFAULT) -> Episode:
    """Episode `index` of map scenario `name` with recorded ORCA tracks (`record_tracks`), cached in memory and,
    for the val and test splits, on disk (`crowdzoo.cache`; about 30–140 kB a file), since making one takes
    0.2–1 s and every evaluation of a map reads them all again."""
    key = (name, split, int(index), config)
    ep = _RECORDED.pop(key, None)
    if ep is None:
        path = _disk_path(name, split, int(index), config)
        ep = _read_episode(path) if path is not None else None
        if ep is None:
            ep = record_tracks(generate_episode(name, split, index, config=config), config)
            if path is not None:
                _write_episode(path, ep)
        if len(_RECORDED) >= _RECORDED_SIZE:
            _RECORDED.pop(next(iter(_RECORDED)))
    _RECORDED[key] = ep
    return ep


_FOLDERS: set = set()


def _disk_path(name: str, split: str, index: int, config: Config):
    """Where episode (name, split, index) of the registered scenario is cached; None when it is not cached."""
    root = cache_root()
    scene = MAP_SCENARIOS.get(name)
    if root is None or split not in DISK_SPLITS or scene is None or not type(scene).__module__.startswith("crowdzoo."):
        return None  # a user-defined scenario class is outside the code key: never cached
    folder = root / "maps" / code_key()
    if folder not in _FOLDERS:  # once per process: mark this version used, drop old versions' folders
        _FOLDERS.add(folder)
        folder.mkdir(parents=True, exist_ok=True)
        os.utime(folder)
        prune(folder.parent)
    what = hashlib.sha256(repr((_CACHE_FORMAT, scene, config)).encode()).hexdigest()[:16]
    return folder / f"{name}-{split}-{index:04d}-{what}.npz"


_EP_ARRAYS = ("robot_start", "robot_goal", "human_positions", "human_velocities", "human_active", "human_goals",
              "human_pref_speed")


def _write_episode(path, ep: Episode) -> None:
    counts = np.array([len(v) for v in ep.obstacles], np.int64)
    verts = np.concatenate(ep.obstacles) if len(ep.obstacles) else np.zeros((0, 2))
    save_npz(path, compress=True, **{k: getattr(ep, k) for k in _EP_ARRAYS}, obstacle_counts=counts,
             obstacle_vertices=verts, text=np.array([ep.name, ep.dataset, ep.scene]),
             numbers=np.array([ep.dt, ep.robot_heading, ep.time_limit]),
             integers=np.array([ep.seed, ep.start_frame], np.int64))


def _read_episode(path) -> Episode | None:
    z = load_npz(path)
    if z is None:
        return None
    try:
        name, dataset, scene = (str(x) for x in z["text"])
        dt, heading, limit = (float(x) for x in z["numbers"])
        seed, start_frame = (int(x) for x in z["integers"])
        cuts = np.cumsum(z["obstacle_counts"])[:-1]
        obstacles = tuple(np.split(z["obstacle_vertices"], cuts)) if z["obstacle_counts"].size else ()
        return Episode(name=name, dataset=dataset, scene=scene, seed=seed, dt=dt, robot_heading=heading,
                       time_limit=limit, start_frame=start_frame, obstacles=obstacles,
                       **{k: z[k] for k in _EP_ARRAYS})
    except (KeyError, ValueError, TypeError) as exc:  # a damaged or foreign file is made again
        warnings.warn(f"ignoring unreadable cache file {path}: {exc}", stacklevel=3)
        return None


class RecordedMapEpisodes(MapEpisodes):
    """`MapEpisodes` whose tracks are the robot-free ORCA crowd's (`record_tracks`): the episode set of
    ``crowdzoo.scenarios.get_episodes(name, split)`` for both settings (offline replays these tracks; online
    starts every pedestrian where and when its track starts, as with the nominal tracks)."""

    def __init__(self, name: str, split: str = "test", config: Config = DEFAULT):
        super().__init__(name, split, config=config)

    def _episode(self, i: int) -> Episode:
        return recorded_episode(self.name, self.split, i, self.config)


def stats(name: str, split: str = "test", limit: int | None = None, config: Config = DEFAULT) -> dict:
    """Pedestrians per episode (min / mean / max), time limit (s), median speed (m/s), obstacles and edges per map
    over the first `limit` (all by default) nominal episodes of `split`."""
    eps = MapEpisodes(name, split, config=config)
    n = len(eps) if limit is None else min(int(limit), len(eps))
    counts, limits, speeds, obst, edges = [], [], [], [], []
    for i in range(n):
        ep = eps[i]
        counts.append(ep.humans_per_episode())
        limits.append(ep.time_limit)
        speeds.append(np.median(ep.human_pref_speed) if ep.num_humans else np.nan)
        obst.append(len(ep.obstacles))
        edges.append(sum(1 if v.shape[0] == 2 else v.shape[0] for v in ep.obstacles))
    return {
        "dataset": name, "split": split, "episodes": n,
        "humans": (int(np.min(counts)), float(np.mean(counts)), int(np.max(counts))),
        "time_limit": (float(np.min(limits)), float(np.mean(limits)), float(np.max(limits))),
        "median_speed": float(np.nanmedian(speeds)),
        "obstacles": (int(np.min(obst)), float(np.mean(obst)), int(np.max(obst))),
        "edges": (int(np.min(edges)), float(np.mean(edges)), int(np.max(edges))),
    }


def format_stats(s: dict) -> str:
    lo, mean, hi = s["humans"]
    tl, ob, ed = s["time_limit"], s["obstacles"], s["edges"]
    return "\n".join([
        f"{s['dataset']} {s['split']}: {s['episodes']} episodes",
        "| | pedestrians / episode (min / mean / max) | time limit s (min / mean / max) | median speed m/s "
        "| obstacles / map | edges / map |",
        "|---|---|---|---|---|---|",
        f"| crowdzoo | {lo} / {mean:.1f} / {hi} | {tl[0]:.1f} / {tl[1]:.1f} / {tl[2]:.1f} | {s['median_speed']:.2f} "
        f"| {ob[0]} / {ob[1]:.1f} / {ob[2]} | {ed[0]} / {ed[1]:.1f} / {ed[2]} |",
    ])

"""HiCrowd's synthetic dataset: two opposing pedestrian flows, and a robot that must cross them.

The scene is a corridor along x. Groups of 2–5 pedestrians are spawned at randomized intervals of about 5 s
(uniform in `spawn_interval`), each group at the left or right end (chosen at random, so the two flows oppose each
other), and walk straight across at constant velocity; each pedestrian draws its speed from 0.9 ± 0.05 m/s. A
pedestrian leaves at the far end of the corridor. Spawning starts before t = 0 (`preroll`) so the corridor is
already populated when the robot starts.

The robot starts below the corridor and its goal lies above it: start and goal are drawn uniformly from two
regions on opposite sides of the flows, so that it must cross them and interact. The time limit is 3× the
straight-line time (`WorldConfig.timeout_factor`).

Sets: 3,000 training, 500 validation and 500 test episodes. Episode i of a split is generated from
``SeedSequence([base_seed, split_id, i])``, so the same test episodes serve every method on every machine, and
the splits never share a seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crowdzoo.config import DEFAULT, Config
from crowdzoo.core.episode import Episode, straight_line_time_limit
from crowdzoo.scenarios.lazy import LazyEpisodes

SPLITS = {"train": (0, 3000), "val": (2, 500), "test": (1, 500)}
"""split -> (split id used in the seed, number of episodes)."""


@dataclass(frozen=True)
class SyntheticFlows:
    """Parameters of the two-flow scene (m, s, m/s)."""

    corridor_half_length: float = 5.0
    """Pedestrians enter at x = ∓this and leave at x = ±this."""
    corridor_half_width: float = 2.5
    """Group centres are spawned uniformly in |y| ≤ this."""
    group_size: tuple[int, int] = (2, 5)
    """Inclusive range of the group size. HiCrowd: groups of 2–5."""
    spawn_interval: tuple[float, float] = (3.0, 7.0)
    """Time between group spawns, uniform (s). HiCrowd: about 5 s."""
    speed: tuple[float, float] = (0.85, 0.95)
    """Walking speed, uniform (m/s). HiCrowd: 0.9 ± 0.05 m/s."""
    group_spread: float = 1.0
    """Members are placed within this radius (m) of the group centre."""
    member_spacing: float = 0.6
    """Minimum distance (m) between members of a group at spawn."""
    preroll: float = 11.0
    """Spawning starts this long (s) before the robot does."""
    start_region: tuple[float, float, float, float] = (-2.0, 2.0, -4.5, -3.5)
    """Robot start region (x_min, x_max, y_min, y_max), below the corridor."""
    goal_region: tuple[float, float, float, float] = (-2.0, 2.0, 3.5, 4.5)
    """Robot goal region (x_min, x_max, y_min, y_max), above the corridor."""
    base_seed: int = 20240101
    """Root of every episode's seed."""


def _uniform_in(rng: np.random.Generator, region: tuple[float, float, float, float]) -> np.ndarray:
    x0, x1, y0, y1 = region
    return np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])


def _group_offsets(rng: np.random.Generator, n: int, spread: float, spacing: float) -> np.ndarray:
    pts: list[np.ndarray] = []
    while len(pts) < n:
        r = spread * np.sqrt(rng.uniform())
        a = rng.uniform(-np.pi, np.pi)
        p = np.array([r * np.cos(a), r * np.sin(a)])
        if all(np.hypot(*(p - q)) >= spacing for q in pts):
            pts.append(p)
    return np.array(pts)


def generate_episode(
    split: str, index: int, flows: SyntheticFlows = SyntheticFlows(), config: Config = DEFAULT
) -> Episode:
    """Episode `index` of `split` ("train", "val" or "test"), generated from its own seed.

    An impossible draw, where the robot would start within d_c of a pedestrian, is discarded and the episode is
    drawn again from ``SeedSequence([base_seed, split_id, index, attempt])``, attempt = 1, 2, ... — so the
    set stays reproducible and every episode is valid.
    """
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid splits are {list(SPLITS)}")
    split_id, _ = SPLITS[split]
    for attempt in range(100):
        key = [flows.base_seed, split_id, int(index)] + ([attempt] if attempt else [])
        ep = _draw_episode(split, index, np.random.SeedSequence(key), flows, config)
        try:
            ep.validate(collision_distance=config.world.collision_distance)
        except ValueError:
            continue
        return ep
    raise RuntimeError(f"synthetic/{split}/{index}: no valid start in 100 draws; check SyntheticFlows regions")


def _draw_episode(split: str, index: int, seed_seq, flows: SyntheticFlows, config: Config) -> Episode:
    rng = np.random.default_rng(seed_seq)
    dt = config.world.dt

    start = _uniform_in(rng, flows.start_region)
    goal = _uniform_in(rng, flows.goal_region)
    time_limit = straight_line_time_limit(start, goal, config.robot.v_max, config.world.timeout_factor)
    max_steps = int(round(time_limit / dt))
    T = max_steps + 1

    # Spawn schedule: group spawn times from -preroll to the end of the episode.
    L = flows.corridor_half_length
    spawn_pos, velocity, spawn_time = [], [], []
    t = -flows.preroll + rng.uniform(0.0, flows.spawn_interval[1])
    while t <= time_limit:
        side = rng.integers(2)  # 0: enters left, walks +x; 1: enters right, walks -x
        direction = 1.0 if side == 0 else -1.0
        n = int(rng.integers(flows.group_size[0], flows.group_size[1] + 1))
        centre = np.array([-direction * L, rng.uniform(-flows.corridor_half_width, flows.corridor_half_width)])
        offsets = _group_offsets(rng, n, flows.group_spread, flows.member_spacing)
        for off in offsets:
            speed = rng.uniform(*flows.speed)
            p0 = centre + off
            p0[0] = centre[0] - direction * abs(off[0])  # members queue behind the entry line
            spawn_pos.append(p0)
            velocity.append(np.array([direction * speed, 0.0]))
            spawn_time.append(t)
        t += rng.uniform(*flows.spawn_interval)

    N = len(spawn_pos)
    times = np.arange(T) * dt
    pos = np.zeros((T, N, 2))
    vel = np.zeros((T, N, 2))
    active = np.zeros((T, N), bool)
    goals = np.zeros((N, 2))
    speeds = np.zeros(N)
    for n, (p0, v, ts) in enumerate(zip(spawn_pos, velocity, spawn_time)):
        speeds[n] = abs(v[0])
        travel = abs(np.sign(v[0]) * L - p0[0]) / speeds[n]  # time from spawn to the far end
        goals[n] = p0 + v * travel
        along = times - ts
        on = (along >= 0.0) & (along <= travel)
        pos[on, n] = p0 + along[on, None] * v
        vel[on, n] = v
        active[on, n] = True
    keep = active.any(axis=0)
    pos, vel, active, goals, speeds = pos[:, keep], vel[:, keep], active[:, keep], goals[keep], speeds[keep]

    return Episode(
        name=f"synthetic/{split}/{index:04d}",
        dataset="synthetic",
        scene="flows",
        seed=int(seed_seq.generate_state(1)[0]),
        dt=dt,
        robot_start=start,
        robot_goal=goal,
        robot_heading=float(np.arctan2(goal[1] - start[1], goal[0] - start[0])),
        time_limit=time_limit,
        human_positions=pos,
        human_velocities=vel,
        human_active=active,
        human_goals=goals,
        human_pref_speed=speeds,
    )


class SyntheticEpisodes(LazyEpisodes):
    """The lazy episode set of one split: episodes are generated on access, not held in memory."""

    label = "synthetic"

    def __init__(self, split: str = "test", flows: SyntheticFlows = SyntheticFlows(), config: Config = DEFAULT):
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; valid splits are {list(SPLITS)}")
        self.split, self.flows, self.config = split, flows, config
        self._n = SPLITS[split][1]

    def _episode(self, i: int) -> Episode:
        return generate_episode(self.split, i, self.flows, self.config)


PAPER_HUMANS_PER_EPISODE = (6, 19.8, 63)
"""HiCrowd's reported pedestrians per synthetic episode (min, mean, max)."""


def stats(split: str = "test") -> dict:
    """Pedestrians per episode (min / mean / max), episode time limit (s) and median pedestrian speed (m/s)."""
    eps = SyntheticEpisodes(split)
    counts, limits, speeds = [], [], []
    for ep in eps:
        counts.append(ep.humans_per_episode())
        limits.append(ep.time_limit)
        speeds.append(np.median(ep.human_pref_speed))
    return {
        "split": split,
        "episodes": len(eps),
        "humans": (int(np.min(counts)), float(np.mean(counts)), int(np.max(counts))),
        "time_limit": (float(np.min(limits)), float(np.mean(limits)), float(np.max(limits))),
        "median_speed": float(np.median(speeds)),
    }


def format_stats(s: dict) -> str:
    lo, mean, hi = s["humans"]
    plo, pmean, phi = PAPER_HUMANS_PER_EPISODE
    tl = s["time_limit"]
    return "\n".join([
        f"synthetic {s['split']}: {s['episodes']} episodes",
        "| | pedestrians / episode (min / mean / max) | time limit s (min / mean / max) | median speed m/s |",
        "|---|---|---|---|",
        f"| crowdzoo | {lo} / {mean:.1f} / {hi} | {tl[0]:.1f} / {tl[1]:.1f} / {tl[2]:.1f} | {s['median_speed']:.2f} |",
        f"| HiCrowd paper | {plo} / {pmean} / {phi} | – | – |",
    ])

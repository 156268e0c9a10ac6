"""The navigation episode: recorded (or generated) pedestrian tracks plus the robot's task.

Every dataset (synthetic flows, ETH-UCY) produces `Episode` objects, and everything downstream (the world, the
human behaviours, the envs, evaluation) consumes only this type. Replay and ORCA humans both read it: replay
plays `human_positions` back; ORCA starts each pedestrian where and when its track starts and steers it to
`human_goals` at `human_pref_speed`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crowdzoo.core.geometry import as_polygons


@dataclass(frozen=True, eq=False)
class Episode:
    """One navigation episode on the control-time grid.

    Attributes:
        name: Unique, human-readable id, e.g. ``"synthetic/test/0017"``.
        dataset: ``"synthetic"`` or ``"eth_ucy"``.
        scene: Scene within the dataset (``"flows"``, ``"eth"``, ``"hotel"``, ...).
        seed: The seed that generated this episode (start/goal draw, synthetic crowd).
        dt: Time step of the tracks (s); equals the world's control step.
        robot_start: Robot start position. Shape: (2,), m.
        robot_goal: Robot goal position. Shape: (2,), m.
        robot_heading: Initial robot heading (rad); by convention facing the goal.
        time_limit: Episode time limit (s), 3× the straight-line time at v_max.
        human_positions: Track positions, zero where inactive. Shape: (T, N, 2), m.
        human_velocities: Track velocities (finite differences of the track). Shape: (T, N, 2), m/s.
        human_active: Whether pedestrian n is in the scene at step t. Shape: (T, N), bool.
        human_goals: Each pedestrian's destination (its last recorded position). Shape: (N, 2), m.
        human_pref_speed: Each pedestrian's preferred walking speed (mean recorded speed). Shape: (N,), m/s.
        start_frame: For recorded data, the source frame id at step 0 (0 for synthetic).
        obstacles: The static map in RVO2's ``addObstacle`` convention (`crowdzoo.core.geometry.as_polygons`):
            a tuple of (M, 2) m vertex arrays, counterclockwise polygons solid inside, 2 vertices a wall segment.
            Empty (the default) for open spaces: the synthetic flows and ETH-UCY.

    T covers the whole time limit: ``T >= round(time_limit / dt) + 1``. A pedestrian is active on one contiguous
    run of steps (it enters once and leaves once).
    """

    name: str
    dataset: str
    scene: str
    seed: int
    dt: float
    robot_start: np.ndarray
    robot_goal: np.ndarray
    robot_heading: float
    time_limit: float
    human_positions: np.ndarray
    human_velocities: np.ndarray
    human_active: np.ndarray
    human_goals: np.ndarray
    human_pref_speed: np.ndarray
    start_frame: int = 0
    obstacles: tuple[np.ndarray, ...] = ()

    def __post_init__(self) -> None:
        if self.obstacles is not None and len(self.obstacles):
            try:
                polygons = as_polygons(self.obstacles)
            except ValueError as err:
                raise ValueError(f"episode {self.name!r}: obstacles: {err}") from None
            object.__setattr__(self, "obstacles", polygons)
        else:
            object.__setattr__(self, "obstacles", ())
        # An episode is checked where it is made: shapes, finiteness and the time grid (see `validate`).
        self.validate()

    @property
    def num_steps(self) -> int:
        """T, the number of track steps."""
        return int(self.human_positions.shape[0])

    @property
    def num_humans(self) -> int:
        """N, the number of pedestrians that appear in the episode."""
        return int(self.human_positions.shape[1])

    @property
    def max_steps(self) -> int:
        """Control steps until truncation: round(time_limit / dt)."""
        return int(round(self.time_limit / self.dt))

    def entry_step(self) -> np.ndarray:
        """First active step of each pedestrian. Shape: (N,), int."""
        return np.argmax(self.human_active, axis=0)

    def exit_step(self) -> np.ndarray:
        """Last active step of each pedestrian. Shape: (N,), int."""
        T = self.num_steps
        return T - 1 - np.argmax(self.human_active[::-1], axis=0)

    def humans_per_episode(self) -> int:
        """Pedestrians that are active at some step within the time limit."""
        return int(self.human_active[: self.max_steps + 1].any(axis=0).sum())

    def validate(self, collision_distance: float | None = None) -> None:
        """Raise ValueError naming the episode and the field when the episode is not well-formed.

        With `collision_distance`, also reject an impossible start: the robot starting within that distance
        of a pedestrian active at step 0.
        """
        T, N = self.human_active.shape if self.human_active.ndim == 2 else (-1, -1)
        checks = [
            (self.human_active.ndim == 2 and self.human_active.dtype == bool, "human_active must be (T, N) bool"),
            (self.human_positions.shape == (T, N, 2), f"human_positions must be (T, N, 2) = ({T}, {N}, 2)"),
            (self.human_velocities.shape == (T, N, 2), f"human_velocities must be (T, N, 2) = ({T}, {N}, 2)"),
            (self.human_goals.shape == (N, 2), f"human_goals must be (N, 2) = ({N}, 2)"),
            (self.human_pref_speed.shape == (N,), f"human_pref_speed must be (N,) = ({N},)"),
            (np.shape(self.robot_start) == (2,) and np.shape(self.robot_goal) == (2,), "robot start/goal must be (2,)"),
            (self.dt > 0 and self.time_limit > 0, "dt and time_limit must be positive"),
        ]
        for ok, msg in checks:
            if not ok:
                raise ValueError(f"episode {self.name!r}: {msg}")
        arrays = {
            "human_positions": self.human_positions,
            "human_velocities": self.human_velocities,
            "human_goals": self.human_goals,
            "human_pref_speed": self.human_pref_speed,
            "robot_start": np.asarray(self.robot_start),
            "robot_goal": np.asarray(self.robot_goal),
        }
        for key, arr in arrays.items():
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"episode {self.name!r}: {key} holds NaN or inf")
        if T < self.max_steps + 1:
            raise ValueError(f"episode {self.name!r}: tracks have {T} steps, the time limit needs {self.max_steps + 1}")
        if np.any(self.human_pref_speed < 0):
            raise ValueError(f"episode {self.name!r}: human_pref_speed must be non-negative")
        if collision_distance is not None and N:
            d = np.linalg.norm(self.human_positions[0] - np.asarray(self.robot_start), axis=-1)
            bad = np.flatnonzero(self.human_active[0] & (d < collision_distance))
            if bad.size:
                raise ValueError(
                    f"episode {self.name!r}: impossible start, the robot starts {d[bad[0]]:.2f} m from pedestrian "
                    f"{int(bad[0])} (collision distance {collision_distance} m)"
                )


def straight_line_time_limit(start: np.ndarray, goal: np.ndarray, v_max: float, factor: float) -> float:
    """HiCrowd's time limit: `factor` × the straight-line time |goal − start| / v_max (s)."""
    return float(factor * np.linalg.norm(np.asarray(goal) - np.asarray(start)) / v_max)


def finite_difference_velocities(positions: np.ndarray, active: np.ndarray, dt: float) -> np.ndarray:
    """Track velocities by finite differences on the time grid.

    Central differences inside a track, one-sided at its first and last step, zero where inactive and for
    single-step tracks. Shapes: positions (T, N, 2) m, active (T, N) bool -> (T, N, 2) m/s.
    """
    T, N = active.shape
    vel = np.zeros_like(positions)
    if T < 2:
        return vel
    both_next = active[1:] & active[:-1]  # (T-1, N): step t and t+1 both active
    fwd = np.zeros_like(positions)
    fwd[:-1] = np.where(both_next[..., None], (positions[1:] - positions[:-1]) / dt, 0.0)
    bwd = np.zeros_like(positions)
    bwd[1:] = np.where(both_next[..., None], (positions[1:] - positions[:-1]) / dt, 0.0)
    has_fwd = np.zeros((T, N), bool)
    has_fwd[:-1] = both_next
    has_bwd = np.zeros((T, N), bool)
    has_bwd[1:] = both_next
    central = has_fwd & has_bwd
    vel = np.where(central[..., None], 0.5 * (fwd + bwd), np.where(has_fwd[..., None], fwd, bwd))
    return np.where(active[..., None], vel, 0.0)

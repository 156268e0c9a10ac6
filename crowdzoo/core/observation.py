"""The robot's observation: its own state, the goal and the K nearest pedestrians, all in the robot frame.

Flat layout (float32 vector of length ``ROBOT_DIM + 5 * K``, plus ``S`` scan beams on a map)::

    [0]  v            forward speed (m/s)
    [1]  omega        turn rate (rad/s)
    [2]  cos_heading  cos θ of the world-frame heading
    [3]  sin_heading  sin θ of the world-frame heading
    [4]  goal_x       goal position in the robot frame (m), x forward
    [5]  goal_y       goal position in the robot frame (m), y to the left
    [6 : 6+4K]        K humans, each (p_x, p_y, v_x, v_y) in the robot frame (m, m/s), nearest first
    [6+4K : 6+5K]     K mask entries: 1 for an observed pedestrian, 0 for padding
    [6+5K : 6+5K+S]   map scenarios only: the range scan (m), S = ``WorldConfig.scan_beams`` (72) beams, beam k
                      at angle 2πk/S from the heading (counterclockwise, robot frame), each the distance to the
                      first obstacle edge (either face) or r_obs where none is within r_obs
                      (`crowdzoo.core.geometry.range_scan`; pedestrians do not block it)

Only active pedestrians within r_obs (``WorldConfig.observation_radius``) are observed, nearest first, at most
K (``WorldConfig.max_humans_observed``). Padding rows are all zero *and* carry mask 0: every crowdzoo consumer
(the MPC, the policies' networks, grouping) reads the mask, so padding never acts as a person standing at the
robot — the bug of the public HiCrowd code, whose zero padding did.

The scan is there exactly when the world observes one (`crowdzoo.core.world.World.scan_beams` > 0: the envs of
the map datasets); the obstacle-free datasets keep the 6 + 5K layout, so their checkpoints work unchanged.
`observation_dim(K, S)` gives the length and `split_observation(obs).scan` the (..., S) ranges (empty without
a scan).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from crowdzoo.config import DEFAULT

ROBOT_FEATURES = ("v", "omega", "cos_heading", "sin_heading", "goal_x", "goal_y")
ROBOT_DIM = len(ROBOT_FEATURES)
HUMAN_DIM = 4
_DEFAULT_BEAMS = DEFAULT.world.scan_beams


def observation_dim(max_humans: int, scan_beams: int = 0) -> int:
    """Length of the flat robot observation for K = `max_humans` and S = `scan_beams` (0: no scan)."""
    return ROBOT_DIM + (HUMAN_DIM + 1) * max_humans + scan_beams


class RobotObservation(NamedTuple):
    """The flat observation split into its parts (views, no copies).

    robot: (..., ROBOT_DIM); humans: (..., K, 4) robot-frame (p_x, p_y, v_x, v_y); mask: (..., K), 1.0 = observed;
    scan: (..., S) m, the range scan of a map scenario (beam k at 2πk/S from the heading), S = 0 without one.
    """

    robot: np.ndarray
    humans: np.ndarray
    mask: np.ndarray
    scan: np.ndarray

    @property
    def goal(self) -> np.ndarray:
        """Goal in the robot frame. Shape: (..., 2), m."""
        return self.robot[..., 4:6]


def split_observation(obs: np.ndarray, max_humans: int | None = None, scan_beams: int | None = None
                      ) -> RobotObservation:
    """Split flat observations of shape (..., ROBOT_DIM + 5K + S) into robot, humans, mask and scan.

    K and S are read from the length when not given: with `max_humans` given, S is the rest; with neither, the
    layout without a scan when the length fits one (6 + 5K), else with ``WorldConfig.scan_beams`` (72) beams
    (72 is no multiple of 5, so the two never fit the same length). Pass both for other beam counts.
    """
    obs = np.asarray(obs)
    D = obs.shape[-1]
    if max_humans is None:
        rest = D - ROBOT_DIM
        if scan_beams is None:
            scan_beams = 0 if rest >= 0 and rest % (HUMAN_DIM + 1) == 0 else _DEFAULT_BEAMS
        rest -= scan_beams
        if rest < 0 or rest % (HUMAN_DIM + 1):
            raise ValueError(f"observation of length {D} does not match ROBOT_DIM + 5K (+ {_DEFAULT_BEAMS} scan "
                             f"beams); pass max_humans and scan_beams")
        max_humans = rest // (HUMAN_DIM + 1)
    K = max_humans
    if scan_beams is None:
        scan_beams = D - observation_dim(K)
        if scan_beams < 0:
            raise ValueError(f"observation of length {D}, expected at least {observation_dim(K)} for K={K}")
    if D != observation_dim(K, scan_beams):
        raise ValueError(f"observation of length {D}, expected {observation_dim(K, scan_beams)} for K={K} and "
                         f"{scan_beams} scan beams")
    robot = obs[..., :ROBOT_DIM]
    humans = obs[..., ROBOT_DIM : ROBOT_DIM + HUMAN_DIM * K].reshape(*obs.shape[:-1], K, HUMAN_DIM)
    end = ROBOT_DIM + (HUMAN_DIM + 1) * K
    mask = obs[..., ROBOT_DIM + HUMAN_DIM * K : end]
    return RobotObservation(robot, humans, mask, obs[..., end:])


def world_to_robot(vectors: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Rotate world-frame vectors into the robot frame.

    vectors: (B, ..., 2); heading: (B,) rad. Returns (B, ..., 2).
    """
    c = np.cos(heading)
    s = np.sin(heading)
    shape = (-1,) + (1,) * (vectors.ndim - 2)
    c = c.reshape(shape)
    s = s.reshape(shape)
    x = vectors[..., 0]
    y = vectors[..., 1]
    return np.stack([c * x + s * y, -s * x + c * y], axis=-1)


def robot_to_world(vectors: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Rotate robot-frame vectors into the world frame. vectors: (B, ..., 2); heading: (B,) rad."""
    return world_to_robot(vectors, -np.asarray(heading))


def build_observation(
    robot_pose: np.ndarray,
    robot_control: np.ndarray,
    robot_goal: np.ndarray,
    human_pos: np.ndarray,
    human_vel: np.ndarray,
    human_active: np.ndarray,
    *,
    max_humans: int,
    observation_radius: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Batched robot observations.

    Args:
        robot_pose: (B, 3) x, y (m), θ (rad).
        robot_control: (B, 2) current v (m/s), ω (rad/s).
        robot_goal: (B, 2) world-frame goal (m).
        human_pos: (B, N, 2) m. human_vel: (B, N, 2) m/s. human_active: (B, N) bool.
        max_humans: K. observation_radius: r_obs (m).

    Returns:
        obs: (B, ROBOT_DIM + 5K) float32 flat observations (layout in the module docstring).
        index: (B, K) int, the pedestrian index of each observed slot, -1 for padding.
    """
    B = robot_pose.shape[0]
    out = np.zeros((B, observation_dim(max_humans)), dtype=np.float32)
    index = np.full((B, max_humans), -1, dtype=np.int64)
    _observe_kernel(
        np.ascontiguousarray(robot_pose, dtype=np.float64),
        np.ascontiguousarray(robot_control, dtype=np.float64),
        np.ascontiguousarray(robot_goal, dtype=np.float64),
        np.ascontiguousarray(human_pos, dtype=np.float64),
        np.ascontiguousarray(human_vel, dtype=np.float64),
        np.ascontiguousarray(human_active, dtype=np.bool_),
        float(observation_radius) ** 2,
        out,
        index,
    )
    return out, index


@njit(cache=True)
def _observe_kernel(pose, control, goal, hpos, hvel, active, r2, out, index):
    B, N = active.shape
    K = index.shape[1]
    d2 = np.empty(N)
    order = np.empty(N, np.int64)
    for b in range(B):
        c = math.cos(pose[b, 2])
        s = math.sin(pose[b, 2])
        out[b, 0] = control[b, 0]
        out[b, 1] = control[b, 1]
        out[b, 2] = c
        out[b, 3] = s
        gx = goal[b, 0] - pose[b, 0]
        gy = goal[b, 1] - pose[b, 1]
        out[b, 4] = c * gx + s * gy
        out[b, 5] = -s * gx + c * gy
        m = 0
        for n in range(N):
            if active[b, n]:
                dx = hpos[b, n, 0] - pose[b, 0]
                dy = hpos[b, n, 1] - pose[b, 1]
                dd = dx * dx + dy * dy
                if dd < r2:
                    # insertion into the sorted list of the nearest (ties keep index order)
                    j = m if m < K else K
                    if j == K and dd >= d2[K - 1]:
                        continue
                    while j > 0 and d2[j - 1] > dd:
                        if j < K:
                            d2[j] = d2[j - 1]
                            order[j] = order[j - 1]
                        j -= 1
                    d2[j] = dd
                    order[j] = n
                    if m < K:
                        m += 1
        for k in range(m):
            n = order[k]
            dx = hpos[b, n, 0] - pose[b, 0]
            dy = hpos[b, n, 1] - pose[b, 1]
            vx = hvel[b, n, 0]
            vy = hvel[b, n, 1]
            base = ROBOT_DIM + HUMAN_DIM * k
            out[b, base] = c * dx + s * dy
            out[b, base + 1] = -s * dx + c * dy
            out[b, base + 2] = c * vx + s * vy
            out[b, base + 3] = -s * vx + c * vy
            out[b, ROBOT_DIM + HUMAN_DIM * K + k] = 1.0
            index[b, k] = n


@njit(cache=True)
def human_observation_rows(hpos, hvel, hgoal, hactive, robot_xy, robot_vel, slots, out):
    """Pedestrian agents' observations (the PettingZoo env's layout, world frame) of pedestrians `slots` (M,)
    of one env, into out (M, 11) float32: own position, velocity, destination, the robot's position relative to
    it, the robot's velocity `robot_vel` (2,), and 1.0 when in the scene. Each value is the float64 result cast
    to float32, as NumPy's assignment does."""
    for m in range(slots.shape[0]):
        k = slots[m]
        px = hpos[k, 0]
        py = hpos[k, 1]
        out[m, 0] = px
        out[m, 1] = py
        out[m, 2] = hvel[k, 0]
        out[m, 3] = hvel[k, 1]
        out[m, 4] = hgoal[k, 0]
        out[m, 5] = hgoal[k, 1]
        out[m, 6] = robot_xy[0] - px
        out[m, 7] = robot_xy[1] - py
        out[m, 8] = robot_vel[0]
        out[m, 9] = robot_vel[1]
        out[m, 10] = 1.0 if hactive[k] else 0.0

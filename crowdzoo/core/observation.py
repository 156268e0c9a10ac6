"""The robot's observation: its own state, the goal and the K nearest pedestrians, all in the robot frame.

Flat layout (float32 vector of length ``ROBOT_DIM + 5 * K``)::

    [0]  v            forward speed (m/s)
    [1]  omega        turn rate (rad/s)
    [2]  cos_heading  cos θ of the world-frame heading
    [3]  sin_heading  sin θ of the world-frame heading
    [4]  goal_x       goal position in the robot frame (m), x forward
    [5]  goal_y       goal position in the robot frame (m), y to the left
    [6 : 6+4K]        K humans, each (p_x, p_y, v_x, v_y) in the robot frame (m, m/s), nearest first
    [6+4K : 6+5K]     K mask entries: 1 for an observed pedestrian, 0 for padding

Only active pedestrians within r_obs (``WorldConfig.observation_radius``) are observed, nearest first, at most
K (``WorldConfig.max_humans_observed``). Padding rows are all zero *and* carry mask 0: every crowdzoo consumer
(the MPC, the policies' networks, grouping) reads the mask, so padding never acts as a person standing at the
robot — the bug of the public HiCrowd code, whose zero padding did.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

ROBOT_FEATURES = ("v", "omega", "cos_heading", "sin_heading", "goal_x", "goal_y")
ROBOT_DIM = len(ROBOT_FEATURES)
HUMAN_DIM = 4


def observation_dim(max_humans: int) -> int:
    """Length of the flat robot observation for K = `max_humans`."""
    return ROBOT_DIM + (HUMAN_DIM + 1) * max_humans


class RobotObservation(NamedTuple):
    """The flat observation split into its parts (views, no copies).

    robot: (..., ROBOT_DIM); humans: (..., K, 4) robot-frame (p_x, p_y, v_x, v_y); mask: (..., K), 1.0 = observed.
    """

    robot: np.ndarray
    humans: np.ndarray
    mask: np.ndarray

    @property
    def goal(self) -> np.ndarray:
        """Goal in the robot frame. Shape: (..., 2), m."""
        return self.robot[..., 4:6]


def split_observation(obs: np.ndarray, max_humans: int | None = None) -> RobotObservation:
    """Split flat observations of shape (..., ROBOT_DIM + 5K) into robot, humans and mask."""
    obs = np.asarray(obs)
    if max_humans is None:
        rest = obs.shape[-1] - ROBOT_DIM
        if rest < 0 or rest % (HUMAN_DIM + 1):
            raise ValueError(f"observation of length {obs.shape[-1]} does not match ROBOT_DIM + 5K")
        max_humans = rest // (HUMAN_DIM + 1)
    K = max_humans
    if obs.shape[-1] != observation_dim(K):
        raise ValueError(f"observation of length {obs.shape[-1]}, expected {observation_dim(K)} for K={K}")
    robot = obs[..., :ROBOT_DIM]
    humans = obs[..., ROBOT_DIM : ROBOT_DIM + HUMAN_DIM * K].reshape(*obs.shape[:-1], K, HUMAN_DIM)
    mask = obs[..., ROBOT_DIM + HUMAN_DIM * K :]
    return RobotObservation(robot, humans, mask)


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
    B, N = human_active.shape
    K = max_humans
    theta = robot_pose[:, 2]
    out = np.zeros((B, observation_dim(K)), dtype=np.float64)
    out[:, 0:2] = robot_control
    out[:, 2] = np.cos(theta)
    out[:, 3] = np.sin(theta)
    out[:, 4:6] = world_to_robot((robot_goal - robot_pose[:, :2])[:, None, :], theta)[:, 0]
    index = np.full((B, K), -1, dtype=np.int64)
    if N and K:
        rel = human_pos - robot_pose[:, None, :2]
        d2 = np.einsum("bni,bni->bn", rel, rel)
        visible = human_active & (d2 < observation_radius * observation_radius)
        key = np.where(visible, d2, np.inf)
        k = min(K, N)
        order = np.argsort(key, axis=1, kind="stable")[:, :k]
        seen = np.take_along_axis(visible, order, axis=1)
        index[:, :k] = np.where(seen, order, -1)
        p = world_to_robot(np.take_along_axis(rel, order[..., None], axis=1), theta)
        v = world_to_robot(np.take_along_axis(human_vel, order[..., None], axis=1), theta)
        feats = np.concatenate([p, v], axis=-1) * seen[..., None]
        humans = np.zeros((B, K, HUMAN_DIM))
        humans[:, :k] = feats
        out[:, ROBOT_DIM : ROBOT_DIM + HUMAN_DIM * K] = humans.reshape(B, K * HUMAN_DIM)
        out[:, ROBOT_DIM + HUMAN_DIM * K : ROBOT_DIM + HUMAN_DIM * K + k] = seen
    return out.astype(np.float32), index

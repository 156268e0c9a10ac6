"""The robot: a unicycle with HiCrowd's exact arc transition.

State (x, y, θ), control (v, ω). Over one step of length dt with constant (v, ω) the robot moves on a circular
arc of radius v/ω (HiCrowd's transition equation)::

    x' = x + (v/ω) (sin(θ + ω dt) − sin θ)
    y' = y − (v/ω) (cos(θ + ω dt) − cos θ)
    θ' = θ + ω dt

and straight when ω = 0. Near ω = 0 the same arc is evaluated in the algebraically equal, well-conditioned form
``chord = v dt · sinc(ω dt / 2)`` along the mean heading ``θ + ω dt / 2``, so there is no 0/0.
"""

from __future__ import annotations

import numpy as np

from crowdzoo.config import RobotConfig


def clip_control(control: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """Clip (v, ω) to the unicycle limits v ∈ [v_min, v_max], |ω| ≤ ω_max. Shape: (B, 2) -> (B, 2)."""
    out = np.empty_like(control, dtype=np.float64)
    out[..., 0] = np.clip(control[..., 0], robot.v_min, robot.v_max)
    out[..., 1] = np.clip(control[..., 1], -robot.omega_max, robot.omega_max)
    return out


def unicycle_step(pose: np.ndarray, control: np.ndarray, dt: float) -> np.ndarray:
    """Exact arc update of the unicycle; limits are not applied here (see `clip_control`).

    Args:
        pose: (B, 3) x, y (m), θ (rad).
        control: (B, 2) v (m/s), ω (rad/s).
        dt: step (s).

    Returns:
        (B, 3) the new pose; θ is wrapped to (−π, π].
    """
    v = control[..., 0]
    w = control[..., 1]
    theta = pose[..., 2]
    half = 0.5 * w * dt
    # sinc(half) = sin(half)/half; np.sinc is the normalised sinc, hence the division by π.
    chord = v * dt * np.sinc(half / np.pi)
    mid = theta + half
    out = np.empty_like(pose, dtype=np.float64)
    out[..., 0] = pose[..., 0] + chord * np.cos(mid)
    out[..., 1] = pose[..., 1] + chord * np.sin(mid)
    out[..., 2] = wrap_angle(theta + w * dt)
    return out


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to (−π, π]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def holonomic_to_unicycle(velocity: np.ndarray, heading: np.ndarray, dt: float, robot: RobotConfig) -> np.ndarray:
    """Map a desired holonomic velocity to (v, ω), as HiCrowd and CrowdNav++ do for ORCA-like policies.

    v is the norm of the velocity vector and ω the turning angle between the robot's heading and the velocity,
    taken over one step (ω = Δθ / dt); both are then clipped to the unicycle limits.

    velocity: (B, 2) m/s world frame; heading: (B,) rad. Returns (B, 2).
    """
    speed = np.hypot(velocity[..., 0], velocity[..., 1])
    target = np.arctan2(velocity[..., 1], velocity[..., 0])
    turn = np.where(speed > 0.0, wrap_angle(target - heading), 0.0)
    control = np.stack([speed, turn / dt], axis=-1)
    return clip_control(control, robot)

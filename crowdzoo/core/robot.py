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

import math

import numpy as np
from numba import njit

from crowdzoo.config import RobotConfig


def clip_control(control: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """Clip (v, ω) to the unicycle limits v ∈ [v_min, v_max], |ω| ≤ ω_max. Shape: (B, 2) -> (B, 2)."""
    out = np.empty_like(control, dtype=np.float64)
    out[..., 0] = np.clip(control[..., 0], robot.v_min, robot.v_max)
    out[..., 1] = np.clip(control[..., 1], -robot.omega_max, robot.omega_max)
    return out


def limit_acceleration(control: np.ndarray, previous: np.ndarray, robot: RobotConfig, dt: float) -> np.ndarray:
    """Move each command at most ``max_accel·dt`` (v) and ``max_yaw_accel·dt`` (ω) away from the previous one.

    The acceleration limits of `RobotConfig` (None: that channel unlimited, HiCrowd's ideal unicycle), applied
    per channel as a base controller does. Shapes: (B, 2), (B, 2) -> (B, 2). Returns `control` itself (not a
    copy) when the robot has no limits.
    """
    if not robot.accel_limited:
        return control
    out = np.array(control, dtype=np.float64, copy=True)
    for k, a in enumerate((robot.max_accel, robot.max_yaw_accel)):
        if a is not None:
            step = a * dt
            out[..., k] = np.clip(out[..., k], previous[..., k] - step, previous[..., k] + step)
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
    pose = np.ascontiguousarray(pose, dtype=np.float64).reshape(-1, 3)
    control = np.ascontiguousarray(control, dtype=np.float64).reshape(-1, 2)
    out = np.empty_like(pose)
    arc_batch(pose, control, float(dt), out)
    return out


@njit(cache=True, inline="always")
def _clip_scalar_bounds(x, lo, hi):
    """np.clip of one finite float between scalar bounds, bit for bit (x itself where it equals a bound, so a
    −0.0 stays −0.0)."""
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


@njit(cache=True, inline="always")
def _clip_array_bounds(x, lo, hi):
    """np.clip of one finite float between array bounds, bit for bit: NumPy's loop for array bounds computes
    min(max(x, lo), hi) and takes the bound where x equals it (which differs from the scalar loop only in the
    sign of a zero)."""
    x = x if x > lo else lo
    return x if x < hi else hi


@njit(cache=True)
def clip_limits(v, w, v_prev, w_prev, v_min, v_max, omega_max, dv, dw, accel_limited):
    """`clip_control` then `limit_acceleration` of one robot's (v, ω), compiled, with the same results bit for
    bit: dv, dw are ``max_accel·dt`` and ``max_yaw_accel·dt`` (NaN for an unlimited channel), applied only when
    `accel_limited`."""
    v = _clip_scalar_bounds(v, v_min, v_max)
    w = _clip_scalar_bounds(w, -omega_max, omega_max)
    if accel_limited:
        if not math.isnan(dv):
            v = _clip_array_bounds(v, v_prev - dv, v_prev + dv)
        if not math.isnan(dw):
            w = _clip_array_bounds(w, w_prev - dw, w_prev + dw)
    return v, w


@njit(cache=True)
def arc_batch(pose, control, dt, out):
    for b in range(pose.shape[0]):
        arc_step(pose[b, 0], pose[b, 1], pose[b, 2], control[b, 0], control[b, 1], dt, out[b])


SMALL_HALF_TURN = 1e-6
"""Below this |ω dt / 2| the sinc is evaluated by its series 1 − h²/6 (exact to double precision there)."""


@njit(cache=True, inline="always")
def wrap_scalar(a):
    """Wrap one angle to (−π, π]; angles already inside are returned unchanged."""
    if -math.pi < a <= math.pi:
        return a
    return math.pi - (math.pi - a) % (2.0 * math.pi)


@njit(cache=True, inline="always")
def arc(x, y, theta, v, w, dt):
    """One exact arc step of one robot: chord v·dt·sinc(ω dt/2) along θ + ω dt/2. Returns x', y', θ + ω dt
    (not wrapped). The single implementation the world and the MPC share."""
    half = 0.5 * w * dt
    if abs(half) < SMALL_HALF_TURN:
        sinc = 1.0 - half * half / 6.0
    else:
        sinc = math.sin(half) / half
    chord = v * dt * sinc
    mid = theta + half
    return x + chord * math.cos(mid), y + chord * math.sin(mid), theta + w * dt


@njit(cache=True)
def arc_step(x, y, theta, v, w, dt, out):
    """One exact arc step of one robot, written into out[0:3] (x, y, θ wrapped to (−π, π])."""
    nx, ny, nt = arc(x, y, theta, v, w, dt)
    out[0] = nx
    out[1] = ny
    out[2] = wrap_scalar(nt)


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

"""HiCrowd's low-level sampling MPC (Zhu et al., "HiCrowd", Sec. III-B), batched over environments.

The robot is a unicycle (x, y, θ) driven by (v, ω). Everything here is in the **robot frame**: the robot
starts each solve at the origin heading +x, and the observed pedestrians are given in that frame (as the
robot's observation, `crowdzoo.core.observation`, provides them).

Cost (the paper's)
------------------
Over the horizon H (`MPCConfig.horizon`) a control sequence u_0 … u_{H−1} moves the robot along
p_1 … p_H (p_0 = origin). Pedestrians are predicted with constant velocity, q^i_τ = q^i + v^i (τ+1) dt, so
that step τ ∈ [0, H−1] compares the robot after τ+1 controls with the pedestrians one more dt ahead, as the
public HiCrowd code does::

    J        = J_follow + J_safe (+ w_smooth · S, off by default)
    J_follow = min_τ ‖p_{τ+1} − f‖                        (f: the follow point)
    J_safe   = Σ_τ β^τ Σ_i exp(d_c − ‖p_{τ+1} − q^i_τ‖)   (masked pedestrians excluded)
    S        = Σ_{t≥1} ‖u_t − u_{t−1}‖² (+ ‖u_0 − u_prev‖² when the previous control is given)

with β (`MPCConfig.beta`) and d_c (`MPCConfig.collision_distance`). The public code takes the nearest
pedestrian only; crowdzoo sums over all observed ones, as the paper's equation writes it, unless
``safety="nearest"`` asks for the public code's term (Σ_τ β^τ max_i exp(d_c − d_τ^i)).

The margin cost (crowdzoo's, off by default). The paper's J_safe is soft everywhere: it charges as much for a
pedestrian 1.5 m away as for a 1 m of lost progress (e^{−1} ≈ 0.37 per step, ≈ 2.4 over the discounted
horizon), so in a crowd the robot keeps its distance, circles and times out, yet nothing in it forbids the last
few centimetres before contact. ``safety_weight`` w_s and ``margin`` m with ``margin_weight`` w_m reshape each
pedestrian's term to::

    w_s · exp(d_c − d) + w_m · max(0, m − d)

a weak repulsion plus a steep hinge inside m (> d_c, so it bites before contact). With w_s = 1 and w_m = 0 it
is the paper's term, bit for bit (w_s folds into the exponent as d_c + ln w_s). The preset ``margin`` of
`crowdzoo.config.MPC_COSTS` holds the tuned values; `docs/experiments.md` tells how they were chosen.

The lookahead term (crowdzoo's, off by default). H = 10 steps of 0.1 s see 1 s ahead, and a pedestrian faster
than the robot that comes up from behind is still more than m away after 1 s if the robot runs ahead of it, so
the cheapest plan is to flee, and the robot is caught a second later. ``lookahead`` T (s) with
``lookahead_weight`` w_T adds, once per plan::

    w_T · β^H · Σ_i g(min_{s ∈ [0, T]} ‖(q^i_{H−1} + v^i s) − (p_H + v_H (cos θ_H, sin θ_H) s)‖)

(max over i with ``safety="nearest"``), where g is the per-pedestrian term above: each pedestrian's closest
approach over the T seconds after the horizon, the robot going on straight at its last speed v_H and the
pedestrian at constant velocity (closed form: the clamped minimum of a quadratic in s). It counts as one more
discounted step. A plan that steps out of the pedestrian's way ends with a closest approach far from it; a
plan that runs ahead ends with the pedestrian closing in. T = 0 leaves the cost as it was, bit for bit.
The preset ``lookahead`` of `crowdzoo.config.MPC_COSTS` holds the tuned values.

Static obstacles (crowdzoo's, for maps). The robot sees a map only through its range scan; the scan's hits
(beam endpoints with range < r_max, robot frame; `crowdzoo.control.follow.scan_points`) are given to `plan` as
``obstacle_points``. They add, per horizon step, a term for the *nearest* point only, d_τ = min_j ‖p_{τ+1} − s_j‖::

    J_static = Σ_τ β^τ [ g(d_τ + d_c − r) + w_wall · max(0, r + δ − d_τ) ]

with g the preset's per-pedestrian term above (w_s, m, w_m and "all"/"nearest" alike) and r the robot radius
(`RobotConfig.radius`). Why this shape: a scan point is a point of a surface, not a body, so the robot touches it
at d = r where it touches a pedestrian at d = d_c; shifting the distance by d_c − r (a pedestrian's radius) gives
each preset its own safety semantics against a wall (collision distance r, margin m − (d_c − r)). Only the
nearest point counts, because the scan samples surfaces: a sum would charge a wall for how many beams hit it (a
near wall by dozens), whichever preset sums its pedestrians. The soft terms alone let a plan cross a thin wall
(past the surface d grows again), so a steep hinge inside r + δ (`WALL_MARGIN`, `WALL_WEIGHT`) makes touching a
wall cost more than any plan can gain. With a lookahead T > 0 the nearest point's closest approach to the
straight continuation adds w_T β^H g(d* + d_c − r), as for pedestrians (a point does not move), without the
hinge: heading at a wall 2 m away is a soft cost, not a collision. Without points (``obstacle_points=None``, or
none masked in) nothing is added and every result is that of the cost above, bit for bit.

Solver
------
Sampling, deterministic, numba-compiled, each environment solved on its own (a batch equals single calls
bit for bit):

1. a fixed candidate set: the 82 constant (v, ω) arcs of the public HiCrowd code (`hicrowd_arc_grid`),
   plus two-segment sequences (one (v, ω) for the first H/2 steps, another for the rest) on a (v, ω)
   lattice, plus the previous control held constant when it is given (warm start);
2. a refinement around the best: a few iterations of a (1+λ) evolution strategy (the elitist relative of
   CEM): λ perturbations of the current best sequence, drawn once from a fixed seed (smooth, piecewise
   linear over the horizon, in antithetic pairs), scaled down each iteration and clipped to the unicycle
   limits; the best of each round becomes the next centre.

Acceleration limits. For a robot with `RobotConfig.max_accel` / ``max_yaw_accel`` (None by default: the
paper's unicycle changes (v, ω) at once) every sequence above is a *target*: the plan starts from the current
control (``prev_control``, then required) and moves each step at most max_accel·dt and max_yaw_accel·dt
towards it, which is what the world then executes (`crowdzoo.core.robot.limit_acceleration`). The 82 arcs
become ramps into those arcs, the same candidate count.

Because the candidate set contains the public code's 82 arcs and refinement only accepts strict
improvements, the returned cost is never above the 82-arc solver's (with acceleration limits: the 82 ramps).
Candidates are scored with an exact branch-and-bound: J_safe is a sum of positive terms, so a candidate is
dropped as soon as its partial sum reaches the best cost so far; the best candidate is always scored in full.
Two-segment candidates that share their first segment share its partial sums too. Neither shortcut changes a
single bit of the result.

Note on J_follow: being a minimum over the horizon, it does not grow when the robot moves away after
having come close; with a pedestrian in the way the cheapest plan can be to back off (the paper's cost).
The high-level policy's next follow point is what moves the robot on.

Motion model
------------
`unicycle_step` is HiCrowd's exact arc update (limits are not applied; the caller clips); the MPC rolls
candidates out with the same compiled arc, so its predicted path is exactly `unicycle_rollout` of its plan.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from crowdzoo.config import DEFAULT, MPC_COSTS, SAFETY_TERMS, MPCConfig, MPCCost, RobotConfig
from crowdzoo.core.robot import arc, wrap_scalar

__all__ = [
    "SAFETY_TERMS",
    "WALL_MARGIN",
    "WALL_WEIGHT",
    "SamplingMPC",
    "hicrowd_arc_grid",
    "unicycle_rollout",
    "unicycle_step",
]

WALL_MARGIN = 0.1
"""δ (m): J_static's wall hinge bites inside robot radius + δ of a static point (crowdzoo's choice): 0.1 m covers
the gap between scan points (a 72-beam scan is 5° apart, 0.09 m at 1 m) and one step of the horizon (v_max·dt)."""
WALL_WEIGHT = 100.0
"""w_wall (per m): the hinge's slope. One step 0.1 m inside it costs 10, ten times what the whole horizon can
gain in J_follow (≤ v_max·H·dt = 1 m), so no plan that touches a wall wins (crowdzoo's choice)."""


# --------------------------------------------------------------------------------------------------------------
# Unicycle (exact arc)
# --------------------------------------------------------------------------------------------------------------


@numba.njit(cache=True, inline="always")
def _arc(x, y, th, v, w, dt, wrap):
    """One exact arc step (`crowdzoo.core.robot.arc`, the world's own), θ optionally wrapped to (−π, π]."""
    x2, y2, th2 = arc(x, y, th, v, w, dt)
    if wrap:
        th2 = wrap_scalar(th2)
    return x2, y2, th2


@numba.njit(cache=True)
def _step_kernel(pose, control, dt, wrap, out):
    for b in range(pose.shape[0]):
        x, y, th = _arc(pose[b, 0], pose[b, 1], pose[b, 2], control[b, 0], control[b, 1], dt, wrap)
        out[b, 0] = x
        out[b, 1] = y
        out[b, 2] = th


@numba.njit(cache=True, inline="always")
def _rollout_one(ctrl, x, y, th, dt, wrap, path):
    """ctrl (H, 2) -> path (H+1, 3) starting at (x, y, th)."""
    path[0, 0] = x
    path[0, 1] = y
    path[0, 2] = th
    for t in range(ctrl.shape[0]):
        x, y, th = _arc(x, y, th, ctrl[t, 0], ctrl[t, 1], dt, wrap)
        path[t + 1, 0] = x
        path[t + 1, 1] = y
        path[t + 1, 2] = th


@numba.njit(cache=True)
def _rollout_kernel(controls, pose0, dt, wrap, out):
    for b in range(controls.shape[0]):
        _rollout_one(controls[b], pose0[b, 0], pose0[b, 1], pose0[b, 2], dt, wrap, out[b])


def _as_float_array(name: str, value, ndim: int, last: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    if arr.ndim != ndim or (last is not None and arr.shape[-1] != last):
        want = f"{ndim}-D" + (f" with last dimension {last}" if last is not None else "")
        raise ValueError(f"{name} must be {want}, got shape {arr.shape}")
    return np.ascontiguousarray(arr)


def _check_finite(name: str, arr: np.ndarray) -> None:
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")


def _check_dt(dt) -> float:
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt}")
    return dt


def unicycle_step(pose: np.ndarray, control: np.ndarray, dt: float, *, wrap: bool = True) -> np.ndarray:
    """HiCrowd's exact unicycle arc over one step of constant (v, ω); the limits are not applied here.

    x' = x + v/ω (sin(θ+ωdt) − sin θ), y' = y − v/ω (cos(θ+ωdt) − cos θ), θ' = θ + ωdt, straight for ω = 0,
    evaluated as the algebraically equal chord v·dt·sinc(ωdt/2) along θ + ωdt/2 (no 0/0 near ω = 0; ω = 0
    gives exactly x + v dt cos θ, y + v dt sin θ). Compiled, deterministic bit for bit.

    Args:
        pose: (B, 3) x, y (m), θ (rad).
        control: (B, 2) v (m/s), ω (rad/s); clip to the limits before calling if needed.
        dt: step (s).
        wrap: wrap θ' to (−π, π] (the world's convention); False keeps θ + ω dt unwrapped.

    Returns:
        (B, 3) the new pose.
    """
    pose = _as_float_array("pose", pose, 2, 3)
    control = _as_float_array("control", control, 2, 2)
    if pose.shape[0] != control.shape[0]:
        raise ValueError(f"pose has batch {pose.shape[0]} but control has batch {control.shape[0]}")
    _check_finite("pose", pose)
    _check_finite("control", control)
    out = np.empty_like(pose)
    _step_kernel(pose, control, _check_dt(dt), bool(wrap), out)
    return out


def unicycle_rollout(
    controls: np.ndarray, dt: float, pose0: np.ndarray | None = None, *, wrap: bool = True
) -> np.ndarray:
    """Roll control sequences out with `unicycle_step`.

    Args:
        controls: (B, H, 2) v (m/s), ω (rad/s) per step.
        dt: step (s).
        pose0: (B, 3) start poses x, y (m), θ (rad); default the origin heading +x (the robot frame).
        wrap: wrap θ to (−π, π] after every step.

    Returns:
        (B, H+1, 3) poses; [:, 0] is pose0.
    """
    controls = _as_float_array("controls", controls, 3, 2)
    B = controls.shape[0]
    if pose0 is None:
        pose0 = np.zeros((B, 3))
    else:
        pose0 = _as_float_array("pose0", pose0, 2, 3)
        if pose0.shape[0] != B:
            raise ValueError(f"pose0 has batch {pose0.shape[0]} but controls has batch {B}")
    _check_finite("controls", controls)
    _check_finite("pose0", pose0)
    out = np.empty((B, controls.shape[1] + 1, 3))
    _rollout_kernel(controls, pose0, _check_dt(dt), bool(wrap), out)
    return out


# --------------------------------------------------------------------------------------------------------------
# Candidate sets
# --------------------------------------------------------------------------------------------------------------


def hicrowd_arc_grid(robot: RobotConfig = DEFAULT.robot, num_speeds: int = 9, num_turns: int = 9) -> np.ndarray:
    """The constant (v, ω) arcs of the public HiCrowd MPC: 9 speeds × 9 turn rates + standing still = 82.

    Speeds are ``linspace(v_min, v_max, num_speeds + 1)[1:]``, turn rates ``±linspace(0, ω_max, (num_turns+1)//2)``
    and the last arc is (v_min, 0).

    Returns:
        (num_speeds · num_turns + 1, 2) (v m/s, ω rad/s).
    """
    if num_speeds < 1 or num_turns < 1 or num_turns % 2 == 0:
        raise ValueError(f"num_speeds must be ≥ 1 and num_turns odd ≥ 1, got {num_speeds}, {num_turns}")
    v = np.linspace(robot.v_min, robot.v_max, num_speeds + 1)[1:]
    w = np.linspace(0.0, robot.omega_max, (num_turns + 1) // 2)
    w = np.concatenate([w, -w[1:]])
    V, W = np.meshgrid(v, w, indexing="ij")
    grid = np.stack([V.ravel(), W.ravel()], axis=-1)
    return np.concatenate([grid, [[robot.v_min, 0.0]]], axis=0)


def _two_segment_set(robot: RobotConfig, horizon: int, switch: int, num_speeds: int, num_turns: int) -> np.ndarray:
    """(v1, ω1) for steps [0, switch), (v2, ω2) after, on a lattice; constant and redundant ones left out."""
    speeds = np.linspace(robot.v_min, robot.v_max, num_speeds)
    turns = np.linspace(-robot.omega_max, robot.omega_max, num_turns)
    out = []
    for v1 in speeds:
        for w1 in turns:
            for v2 in speeds:
                for w2 in turns:
                    if v1 == v2 and w1 == w2:
                        continue  # a constant arc
                    if v1 == robot.v_min == 0.0 and v2 == 0.0:
                        continue  # never leaves the origin
                    if v2 == 0.0 and robot.v_min == 0.0 and w2 != 0.0:
                        continue  # turning on the spot at the end does not move the robot
                    seq = np.empty((horizon, 2))
                    seq[:switch] = (v1, w1)
                    seq[switch:] = (v2, w2)
                    out.append(seq)
    return np.asarray(out).reshape(-1, horizon, 2)


def _perturbations(horizon: int, count: int, knots: int, seed: int) -> np.ndarray:
    """Fixed smooth perturbations (count, H, 2): N(0, 1) at `knots` knots, linear in between, ± pairs."""
    rng = np.random.default_rng(seed)
    half = (count + 1) // 2
    at_knots = rng.standard_normal((half, knots, 2))
    t = np.linspace(0.0, knots - 1.0, horizon)
    lo = np.minimum(np.floor(t).astype(int), knots - 2) if knots > 1 else np.zeros(horizon, int)
    frac = (t - lo)[None, :, None]
    if knots > 1:
        noise = at_knots[:, lo] * (1.0 - frac) + at_knots[:, lo + 1] * frac
    else:
        noise = np.repeat(at_knots, horizon, axis=1)
    return np.ascontiguousarray(np.concatenate([noise, -noise], axis=0)[:count])


# --------------------------------------------------------------------------------------------------------------
# Cost and solver kernels
# --------------------------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _predict(hp, hv, mask, dt, horizon, qx, qy, vx, vy):
    """Compact the observed pedestrians and predict them with constant velocity: qx, qy (H, K), their
    velocities vx, vy (K,). Returns count."""
    n = 0
    for k in range(hp.shape[0]):
        if mask[k]:
            for t in range(horizon):
                s = (t + 1) * dt
                qx[t, n] = hp[k, 0] + hv[k, 0] * s
                qy[t, n] = hp[k, 1] + hv[k, 1] * s
            vx[n] = hv[k, 0]
            vy[n] = hv[k, 1]
            n += 1
    return n


@numba.njit(cache=True, inline="always")
def _pedestrian_term(dx, dy, d_c, margin, w_margin):
    """One pedestrian's J_safe term at offset (dx, dy): exp(d_c − d) (+ w_margin·(margin − d) inside the margin)."""
    d = math.sqrt(dx * dx + dy * dy)
    e = math.exp(d_c - d)
    if d < margin:
        e += w_margin * (margin - d)
    return e


@numba.njit(cache=True)
def _compact_static(points, mask, sp, reach):
    """Copy the masked static points (S, 2) that can be the nearest to a point within `reach` (m) of the origin
    into sp (S, 2), first rows; returns their count. With r the nearest point's distance from the origin, a
    point p with |p| ≤ reach has a point within reach + r, so only points with |s| ≤ 2 reach + r can be its
    nearest: leaving the others out changes no minimum."""
    r2 = math.inf
    for k in range(points.shape[0]):
        if mask[k]:
            d2 = points[k, 0] * points[k, 0] + points[k, 1] * points[k, 1]
            if d2 < r2:
                r2 = d2
    if r2 == math.inf:
        return 0
    lim = 2.0 * reach + math.sqrt(r2)
    lim2 = lim * lim * (1.0 + 1e-9) + 1e-12
    n = 0
    for k in range(points.shape[0]):
        if mask[k] and points[k, 0] * points[k, 0] + points[k, 1] * points[k, 1] <= lim2:
            sp[n, 0] = points[k, 0]
            sp[n, 1] = points[k, 1]
            n += 1
    return n


@numba.njit(cache=True, inline="always")
def _nearest_static(px, py, sp, ns):
    """Distance (m) from (px, py) to the nearest of the first ns static points sp (S, 2)."""
    best = math.inf
    for j in range(ns):
        dx = px - sp[j, 0]
        dy = py - sp[j, 1]
        dd = dx * dx + dy * dy
        if dd < best:
            best = dd
    return math.sqrt(best)


@numba.njit(cache=True, inline="always")
def _static_term(d, d_c, margin, w_margin, st):
    """J_static's term at distance d (m) from the nearest static point: the pedestrian term at d + shift
    (st[0] = d_c − robot radius) plus the wall hinge st[2] · max(0, st[1] − d)."""
    dd = d + st[0]
    e = math.exp(d_c - dd)
    if dd < margin:
        e += w_margin * (margin - dd)
    if d < st[1]:
        e += st[2] * (st[1] - d)
    return e


@numba.njit(cache=True)
def _static_lookahead(path, ctrl, sp, ns, d_c, margin, w_margin, lookahead, w_look, st):
    """The lookahead term of the static points: the pedestrian term (without the wall hinge) at the nearest
    point's closest approach to the robot going on straight at its last speed for `lookahead` s, times w_look."""
    if lookahead <= 0.0 or ns == 0:
        return 0.0
    H = ctrl.shape[0]
    px = path[H, 0]
    py = path[H, 1]
    th = path[H, 2]
    ux = -ctrl[H - 1, 0] * math.cos(th)  # a point's velocity relative to the robot
    uy = -ctrl[H - 1, 0] * math.sin(th)
    uu = ux * ux + uy * uy
    best = math.inf
    for j in range(ns):
        rx = sp[j, 0] - px
        ry = sp[j, 1] - py
        t = 0.0
        if uu > 0.0:
            t = min(max(-(rx * ux + ry * uy) / uu, 0.0), lookahead)
        dx = rx + ux * t
        dy = ry + uy * t
        dd = dx * dx + dy * dy
        if dd < best:
            best = dd
    dd = math.sqrt(best) + st[0]
    e = math.exp(d_c - dd)
    if dd < margin:
        e += w_margin * (margin - dd)
    return w_look * e


@numba.njit(cache=True)
def _lookahead(path, ctrl, qx, qy, vx, vy, n, d_c, nearest, margin, w_margin, lookahead, w_look):
    """The lookahead term: each pedestrian's J_safe term at its closest approach over the `lookahead` seconds
    after the horizon, the robot going on straight at its last speed and the pedestrians at constant velocity;
    times w_look (which includes β^H). 0 when lookahead is 0."""
    if lookahead <= 0.0 or n == 0:
        return 0.0
    H = ctrl.shape[0]
    px = path[H, 0]
    py = path[H, 1]
    th = path[H, 2]
    rvx = ctrl[H - 1, 0] * math.cos(th)
    rvy = ctrl[H - 1, 0] * math.sin(th)
    s = 0.0
    for i in range(n):
        rx = qx[H - 1, i] - px
        ry = qy[H - 1, i] - py
        ux = vx[i] - rvx
        uy = vy[i] - rvy
        uu = ux * ux + uy * uy
        t = 0.0
        if uu > 0.0:
            t = min(max(-(rx * ux + ry * uy) / uu, 0.0), lookahead)
        e = _pedestrian_term(rx + ux * t, ry + uy * t, d_c, margin, w_margin)
        if nearest:
            s = max(s, e)
        else:
            s += e
    return w_look * s


@numba.njit(cache=True)
def _follow_smooth(path, ctrl, fx, fy, w_smooth, prev, has_prev):
    """J_follow (+ w_smooth S) of one sequence."""
    H = ctrl.shape[0]
    follow = math.inf
    for t in range(H):
        dx = path[t + 1, 0] - fx
        dy = path[t + 1, 1] - fy
        d = math.sqrt(dx * dx + dy * dy)
        if d < follow:
            follow = d
    if w_smooth > 0.0:
        s = 0.0
        if has_prev:
            dv = ctrl[0, 0] - prev[0]
            dw = ctrl[0, 1] - prev[1]
            s += dv * dv + dw * dw
        for t in range(1, H):
            dv = ctrl[t, 0] - ctrl[t - 1, 0]
            dw = ctrl[t, 1] - ctrl[t - 1, 1]
            s += dv * dv + dw * dw
        follow += w_smooth * s
    return follow


@numba.njit(cache=True)
def _safe_from(path, qx, qy, n, beta_pow, d_c, nearest, margin, w_margin, start, safe, head, bound, cum, sp, ns, st):
    """Continue J_safe (+ J_static with ns > 0 static points) from step `start` (partial sum `safe`), writing
    partial sums to cum (H,).

    Returns (safe, steps done): stops early, with the partial sum, once head + safe ≥ bound.
    """
    H = beta_pow.shape[0]
    if head + safe >= bound:
        return safe, start
    for t in range(start, H):
        px = path[t + 1, 0]
        py = path[t + 1, 1]
        s = 0.0
        for i in range(n):
            e = _pedestrian_term(px - qx[t, i], py - qy[t, i], d_c, margin, w_margin)
            if nearest:
                s = max(s, e)
            else:
                s += e
        if ns > 0:
            s += _static_term(_nearest_static(px, py, sp, ns), d_c, margin, w_margin, st)
        safe += beta_pow[t] * s
        cum[t] = safe
        if head + safe >= bound:
            return safe, t + 1
    return safe, H


@numba.njit(cache=True)
def _sequence_cost(
    path, ctrl, fx, fy, qx, qy, vx, vy, n, beta_pow, d_c, nearest, margin, w_margin, lookahead, w_look, w_smooth,
    prev, has_prev, bound, cum, sp, ns, st,
):
    """J (+ w_smooth S) = (J_follow + w_smooth S) + J_safe (+ the lookahead term); +inf as soon as a partial sum
    reaches `bound`."""
    head = _follow_smooth(path, ctrl, fx, fy, w_smooth, prev, has_prev)
    safe, done = _safe_from(path, qx, qy, n, beta_pow, d_c, nearest, margin, w_margin, 0, 0.0, head, bound, cum,
                            sp, ns, st)
    if done < beta_pow.shape[0] or head + safe >= bound:
        return math.inf
    safe += _lookahead(path, ctrl, qx, qy, vx, vy, n, d_c, nearest, margin, w_margin, lookahead, w_look)
    if ns > 0:
        safe += _static_lookahead(path, ctrl, sp, ns, d_c, margin, w_margin, lookahead, w_look, st)
    if head + safe >= bound:
        return math.inf
    return head + safe


@numba.njit(cache=True)
def _evaluate_kernel(
    controls, follow, hp, hv, mask, prev, has_prev, dt, beta_pow, d_c, nearest, margin, w_margin, lookahead, w_look,
    w_smooth, spts, smask, st, out,
):
    """Full cost of given sequences controls (B, C, H, 2) -> out (B, C)."""
    B, C, H = controls.shape[0], controls.shape[1], controls.shape[2]
    K = hp.shape[1]
    path = np.empty((H + 1, 3))
    qx = np.empty((H, K))
    qy = np.empty((H, K))
    vx = np.empty(K)
    vy = np.empty(K)
    cum = np.empty(H)
    sp = np.empty((spts.shape[1], 2))
    for b in range(B):
        n = _predict(hp[b], hv[b], mask[b], dt, H, qx, qy, vx, vy)
        ns = _compact_static(spts[b], smask[b], sp, math.inf)  # given sequences may leave the limits' reach
        for c in range(C):
            _rollout_one(controls[b, c], 0.0, 0.0, 0.0, dt, True, path)
            out[b, c] = _sequence_cost(
                path, controls[b, c], follow[b, 0], follow[b, 1], qx, qy, vx, vy, n, beta_pow, d_c, nearest, margin,
                w_margin, lookahead, w_look, w_smooth, prev[b], has_prev, math.inf, cum, sp, ns, st,
            )


@numba.njit(cache=True, inline="always")
def _ramp(target, start, v0, w0, dv, dw, v_min, v_max, w_max, out, path, dt):
    """Steps start … H−1 of out (H, 2): from the control before them ((v0, ω0) when start is 0, else
    out[start − 1]) each step moves at most (dv, dw) towards target (H, 2), within the limits; path (H+1, 3)
    is rolled out from path[start] (the origin at start 0). Steps before `start` are kept: the ramp is causal,
    so a sequence sharing its first `start` targets with the one already in `out` shares those steps too."""
    v = v0 if start == 0 else out[start - 1, 0]
    w = w0 if start == 0 else out[start - 1, 1]
    for t in range(start, target.shape[0]):
        v = min(max(target[t, 0], v - dv), v + dv)
        w = min(max(target[t, 1], w - dw), w + dw)
        v = min(max(v, v_min), v_max)
        w = min(max(w, -w_max), w_max)
        out[t, 0] = v
        out[t, 1] = w
    if start == 0:
        path[0, 0] = 0.0
        path[0, 1] = 0.0
        path[0, 2] = 0.0
    x, y, th = path[start, 0], path[start, 1], path[start, 2]
    for t in range(start, target.shape[0]):
        x, y, th = _arc(x, y, th, out[t, 0], out[t, 1], dt, True)
        path[t + 1, 0] = x
        path[t + 1, 1] = y
        path[t + 1, 2] = th


@numba.njit(cache=True)
def _solve_one(
    fx, fy, hp, hv, mask, prev, has_prev, base_ctrl, base_path, base_shared, noise, scales,
    dt, beta_pow, d_c, nearest, margin, w_margin, lookahead, w_look, w_smooth, v_min, v_max, w_max, limited, dv, dw,
    spts, smask, st, best_ctrl, best_path,
):
    C, H = base_ctrl.shape[0], base_ctrl.shape[1]
    K = hp.shape[0]
    qx = np.empty((H, K))
    qy = np.empty((H, K))
    vx = np.empty(K)
    vy = np.empty(K)
    n = _predict(hp, hv, mask, dt, H, qx, qy, vx, vy)
    sp = np.empty((spts.shape[0], 2))
    ns = _compact_static(spts, smask, sp, st[3])
    cand = np.empty((H, 2))
    cand_path = np.empty((H + 1, 3))
    center = np.empty((H, 2))
    cum = np.empty(H)
    v0 = min(max(prev[0], v_min), v_max)
    w0 = min(max(prev[1], -w_max), w_max)
    ramped = np.empty((H, 2))
    ramped_path = np.empty((H + 1, 3))

    best = math.inf
    found = False
    if has_prev:  # warm start: the previous control held over the horizon
        for t in range(H):
            cand[t, 0] = v0
            cand[t, 1] = w0
        _rollout_one(cand, 0.0, 0.0, 0.0, dt, True, cand_path)
        best = _sequence_cost(cand_path, cand, fx, fy, qx, qy, vx, vy, n, beta_pow, d_c, nearest, margin, w_margin,
                              lookahead, w_look, w_smooth, prev, has_prev, math.inf, cum, sp, ns, st)
        best_ctrl[:] = cand
        best_path[:] = cand_path
        found = True
    # The fixed set, with J_safe's partial sums shared along common prefixes: candidate c repeats the first
    # base_shared[c] controls of candidate c − 1, so its first partial sums are those already in `cum`.
    # With acceleration limits each fixed sequence is a target: the plan ramps to it from the current control
    # (`_ramp`, causal, so sequences with a common prefix still share their first controls and partial sums).
    valid = 0  # leading steps of `cum` that hold the partial sums of the current prefix
    for c in range(C):
        valid = min(valid, base_shared[c])
        if limited:  # `ramped` holds candidate c − 1's ramp in full, whatever its cost did
            _ramp(base_ctrl[c], base_shared[c], v0, w0, dv, dw, v_min, v_max, w_max, ramped, ramped_path, dt)
            c_ctrl = ramped
            c_path = ramped_path
        else:
            c_ctrl = base_ctrl[c]
            c_path = base_path[c]
        head = _follow_smooth(c_path, c_ctrl, fx, fy, w_smooth, prev, has_prev)
        start = valid
        safe = cum[start - 1] if start > 0 else 0.0
        safe, done = _safe_from(c_path, qx, qy, n, beta_pow, d_c, nearest, margin, w_margin, start, safe, head, best,
                                cum, sp, ns, st)
        valid = done
        if done == H:  # not pruned; the lookahead term is ≥ 0 and needs the whole plan, so it comes after pruning
            safe += _lookahead(c_path, c_ctrl, qx, qy, vx, vy, n, d_c, nearest, margin, w_margin, lookahead, w_look)
            if ns > 0:
                safe += _static_lookahead(c_path, c_ctrl, sp, ns, d_c, margin, w_margin, lookahead, w_look, st)
            if head + safe < best or not found:  # (`not found`: keep the first even if it overflowed)
                best = head + safe
                best_ctrl[:] = c_ctrl
                best_path[:] = c_path
                found = True

    for it in range(scales.shape[0]):
        center[:] = best_ctrl
        sv = scales[it, 0]
        sw = scales[it, 1]
        for p in range(noise.shape[0]):
            for t in range(H):
                v = center[t, 0] + sv * noise[p, t, 0]
                w = center[t, 1] + sw * noise[p, t, 1]
                cand[t, 0] = min(max(v, v_min), v_max)
                cand[t, 1] = min(max(w, -w_max), w_max)
            if limited:
                _ramp(cand, 0, v0, w0, dv, dw, v_min, v_max, w_max, cand, cand_path, dt)
            else:
                _rollout_one(cand, 0.0, 0.0, 0.0, dt, True, cand_path)
            cost = _sequence_cost(cand_path, cand, fx, fy, qx, qy, vx, vy, n, beta_pow, d_c, nearest, margin,
                                  w_margin, lookahead, w_look, w_smooth, prev, has_prev, best, cum, sp, ns, st)
            if cost < best:
                best = cost
                best_ctrl[:] = cand
                best_path[:] = cand_path
    return best


@numba.njit(cache=True)
def _solve_kernel(
    follow, hp, hv, mask, prev, has_prev, base_ctrl, base_path, base_shared, noise, scales,
    dt, beta_pow, d_c, nearest, margin, w_margin, lookahead, w_look, w_smooth, v_min, v_max, w_max, limited, dv, dw,
    spts, smask, st, out_ctrl, out_path, out_cost,
):
    for b in range(follow.shape[0]):
        out_cost[b] = _solve_one(
            follow[b, 0], follow[b, 1], hp[b], hv[b], mask[b], prev[b], has_prev, base_ctrl, base_path,
            base_shared, noise, scales, dt, beta_pow, d_c, nearest, margin, w_margin, lookahead, w_look, w_smooth,
            v_min, v_max, w_max, limited, dv, dw, spts[b], smask[b], st,
            out_ctrl[b], out_path[b],
        )


# --------------------------------------------------------------------------------------------------------------
# Public solver
# --------------------------------------------------------------------------------------------------------------


class SamplingMPC:
    """HiCrowd's sampling MPC (Sec. III-B), batched, deterministic and compiled.

    Minimises J = J_follow + J_safe over H-step (v, ω) sequences within the unicycle limits (module
    docstring for the exact cost and the solver). Stateless: the same inputs always give the same output,
    and each environment of a batch gets exactly the result of solving it alone.

    Args:
        mpc: horizon H, discount β, collision distance d_c.
        robot: unicycle limits v ∈ [v_min, v_max], |ω| ≤ ω_max, and optional acceleration limits (plans then
            ramp from ``prev_control``, see the module docstring).
        dt: control step (s).
        two_segment_speeds: speeds in the two-segment lattice (0 disables two-segment candidates).
        two_segment_turns: turn rates in the two-segment lattice (odd, so that ω = 0 is included).
        switch_step: first step of the second segment; default H // 2.
        refine_iters: refinement iterations (0: candidate set only).
        refine_samples: perturbations per iteration (λ).
        refine_scale: (v, ω) perturbation std of the first iteration as fractions of (v_max − v_min, ω_max).
        refine_decay: factor applied to the perturbation std after each iteration.
        refine_knots: knots of the piecewise-linear perturbations over the horizon.
        smooth_weight: w_smooth on S = Σ‖u_t − u_{t−1}‖² (incl. the previous control when given). 0 keeps the
            paper's J exactly.
        cost: the safety cost (`crowdzoo.config.MPCCost`; the presets are `crowdzoo.config.MPC_COSTS`); the
            default is the paper's J_safe.
        seed: seed of the fixed perturbation set (drawn once, here).
        wall_margin: δ (m) of J_static's wall hinge, which bites inside robot radius + δ of a static point
            (module docstring, "Static obstacles"); default `WALL_MARGIN`.
        wall_weight: w_wall of that hinge, per m inside it; default `WALL_WEIGHT`.
    """

    def __init__(
        self,
        mpc: MPCConfig = DEFAULT.mpc,
        robot: RobotConfig = DEFAULT.robot,
        dt: float = DEFAULT.world.dt,
        *,
        two_segment_speeds: int = 3,
        two_segment_turns: int = 7,
        switch_step: int | None = None,
        refine_iters: int = 3,
        refine_samples: int = 32,
        refine_scale: tuple[float, float] = (0.25, 0.5),
        refine_decay: float = 0.5,
        refine_knots: int = 3,
        smooth_weight: float = 0.0,
        cost: MPCCost = MPC_COSTS["paper"],
        seed: int = 0,
        wall_margin: float = WALL_MARGIN,
        wall_weight: float = WALL_WEIGHT,
    ) -> None:
        if not isinstance(mpc, MPCConfig):
            raise TypeError(f"mpc must be an MPCConfig, got {type(mpc).__name__}")
        if not isinstance(robot, RobotConfig):
            raise TypeError(f"robot must be a RobotConfig, got {type(robot).__name__}")
        H = int(mpc.horizon)
        if H < 1:
            raise ValueError(f"mpc.horizon must be ≥ 1, got {mpc.horizon}")
        if not (robot.v_min <= robot.v_max and robot.omega_max >= 0.0):
            raise ValueError(f"robot limits are inconsistent: {robot}")
        if two_segment_speeds < 0 or (two_segment_speeds and (two_segment_turns < 1 or two_segment_turns % 2 == 0)):
            raise ValueError("two_segment_speeds must be ≥ 0 and two_segment_turns odd ≥ 1")
        switch = H // 2 if switch_step is None else int(switch_step)
        if not 0 < switch < H and two_segment_speeds and H > 1:
            raise ValueError(f"switch_step must lie in (0, {H}), got {switch}")
        if refine_iters < 0 or refine_samples < 0 or refine_knots < 1:
            raise ValueError("refine_iters and refine_samples must be ≥ 0 and refine_knots ≥ 1")
        if not isinstance(cost, MPCCost):
            raise TypeError(f"cost must be an MPCCost (crowdzoo.config.mpc_cost makes one), got {type(cost).__name__}")
        if not (smooth_weight >= 0.0 and math.isfinite(smooth_weight)):
            raise ValueError(f"smooth_weight must be finite and ≥ 0, got {smooth_weight}")
        self.mpc = mpc
        self.cost = cost
        """The safety cost (`MPCCost`)."""
        safety, safety_weight = cost.safety, float(cost.safety_weight)
        self.robot = robot
        self.dt = _check_dt(dt)
        self.horizon = H
        self.smooth_weight = float(smooth_weight)
        self.safety = safety
        self._nearest = safety == "nearest"
        self.safety_weight = float(safety_weight)
        self.margin = float(cost.margin)
        self.margin_weight = float(cost.margin_weight)
        self.lookahead = float(cost.lookahead)
        self.lookahead_weight = float(cost.lookahead_weight)
        # w · exp(d_c − d) = exp(d_c + ln w − d): the weight folds into the exponent (exactly d_c when w = 1)
        self._d_c = float(mpc.collision_distance) + math.log(safety_weight) if safety_weight > 0 else -math.inf

        arcs = np.repeat(hicrowd_arc_grid(robot)[:, None, :], H, axis=1)
        sets = [arcs]
        if two_segment_speeds and H > 1:
            sets.append(_two_segment_set(robot, H, switch, two_segment_speeds, two_segment_turns))
        self.candidates = np.ascontiguousarray(np.concatenate(sets, axis=0))
        """(C, H, 2) the fixed candidate sequences; the first 82 are the public HiCrowd arcs."""
        self._candidate_paths = unicycle_rollout(self.candidates, self.dt)
        same = self.candidates[1:] == self.candidates[:-1]  # (C−1, H, 2)
        prefix = np.cumprod(np.all(same, axis=-1), axis=-1).sum(axis=-1)
        self._shared = np.concatenate([[0], prefix]).astype(np.int64)
        iters = refine_iters if refine_samples else 0
        self._noise = (
            _perturbations(H, refine_samples, min(refine_knots, H), seed) if refine_samples else np.zeros((0, H, 2))
        )
        base = np.array([refine_scale[0] * (robot.v_max - robot.v_min), refine_scale[1] * robot.omega_max])
        self._scales = np.ascontiguousarray(base[None, :] * refine_decay ** np.arange(iters)[:, None])
        self._beta_pow = float(mpc.beta) ** np.arange(H, dtype=np.float64)
        self._w_look = self.lookahead_weight * float(mpc.beta) ** H  # the lookahead term counts as step H
        self._dv = math.inf if robot.max_accel is None else float(robot.max_accel) * self.dt
        self._dw = math.inf if robot.max_yaw_accel is None else float(robot.max_yaw_accel) * self.dt
        for name, val in (("wall_margin", wall_margin), ("wall_weight", wall_weight)):
            if not (math.isfinite(val) and val >= 0.0):
                raise ValueError(f"{name} must be finite and ≥ 0, got {val}")
        self.wall_margin = float(wall_margin)
        self.wall_weight = float(wall_weight)
        # J_static's constants: the shift d_c − robot radius, the hinge's distance and its weight
        # and how far from the origin a plan (or its lookahead's straight continuation) can reach
        speed = max(abs(float(robot.v_min)), abs(float(robot.v_max)))
        reach = speed * (H * self.dt + self.lookahead)
        self._static = np.array([float(mpc.collision_distance) - float(robot.radius),
                                 float(robot.radius) + self.wall_margin, self.wall_weight, reach])

    @property
    def num_evaluations(self) -> int:
        """Sequences scored per environment and solve (upper bound; the warm start adds one)."""
        return int(self.candidates.shape[0] + self._noise.shape[0] * self._scales.shape[0])

    # ----------------------------------------------------------------------------------------------------------

    def _inputs(self, follow_point, human_pos, human_vel, human_mask, prev_control):
        follow = _as_float_array("follow_point", follow_point, 2, 2)
        B = follow.shape[0]
        hp = _as_float_array("human_pos", human_pos, 3, 2)
        hv = _as_float_array("human_vel", human_vel, 3, 2)
        if hp.shape[0] != B or hv.shape != hp.shape:
            raise ValueError(
                f"human_pos {hp.shape} and human_vel {hv.shape} must both be (B, K, 2) with B = {B} (follow_point)"
            )
        mask_arr = np.asarray(human_mask)
        if mask_arr.shape != hp.shape[:2]:
            raise ValueError(f"human_mask must have shape {hp.shape[:2]} (B, K), got {mask_arr.shape}")
        if mask_arr.dtype != np.bool_:
            if not np.issubdtype(mask_arr.dtype, np.number) or not np.all((mask_arr == 0) | (mask_arr == 1)):
                raise ValueError("human_mask must be boolean or hold only 0 and 1")
        mask = np.ascontiguousarray(mask_arr.astype(np.bool_))
        _check_finite("follow_point", follow)
        if not np.all(np.isfinite(hp[mask])):
            raise ValueError("human_pos contains NaN or inf for an observed (mask 1) pedestrian")
        if not np.all(np.isfinite(hv[mask])):
            raise ValueError("human_vel contains NaN or inf for an observed (mask 1) pedestrian")
        if prev_control is None:
            prev = np.zeros((B, 2))
            has_prev = False
        else:
            prev = _as_float_array("prev_control", prev_control, 2, 2)
            if prev.shape[0] != B:
                raise ValueError(f"prev_control must have shape ({B}, 2), got {prev.shape}")
            _check_finite("prev_control", prev)
            has_prev = True
        return follow, hp, hv, mask, prev, has_prev

    @staticmethod
    def _static_inputs(B, obstacle_points, obstacle_mask):
        if obstacle_points is None:
            if obstacle_mask is not None:
                raise ValueError("obstacle_mask was given without obstacle_points")
            return np.zeros((B, 0, 2)), np.zeros((B, 0), np.bool_)
        pts = _as_float_array("obstacle_points", obstacle_points, 3, 2)
        if pts.shape[0] != B:
            raise ValueError(f"obstacle_points must have shape ({B}, S, 2), got {pts.shape}")
        if obstacle_mask is None:
            m = np.ones(pts.shape[:2], np.bool_)
        else:
            m = np.asarray(obstacle_mask)
            if m.shape != pts.shape[:2]:
                raise ValueError(f"obstacle_mask must have shape {pts.shape[:2]} (B, S), got {m.shape}")
            m = np.ascontiguousarray(m > 0.5 if m.dtype != np.bool_ else m)
        if not np.all(np.isfinite(pts[m])):
            raise ValueError("obstacle_points contains NaN or inf for a masked-in point")
        return pts, m

    def plan(
        self,
        follow_point: np.ndarray,
        human_pos: np.ndarray,
        human_vel: np.ndarray,
        human_mask: np.ndarray,
        prev_control: np.ndarray | None = None,
        *,
        obstacle_points: np.ndarray | None = None,
        obstacle_mask: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Best control sequence, its predicted path and its cost.

        Args:
            follow_point: (B, 2) follow point f in the robot frame (m).
            human_pos: (B, K, 2) observed pedestrian positions in the robot frame (m); K may be 0.
            human_vel: (B, K, 2) their velocities in the robot frame (m/s).
            human_mask: (B, K) bool or 0/1; 0 rows are padding and never act as pedestrians (any values).
            prev_control: (B, 2) the control (v m/s, ω rad/s) applied last, tried as a warm start (and the
                reference of the smoothness term); optional.
            obstacle_points: (B, S, 2) static obstacle points in the robot frame (m), e.g. the range scan's hits
                (`crowdzoo.control.follow.scan_points`); they add J_static (module docstring). None: no static
                obstacles, the cost as without maps, bit for bit.
            obstacle_mask: (B, S) bool or 0/1, which points are real (default all).

        Returns:
            controls: (B, H, 2) (v m/s, ω rad/s) within the unicycle limits.
            path: (B, H+1, 3) predicted robot poses x, y (m), θ (rad) in the robot frame; [:, 0] is the origin.
            cost: (B,) J of the plan (+ w_smooth S if enabled).
        """
        follow, hp, hv, mask, prev, has_prev = self._inputs(follow_point, human_pos, human_vel, human_mask, prev_control)
        if self.robot.accel_limited and not has_prev:
            raise ValueError(
                "this robot has acceleration limits (RobotConfig.max_accel / max_yaw_accel), so the MPC plans from "
                "its current control: pass prev_control, the (B, 2) (v, ω) it applied last"
            )
        B, H = follow.shape[0], self.horizon
        spts, smask = self._static_inputs(B, obstacle_points, obstacle_mask)
        ctrl = np.empty((B, H, 2))
        path = np.empty((B, H + 1, 3))
        cost = np.empty(B)
        r = self.robot
        _solve_kernel(
            follow, hp, hv, mask, prev, has_prev, self.candidates, self._candidate_paths, self._shared,
            self._noise, self._scales,
            self.dt, self._beta_pow, self._d_c, self._nearest, self.margin, self.margin_weight, self.lookahead,
            self._w_look, self.smooth_weight,
            float(r.v_min), float(r.v_max), float(r.omega_max), r.accel_limited, self._dv, self._dw,
            spts, smask, self._static, ctrl, path, cost,
        )
        return ctrl, path, cost

    def solve(
        self,
        follow_point: np.ndarray,
        human_pos: np.ndarray,
        human_vel: np.ndarray,
        human_mask: np.ndarray,
        prev_control: np.ndarray | None = None,
        *,
        obstacle_points: np.ndarray | None = None,
        obstacle_mask: np.ndarray | None = None,
    ) -> np.ndarray:
        """The first control of the best plan. Same arguments as `plan`. Returns (B, 2) (v m/s, ω rad/s)."""
        return self.plan(follow_point, human_pos, human_vel, human_mask, prev_control,
                         obstacle_points=obstacle_points, obstacle_mask=obstacle_mask)[0][:, 0]

    def evaluate(
        self,
        controls: np.ndarray,
        follow_point: np.ndarray,
        human_pos: np.ndarray,
        human_vel: np.ndarray,
        human_mask: np.ndarray,
        prev_control: np.ndarray | None = None,
        *,
        obstacle_points: np.ndarray | None = None,
        obstacle_mask: np.ndarray | None = None,
    ) -> np.ndarray:
        """The cost J (+ w_smooth S) of given sequences, as the solver scores them (limits not applied).

        Args:
            controls: (B, C, H, 2) C sequences per environment (v m/s, ω rad/s).
            follow_point, human_pos, human_vel, human_mask, prev_control, obstacle_points, obstacle_mask: as in
                `plan`.

        Returns:
            (B, C) costs.
        """
        follow, hp, hv, mask, prev, has_prev = self._inputs(follow_point, human_pos, human_vel, human_mask, prev_control)
        controls = _as_float_array("controls", controls, 4, 2)
        if controls.shape[0] != follow.shape[0] or controls.shape[2] != self.horizon:
            raise ValueError(f"controls must have shape ({follow.shape[0]}, C, {self.horizon}, 2), got {controls.shape}")
        _check_finite("controls", controls)
        spts, smask = self._static_inputs(follow.shape[0], obstacle_points, obstacle_mask)
        out = np.empty(controls.shape[:2])
        _evaluate_kernel(
            controls, follow, hp, hv, mask, prev, has_prev, self.dt, self._beta_pow,
            self._d_c, self._nearest, self.margin, self.margin_weight, self.lookahead, self._w_look, self.smooth_weight,
            spts, smask, self._static, out,
        )
        return out

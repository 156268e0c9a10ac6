"""A space-time follow-point planner: where the robot should be in 1 s so that it can still get through the crowd.

The MPC (`crowdzoo.control.mpc`) sees H = 10 steps of 0.1 s ahead. In a fast pedestrian stream that is too short
to tell a gap that stays open from one that closes on the robot a second later: aimed at a point across the stream,
the MPC enters it and is carried along or caught (most of `mpc-lookahead`'s offline ETH-UCY failures). Waiting at
the edge for a gap needs a longer look at where everyone will be.

`SpaceTimePlanner` takes that look over ``horizon`` (3 s) on a grid in the robot frame, with the MPC's own
prediction model: every observed pedestrian walks on at constant velocity. It grows the set of cells the robot can
occupy at each planning step of ``step`` s without coming closer than the clearance r(t) = ``clearance`` +
``growth`` · t to any predicted pedestrian (the reachable-set recursion of `crowdzoo.eval.reachability`, applied to
predictions instead of the recorded future)::

    R_0 = {robot},   R_k = (R_{k−1} ⊕ disc(v_max · step)) \\ {cells within r(k · step) of a pedestrian at k · step}

The robot is relaxed to a holonomic disc of speed ≤ v_max there; the MPC below turns the plan into unicycle
controls. The planner then picks a target: the first cell that reaches the goal (within `WorldConfig.goal_radius`)
or, when none does within the horizon, the cell of the last non-empty R_k nearest the goal. It traces a path back
to the robot, at each step back the cell of R_{k} within one step of the next that lies closest to where a
constant-speed path from the robot would be (the straightest path), and returns the path's position at
``follow_time`` (2 s): the follow point. A path that waits at the edge of a stream has that
position near the robot, so the MPC holds back; one through a gap has it across.

Each row gets a status (`PLANNED`, or `ARRIVING` when the goal is reached within ``follow_time``, or `BLOCKED`
when no cell is left after the first step); callers use their own follow point for the last two (the "plan" prior
of `crowdzoo.policies.hicrowd` uses the carrot). A reachable set that empties between the first step and
``follow_time`` still gives `PLANNED`, with the point nearest the goal at its last non-empty step.

Maps. The robot sees static obstacles only through its range scan; `plan` takes the scan's hits as
``obstacle_points`` and removes every cell within `SpaceTimePlanner.obstacle_clearance` (robot radius +
`OBSTACLE_MARGIN`) of one from every R_k, k ≥ 1, as a pedestrian that never moves. The target is still the
reachable cell nearest the goal in a straight line: the planner is local and knows no route round a wall beyond
its 3 s look (a policy sees only its observation); in a dead end facing the goal it waits at the wall.

The defaults were chosen on ETH-UCY *train* episodes (`docs/experiments.md`, "Space-time planner"). Compiled with
numba, deterministic, each row planned on its own (a batch equals single calls bit for bit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from crowdzoo.config import DEFAULT, RobotConfig, WorldConfig, _Config

PLANNED, ARRIVING, BLOCKED = 0, 1, 2
"""`SpaceTimePlanner.plan` statuses: a follow point was planned; the goal is reached within ``follow_time``; no
collision-free cell was left after the first planning step."""

__all__ = ["ARRIVING", "BLOCKED", "OBSTACLE_MARGIN", "PLANNED", "PlannerConfig", "SpaceTimePlanner", "dilate_disc",
           "disc_widths"]


@dataclass(frozen=True)
class PlannerConfig(_Config):
    """`SpaceTimePlanner`'s constants (crowdzoo's), chosen on ETH-UCY *train* episodes (`docs/experiments.md`,
    "Space-time planner")."""

    horizon: float = 3.0
    """How far ahead (s) the planner looks: pedestrians walking at 1.4 m/s cross r_obs = 5 m in about 3.5 s, so
    a longer look sees no one new."""
    step: float = 0.2
    """Planning step (s): the robot moves up to v_max · step (2 cells) per step."""
    cell: float = 0.1
    """Grid cell (m)."""
    clearance: float = 0.65
    """r(0) (m): the closest a planned position may come to a predicted pedestrian; the MPC margin of
    the ``lookahead`` MPC cost (`crowdzoo.config.MPC_COSTS`; 0.65 m > d_c = 0.5 m)."""
    growth: float = 0.1
    """How fast (m/s) the clearance grows along the plan, r(t) = clearance + growth · t: constant-velocity
    predictions drift with time."""
    follow_time: float = 2.0
    """The plan's position this far ahead (s) is the follow point. HiCrowd holds a follow point for a decision
    (1 s), and a point 1 s ahead would be reached and waited at; 2 s keeps the robot moving along the plan. A
    point recomputed at every control step uses `REPLANNED` (1 s)."""

    def check(self) -> "PlannerConfig":
        for name in ("horizon", "step", "cell", "follow_time"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"PlannerConfig.{name} must be a positive number, got {v!r}")
        for name in ("clearance", "growth"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"PlannerConfig.{name} must be a number ≥ 0, got {v!r}")
        if self.follow_time > self.horizon:
            raise ValueError(f"PlannerConfig.follow_time ({self.follow_time} s) must not exceed its horizon "
                             f"({self.horizon} s)")
        return self


OBSTACLE_MARGIN = 0.15
"""(m) How much farther than the robot radius a planned position keeps from a static obstacle point (a range scan
hit): the 0.15 m that `PlannerConfig.clearance` (0.65 m) keeps over d_c (0.5 m). With 0.25 + 0.15 = 0.4 m the
blocked discs of a 72-beam scan's neighbouring hits overlap out to r_obs = 5 m (0.44 m apart there), so a wall
seen by the scan is closed, and a 1.0 m door (0.5 m to each jamb) stays open."""

REPLANNED = PlannerConfig(follow_time=1.0)
"""The planner of a follow point recomputed at every control step (`mpc-plan`, ``follow="plan"`` of
`crowdzoo.policies.mpc_policy.MPCPolicy`): 1 s ahead, where a point held for a decision wants 2 s."""


# --------------------------------------------------------------------------------------------------------------
# Grid helpers, shared with crowdzoo.eval.reachability
# --------------------------------------------------------------------------------------------------------------


@njit(cache=True)
def disc_widths(step_cells2):
    """Half-widths (in cells) of the rows of a disc of squared radius `step_cells2` (cells²): entry k + r is the
    half-width of row offset k, for k in [−r, r] with r = ⌊√step_cells2⌋."""
    r = int(math.floor(math.sqrt(step_cells2)))
    widths = np.zeros(2 * r + 1, np.int64)
    for k in range(-r, r + 1):
        widths[k + r] = int(math.floor(math.sqrt(max(step_cells2 - k * k, 0.0))))
    return widths


@njit(cache=True)
def dilate_disc(R, new, i0, i1, b0, b1, widths, prefix):
    """new |= R ⊕ disc: sets every cell of `new` within the disc (`disc_widths`) of a set cell of `R`, for the set
    cells in rows [i0, i1] and columns [b0, b1] (which must contain them and one disc radius around them).
    Row i's disc adds to row i + k a 1-D dilation of half-width widths[k] (prefix sums). `prefix` is scratch of
    length ≥ b1 + 2."""
    nx = new.shape[0]
    r = (widths.shape[0] - 1) // 2
    for i in range(i0, i1 + 1):
        prefix[b0] = 0
        for j in range(b0, b1 + 1):
            prefix[j + 1] = prefix[j] + R[i, j]
        if prefix[b1 + 1] == 0:
            continue
        for k in range(-r, r + 1):
            ii = i + k
            if ii < 0 or ii >= nx:
                continue
            w = widths[k + r]
            for j in range(b0, b1 + 1):
                lo = max(j - w, b0)
                hi = min(j + w, b1)
                if prefix[hi + 1] - prefix[lo] > 0:
                    new[ii, j] = 1


# --------------------------------------------------------------------------------------------------------------
# The planner
# --------------------------------------------------------------------------------------------------------------


@njit(cache=True)
def _block_static(spts, smask, h, L, rs, blocked):
    """blocked (n, n) uint8 := 1 on the cells within rs (m, strict) of a masked static point spts (S, 2) m;
    returns whether any cell is blocked."""
    n = blocked.shape[0]
    blocked[:] = 0
    rr = rs / h
    anyb = False
    for m in range(spts.shape[0]):
        if not smask[m]:
            continue
        px = spts[m, 0] / h + L
        py = spts[m, 1] / h + L
        ci0 = max(int(math.floor(px - rr)), 0)
        ci1 = min(int(math.ceil(px + rr)), n - 1)
        cj0 = max(int(math.floor(py - rr)), 0)
        cj1 = min(int(math.ceil(py + rr)), n - 1)
        for i in range(ci0, ci1 + 1):
            dx = i - px
            for j in range(cj0, cj1 + 1):
                dy = j - py
                if dx * dx + dy * dy < rr * rr:
                    blocked[i, j] = 1
                    anyb = True
    return anyb


@njit(cache=True)
def _plan_one(pos, vel, mask, goal, R, widths, prefix, h, L, steps, dtp, r0, growth, goal_r, follow_step, out,
              blocked, has_static):
    """One row: fills out[0:2] with the follow point (m, robot frame); returns (status, arrival step or −1).
    With `has_static`, the cells set in blocked (n, n) are removed from every R_k, k ≥ 1."""
    n = 2 * L + 1
    r = (widths.shape[0] - 1) // 2
    R[:] = 0
    R[0, L, L] = 1
    i0 = i1 = j0 = j1 = L
    last = 0
    arrive = -1
    gi = goal[0] / h
    gj = goal[1] / h
    gr2 = (goal_r / h) ** 2
    for k in range(1, steps + 1):
        a0 = max(i0 - r, 0)
        a1 = min(i1 + r, n - 1)
        b0 = max(j0 - r, 0)
        b1 = min(j1 + r, n - 1)
        dilate_disc(R[k - 1], R[k], i0, i1, b0, b1, widths, prefix)
        Rn = R[k]
        t = k * dtp
        rr = (r0 + growth * t) / h
        for m in range(pos.shape[0]):
            if not mask[m]:
                continue
            px = (pos[m, 0] + vel[m, 0] * t) / h + L
            py = (pos[m, 1] + vel[m, 1] * t) / h + L
            ci0 = max(int(math.floor(px - rr)), a0)
            ci1 = min(int(math.ceil(px + rr)), a1)
            cj0 = max(int(math.floor(py - rr)), b0)
            cj1 = min(int(math.ceil(py + rr)), b1)
            for i in range(ci0, ci1 + 1):
                dx = i - px
                for j in range(cj0, cj1 + 1):
                    dy = j - py
                    if dx * dx + dy * dy < rr * rr:
                        Rn[i, j] = 0
        if has_static:
            for i in range(a0, a1 + 1):
                for j in range(b0, b1 + 1):
                    if blocked[i, j]:
                        Rn[i, j] = 0
        ni0, ni1, nj0, nj1 = n, -1, n, -1
        hit = False
        for i in range(a0, a1 + 1):
            for j in range(b0, b1 + 1):
                if Rn[i, j]:
                    ni0 = min(ni0, i)
                    ni1 = max(ni1, i)
                    nj0 = min(nj0, j)
                    nj1 = max(nj1, j)
                    dgi = i - L - gi
                    dgj = j - L - gj
                    if dgi * dgi + dgj * dgj < gr2:
                        hit = True
        if ni1 < 0:
            break
        last = k
        i0, i1, j0, j1 = ni0, ni1, nj0, nj1
        if hit:
            arrive = k
            break
    if last == 0:
        out[0] = 0.0
        out[1] = 0.0
        return BLOCKED, -1
    # the target: the cell of R_last nearest the goal (the first in row-major order on ties)
    best = np.inf
    ci = L
    cj = L
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            if R[last, i, j]:
                d = (i - L - gi) ** 2 + (j - L - gj) ** 2
                if d < best:
                    best = d
                    ci = i
                    cj = j
    # back to follow_step: the reachable cell within one step that is nearest the constant-speed path's point
    k = last - 1
    while k >= follow_step:
        f = k / (k + 1.0)
        ai = (ci - L) * f + L
        aj = (cj - L) * f + L
        bd = np.inf
        bi = ci
        bj = cj
        for kk in range(-r, r + 1):
            ii = ci + kk
            if ii < 0 or ii >= n:
                continue
            w = widths[kk + r]
            for j in range(max(cj - w, 0), min(cj + w, n - 1) + 1):
                if R[k, ii, j]:
                    d = (ii - ai) ** 2 + (j - aj) ** 2
                    if d < bd:
                        bd = d
                        bi = ii
                        bj = j
        ci = bi
        cj = bj
        k -= 1
    out[0] = (ci - L) * h
    out[1] = (cj - L) * h
    if 0 <= arrive <= follow_step:
        return ARRIVING, arrive
    return PLANNED, arrive


@njit(cache=True)
def _plan_batch(pos, vel, mask, goal, h, L, steps, dtp, v_max, r0, growth, goal_r, follow_step, points, status,
                spts, smask, rs):
    n = 2 * L + 1
    sc = v_max * dtp / h
    widths = disc_widths(sc * sc)
    prefix = np.zeros(n + 1, np.int64)
    R = np.zeros((steps + 1, n, n), np.uint8)
    blocked = np.zeros((n, n), np.uint8)
    for b in range(pos.shape[0]):
        has_static = _block_static(spts[b], smask[b], h, L, rs, blocked) if spts.shape[1] > 0 else False
        s, _ = _plan_one(pos[b], vel[b], mask[b], goal[b], R, widths, prefix, h, L, steps, dtp, r0, growth, goal_r,
                         follow_step, points[b], blocked, has_static)
        status[b] = s


class SpaceTimePlanner:
    """The space-time follow-point planner of the module docstring, batched over rows (robots).

    `SpaceTimePlanner(config=PlannerConfig(), robot=DEFAULT.robot, world=DEFAULT.world)`; `plan(...)` gives each
    row's follow point in the robot frame and its status.
    """

    def __init__(self, config: PlannerConfig | None = None, robot: RobotConfig = DEFAULT.robot,
                 world: WorldConfig = DEFAULT.world, *, obstacle_margin: float = OBSTACLE_MARGIN):
        self.config = (config or PlannerConfig()).check()
        c = self.config
        if not (math.isfinite(obstacle_margin) and obstacle_margin >= 0.0):
            raise ValueError(f"obstacle_margin must be a number ≥ 0 (m), got {obstacle_margin!r}")
        self.world = world
        """The world constants the observations come from (K, r_obs: `crowdzoo.control.follow` reads scans)."""
        self.obstacle_clearance = float(robot.radius) + float(obstacle_margin)
        """(m) planned positions keep at least this far from every static point: robot radius + margin."""
        self.v_max = float(robot.v_max)
        self.goal_radius = float(world.goal_radius)
        self.steps = max(int(round(c.horizon / c.step)), 1)
        self.follow_step = min(max(int(round(c.follow_time / c.step)), 1), self.steps)
        self.half_cells = int(math.ceil(self.v_max * c.horizon / c.cell)) + 2
        """The grid spans ±half_cells cells around the robot: as far as it can drive in the horizon, and two more."""

    def plan(self, goal, positions, velocities, mask, *, obstacle_points=None, obstacle_mask=None
             ) -> tuple[np.ndarray, np.ndarray]:
        """Follow points and statuses of B robots.

        Args:
            goal: (B, 2) the goal in the robot frame (m).
            positions: (B, K, 2) observed pedestrians' positions in the robot frame (m).
            velocities: (B, K, 2) their velocities in the robot frame (m/s).
            mask: (B, K) True (or 1) for an observed pedestrian; other rows are ignored.
            obstacle_points: (B, S, 2) static obstacle points in the robot frame (m), e.g. the range scan's hits
                (`crowdzoo.control.follow.scan_points`): cells within `obstacle_clearance` of one are blocked at
                every planning step. None: no static obstacles (the plan as without maps, bit for bit).
            obstacle_mask: (B, S) True (or 1) for a real point (default all).

        Returns:
            points (B, 2) float64, m, robot frame; status (B,) int8: `PLANNED`, `ARRIVING` or `BLOCKED` (the point is
            the robot's own position, 0, for `BLOCKED`).
        """
        goal = np.ascontiguousarray(goal, np.float64)
        pos = np.ascontiguousarray(positions, np.float64)
        vel = np.ascontiguousarray(velocities, np.float64)
        m = np.ascontiguousarray(np.asarray(mask) > 0.5)
        B = goal.shape[0] if goal.ndim == 2 else -1
        if goal.shape != (B, 2) or pos.ndim != 3 or pos.shape[0] != B or pos.shape[2] != 2 \
                or vel.shape != pos.shape or m.shape != pos.shape[:2]:
            raise ValueError(f"plan needs goal (B, 2), positions and velocities (B, K, 2), mask (B, K); got "
                             f"{goal.shape}, {pos.shape}, {vel.shape}, {m.shape}")
        for name, a in (("goal", goal), ("positions", pos[m]), ("velocities", vel[m])):  # padding rows may be junk
            if not np.all(np.isfinite(a)):
                raise ValueError(f"plan: {name} contains NaN or inf")
        if obstacle_points is None:
            if obstacle_mask is not None:
                raise ValueError("plan: obstacle_mask was given without obstacle_points")
            spts = np.zeros((B, 0, 2))
            smask = np.zeros((B, 0), np.bool_)
        else:
            spts = np.ascontiguousarray(obstacle_points, np.float64)
            if spts.ndim != 3 or spts.shape[0] != B or spts.shape[2] != 2:
                raise ValueError(f"plan needs obstacle_points (B, S, 2) with B = {B}, got {spts.shape}")
            smask = (np.ones(spts.shape[:2], np.bool_) if obstacle_mask is None
                     else np.ascontiguousarray(np.asarray(obstacle_mask) > 0.5))
            if smask.shape != spts.shape[:2]:
                raise ValueError(f"plan needs obstacle_mask {spts.shape[:2]} (B, S), got {smask.shape}")
            if not np.all(np.isfinite(spts[smask])):
                raise ValueError("plan: obstacle_points contains NaN or inf")
        c = self.config
        points = np.zeros((B, 2))
        status = np.zeros(B, np.int8)
        _plan_batch(pos, vel, m, goal, float(c.cell), self.half_cells, self.steps, float(c.step), self.v_max,
                    float(c.clearance), float(c.growth), self.goal_radius, self.follow_step, points, status,
                    spts, smask, self.obstacle_clearance)
        return points, status

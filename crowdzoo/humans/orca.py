"""ORCA pedestrians: RVO2-exact optimal reciprocal collision avoidance, batched and compiled with numba.

Reference: J. van den Berg, S. J. Guy, M. Lin, D. Manocha, "Reciprocal n-body collision avoidance",
Robotics Research (ISRR 2009), Springer Tracts in Advanced Robotics 70, 2011, pp. 3-19; and its reference
implementation, the RVO2 library 2.0 (van den Berg, Guy, Snape, Lin, Manocha, UNC; Apache-2.0), whose
`RVOSimulator::doStep`, with static obstacles or without, this module reproduces step for step, in float64 or
(``precision="float32"``) in the stock library's own float32 arithmetic.

The algorithm (one call of :func:`orca_step` is one RVO2 ``doStep`` without the position update):

1. **Neighbours.** Each present agent takes up to ``max_neighbors`` other present agents whose squared
   distance is strictly below ``neighbor_dist**2``, keeping the nearest, sorted by ascending squared distance.
   RVO2 finds them with a kd-tree; crowdzoo uses a uniform grid (cell list) per environment, visited in rings
   of cells around the agent's cell and stopped as soon as no unvisited cell can hold a closer agent. The set
   and order are the same as RVO2's, except among neighbours at *exactly* equal squared distance: crowdzoo
   puts the lower agent index first (and keeps it when only one fits), RVO2 keeps the one its kd-tree visits
   first. This only shows in perfectly symmetric scenes, and rarely in float32, whose squared distances coincide
   more often (one agent-step of 4,800 in RVO2's bottleneck run).
2. **ORCA half-planes** (paper Sec. 4, Eq. 6), one per neighbour, in neighbour order, from the *current*
   velocities. With relative position ``p = p_j - p_i``, relative velocity ``v = v_i - v_j``, combined
   radius ``R = r_i + r_j`` and ``w = v - p / tau``: if the agents do not overlap (``|p|^2 > R^2``), ``v``
   is projected onto the truncated velocity obstacle: onto its cut-off circle when ``w . p < 0`` and
   ``(w . p)^2 > R^2 |w|^2``, else onto the left leg if ``det(p, w) > 0`` (strict) and the right leg
   otherwise. If they overlap, the cut-off circle of time ``dt`` (``1/dt`` instead of ``1/tau``) is used.
   The projection gives the smallest change ``u``; each agent takes half of it (reciprocity):
   the half-plane passes through ``v_i + u / 2``.
3. **Linear programs** (paper Sec. 5): ``linear_program2`` finds the velocity in the ``max_speed`` disc closest
   to the preferred velocity that satisfies all half-planes, adding them one at a time (``linear_program1``
   solves the one-dimensional problem on a constraint line). If that is infeasible it returns the first line
   it failed on, and ``linear_program3`` minimises the largest violation of the remaining half-planes
   (a 3-D LP solved as 2-D LPs on projected lines). The branches and the tolerance ``RVO_EPSILON = 1e-5``
   for parallel lines are RVO2's.

The caller then integrates ``p += v_new * dt`` for all agents together, like RVO2's ``Agent::update``.

**Conformance** (``tests/humans/test_orca.py``, against trajectories recorded from RVO2): one step from a recorded
state lands within 3e-6 m of the stock float32 library's next state, and within 2e-18 m (mostly bit for bit) of
a float64 build of RVO2's; whole 60-120 step runs follow the float64 build to 5e-9 m. With obstacles
(``tests/humans/test_orca_obstacles.py``): one step from every recorded state of the float64 build is bit for bit
its next velocity; against stock float32 RVO2 the float64 answers differ by float32's rounding (99.9th percentile
of |dv| up to 3.7e-5 m/s, see that file). With ``precision="float32"``, one step from every recorded state of the
stock float32 library (8 scenes, 39,240 agent-steps, with obstacles or without) is bit for bit its next velocity
but for 31 agent-steps (|dv| <= 6e-8 m/s) where two neighbours sit at exactly equal float32 squared distance and
RVO2's kd-tree takes them in the other order (see 1. above); run closed-loop (with RVO2's float32 ``p += v * dt``),
six of the eight recorded runs are bit for bit from start to end; fresh ``pyrvo`` crowds and maps are bit for bit,
the processed obstacles (split vertices included) too.

**Static obstacles** (paper Sec. 4; ``obstacles=`` of :func:`orca_step`). A map of counterclockwise polygons and
two-vertex wall segments is processed once, as RVO2's ``processObstacles`` does, into its obstacle list and k-d tree
with split edges (`crowdzoo.humans.obstacles`). Each agent then takes the edges within
``time_horizon_obst * max_speed + radius`` whose outer side it is on, nearest first in RVO2's tree order, and
turns each into one ORCA half-plane *before* its agent lines, with full responsibility (no 1/2) and the obstacle
time horizon: RVO2's ``alreadyCovered`` test skips an edge whose velocity obstacle earlier lines cover, vertex
convexity and the "foreign leg" checks pick the legs, and a collision with an edge or a convex vertex gives a line
through the origin. ``linear_program3`` keeps the obstacle lines hard and relaxes only the agent lines. A batch
of environments may share one map or have one each (``pack_obstacles``: padded arrays with a vertex count per env);
the kernels read one environment's arrays at a time.

**A robot that does not run ORCA.** To let ORCA pedestrians avoid a robot driven by another policy, pass the
robot as one more ordinary agent (its position, its *current* velocity, its radius) and ignore the velocity
returned for it. The pedestrians see the robot with its current velocity and take half the responsibility for
avoiding it, as if it were a reciprocating agent; this is how CrowdNav's ORCA humans treat the robot.
The robot's preferred velocity and max speed then only shape its own (discarded) answer.

**Numerics.** Everything is IEEE arithmetic (numba ``fastmath=False``: no FMA, no reassociation) in RVO2's order of
operations, so results are reproducible bit for bit on one machine and a batch of environments gives exactly
the answers of separate calls. By default it is float64. ``precision="float32"`` runs the same kernels compiled for
float32 inputs (numba compiles one specialization per argument type; every literal goes through `_lit` and every
scratch array takes the input's dtype), which is what stock RVO2 computes from its float sources: float32
operations (SSE scalar, no FMA), ``std::sqrt`` of a float, ``RVO_EPSILON`` as ``1e-5f``, on inputs rounded to
float32 once. Why: an ill-conditioned LP amplifies float32's rounding to ~3e-4 m/s, so only float32 arithmetic gives
the stock library's (and ``pyrvo``'s) answer there. Only the neighbour grid's geometry stays float64 (it chooses
which agents are looked at, never the result); float32 squared distances make exact neighbour ties more frequent
than in float64. One deliberate difference from RVO2: when two overlapping agents have a relative
velocity of exactly ``(p_j - p_i) / dt`` (e.g. two agents at the same point with the same velocity), RVO2
divides by zero and returns NaN; crowdzoo pushes them apart along x (the lower index to -x) instead. And vectors
shorter than 1e-150 are rescaled before normalising, where RVO2 would lose precision to underflow (float32: only
those whose squared length underflows to 0, where RVO2 divides by zero). An agent exactly
at the end of an edge's projection (``s == 1``) within its radius counts as touching the edge, as in RVO2's
current sources; RVO2 2.0.1-2.0.2 (bundled by Python-RVO2) took a square root of a negative number there.
"""

from __future__ import annotations

import math
import numbers
from typing import Literal

import numpy as np
from numba import njit, types
from numba.extending import overload

from crowdzoo.humans.obstacles import PRECISIONS, RVO_EPSILON, ObstacleArrays, build_obstacles

__all__ = ["RVO_EPSILON", "orca_neighbors", "orca_step", "pref_velocity_towards"]


_AGENTS_PER_CELL = 2.0  # target occupancy of a neighbour-grid cell; affects speed only, never the result
_BRUTE_FORCE_MAX = 64  # crowds up to this size skip the grid (one cell); affects speed only
_NO_ROW = np.empty((1, 0), dtype=np.float64)  # "no per-agent array": the scalar passed beside it applies
_NO_ROW32 = np.empty((1, 0), dtype=np.float32)  # the same for precision="float32"


# ----------------------------------------------------------------------------------------------------------
# One source, two precisions. numba compiles each kernel once per argument type: float64 arrays and scalars give
# the float64 kernels, float32 ones (precision="float32") the float32 kernels. In numba a float literal is a
# float64 and promotes float32 arithmetic to float64 (``0.5 * x``), where RVO2's float sources write ``0.5f * x``;
# so every literal that enters the arithmetic goes through `_lit`, and every scratch array takes the input's dtype.
# ----------------------------------------------------------------------------------------------------------


def _is_float32(ref):
    """Whether the numba type ``ref`` (a scalar or an array) is float32."""
    return (ref.dtype if isinstance(ref, types.Array) else ref) == types.float32


def _lit(ref, value):
    """The float literal ``value`` in the precision of ``ref`` (a float or a float array): ``np.float32(value)``
    when ``ref`` is float32 (RVO2's ``0.5f``), else ``value`` itself. Compiled away (see the overload)."""
    return value


@overload(_lit, inline="always")
def _lit_typed(ref, value):
    if _is_float32(ref):
        return lambda ref, value: np.float32(value)
    return lambda ref, value: value


def _pick(ref, value64, value32):
    """``value64`` when ``ref`` is float64, else ``np.float32(value32)``: a constant of crowdzoo's own that
    depends on the precision, never one of RVO2's: the slack of the neighbour grid's and the obstacle tree's
    pruning (which only save time), sized for each precision's rounding, and `_unit`'s underflow threshold."""
    return value64


@overload(_pick, inline="always")
def _pick_typed(ref, value64, value32):
    if _is_float32(ref):
        return lambda ref, value64, value32: np.float32(value32)
    return lambda ref, value64, value32: value64


# ----------------------------------------------------------------------------------------------------------
# Linear programs (RVO2 Agent.cpp: linearProgram1/2/3). A line is a row (point_x, point_y, dir_x, dir_y);
# the permitted half-plane lies to the left of the direction.
# ----------------------------------------------------------------------------------------------------------


@njit(cache=True, fastmath=False, inline="always")
def _lp1(lines, line_no, radius, opt_x, opt_y, direction_opt, res_x, res_y):
    """One-dimensional LP on line ``line_no`` inside the disc ``radius`` subject to lines ``0..line_no-1``.

    Returns (ok, x, y); on failure the result (res_x, res_y) is passed back unchanged.
    """
    px = lines[line_no, 0]
    py = lines[line_no, 1]
    dx = lines[line_no, 2]
    dy = lines[line_no, 3]
    dot = px * dx + py * dy
    discriminant = dot * dot + radius * radius - (px * px + py * py)
    if discriminant < 0.0:
        # The max-speed disc fully invalidates this line.
        return False, res_x, res_y
    sqrt_disc = math.sqrt(discriminant)
    t_left = -dot - sqrt_disc
    t_right = -dot + sqrt_disc
    for i in range(line_no):
        ix = lines[i, 2]
        iy = lines[i, 3]
        denominator = dx * iy - dy * ix
        numerator = ix * (py - lines[i, 1]) - iy * (px - lines[i, 0])
        if math.fabs(denominator) <= _lit(dx, RVO_EPSILON):
            # Lines line_no and i are (almost) parallel.
            if numerator < 0.0:
                return False, res_x, res_y
            continue
        t = numerator / denominator
        if denominator >= 0.0:
            # Line i bounds line line_no on the right.
            if t < t_right:
                t_right = t
        else:
            # Line i bounds line line_no on the left.
            if t_left < t:
                t_left = t
        if t_left > t_right:
            return False, res_x, res_y
    if direction_opt:
        if opt_x * dx + opt_y * dy > 0.0:
            return True, px + t_right * dx, py + t_right * dy
        return True, px + t_left * dx, py + t_left * dy
    t = dx * (opt_x - px) + dy * (opt_y - py)
    if t < t_left:
        return True, px + t_left * dx, py + t_left * dy
    if t > t_right:
        return True, px + t_right * dx, py + t_right * dy
    return True, px + t * dx, py + t * dy


@njit(cache=True, fastmath=False, inline="always")
def _lp2(lines, n_lines, radius, opt_x, opt_y, direction_opt):
    """Two-dimensional LP: the point of the disc ``radius`` closest to ``opt`` (or furthest along the unit
    vector ``opt`` if ``direction_opt``) satisfying lines ``0..n_lines-1``, added incrementally.

    Returns (fail, x, y): ``fail == n_lines`` on success, else the index of the line that made it infeasible,
    with (x, y) the result before that line.
    """
    if direction_opt:
        res_x = opt_x * radius
        res_y = opt_y * radius
    elif opt_x * opt_x + opt_y * opt_y > radius * radius:
        inv = _lit(opt_x, 1.0) / math.sqrt(opt_x * opt_x + opt_y * opt_y)
        res_x = opt_x * inv * radius
        res_y = opt_y * inv * radius
    else:
        res_x = opt_x
        res_y = opt_y
    for i in range(n_lines):
        if lines[i, 2] * (lines[i, 1] - res_y) - lines[i, 3] * (lines[i, 0] - res_x) > 0.0:
            # The result violates constraint i: re-optimise on line i.
            ok, nx, ny = _lp1(lines, i, radius, opt_x, opt_y, direction_opt, res_x, res_y)
            if not ok:
                return i, res_x, res_y
            res_x = nx
            res_y = ny
    return n_lines, res_x, res_y


@njit(cache=True, fastmath=False)
def _lp3(lines, n_lines, n_obst, begin_line, radius, res_x, res_y, proj):
    """Three-dimensional LP: minimise the largest violation of the agent lines ``begin_line..n_lines-1`` while
    the first ``n_obst`` lines (obstacles) stay hard constraints, starting from the LP2 result.
    ``proj`` is scratch space, >= n_lines rows."""
    distance = _lit(res_x, 0.0)
    for i in range(begin_line, n_lines):
        pix = lines[i, 0]
        piy = lines[i, 1]
        dix = lines[i, 2]
        diy = lines[i, 3]
        if dix * (piy - res_y) - diy * (pix - res_x) > distance:
            # The result does not satisfy line i (by more than the current worst violation).
            for j in range(n_obst):
                proj[j, 0] = lines[j, 0]
                proj[j, 1] = lines[j, 1]
                proj[j, 2] = lines[j, 2]
                proj[j, 3] = lines[j, 3]
            n_proj = n_obst
            for j in range(n_obst, i):
                pjx = lines[j, 0]
                pjy = lines[j, 1]
                djx = lines[j, 2]
                djy = lines[j, 3]
                determinant = dix * djy - diy * djx
                if math.fabs(determinant) <= _lit(dix, RVO_EPSILON):
                    # Lines i and j are parallel.
                    if dix * djx + diy * djy > 0.0:
                        # Same direction.
                        continue
                    # Opposite directions.
                    qx = _lit(pix, 0.5) * (pix + pjx)
                    qy = _lit(pix, 0.5) * (piy + pjy)
                else:
                    s = (djx * (piy - pjy) - djy * (pix - pjx)) / determinant
                    qx = pix + s * dix
                    qy = piy + s * diy
                ex = djx - dix
                ey = djy - diy
                inv = _lit(ex, 1.0) / math.sqrt(ex * ex + ey * ey)
                proj[n_proj, 0] = qx
                proj[n_proj, 1] = qy
                proj[n_proj, 2] = ex * inv
                proj[n_proj, 3] = ey * inv
                n_proj += 1
            fail, nx, ny = _lp2(proj, n_proj, radius, -diy, dix, True)
            if fail >= n_proj:
                # (On failure, which only floating-point error can cause, the current result is kept.)
                res_x = nx
                res_y = ny
            distance = dix * (piy - res_y) - diy * (pix - res_x)
    return res_x, res_y


# ----------------------------------------------------------------------------------------------------------
# Neighbour grid
# ----------------------------------------------------------------------------------------------------------


@njit(cache=True, fastmath=False)
def _build_grid(pos, present, has_mask, cell_of, cell_start, cell_agents, cell_xy):
    """Bins the present agents of one environment into a uniform grid.

    Returns (n_present, min_x, min_y, h, nx, ny, margin). Fills ``cell_of`` (N,): each agent's cell (-1 if
    absent); ``cell_start`` (nx*ny+1,): where each cell's agents begin in ``cell_agents`` (N,), which lists the
    present agents sorted by cell (row-major), ascending index within a cell; ``cell_xy`` (N, 2): their
    positions in that order (in pos's dtype). ``cell_start`` must have room for ``_max_cells(N) + 1`` entries.
    The grid's geometry (bounds, cell side, margin) is float64 in either precision: it only decides which agents
    are looked at, never the result, and ``margin`` is far above the rounding of pos's dtype (float32 squared
    distances are off by up to ~2e-7 relative, hence the wider margin there).
    """
    n = pos.shape[0]
    n_present = 0
    min_x = math.inf
    min_y = math.inf
    max_x = -math.inf
    max_y = -math.inf
    for i in range(n):
        if has_mask and not present[i]:
            continue
        n_present += 1
        x = pos[i, 0]
        y = pos[i, 1]
        if x < min_x:
            min_x = x
        if x > max_x:
            max_x = x
        if y < min_y:
            min_y = y
        if y > max_y:
            max_y = y
    if n_present == 0:
        return 0, 0.0, 0.0, math.inf, 1, 1, 0.0
    width = max_x - min_x
    height = max_y - min_y
    # Cell side: about _AGENTS_PER_CELL agents per cell over the bounding box, and never so small that a
    # thin (collinear) crowd gets more than ~n_present / _AGENTS_PER_CELL cells.
    h = math.sqrt(width) * math.sqrt(height) * math.sqrt(_AGENTS_PER_CELL / n_present)
    h_line = max(width, height) * (_AGENTS_PER_CELL / n_present)
    if h_line > h:
        h = h_line
    nx = 1
    ny = 1
    if n_present > _BRUTE_FORCE_MAX and h > 0.0 and h < math.inf:
        nx = int(width / h) + 1
        ny = int(height / h) + 1
        if nx * ny > cell_start.shape[0] - 1:  # only reachable through rounding; fall back to one cell
            nx = 1
            ny = 1
    if nx * ny == 1:
        h = math.inf  # a single cell: every agent is scanned (small crowds are fastest that way)
    inv_h = 0.0 if h == math.inf else 1.0 / h
    n_cells = nx * ny
    for c in range(n_cells + 1):
        cell_start[c] = 0
    for i in range(n):
        if has_mask and not present[i]:
            cell_of[i] = -1
            continue
        ix = int((pos[i, 0] - min_x) * inv_h)
        iy = int((pos[i, 1] - min_y) * inv_h)
        ix = min(max(ix, 0), nx - 1)
        iy = min(max(iy, 0), ny - 1)
        c = iy * nx + ix
        cell_of[i] = c
        cell_start[c + 1] += 1
    for c in range(n_cells):
        cell_start[c + 1] += cell_start[c]
    # Counting sort; cell_start[c] is used as the fill cursor and restored afterwards.
    for i in range(n):
        c = cell_of[i]
        if c >= 0:
            q = cell_start[c]
            cell_agents[q] = i
            cell_xy[q, 0] = pos[i, 0]
            cell_xy[q, 1] = pos[i, 1]
            cell_start[c] = q + 1
    for c in range(n_cells - 1, 0, -1):
        cell_start[c] = cell_start[c - 1]
    cell_start[0] = 0
    # Slack that widens every cell when bounding distances, far above any rounding of the binning.
    extent = abs(min_x) + abs(min_y) + width + height + (0.0 if h == math.inf else h)
    margin = _pick(pos, 1e-7, 1e-5) * extent + 1e-300
    return n_present, min_x, min_y, h, nx, ny, margin


@njit(cache=True, fastmath=False)
def _max_cells(n):
    return 4 * n + 16


@njit(cache=True, fastmath=False, inline="always")
def _scan_range(cell_agents, cell_xy, q0, q1, i, px, py, range_sq, k_max, nb_idx, nb_dsq, n_found, bound):
    """Offers agents ``cell_agents[q0:q1]`` (other than ``i``) to agent ``i``'s sorted neighbour list
    ``nb_idx[i]``/``nb_dsq[i]``, keyed by (squared distance, index). Returns the new (n_found, bound)."""
    for q in range(q0, q1):
        j = cell_agents[q]
        ex = px - cell_xy[q, 0]
        ey = py - cell_xy[q, 1]
        dsq = ex * ex + ey * ey
        if not dsq < range_sq or j == i:
            continue
        if n_found < k_max:
            slot = n_found
            n_found += 1
        else:
            last = k_max - 1
            if not (dsq < nb_dsq[i, last] or (dsq == nb_dsq[i, last] and j < nb_idx[i, last])):
                continue
            slot = last
        while slot > 0 and (dsq < nb_dsq[i, slot - 1] or (dsq == nb_dsq[i, slot - 1] and j < nb_idx[i, slot - 1])):
            nb_dsq[i, slot] = nb_dsq[i, slot - 1]
            nb_idx[i, slot] = nb_idx[i, slot - 1]
            slot -= 1
        nb_dsq[i, slot] = dsq
        nb_idx[i, slot] = j
        if n_found == k_max:
            bound = nb_dsq[i, k_max - 1]
    return n_found, bound


@njit(cache=True, fastmath=False)
def _neighbor_lists(pos, present, has_mask, range_sq, k_max, cell_of, cell_start, cell_agents, cell_xy, nb_idx,
                    nb_dsq, nb_count):
    """Every present agent's neighbours in one environment: up to ``k_max`` other present agents with squared
    distance < ``range_sq``, nearest first (ties: lower index first).

    pos (N, 2); present (N,) (read only if has_mask); fills nb_idx/nb_dsq (N, >= k_max) and nb_count (N,).
    The agents are binned into a uniform grid (``_build_grid``) and, for each agent, cells are visited in square
    rings around its cell; a ring's top and bottom rows are scanned as one contiguous run of cells trimmed to
    the current bound, its side cells one by one, and a cell is skipped when its (slightly widened) rectangle is
    farther than the current bound. The search ends when a whole ring is. The result does not depend on the
    grid: it equals a brute-force search.
    """
    n = pos.shape[0]
    _, min_x, min_y, h, nx, ny, margin = _build_grid(pos, present, has_mask, cell_of, cell_start, cell_agents,
                                                     cell_xy)
    inv_h = 0.0 if nx * ny == 1 else 1.0 / h
    for i in range(n):
        nb_count[i] = 0
        if k_max <= 0 or (has_mask and not present[i]):
            continue
        nb_count[i] = _query(pos, i, cell_of, cell_start, cell_agents, cell_xy, min_x, min_y, h, inv_h, nx, ny,
                             margin, range_sq, k_max, nb_idx, nb_dsq)


@njit(cache=True, fastmath=False, inline="always")
def _query(pos, i, cell_of, cell_start, cell_agents, cell_xy, min_x, min_y, h, inv_h, nx, ny, margin, range_sq,
           k_max, nb_idx, nb_dsq):
    """Agent ``i``'s neighbour search (see ``_neighbor_lists``); returns the count."""
    px = pos[i, 0]
    py = pos[i, 1]
    c0 = cell_of[i]
    n_found, bound = _scan_range(cell_agents, cell_xy, cell_start[c0], cell_start[c0 + 1], i, px, py, range_sq,
                                 k_max, nb_idx, nb_dsq, 0, range_sq)
    if nx * ny == 1:
        return n_found
    cx = c0 % nx
    cy = c0 // nx
    r = 1
    while True:
        x_l = cx - r
        x_r = cx + r
        if x_l < 0 and cy - r < 0 and x_r >= nx and cy + r >= ny:
            break
        lb = (r - 1) * h - margin
        if lb > 0.0 and lb * lb > bound:
            break
        # x-distance from the agent to the ring's left and right columns.
        ddx_l = px - (min_x + (x_l + 1) * h + margin)
        ddx_l = ddx_l if ddx_l > 0.0 else 0.0
        ddx_r = (min_x + x_r * h - margin) - px
        ddx_r = ddx_r if ddx_r > 0.0 else 0.0
        for iy in range(max(cy - r, 0), min(cy + r, ny - 1) + 1):
            ddy = 0.0
            ry0 = min_y + iy * h - margin
            if ry0 > py:
                ddy = ry0 - py
            else:
                ry1 = min_y + (iy + 1) * h + margin
                if py > ry1:
                    ddy = py - ry1
            ddy2 = ddy * ddy
            if ddy2 > bound:
                continue
            row = iy * nx
            if iy == cy - r or iy == cy + r:
                # Top or bottom row of the ring: one contiguous run of cells, trimmed to the bound.
                span = math.sqrt(bound - ddy2) + 2.0 * margin
                fa = math.floor((px - span - min_x) * inv_h)
                fb = math.floor((px + span - min_x) * inv_h)
                a = max(x_l, 0) if fa < x_l else int(fa)
                b = min(x_r, nx - 1) if fb > x_r else int(fb)
                a = max(a, 0)
                b = min(b, nx - 1)
                if a <= b:
                    n_found, bound = _scan_range(cell_agents, cell_xy, cell_start[row + a],
                                                 cell_start[row + b + 1], i, px, py, range_sq, k_max, nb_idx,
                                                 nb_dsq, n_found, bound)
            else:
                if x_l >= 0 and ddx_l * ddx_l + ddy2 <= bound:
                    c = row + x_l
                    n_found, bound = _scan_range(cell_agents, cell_xy, cell_start[c], cell_start[c + 1], i, px,
                                                 py, range_sq, k_max, nb_idx, nb_dsq, n_found, bound)
                if x_r < nx and ddx_r * ddx_r + ddy2 <= bound:
                    c = row + x_r
                    n_found, bound = _scan_range(cell_agents, cell_xy, cell_start[c], cell_start[c + 1], i, px,
                                                 py, range_sq, k_max, nb_idx, nb_dsq, n_found, bound)
        r += 1
    return n_found


# ----------------------------------------------------------------------------------------------------------
# Kernels
# ----------------------------------------------------------------------------------------------------------


@njit(cache=True, fastmath=False, inline="always")
def _unit(x, y, length_sq):
    """(x, y) / |(x, y)| and |(x, y)|, given length_sq = x*x + y*y, in RVO2's arithmetic. In float64, vectors so
    short that their squared length loses precision to underflow (|v| < 1e-150, where RVO2's normalisation is off
    by up to 1e-6) are rescaled first; in float32 only those whose squared length underflows to 0, where RVO2
    divides by zero (any float32 length_sq > 0 is >= the smallest subnormal, 1.4e-45). The zero vector gives
    (0, 0, 0)."""
    if length_sq >= _pick(length_sq, 1e-300, 1e-45):
        length = math.sqrt(length_sq)
        inv = _lit(length, 1.0) / length
        return x * inv, y * inv, length
    m = max(abs(x), abs(y))
    if m == 0.0:
        zero = _lit(x, 0.0)
        return zero, zero, zero
    xs = x / m
    ys = y / m
    ls = math.sqrt(xs * xs + ys * ys)
    return xs / ls, ys / ls, m * ls


# ----------------------------------------------------------------------------------------------------------
# Static obstacles (RVO2 KdTree::queryObstacleTreeRecursive, Agent::insertObstacleNeighbor and the obstacle part
# of Agent::computeNewVelocity). The map's arrays are one environment's rows of an ObstacleArrays
# (crowdzoo.humans.obstacles): point/direction (V, 2), next/prev/node_* (V,), convex (V,).
# ----------------------------------------------------------------------------------------------------------


@njit(cache=True, fastmath=False, inline="always")
def _insert_obstacle(o_point, o_next, o1, ax, ay, ex, ey, edge_sq, px, py, range_sq, nb_idx, nb_dsq, n_found):
    """Offers edge ``o1`` (from (ax, ay) along (ex, ey), ``edge_sq = ex*ex + ey*ey``) to the agent at (px, py):
    kept, in ascending squared distance to the edge (stable), when that distance is below ``range_sq``.
    Returns the new count."""
    r = ((px - ax) * ex + (py - ay) * ey) / edge_sq
    if r < 0.0:
        qx = px - ax
        qy = py - ay
    elif r > 1.0:
        o2 = o_next[o1]
        qx = px - o_point[o2, 0]
        qy = py - o_point[o2, 1]
    else:
        qx = px - (ax + r * ex)
        qy = py - (ay + r * ey)
    dsq = qx * qx + qy * qy
    if dsq < range_sq:
        k = n_found
        while k != 0 and dsq < nb_dsq[k - 1]:
            nb_dsq[k] = nb_dsq[k - 1]
            nb_idx[k] = nb_idx[k - 1]
            k -= 1
        nb_dsq[k] = dsq
        nb_idx[k] = o1
        n_found += 1
    return n_found


@njit(cache=True, fastmath=False)
def _obstacle_neighbors(o_point, o_next, node_obst, node_left, node_right, node_edge, px, py, range_sq, nb_idx,
                        nb_dsq, stack_node, stack_val, stack_seen):
    """The edges within ``range_sq`` of the agent at (px, py) whose outer (right-hand) side it is on, sorted by
    squared distance, in RVO2's k-d tree traversal order among equal distances. Fills nb_idx/nb_dsq (>= V) and
    returns the count. node_edge (T, 9): each node's edge (ax, ay, ex, ey, ex*ex + ey*ey) and its subtree's
    widened bounding box.
    stack_node/stack_val/stack_seen: scratch, >= V + 1 entries (the recursion as an explicit stack; a node's
    second child replaces its frame)."""
    n_found = 0
    sp = 0
    stack_node[0] = 0
    stack_seen[0] = False  # False: the node's first visit; True: its agentLeftOfLine is in stack_val
    # RVO2 tests agentLeftOfLine**2 / |edge|**2 < rangeSq; the division is done only where the product form is
    # within 1e-9 (float32: 1e-5) relative of the threshold, far beyond any rounding, so the outcome is the same.
    slack = _pick(px, 1e-9, 1e-5)
    lo_factor = _lit(px, 1.0) - slack
    hi_factor = _lit(px, 1.0) + slack
    while sp >= 0:
        node = stack_node[sp]
        if node < 0:
            sp -= 1
            continue
        ax = node_edge[node, 0]
        ay = node_edge[node, 1]
        ex = node_edge[node, 2]
        ey = node_edge[node, 3]
        if not stack_seen[sp]:
            # A subtree whose (widened) bounding box is out of range holds no neighbour: skip it, which changes
            # neither the neighbours nor their order.
            bx = node_edge[node, 5] - px
            if bx < 0.0:
                bx = px - node_edge[node, 7]
                if bx < 0.0:
                    bx = _lit(px, 0.0)
            by = node_edge[node, 6] - py
            if by < 0.0:
                by = py - node_edge[node, 8]
                if by < 0.0:
                    by = _lit(px, 0.0)
            if bx * bx + by * by > range_sq * hi_factor:
                sp -= 1
                continue
            left_of = (ax - px) * ey - (ay - py) * ex
            stack_val[sp] = left_of
            stack_seen[sp] = True
            sp += 1
            stack_node[sp] = node_left[node] if left_of >= 0.0 else node_right[node]
            stack_seen[sp] = False
            continue
        left_of = stack_val[sp]
        edge_sq = node_edge[node, 4]
        q = left_of * left_of
        thr = range_sq * edge_sq
        if q < thr * lo_factor:
            near = True
        elif q > thr * hi_factor:
            near = False
        else:
            near = q / edge_sq < range_sq
        if near:
            if left_of < 0.0:
                # The agent is on the right (outer) side of this edge.
                n_found = _insert_obstacle(o_point, o_next, node_obst[node], ax, ay, ex, ey, edge_sq, px, py,
                                           range_sq, nb_idx, nb_dsq, n_found)
            # The other side of the line.
            stack_node[sp] = node_right[node] if left_of >= 0.0 else node_left[node]
            stack_seen[sp] = False
        else:
            sp -= 1
    return n_found


@njit(cache=True, fastmath=False, inline="always")
def _add_line(lines, n, px, py, dx, dy):
    lines[n, 0] = px
    lines[n, 1] = py
    lines[n, 2] = dx
    lines[n, 3] = dy
    return n + 1


@njit(cache=True, fastmath=False)
def _obstacle_lines(o_point, o_dir, o_next, o_prev, o_convex, nb_idx, n_nb, px, py, vx, vy, r, inv_tho, lines):
    """The obstacle ORCA lines of the agent at (px, py) with velocity (vx, vy) and radius r (paper Sec. 4, as
    RVO2 builds them): one per neighbouring edge, nearest first, unless earlier lines already cover the edge's
    velocity obstacle (truncated at time 1 / inv_tho) or the velocity projects on a leg that belongs to a
    neighbouring edge. Writes lines[0..] and returns their count. Obstacles take full responsibility (no 1/2)."""
    n_lines = 0
    radius_sq = r * r
    r_inv = r * inv_tho
    for k in range(n_nb):
        o1 = nb_idx[k]
        o2 = o_next[o1]
        rp1x = o_point[o1, 0] - px
        rp1y = o_point[o1, 1] - py
        rp2x = o_point[o2, 0] - px
        rp2y = o_point[o2, 1] - py
        # Already covered by earlier obstacle lines?
        covered = False
        for j in range(n_lines):
            lpx = lines[j, 0]
            lpy = lines[j, 1]
            ldx = lines[j, 2]
            ldy = lines[j, 3]
            ax = inv_tho * rp1x - lpx
            ay = inv_tho * rp1y - lpy
            bx = inv_tho * rp2x - lpx
            by = inv_tho * rp2y - lpy
            if (ax * ldy - ay * ldx) - inv_tho * r >= -_lit(r, RVO_EPSILON) and (
                    bx * ldy - by * ldx) - inv_tho * r >= -_lit(r, RVO_EPSILON):
                covered = True
                break
        if covered:
            continue
        dist_sq1 = rp1x * rp1x + rp1y * rp1y
        dist_sq2 = rp2x * rp2x + rp2y * rp2y
        ovx = o_point[o2, 0] - o_point[o1, 0]
        ovy = o_point[o2, 1] - o_point[o1, 1]
        s = (-rp1x * ovx + -rp1y * ovy) / (ovx * ovx + ovy * ovy)
        ex = -rp1x - s * ovx
        ey = -rp1y - s * ovy
        dist_sq_line = ex * ex + ey * ey
        if s < 0.0 and dist_sq1 <= radius_sq:
            # Collision with the left vertex; ignored if non-convex.
            if o_convex[o1]:
                ux, uy, _ = _unit(-rp1y, rp1x, rp1y * rp1y + rp1x * rp1x)
                n_lines = _add_line(lines, n_lines, 0.0, 0.0, ux, uy)
            continue
        if s > 1.0 and dist_sq2 <= radius_sq:
            # Collision with the right vertex; ignored if non-convex or if the next edge takes care of it.
            if o_convex[o2] and rp2x * o_dir[o2, 1] - rp2y * o_dir[o2, 0] >= 0.0:
                ux, uy, _ = _unit(-rp2y, rp2x, rp2y * rp2y + rp2x * rp2x)
                n_lines = _add_line(lines, n_lines, 0.0, 0.0, ux, uy)
            continue
        if s >= 0.0 and s <= 1.0 and dist_sq_line <= radius_sq:
            # Collision with the edge itself.
            n_lines = _add_line(lines, n_lines, 0.0, 0.0, -o_dir[o1, 0], -o_dir[o1, 1])
            continue
        # No collision: the legs. Viewed obliquely, both come from one vertex; a non-convex vertex's leg
        # extends the cut-off line.
        if s < 0.0 and dist_sq_line <= radius_sq:
            if not o_convex[o1]:
                continue
            o2 = o1
            leg1 = math.sqrt(dist_sq1 - radius_sq)
            inv = _lit(r, 1.0) / dist_sq1
            llx = (rp1x * leg1 - rp1y * r) * inv
            lly = (rp1x * r + rp1y * leg1) * inv
            rlx = (rp1x * leg1 + rp1y * r) * inv
            rly = (-rp1x * r + rp1y * leg1) * inv
        elif s > 1.0 and dist_sq_line <= radius_sq:
            if not o_convex[o2]:
                continue
            o1 = o2
            leg2 = math.sqrt(dist_sq2 - radius_sq)
            inv = _lit(r, 1.0) / dist_sq2
            llx = (rp2x * leg2 - rp2y * r) * inv
            lly = (rp2x * r + rp2y * leg2) * inv
            rlx = (rp2x * leg2 + rp2y * r) * inv
            rly = (-rp2x * r + rp2y * leg2) * inv
        else:
            if o_convex[o1]:
                leg1 = math.sqrt(dist_sq1 - radius_sq)
                inv = _lit(r, 1.0) / dist_sq1
                llx = (rp1x * leg1 - rp1y * r) * inv
                lly = (rp1x * r + rp1y * leg1) * inv
            else:
                llx = -o_dir[o1, 0]
                lly = -o_dir[o1, 1]
            if o_convex[o2]:
                leg2 = math.sqrt(dist_sq2 - radius_sq)
                inv = _lit(r, 1.0) / dist_sq2
                rlx = (rp2x * leg2 + rp2y * r) * inv
                rly = (-rp2x * r + rp2y * leg2) * inv
            else:
                rlx = o_dir[o1, 0]
                rly = o_dir[o1, 1]
        # A convex vertex's leg never points into the neighbouring edge: take that edge's cut-off line instead
        # (a "foreign" leg: a velocity projected on it adds no line).
        left_nb = o_prev[o1]
        left_foreign = False
        right_foreign = False
        nlx = -o_dir[left_nb, 0]
        nly = -o_dir[left_nb, 1]
        if o_convex[o1] and llx * nly - lly * nlx >= 0.0:
            llx = nlx
            lly = nly
            left_foreign = True
        if o_convex[o2] and rlx * o_dir[o2, 1] - rly * o_dir[o2, 0] <= 0.0:
            rlx = o_dir[o2, 0]
            rly = o_dir[o2, 1]
            right_foreign = True
        # Cut-off centres.
        lcx = inv_tho * (o_point[o1, 0] - px)
        lcy = inv_tho * (o_point[o1, 1] - py)
        rcx = inv_tho * (o_point[o2, 0] - px)
        rcy = inv_tho * (o_point[o2, 1] - py)
        cvx = rcx - lcx
        cvy = rcy - lcy
        same = o1 == o2
        wlx = vx - lcx
        wly = vy - lcy
        t = _lit(r, 0.5) if same else (wlx * cvx + wly * cvy) / (cvx * cvx + cvy * cvy)
        t_left = wlx * llx + wly * lly
        wrx = vx - rcx
        wry = vy - rcy
        t_right = wrx * rlx + wry * rly
        if (t < 0.0 and t_left < 0.0) or (same and t_left < 0.0 and t_right < 0.0):
            # Project on the left cut-off circle.
            uwx, uwy, _ = _unit(wlx, wly, wlx * wlx + wly * wly)
            n_lines = _add_line(lines, n_lines, lcx + r_inv * uwx, lcy + r_inv * uwy, uwy, -uwx)
            continue
        if t > 1.0 and t_right < 0.0:
            # Project on the right cut-off circle.
            uwx, uwy, _ = _unit(wrx, wry, wrx * wrx + wry * wry)
            n_lines = _add_line(lines, n_lines, rcx + r_inv * uwx, rcy + r_inv * uwy, uwy, -uwx)
            continue
        # Project on the left leg, the right leg or the cut-off line, whichever is closest to the velocity.
        if t < 0.0 or t > 1.0 or same:
            dsq_cutoff = _lit(r, math.inf)
        else:
            qx = vx - (lcx + t * cvx)
            qy = vy - (lcy + t * cvy)
            dsq_cutoff = qx * qx + qy * qy
        if t_left < 0.0:
            dsq_left = _lit(r, math.inf)
        else:
            qx = vx - (lcx + t_left * llx)
            qy = vy - (lcy + t_left * lly)
            dsq_left = qx * qx + qy * qy
        if t_right < 0.0:
            dsq_right = _lit(r, math.inf)
        else:
            qx = vx - (rcx + t_right * rlx)
            qy = vy - (rcy + t_right * rly)
            dsq_right = qx * qx + qy * qy
        if dsq_cutoff <= dsq_left and dsq_cutoff <= dsq_right:
            # The cut-off line.
            dx = -o_dir[o1, 0]
            dy = -o_dir[o1, 1]
            n_lines = _add_line(lines, n_lines, lcx + r_inv * -dy, lcy + r_inv * dx, dx, dy)
            continue
        if dsq_left <= dsq_right:
            # The left leg.
            if left_foreign:
                continue
            n_lines = _add_line(lines, n_lines, lcx + r_inv * -lly, lcy + r_inv * llx, llx, lly)
            continue
        # The right leg.
        if right_foreign:
            continue
        dx = -rlx
        dy = -rly
        n_lines = _add_line(lines, n_lines, rcx + r_inv * -dy, rcy + r_inv * dx, dx, dy)
    return n_lines


@njit(cache=True, fastmath=False)
def _orca_env(pos, vel, pref, radius, radius_val, max_speed, speed_val, present, has_mask, dt, range_sq, k_max,
              time_horizon, out, cell_of, cell_start, cell_agents, cell_xy, nb_idx, nb_dsq, nb_count, lines, proj,
              o_point, o_dir, o_next, o_prev, o_convex, node_obst, node_left, node_right, node_edge, n_vert,
              time_horizon_obst,
              ob_idx, ob_dsq, stack_node, stack_val, stack_seen):
    """One environment: pos/vel/pref/out (N, 2); radius and max_speed (N,), or empty to use the scalars
    radius_val and speed_val; present (N,) (read only if has_mask). The map: one environment's rows of an
    ObstacleArrays (o_point (V, 2), ...) with ``n_vert`` vertices (0: no obstacles, the arrays are not read), or
    None for every map and obstacle-scratch argument (numba then compiles this function without obstacles).
    lines/proj: >= n_vert + k_max rows; ob_idx/ob_dsq/stack_*: >= n_vert + 1 entries. Every float argument, array
    or scalar, is float64, or every one float32 (precision="float32": stock RVO2's float32 arithmetic)."""
    n = pos.shape[0]
    _neighbor_lists(pos, present, has_mask, range_sq, k_max, cell_of, cell_start, cell_agents, cell_xy, nb_idx,
                    nb_dsq, nb_count)
    per_agent_radius = radius.shape[0] != 0
    per_agent_speed = max_speed.shape[0] != 0
    inv_time_horizon = _lit(time_horizon, 1.0) / time_horizon
    inv_time_step = _lit(dt, 1.0) / dt
    inv_time_horizon_obst = _lit(time_horizon_obst, 1.0) / time_horizon_obst
    for i in range(n):
        if has_mask and not present[i]:
            out[i, 0] = 0.0
            out[i, 1] = 0.0
            continue
        n_nb = nb_count[i]
        r_i = radius[i] if per_agent_radius else radius_val
        vx = vel[i, 0]
        vy = vel[i, 1]
        speed = max_speed[i] if per_agent_speed else speed_val
        n_ol = 0
        if o_point is not None and n_vert > 0:
            # Obstacle lines first: edges within the distance the agent can cover in time_horizon_obst.
            obst_range = time_horizon_obst * speed + r_i
            n_ob = _obstacle_neighbors(o_point, o_next, node_obst, node_left, node_right, node_edge, pos[i, 0],
                                       pos[i, 1], obst_range * obst_range, ob_idx, ob_dsq, stack_node, stack_val,
                                       stack_seen)
            n_ol = _obstacle_lines(o_point, o_dir, o_next, o_prev, o_convex, ob_idx, n_ob, pos[i, 0], pos[i, 1], vx,
                                   vy, r_i, inv_time_horizon_obst, lines)
        for k in range(n_nb):
            j = nb_idx[i, k]
            r_j = radius[j] if per_agent_radius else radius_val
            rpx = pos[j, 0] - pos[i, 0]
            rpy = pos[j, 1] - pos[i, 1]
            rvx = vx - vel[j, 0]
            rvy = vy - vel[j, 1]
            dist_sq = rpx * rpx + rpy * rpy
            combined_radius = r_i + r_j
            combined_radius_sq = combined_radius * combined_radius
            if dist_sq > combined_radius_sq:
                # No collision. w: from the cut-off centre to the relative velocity.
                wx = rvx - inv_time_horizon * rpx
                wy = rvy - inv_time_horizon * rpy
                w_length_sq = wx * wx + wy * wy
                dot1 = wx * rpx + wy * rpy
                if dot1 < 0.0 and dot1 * dot1 > combined_radius_sq * w_length_sq:
                    # Project on the cut-off circle.
                    uwx, uwy, w_length = _unit(wx, wy, w_length_sq)
                    dirx = uwy
                    diry = -uwx
                    s = combined_radius * inv_time_horizon - w_length
                    ux = s * uwx
                    uy = s * uwy
                else:
                    # Project on the legs.
                    leg = math.sqrt(dist_sq - combined_radius_sq)
                    inv = _lit(dist_sq, 1.0) / dist_sq
                    if rpx * wy - rpy * wx > 0.0:
                        # Left leg.
                        dirx = (rpx * leg - rpy * combined_radius) * inv
                        diry = (rpx * combined_radius + rpy * leg) * inv
                    else:
                        # Right leg.
                        dirx = -((rpx * leg + rpy * combined_radius) * inv)
                        diry = -((-rpx * combined_radius + rpy * leg) * inv)
                    dot2 = rvx * dirx + rvy * diry
                    ux = dot2 * dirx - rvx
                    uy = dot2 * diry - rvy
            else:
                # Collision: project on the cut-off circle of time dt.
                wx = rvx - inv_time_step * rpx
                wy = rvy - inv_time_step * rpy
                uwx, uwy, w_length = _unit(wx, wy, wx * wx + wy * wy)
                if w_length == 0.0:
                    # RVO2 divides by zero here; push the pair apart along x instead (antisymmetric in i, j).
                    uwx = _lit(wx, -1.0) if i < j else _lit(wx, 1.0)
                    uwy = _lit(wx, 0.0)
                dirx = uwy
                diry = -uwx
                s = combined_radius * inv_time_step - w_length
                ux = s * uwx
                uy = s * uwy
            q = n_ol + k
            lines[q, 0] = vx + _lit(vx, 0.5) * ux
            lines[q, 1] = vy + _lit(vx, 0.5) * uy
            lines[q, 2] = dirx
            lines[q, 3] = diry
        n_lines = n_ol + n_nb
        fail, res_x, res_y = _lp2(lines, n_lines, speed, pref[i, 0], pref[i, 1], False)
        if fail < n_lines:
            res_x, res_y = _lp3(lines, n_lines, n_ol, fail, speed, res_x, res_y, proj)
        out[i, 0] = res_x
        out[i, 1] = res_y




@njit(cache=True, fastmath=False)
def _first_bad(pos, vel, pref, radius, max_speed, mask, has_mask):
    """The validation pass that runs before anything is computed. Returns 0 if all is well, else a code naming
    the first bad argument (see ``_BAD_ARRAY``): non-finite positions, velocities or pref_velocities, or a
    non-finite or negative radius or max_speed, on present agents. Empty radius/max_speed rows are skipped."""
    n_env = pos.shape[0]
    n = pos.shape[1]
    for b in range(n_env):
        mb = b if mask.shape[0] != 1 else 0
        rb = b if radius.shape[0] != 1 else 0
        sb = b if max_speed.shape[0] != 1 else 0
        check_radius = radius.shape[1] != 0
        check_speed = max_speed.shape[1] != 0
        for i in range(n):
            if has_mask and not mask[mb, i]:
                continue
            if not (math.isfinite(pos[b, i, 0]) and math.isfinite(pos[b, i, 1])):
                return 1
            if not (math.isfinite(vel[b, i, 0]) and math.isfinite(vel[b, i, 1])):
                return 2
            if not (math.isfinite(pref[b, i, 0]) and math.isfinite(pref[b, i, 1])):
                return 3
            if check_radius:
                r = radius[rb, i]
                if not (math.isfinite(r) and r >= 0.0):
                    return 4
            if check_speed:
                s = max_speed[sb, i]
                if not (math.isfinite(s) and s >= 0.0):
                    return 5
    return 0


@njit(cache=True, fastmath=False)
def _orca_batch(pos, vel, pref, radius, radius_val, max_speed, speed_val, mask, has_mask, dt, neighbor_dist,
                max_neighbors, time_horizon, out):
    """All environments, each on its own: pos/vel/pref/out (B, N, 2); radius, max_speed (1 or B, N), or (1, 0)
    to use the scalars radius_val, speed_val; mask (1 or B, N) (read only if has_mask). The float arrays and
    scalars are all float64 or all float32 (see `_orca_env`); the scratch arrays follow pos's dtype.

    Validates every input first and returns its error code without computing anything if one is bad;
    returns 0 after filling ``out``.
    """
    code = _first_bad(pos, vel, pref, radius, max_speed, mask, has_mask)
    if code != 0:
        return code
    _orca_batch_unchecked(pos, vel, pref, radius, radius_val, max_speed, speed_val, mask, has_mask, dt,
                          neighbor_dist, max_neighbors, time_horizon, out)
    return 0


@njit(cache=True, fastmath=False)
def _orca_batch_unchecked(pos, vel, pref, radius, radius_val, max_speed, speed_val, mask, has_mask, dt,
                          neighbor_dist, max_neighbors, time_horizon, out):
    """`_orca_batch` without the validation pass, for callers whose inputs were validated where they entered
    (the world's fused step: its state is checked at reset, the actions at the public step). No obstacles: the
    map arguments of `_orca_env` are None, so numba compiles a version without the obstacle branch and this
    path costs what it did before obstacles existed."""
    n_env = pos.shape[0]
    n = pos.shape[1]
    k_max = min(max_neighbors, max(n - 1, 0))
    range_sq = neighbor_dist * neighbor_dist
    cell_of = np.empty(n, np.int64)
    cell_start = np.empty(_max_cells(n) + 1, np.int64)
    cell_agents = np.empty(n, np.int64)
    cell_xy = np.empty((n, 2), pos.dtype)
    nb_idx = np.empty((n, max(k_max, 1)), np.int64)
    nb_dsq = np.empty((n, max(k_max, 1)), pos.dtype)
    nb_count = np.empty(n, np.int64)
    lines = np.empty((max(k_max, 1), 4), pos.dtype)
    proj = np.empty((max(k_max, 1), 4), pos.dtype)
    for b in range(n_env):
        rb = b if radius.shape[0] != 1 else 0
        sb = b if max_speed.shape[0] != 1 else 0
        mb = b if mask.shape[0] != 1 else 0
        _orca_env(pos[b], vel[b], pref[b], radius[rb], radius_val, max_speed[sb], speed_val, mask[mb], has_mask,
                  dt, range_sq, k_max, time_horizon, out[b], cell_of, cell_start, cell_agents, cell_xy, nb_idx,
                  nb_dsq, nb_count, lines, proj, None, None, None, None, None, None, None, None, None, 0,
                  _lit(dt, 1.0), None, None, None, None, None)


@njit(cache=True, fastmath=False)
def _orca_batch_obst_unchecked(pos, vel, pref, radius, radius_val, max_speed, speed_val, mask, has_mask, dt,
                               neighbor_dist, max_neighbors, time_horizon, o_point, o_dir, o_next, o_prev, o_convex,
                               node_obst, node_left, node_right, node_edge, o_count, time_horizon_obst, out):
    """The batched kernel entry with static obstacles, one map per environment or one shared map: the fields of
    an ObstacleArrays (crowdzoo.humans.obstacles) with leading dimension B or 1, padded to V vertices, and
    o_count (B or 1,) vertices per env (0: none there). time_horizon_obst (s) > 0 is read only where o_count > 0.
    Inputs are not validated (see `_orca_batch`)."""
    n_env = pos.shape[0]
    n = pos.shape[1]
    k_max = min(max_neighbors, max(n - 1, 0))
    range_sq = neighbor_dist * neighbor_dist
    v_max = 0
    for c in range(o_count.shape[0]):
        v_max = max(v_max, o_count[c])
    cell_of = np.empty(n, np.int64)
    cell_start = np.empty(_max_cells(n) + 1, np.int64)
    cell_agents = np.empty(n, np.int64)
    cell_xy = np.empty((n, 2), pos.dtype)
    nb_idx = np.empty((n, max(k_max, 1)), np.int64)
    nb_dsq = np.empty((n, max(k_max, 1)), pos.dtype)
    nb_count = np.empty(n, np.int64)
    lines = np.empty((max(k_max + v_max, 1), 4), pos.dtype)
    proj = np.empty((max(k_max + v_max, 1), 4), pos.dtype)
    ob_idx = np.empty(v_max + 1, np.int64)
    ob_dsq = np.empty(v_max + 1, pos.dtype)
    stack_node = np.empty(v_max + 1, np.int64)
    stack_val = np.empty(v_max + 1, pos.dtype)
    stack_seen = np.empty(v_max + 1, np.bool_)
    shared_map = o_count.shape[0] == 1
    for b in range(n_env):
        rb = b if radius.shape[0] != 1 else 0
        sb = b if max_speed.shape[0] != 1 else 0
        mb = b if mask.shape[0] != 1 else 0
        ob = 0 if shared_map else b
        _orca_env(pos[b], vel[b], pref[b], radius[rb], radius_val, max_speed[sb], speed_val, mask[mb], has_mask,
                  dt, range_sq, k_max, time_horizon, out[b], cell_of, cell_start, cell_agents, cell_xy, nb_idx,
                  nb_dsq, nb_count, lines, proj, o_point[ob], o_dir[ob], o_next[ob], o_prev[ob], o_convex[ob],
                  node_obst[ob], node_left[ob], node_right[ob], node_edge[ob], o_count[ob], time_horizon_obst, ob_idx,
                  ob_dsq,
                  stack_node, stack_val, stack_seen)




@njit(cache=True, fastmath=False)
def _orca_kernel(pos, vel, pref, radius, radius_val, max_speed, speed_val, mask, has_mask, dt, neighbor_dist,
                 max_neighbors, time_horizon, out):
    """Entry point: pos/vel/pref/out C-contiguous (N, 2) or (B, N, 2) (a single env skips the Python-side
    reshape, which costs as much as a small crowd's step); see ``_orca_batch`` for the rest."""
    n = pos.shape[pos.ndim - 2]
    s3 = (pos.shape[0] if pos.ndim == 3 else 1, n, 2)
    return _orca_batch(pos.reshape(s3), vel.reshape(s3), pref.reshape(s3), radius, radius_val, max_speed,
                       speed_val, mask, has_mask, dt, neighbor_dist, max_neighbors, time_horizon, out.reshape(s3))


@njit(cache=True, fastmath=False)
def _orca_kernel_obst(pos, vel, pref, radius, radius_val, max_speed, speed_val, mask, has_mask, dt, neighbor_dist,
                      max_neighbors, time_horizon, o_point, o_dir, o_next, o_prev, o_convex, node_obst, node_left,
                      node_right, node_edge, o_count, time_horizon_obst, out):
    """`_orca_kernel` with static obstacles (see `_orca_batch_obst_unchecked`); validates the agents first."""
    n = pos.shape[pos.ndim - 2]
    s3 = (pos.shape[0] if pos.ndim == 3 else 1, n, 2)
    pos3 = pos.reshape(s3)
    vel3 = vel.reshape(s3)
    pref3 = pref.reshape(s3)
    code = _first_bad(pos3, vel3, pref3, radius, max_speed, mask, has_mask)
    if code != 0:
        return code
    _orca_batch_obst_unchecked(pos3, vel3, pref3, radius, radius_val, max_speed, speed_val, mask, has_mask, dt,
                               neighbor_dist, max_neighbors, time_horizon, o_point, o_dir, o_next, o_prev, o_convex,
                               node_obst, node_left, node_right, node_edge, o_count, time_horizon_obst,
                               out.reshape(s3))
    return 0


@njit(cache=True, fastmath=False)
def _neighbors_kernel(pos, mask, has_mask, neighbor_dist, out_idx):
    """Neighbour lists of all environments: pos (B, N, 2), mask (1 or B, N); fills out_idx (B, N, K), -1 padded.
    Returns 1 without computing anything if a present agent's position is not finite, else 0."""
    code = _first_bad(pos, pos, pos, _NO_ROW, _NO_ROW, mask, has_mask)
    if code != 0:
        return code
    n_env = pos.shape[0]
    n = pos.shape[1]
    k_max = out_idx.shape[2]
    range_sq = neighbor_dist * neighbor_dist
    cell_of = np.empty(n, np.int64)
    cell_start = np.empty(_max_cells(n) + 1, np.int64)
    cell_agents = np.empty(n, np.int64)
    cell_xy = np.empty((n, 2), np.float64)
    nb_idx = np.empty((n, max(k_max, 1)), np.int64)
    nb_dsq = np.empty((n, max(k_max, 1)), np.float64)
    nb_count = np.empty(n, np.int64)
    for b in range(n_env):
        present = mask[b if mask.shape[0] != 1 else 0]
        _neighbor_lists(pos[b], present, has_mask, range_sq, k_max, cell_of, cell_start, cell_agents, cell_xy,
                        nb_idx, nb_dsq, nb_count)
        for i in range(n):
            for k in range(k_max):
                out_idx[b, i, k] = nb_idx[i, k] if k < nb_count[i] else -1
    return 0


# ----------------------------------------------------------------------------------------------------------
# Public API. The wrappers only check shapes and scalars and reshape (no copies for float64 C-contiguous input):
# per-call Python overhead is what limits small crowds.
# ----------------------------------------------------------------------------------------------------------

_NO_MASK = np.ones((1, 1), dtype=np.bool_)
_F64 = np.dtype(np.float64)
_INF = math.inf
_MAX_COUNT = 2**62  # max_neighbors beyond N - 1 changes nothing; this keeps it an int64
_BAD_ARRAY = {
    1: "positions must be finite (on present agents)",
    2: "velocities must be finite (on present agents)",
    3: "pref_velocities must be finite (on present agents)",
    4: "radius must be finite and >= 0",
    5: "max_speed must be finite and >= 0",
}


def _as_float_array(x, name, dtype=np.float64):
    try:
        return np.asarray(x, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array, got {type(x).__name__}") from exc


def _agent_param(x, name, shape, dtype=np.float64):
    """A scalar or (N,) / (..., N) per-agent parameter as (rows, scalar): rows is ``_NO_ROW`` for a scalar,
    else a C-contiguous (1 or B, N) float64 array (and the scalar 0). With ``dtype=np.float32``: ``_NO_ROW32``
    and the scalar rounded to float32, or float32 rows and ``np.float32(0)``."""
    if isinstance(x, bool):
        raise ValueError(f"{name} must be a number or a float array, got {x!r}")
    if isinstance(x, (float, int)):
        v = float(x)
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name} must be finite and >= 0, got {x!r}")
        if dtype is np.float32:
            return _NO_ROW32, _float32(v, name, False)
        return _NO_ROW, v
    arr = _as_float_array(x, name, dtype)
    if arr.ndim == 0:
        return _agent_param(float(arr), name, shape, dtype)
    zero = 0.0 if dtype is np.float64 else dtype(0.0)
    n = shape[-2]
    if arr.shape == (n,):
        return np.ascontiguousarray(arr).reshape(1, n), zero
    if arr.shape == shape[:-1]:
        return np.ascontiguousarray(arr).reshape(math.prod(shape[:-2]), n), zero
    raise ValueError(f"{name} must be a scalar or have shape (N,) or {shape[:-1]} (positions' leading shape), "
                     f"got {arr.shape}")


def _nonneg_float(x, name, strict):
    try:
        v = float(x)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {x!r}") from exc
    if not (math.isfinite(v) and (v > 0.0 if strict else v >= 0.0)):
        raise ValueError(f"{name} must be finite and {'> 0' if strict else '>= 0'}, got {x!r}")
    return v


_F32_MAX = float(np.finfo(np.float32).max)


def _float32(v, name, strict):
    """The checked float ``v`` >= 0 rounded to float32, which must still be finite and > 0 (``strict``) or >= 0."""
    r = np.float32(v) if v <= _F32_MAX else None  # (beyond float32's range numpy would warn and give inf)
    if r is None or not (r > 0.0 if strict else r >= 0.0):
        raise ValueError(f"{name} must be finite and {'> 0' if strict else '>= 0'} in float32, got {v!r}")
    return r


def _count(x, name):
    if type(x) is not int and (isinstance(x, bool) or not isinstance(x, numbers.Integral)):
        raise ValueError(f"{name} must be an integer, got {x!r}")
    v = int(x)
    if v < 0:
        raise ValueError(f"{name} must be >= 0, got {v}")
    return min(v, _MAX_COUNT)


def _mask_array(mask, shape):
    if mask is None:
        return _NO_MASK, False
    arr = np.asarray(mask)
    if arr.dtype != np.bool_:
        raise ValueError(f"mask must be a bool array, got dtype {arr.dtype}")
    if arr.shape != shape[:-1]:
        raise ValueError(f"mask must have shape {shape[:-1]} (positions' leading shape), got {arr.shape}")
    return np.ascontiguousarray(arr).reshape(math.prod(shape[:-2]), shape[-2]), True


_MAP_CACHE: dict = {p: {} for p in PRECISIONS}  # per precision: polygons' bytes -> ObstacleArrays, so that a
_MAP_CACHE_SIZE = 32  # map passed as polygons is built once


def _map_arrays(obstacles, precision="float64") -> ObstacleArrays:
    """``obstacles`` as an ObstacleArrays: itself, or the polygons built in ``precision`` (and cached by their
    vertices)."""
    if isinstance(obstacles, ObstacleArrays):
        return obstacles
    cache = _MAP_CACHE[precision]
    try:
        key = tuple((a.shape, a.tobytes()) for a in (np.asarray(p, dtype=np.float64) for p in obstacles))
    except (TypeError, ValueError):
        key = None  # unhashable or ragged: build_obstacles names the problem
    if key is not None and key in cache:
        return cache[key]
    arrays = build_obstacles(obstacles, precision=precision)
    if key is not None:
        if len(cache) >= _MAP_CACHE_SIZE:
            cache.pop(next(iter(cache)))
        cache[key] = arrays
    return arrays


def orca_step(positions, velocities, pref_velocities, radius, max_speed, *, dt, neighbor_dist, max_neighbors,
              time_horizon, mask=None, obstacles=None, time_horizon_obst=None,
              precision: Literal["float64", "float32"] = "float64"):
    """One ORCA step (RVO2 ``doStep`` without the position update) for a batch of crowds.

    Args:
        positions: Agent positions. Shape: (..., N, 2), m. Leading dims are independent environments.
        velocities: Current agent velocities, from which the ORCA half-planes are built. Shape: (..., N, 2), m/s.
        pref_velocities: Preferred velocities (see :func:`pref_velocity_towards`). Shape: (..., N, 2), m/s.
        radius: Agent radii, >= 0. Scalar, shape (N,) or (..., N), m.
        max_speed: Agent speed limits, >= 0. Scalar, shape (N,) or (..., N), m/s.
        dt: Time step (s), > 0; used for the overlap case (RVO2's ``timeStep``).
        neighbor_dist: Only agents strictly closer than this (m, >= 0) are neighbours.
        max_neighbors: At most this many neighbours (nearest first), >= 0.
        time_horizon: ORCA time horizon tau (s), > 0.
        mask: Which agents are present. Shape: (..., N), bool; ``None`` means all. Absent agents are nobody's
            neighbour, their other inputs are ignored (they may be NaN) and their new velocity is 0.
        obstacles: Static obstacles (RVO2 ``addObstacle`` + ``processObstacles``), either one map shared by every
            environment, a sequence of polygons, each an (M, 2) vertex array in m (counterclockwise, solid
            inside; two vertices: a wall segment), or an ``ObstacleArrays`` from
            `crowdzoo.humans.obstacles.build_obstacles` (one map) or ``pack_obstacles`` (one map per
            environment: B = prod(leading shape) rows). ``None``: no obstacles. Polygons are validated and
            built once (cached by their vertices); pass prebuilt arrays to skip even the cache lookup. An empty
            list or tuple is the same as ``None``.
        time_horizon_obst: ORCA time horizon for obstacles (s), > 0; required with ``obstacles`` (even a packed
            map whose envs are all empty). An agent considers the edges within
            ``time_horizon_obst * max_speed + radius`` of it.
        precision: ``"float64"`` (default): RVO2's algorithm in float64, equal to a float64 build of RVO2.
            ``"float32"``: stock RVO2 itself, which computes in float32: every input (and map vertex) is rounded
            to float32 once and every operation is a float32 operation in RVO2's order, so the answer is the
            stock library's (and ``pyrvo``'s) where float64 would differ by float32's rounding, which ill-
            conditioned LPs amplify to ~3e-4 m/s. Prebuilt ``obstacles`` must come from
            ``build_obstacles(..., precision="float32")`` (or ``pack_obstacles``'s). The result is float64
            holding float32 values.

    Returns:
        New velocities. Shape: (..., N, 2), m/s, float64. Integrate with ``positions + v * dt``.

    Raises:
        ValueError: naming the argument, for wrong shapes, non-finite values, or negative (or zero, for ``dt``,
            ``time_horizon`` and ``time_horizon_obst``) parameters (in float32 too, with that precision); for a
            bad polygon, naming its index and the problem (see `crowdzoo.humans.obstacles.as_polygons`); for an
            unknown ``precision``, or a prebuilt map of the other one. Nothing is computed for bad input.
    """
    if precision != "float64":
        return _orca_step_float32(positions, velocities, pref_velocities, radius, max_speed, dt, neighbor_dist,
                                  max_neighbors, time_horizon, mask, obstacles, time_horizon_obst, precision)
    # Fast paths first (float64 arrays, Python floats and ints); the helpers handle, and reject, everything else.
    pos = positions if type(positions) is np.ndarray and positions.dtype is _F64 else _as_float_array(
        positions, "positions")
    vel = velocities if type(velocities) is np.ndarray and velocities.dtype is _F64 else _as_float_array(
        velocities, "velocities")
    pref = pref_velocities if type(pref_velocities) is np.ndarray and pref_velocities.dtype is _F64 else (
        _as_float_array(pref_velocities, "pref_velocities"))
    shape = pos.shape
    _check_shapes(shape, vel, pref)
    if type(radius) is float and 0.0 <= radius < _INF:
        rad, rad_val = _NO_ROW, radius
    else:
        rad, rad_val = _agent_param(radius, "radius", shape)
    if type(max_speed) is float and 0.0 <= max_speed < _INF:
        spd, spd_val = _NO_ROW, max_speed
    else:
        spd, spd_val = _agent_param(max_speed, "max_speed", shape)
    if not (type(dt) is float and 0.0 < dt < _INF):
        dt = _nonneg_float(dt, "dt", True)
    if not (type(neighbor_dist) is float and 0.0 <= neighbor_dist < _INF):
        neighbor_dist = _nonneg_float(neighbor_dist, "neighbor_dist", False)
    if not (type(max_neighbors) is int and 0 <= max_neighbors <= _MAX_COUNT):
        max_neighbors = _count(max_neighbors, "max_neighbors")
    if not (type(time_horizon) is float and 0.0 < time_horizon < _INF):
        time_horizon = _nonneg_float(time_horizon, "time_horizon", True)
    if mask is None:
        msk, has_mask = _NO_MASK, False
    else:
        msk, has_mask = _mask_array(mask, shape)
    out = np.empty(shape)
    if obstacles is not None and not (type(obstacles) in (list, tuple) and len(obstacles) == 0):
        return _orca_step_obst(pos, vel, pref, rad, rad_val, spd, spd_val, msk, has_mask, dt, neighbor_dist,
                               max_neighbors, time_horizon, obstacles, time_horizon_obst, out)
    if len(shape) <= 3 and pos.flags.c_contiguous and vel.flags.c_contiguous and pref.flags.c_contiguous:
        code = _orca_kernel(pos, vel, pref, rad, rad_val, spd, spd_val, msk, has_mask, dt, neighbor_dist,
                            max_neighbors, time_horizon, out)
    else:
        kshape = (math.prod(shape[:-2]), shape[-2], 2)
        code = _orca_kernel(np.ascontiguousarray(pos).reshape(kshape), np.ascontiguousarray(vel).reshape(kshape),
                            np.ascontiguousarray(pref).reshape(kshape), rad, rad_val, spd, spd_val, msk, has_mask,
                            dt, neighbor_dist, max_neighbors, time_horizon, out.reshape(kshape))
    if code:
        raise ValueError(_BAD_ARRAY[code])
    return out


def _orca_step_obst(pos, vel, pref, rad, rad_val, spd, spd_val, msk, has_mask, dt, neighbor_dist, max_neighbors,
                    time_horizon, obstacles, time_horizon_obst, out, precision="float64"):
    """`orca_step` with obstacles, after the agent arguments were checked (and, for float32, rounded)."""
    if not (type(time_horizon_obst) is float and 0.0 < time_horizon_obst < _INF):
        if time_horizon_obst is None:
            raise ValueError("time_horizon_obst is required with obstacles (s, > 0)")
        time_horizon_obst = _nonneg_float(time_horizon_obst, "time_horizon_obst", True)
    m = obstacles if type(obstacles) is ObstacleArrays else _map_arrays(obstacles, precision)
    if m.point.dtype != pos.dtype:
        raise ValueError(f"obstacles were built in {m.point.dtype}, not for precision={precision!r}: build them "
                         f"with build_obstacles(..., precision={precision!r})")
    if precision != "float64":
        time_horizon_obst = _float32(time_horizon_obst, "time_horizon_obst", True)
    shape = pos.shape
    n_env = shape[0] if len(shape) == 3 else math.prod(shape[:-2])
    n_maps = m.count.shape[0]
    if n_maps != 1 and n_maps != n_env:
        raise ValueError(f"obstacles must hold one map or one per environment ({n_env}), got {n_maps}")
    if len(shape) <= 3 and pos.flags.c_contiguous and vel.flags.c_contiguous and pref.flags.c_contiguous:
        args = (pos, vel, pref)
        out_k = out
    else:
        kshape = (n_env, shape[-2], 2)
        args = (np.ascontiguousarray(pos).reshape(kshape), np.ascontiguousarray(vel).reshape(kshape),
                np.ascontiguousarray(pref).reshape(kshape))
        out_k = out.reshape(kshape)
    code = _orca_kernel_obst(*args, rad, rad_val, spd, spd_val, msk, has_mask, dt, neighbor_dist, max_neighbors,
                             time_horizon, m.point, m.direction, m.next, m.prev, m.convex, m.node_obst, m.node_left,
                             m.node_right, m.node_edge, m.count, time_horizon_obst, out_k)
    if code:
        raise ValueError(_BAD_ARRAY[code])
    return out


def _check_shapes(shape, vel, pref) -> None:
    """`orca_step`'s shape checks: positions (..., N, 2), velocities and preferred velocities of that shape."""
    if len(shape) < 2 or shape[-1] != 2:
        raise ValueError(f"positions must have shape (..., N, 2), got {shape}")
    if vel.shape != shape:
        raise ValueError(f"velocities must have the shape of positions {shape}, got {vel.shape}")
    if pref.shape != shape:
        raise ValueError(f"pref_velocities must have the shape of positions {shape}, got {pref.shape}")


def _orca_step_float32(positions, velocities, pref_velocities, radius, max_speed, dt, neighbor_dist, max_neighbors,
                       time_horizon, mask, obstacles, time_horizon_obst, precision):
    """`orca_step` for a ``precision`` other than float64: checks it is "float32", checks the arguments as
    `orca_step` does, rounds them to float32 once and runs the kernels' float32 specialization."""
    if precision != "float32":
        raise ValueError(f"precision must be one of {', '.join(map(repr, PRECISIONS))}, got {precision!r}")
    with np.errstate(over="ignore"):  # a value beyond float32's range becomes inf, which the checks reject
        pos = _as_float_array(positions, "positions", np.float32)
        vel = _as_float_array(velocities, "velocities", np.float32)
        pref = _as_float_array(pref_velocities, "pref_velocities", np.float32)
        shape = pos.shape
        _check_shapes(shape, vel, pref)
        rad, rad_val = _agent_param(radius, "radius", shape, np.float32)
        spd, spd_val = _agent_param(max_speed, "max_speed", shape, np.float32)
    dt = _float32(_nonneg_float(dt, "dt", True), "dt", True)
    neighbor_dist = _float32(_nonneg_float(neighbor_dist, "neighbor_dist", False), "neighbor_dist", False)
    max_neighbors = _count(max_neighbors, "max_neighbors")
    time_horizon = _float32(_nonneg_float(time_horizon, "time_horizon", True), "time_horizon", True)
    msk, has_mask = _mask_array(mask, shape)
    kshape = (math.prod(shape[:-2]), shape[-2], 2)
    pos, vel, pref = (np.ascontiguousarray(x).reshape(kshape) for x in (pos, vel, pref))
    out = np.empty(kshape, np.float32)
    if obstacles is not None and not (type(obstacles) in (list, tuple) and len(obstacles) == 0):
        _orca_step_obst(pos, vel, pref, rad, rad_val, spd, spd_val, msk, has_mask, dt, neighbor_dist, max_neighbors,
                        time_horizon, obstacles, time_horizon_obst, out, precision)
    else:
        code = _orca_kernel(pos, vel, pref, rad, rad_val, spd, spd_val, msk, has_mask, dt, neighbor_dist,
                            max_neighbors, time_horizon, out)
        if code:
            raise ValueError(_BAD_ARRAY[code])
    return out.astype(np.float64).reshape(shape)


def orca_neighbors(positions, *, neighbor_dist, max_neighbors, mask=None):
    """The neighbour lists :func:`orca_step` uses (RVO2's ``getAgentAgentNeighbor`` order).

    Args:
        positions: Agent positions. Shape: (..., N, 2), m.
        neighbor_dist: Only agents strictly closer than this (m, >= 0) are neighbours.
        max_neighbors: At most this many neighbours per agent, >= 0.
        mask: Which agents are present. Shape: (..., N), bool; ``None`` means all.

    Returns:
        Neighbour indices, nearest first (ties at exactly equal distance: lower index first), padded with -1.
        Shape: (..., N, min(max_neighbors, N - 1)), int64. Absent agents have no neighbours.
    """
    pos = _as_float_array(positions, "positions")
    shape = pos.shape
    if len(shape) < 2 or shape[-1] != 2:
        raise ValueError(f"positions must have shape (..., N, 2), got {shape}")
    nd = _nonneg_float(neighbor_dist, "neighbor_dist", False)
    k = _count(max_neighbors, "max_neighbors")
    msk, has_mask = _mask_array(mask, shape)
    n = shape[-2]
    shape3 = (math.prod(shape[:-2]), n, 2)
    k_out = min(k, max(n - 1, 0))
    out = np.empty(shape3[:2] + (k_out,), dtype=np.int64)
    if _neighbors_kernel(np.ascontiguousarray(pos).reshape(shape3), msk, has_mask, nd, out):
        raise ValueError(_BAD_ARRAY[1])
    return out.reshape(shape[:-1] + (k_out,))


def pref_velocity_towards(positions, goals, max_speed, dt):
    """Preferred velocity straight to the goal, arriving within one step when close (RVO2 examples' rule):
    ``v_pref = d / |d| * min(max_speed, |d| / dt)`` with ``d = goal - position``, and 0 at the goal.

    Args:
        positions: Agent positions. Shape: (..., N, 2), m.
        goals: Agent goals. Shape: (..., N, 2) (or broadcastable to positions), m.
        max_speed: Speed limits, >= 0. Scalar or shape broadcastable to (..., N), m/s.
        dt: Time step (s), > 0.

    Returns:
        Preferred velocities. Shape: (..., N, 2), m/s, float64.
    """
    pos = _as_float_array(positions, "positions")
    if pos.ndim < 2 or pos.shape[-1] != 2:
        raise ValueError(f"positions must have shape (..., N, 2), got {pos.shape}")
    goal = _as_float_array(goals, "goals")
    try:
        d = goal - pos
    except ValueError as exc:
        raise ValueError(f"goals must broadcast to positions {pos.shape}, got {goal.shape}") from exc
    if d.shape != pos.shape:
        raise ValueError(f"goals must broadcast to positions {pos.shape}, got {goal.shape}")
    spd = _as_float_array(max_speed, "max_speed")
    try:
        spd = np.broadcast_to(spd, pos.shape[:-1])
    except ValueError as exc:
        raise ValueError(f"max_speed must broadcast to {pos.shape[:-1]}, got {spd.shape}") from exc
    if not np.isfinite(spd).all() or (spd < 0).any():
        raise ValueError("max_speed must be finite and >= 0")
    dt_ = _nonneg_float(dt, "dt", True)
    if not np.isfinite(d).all():
        raise ValueError("positions and goals must be finite")
    dist = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])
    speed = np.minimum(spd, dist / dt_)
    safe = np.where(dist > 0.0, dist, 1.0)
    v = d / safe[..., None] * speed[..., None]
    v[dist == 0.0] = 0.0
    return v

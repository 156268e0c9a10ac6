"""How many offline episodes can any robot solve at all: a reachability ceiling on the success rate.

In the *offline* setting the pedestrians replay their recorded tracks and never react, so whether an episode can
be solved does not depend on the robot's policy: it is a property of the episode. `offline_reachability` answers
it on a grid. It grows the set of positions a robot can occupy at each control step without a collision,
R_t = (R_{t−1} ⊕ disc(v_max·dt)) \\ {within d_c of a pedestrian at step t}, and reports the first step at which
R_t meets the goal region. The world's own rules are used: centre distance < d_c is a collision, the goal is
reached within `goal_radius`, and the time limit is the episode's `max_steps`.

The robot is relaxed to a holonomic disc that may move up to v_max·dt in any direction at every step. A unicycle
with v ≤ v_max moves at most that far along its exact arc, so every path it can drive is one of these: an episode
that this relaxation cannot solve cannot be solved by any HiCrowd robot, whatever its policy.

``bound=True`` (the default) keeps that guarantee through the grid as well. A cell stands for "some point inside
it is reachable", so a step may move up to v_max·dt + √2·h between cell centres (h the cell size), a cell is
blocked only when all of it lies within d_c of a pedestrian (centre distance < d_c − h/√2), and the goal counts
when the cell's centre is within goal_radius + h/√2. The grid can therefore only say "solvable" too often: the
fraction it finds solvable is an upper bound on any policy's offline success rate (at h = 0.05 m the relaxed robot
is up to 0.71 m/s faster, so the bound is loose). ``bound=False`` uses cell centres as points (a step of at most
v_max·dt, blocked when the centre is within d_c): an estimate, not a bound, that converges to the relaxed robot
as h shrinks.

Online pedestrians react to the robot, so this ceiling does not apply to the online setting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numba import njit

from crowdzoo.config import DEFAULT, Config
from crowdzoo.control.planner import dilate_disc, disc_widths


@dataclass(frozen=True)
class Reachability:
    """What `offline_reachability` found for one episode."""

    solvable: bool
    """Some collision-free path of the relaxed robot reaches the goal within the time limit."""
    arrival_step: int | None
    """The first control step at which it can be at the goal (None when not solvable)."""
    max_steps: int
    """The episode's time limit in control steps."""
    emptied_at: int | None
    """When not solvable because no collision-free position was left (a pedestrian reaches the robot wherever it
    is), the step at which that happened; None when collision-free positions remained but none at the goal by
    the time limit."""


def _box(start: np.ndarray, goal: np.ndarray, reach: float) -> tuple[float, float, float, float]:
    """The bounding box (x0, y0, x1, y1) of the ellipse |x − start| + |x − goal| ≤ reach: no point outside it lies
    on a path from start to goal of length `reach`."""
    c = (start + goal) / 2
    d = float(np.linalg.norm(goal - start))
    a = max(reach, d) / 2
    b = math.sqrt(max(a * a - (d / 2) ** 2, 0.0))
    th = math.atan2(goal[1] - start[1], goal[0] - start[0]) if d > 0 else 0.0
    hx = math.sqrt((a * math.cos(th)) ** 2 + (b * math.sin(th)) ** 2)
    hy = math.sqrt((a * math.sin(th)) ** 2 + (b * math.cos(th)) ** 2)
    return c[0] - hx, c[1] - hy, c[0] + hx, c[1] + hy


@njit(cache=True)
def _grow(start_cell, goal_xy, pos, active, max_steps, x0, y0, h, nx, ny, step_cells2, block_r, goal_r, slack_step):
    """The reachable-set recursion on an (nx, ny) grid; returns (arrival_step or −1, emptied_at or −1).

    step_cells2: squared largest centre offset (in cells) of one step; block_r: centre distance (m) under which a
    cell is blocked; goal_r: centre distance (m) within which a cell is at the goal; slack_step: how far (m) the
    relaxed robot moves per step, used to drop cells from which the goal can no longer be reached in time.
    """
    R = np.zeros((nx, ny), np.uint8)
    new = np.zeros((nx, ny), np.uint8)
    si, sj = start_cell
    R[si, sj] = 1
    i0, i1, j0, j1 = si, si, sj, sj
    widths = disc_widths(step_cells2)
    r = (widths.shape[0] - 1) // 2
    prefix = np.zeros(ny + 1, np.int64)
    N = pos.shape[1]
    for t in range(1, max_steps + 1):
        a0 = max(i0 - r, 0)
        a1 = min(i1 + r, nx - 1)
        b0 = max(j0 - r, 0)
        b1 = min(j1 + r, ny - 1)
        new[a0:a1 + 1, b0:b1 + 1] = 0
        dilate_disc(R, new, i0, i1, b0, b1, widths, prefix)  # R ⊕ disc(one step)
        # pedestrians at step t take their cells away
        for n in range(N):
            if not active[t, n]:
                continue
            px = pos[t, n, 0]
            py = pos[t, n, 1]
            ci0 = max(int(math.floor((px - block_r - x0) / h)), a0)
            ci1 = min(int(math.ceil((px + block_r - x0) / h)), a1)
            cj0 = max(int(math.floor((py - block_r - y0) / h)), b0)
            cj1 = min(int(math.ceil((py + block_r - y0) / h)), b1)
            for i in range(ci0, ci1 + 1):
                cx = x0 + (i + 0.5) * h - px
                for j in range(cj0, cj1 + 1):
                    cy = y0 + (j + 0.5) * h - py
                    if cx * cx + cy * cy < block_r * block_r:
                        new[i, j] = 0
        # drop cells that cannot reach the goal in the steps left; test the goal; new bounding box
        left = (max_steps - t) * slack_step
        ni0, ni1, nj0, nj1 = nx, -1, ny, -1
        free = False
        for i in range(a0, a1 + 1):
            cx = x0 + (i + 0.5) * h - goal_xy[0]
            for j in range(b0, b1 + 1):
                if new[i, j] == 0:
                    continue
                free = True
                cy = y0 + (j + 0.5) * h - goal_xy[1]
                dg = math.sqrt(cx * cx + cy * cy)
                if dg < goal_r:
                    return t, -1
                if dg - goal_r > left:
                    new[i, j] = 0
                    continue
                ni0 = min(ni0, i)
                ni1 = max(ni1, i)
                nj0 = min(nj0, j)
                nj1 = max(nj1, j)
        if not free:
            return -1, t  # the pedestrians left no collision-free position
        if ni1 < 0:
            return -1, -1  # positions are left, but none can reach the goal in the steps that remain
        R[a0:a1 + 1, b0:b1 + 1] = new[a0:a1 + 1, b0:b1 + 1]
        i0, i1, j0, j1 = ni0, ni1, nj0, nj1
    return -1, -1


def _cell_size(resolution) -> float:
    h = float(resolution)
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(f"resolution must be a positive number of metres, got {resolution!r}")
    return h


def offline_reachability(episode, *, config: Config = DEFAULT, resolution: float = 0.05,
                         bound: bool = True) -> Reachability:
    """Whether any robot with speed ≤ v_max could solve `episode` against its recorded pedestrians (see the module
    docstring). `resolution` is the cell size h (m); `bound` keeps the answer an upper bound (the default)."""
    h = _cell_size(resolution)
    w = config.world
    step = config.robot.v_max * w.dt
    half_diag = h / math.sqrt(2.0)
    if bound:
        step_cells = step / h + math.sqrt(2.0)
        block_r = max(w.collision_distance - half_diag, 0.0)
        goal_r = w.goal_radius + half_diag
        relaxed_step = step + 2 * half_diag
    else:
        step_cells = step / h
        block_r, goal_r, relaxed_step = w.collision_distance, w.goal_radius, step
    max_steps = int(episode.max_steps)
    start = np.asarray(episode.robot_start, np.float64)
    goal = np.asarray(episode.robot_goal, np.float64)
    if np.linalg.norm(goal - start) < goal_r:
        return Reachability(True, 0, max_steps, None)
    x0, y0, x1, y1 = _box(start, goal, relaxed_step * max_steps + goal_r)
    x0, y0 = x0 - 2 * h, y0 - 2 * h
    nx = int(math.ceil((x1 - x0) / h)) + 3
    ny = int(math.ceil((y1 - y0) / h)) + 3
    cell = (int((start[0] - x0) // h), int((start[1] - y0) // h))
    T = min(max_steps + 1, episode.num_steps)
    pos = np.ascontiguousarray(episode.human_positions[:T], np.float64)
    active = np.ascontiguousarray(episode.human_active[:T])
    if T < max_steps + 1:  # tracks shorter than the limit: the last step's pedestrians stay (never the case for
        pad = max_steps + 1 - T  # manifests, which cover the limit; kept for hand-made episodes)
        pos = np.concatenate([pos, np.repeat(pos[-1:], pad, 0)])
        active = np.concatenate([active, np.repeat(active[-1:], pad, 0)])
    arrival, emptied = _grow(cell, goal, pos, active, max_steps, x0, y0, h, nx, ny, step_cells ** 2, block_r,
                             goal_r, relaxed_step)
    if arrival >= 0:
        return Reachability(True, int(arrival), max_steps, None)
    return Reachability(False, None, max_steps, int(emptied) if emptied >= 0 else None)


def reachability_summary(episodes: Sequence, *, config: Config = DEFAULT, resolution: float = 0.05,
                         bound: bool = True, progress: bool = False) -> dict:
    """`offline_reachability` over `episodes`: the solvable fraction (the success-rate ceiling), the unsolvable
    fractions by cause (caught: no collision-free position was left; time: none reached the goal in time), and
    each episode's result."""
    from tqdm.auto import tqdm

    _cell_size(resolution)  # refuse a bad one before the first episode
    results = []
    with tqdm(total=len(episodes), desc="reachability", disable=not progress, unit="ep") as bar:
        for ep in episodes:
            results.append(offline_reachability(ep, config=config, resolution=resolution, bound=bound))
            bar.update(1)
    n = max(len(results), 1)
    solvable = [r.solvable for r in results]
    return {
        "episodes": len(results),
        "resolution": float(resolution),
        "bound": bool(bound),
        "solvable": float(np.mean(solvable)) if results else float("nan"),
        "unsolvable_caught": sum(1 for r in results if not r.solvable and r.emptied_at is not None) / n,
        "unsolvable_time": sum(1 for r in results if not r.solvable and r.emptied_at is None) / n,
        "per_episode": [
            {"name": ep.name, "solvable": r.solvable, "arrival_step": r.arrival_step, "max_steps": r.max_steps,
             "emptied_at": r.emptied_at} for ep, r in zip(episodes, results)
        ],
    }


def format_summary(summary: dict, title: str) -> str:
    """The summary as a few lines of text."""
    kind = ("upper bound (sound at this resolution)" if summary["bound"]
            else "estimate (cell centres as points, not a bound)")
    lines = [f"{title}: {summary['episodes']} episodes, cells of {summary['resolution']:g} m, {kind}",
             f"  solvable by any robot with v <= v_max: {summary['solvable']:.3f}",
             f"  unsolvable, caught (no collision-free position left): {summary['unsolvable_caught']:.3f}",
             f"  unsolvable, goal out of reach within the time limit: {summary['unsolvable_time']:.3f}"]
    bad = [p["name"] for p in summary["per_episode"] if not p["solvable"]]
    if bad:
        lines.append("  unsolvable: " + ", ".join(bad[:20]) + (f" and {len(bad) - 20} more" if len(bad) > 20 else ""))
    return "\n".join(lines)

"""Social-navigation metrics beside HiCrowd's seven (`crowdzoo.eval.metrics`): the standard set and the robot's
impact on the crowd.

The list follows Francis et al., "Principles and Guidelines for Evaluating Social Robot Navigation Algorithms",
ACM THRI 2025 (arXiv 2306.16740), Table 1; the pedestrian impact is crowdzoo's own, measured against the same
crowd without the robot, which crowdzoo can simulate exactly (below). The thresholds are `SocialConfig`
(``config.social``). `SocialMetrics` is the recorder of the episode loop that computes them:
``evaluate(..., social=True)`` (as ``crowdzoo eval`` runs) puts its values into each record's ``social`` dict,
and `aggregate` then adds the aggregates to HiCrowd's seven::

    from crowdzoo.eval.runner import evaluate

    result = evaluate(policy, episodes, social=True)
    result.metrics["SPL"], result.metrics["personal_space_time"], result.records[0].social["min_ttc"]

Conventions. Step t = 1 … T are the episode's control steps (dt = 0.1 s) and "after step t" is the state they
leave; the state at the reset (t = 0) counts for no time. Every time below is (steps) × dt. The robot's signals
are the (v, ω) the world applied at each step (`World.robot_control`: the motion itself in the kinematic world,
the wheel servos' command on the MuJoCo backend) and its pose. It starts at rest: v₀ = ω₀ = 0 and a₀ = 0.

Per episode (``record.social``; JSON null where undefined) and aggregate (``metrics``: the mean of the per-episode
values over the episodes stated; intervals in `crowdzoo.eval.stats`):

Navigation
- **SPL** (Anderson et al., "On Evaluation of Embodied Navigation Agents", arXiv 1807.06757, 2018):
  S · ℓ / max(p, ℓ) with S = 1 on success, ℓ the straight line from start to goal (centre to centre) and p the
  robot's path length. All episodes (failures score 0).
- **time_stalled** (s): time with v < `WorldConfig.stop_speed` (FF's steps, per episode in seconds). All episodes.
- **failure_to_progress** (0/1): the robot went `progress_window` (5 s) without getting `progress_distance`
  (0.1 m) closer to its goal than at the last step that did (the reset counts as such a step). A flag: the
  episode goes on. Aggregate: the fraction of episodes (a Wilson interval).

Motion quality
- **accel_mean**, **accel_max** (m/s²): mean and max over steps of |a_t|, a_t = (v_t − v_{t−1}) / dt.
- **ang_accel_mean**, **ang_accel_max** (rad/s²): the same of ω.
- **jerk**, **jerk_max** (m/s³): mean and max of |a_t − a_{t−1}| / dt. All episodes, for all six.
- **path_irregularity** (rad/m): total heading change Σ|wrap(θ_t − θ_{t−1})| less the turn the straight line
  needs (|wrap(bearing of the goal from the start − θ₀)|), at least 0, per metre of path (Guzzi et al., "Human-
  friendly robot navigation in dynamic environments", ICRA 2013). Episodes with a path (p > 0).

Proximity (to the pedestrians present; distances between **body edges**: centre distance − robot radius −
pedestrian radius, since at 0.5 m between centres the robot already collides)
- **intimate_space_time** (s): time with the nearest body edge < `intimate_distance` (0.45 m, Hall 1966).
- **personal_space_time** (s): time with the nearest body edge < `personal_distance` (1.2 m; the intimate zone
  included). All episodes, for both.
- **min_ttc** (s): the smallest time-to-collision over steps and pedestrians: the time until the centre distance
  falls below d_c if robot and pedestrian kept their velocities (0 at a collision; none when they separate or
  pass wide). Per episode null when nobody was ever on a collision course; the aggregate is over the others.
- **mean_min_distance** (m): the mean over steps of the smallest robot–pedestrian centre distance at each step
  (MP's basis; MP keeps its minimum). Steps and episodes with somebody present.

Groups
- **group_intrusions** (count): how often the robot's centre enters the space of a pedestrian group: the convex
  hull of its members' bodies (the hull of their centres grown by the pedestrian radius) for groups of at least
  two. Groups are HiCrowd's (`crowdzoo.control.grouping`, recomputed at every step over the pedestrians within
  r_obs of the robot); an entry is a step inside some group's space after a step inside none.
- **group_intrusion_time** (s): time inside some group's space. All episodes, for both. A robot that walks
  within a flow (what HiCrowd's follow reward asks for) is inside that flow's space.

Pedestrian impact (online settings)
Each online episode runs twice in lockstep: the real world, and a robot-free *counterfactual*, a
`World(robot_present=False)` reset with the same episode in the same slot: the same ORCA crowd from the same
start, deterministic, with the robot left out of every pedestrian's neighbours. Over the steps the robot's
episode lasted (t = 0 … T), per pedestrian present in that time (entered by T): L its path length (the steps it
walked: active before the step), τ its walking time, r(T) = ‖goal − p_T‖ − `OrcaConfig.goal_tolerance` its
signed distance to the circle where it leaves (positive while it walks; for one that left, p_T is where it left
and r ≤ 0 takes back how far its last step went into the circle), v_pref its preferred speed; primes are the
counterfactual's.
- **ped_extra_path** (m, summed over the pedestrians): Σ (L + r(T)) − (L′ + r′(T)): the extra length of the walk
  to the leaving circle, the part not walked by T counted as the straight remainder. Exact for pedestrians that
  leave in both runs; a pedestrian that only waits adds nothing.
- **ped_extra_time** (s, summed over the pedestrians with v_pref ≥ `GroupingConfig.static_speed`):
  Σ (τ + r(T)/v_pref) − (τ′ + r′(T)/v_pref): the extra time to the leaving circle, the remainder at the
  preferred speed. For pedestrians that leave in both runs, the difference of their leaving times with the last
  step's overshoot taken back at v_pref.
- **ped_speed_loss** (m/s): mean over the pedestrians that walked in both runs of L′/τ′ − L/τ. Episodes with
  such a pedestrian.
- **ped_yielded** (count): pedestrians whose velocity differs from their counterfactual velocity by more than
  `yield_speed` (0.1 m/s) at some step both walked: the ones the robot made yield, directly or through others.
All four: online episodes. They are exactly 0 when the robot never comes within ORCA's neighbour distance of
anyone. Offline (replayed) pedestrians do not react: their records say ``"ped_impact": null`` with the reason
in ``"ped_impact_note"``, and the aggregates leave the ped_* keys out when no episode has an impact.

Cost: a few vectorised numpy operations over the batch per step, one scipy connected-components call for the
groups, and on online settings one more ORCA step of the counterfactual crowd. Every quantity of an episode is
computed from its own rows (sums over its own pedestrians), so the values do not depend on the batch size or
on the padding of other episodes (tested).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from crowdzoo.eval.recorders import Recorder

__all__ = ["SocialMetric", "SOCIAL_METRICS", "IMPACT_METRICS", "SocialMetrics", "social_values",
           "aggregate_social", "format_social_table", "metric_label", "in_group_space", "time_to_collision"]


@dataclass(frozen=True)
class SocialMetric:
    """One social metric: its name (the per-episode key and the aggregate key), unit, which way is better and
    how it aggregates ("mean" of the defined per-episode values, or "rate": a mean of 0/1 with a Wilson
    interval). The definitions are in the module docstring."""

    name: str
    unit: str
    better: str | None
    kind: str = "mean"
    digits: int = 2


SOCIAL_METRICS: tuple[SocialMetric, ...] = (
    SocialMetric("SPL", "", "higher", digits=3),
    SocialMetric("time_stalled", "s", "lower"),
    SocialMetric("failure_to_progress", "", "lower", kind="rate", digits=3),
    SocialMetric("accel_mean", "m/s²", "lower"),
    SocialMetric("accel_max", "m/s²", "lower"),
    SocialMetric("ang_accel_mean", "rad/s²", "lower"),
    SocialMetric("ang_accel_max", "rad/s²", "lower"),
    SocialMetric("jerk", "m/s³", "lower", digits=1),
    SocialMetric("jerk_max", "m/s³", "lower", digits=1),
    SocialMetric("path_irregularity", "rad/m", "lower", digits=3),
    SocialMetric("intimate_space_time", "s", "lower"),
    SocialMetric("personal_space_time", "s", "lower"),
    SocialMetric("min_ttc", "s", "higher"),
    SocialMetric("mean_min_distance", "m", "higher"),
    SocialMetric("group_intrusions", "count", "lower"),
    SocialMetric("group_intrusion_time", "s", "lower"),
    SocialMetric("ped_extra_path", "m", "lower"),
    SocialMetric("ped_extra_time", "s", "lower"),
    SocialMetric("ped_speed_loss", "m/s", "lower", digits=3),
    SocialMetric("ped_yielded", "count", "lower"),
)
"""Every social metric, in the order the tables print them."""

IMPACT_METRICS = tuple(m.name for m in SOCIAL_METRICS if m.name.startswith("ped_"))
"""The pedestrian-impact metrics: per episode under ``social["ped_impact"]``, online only."""

_BY_NAME = {m.name: m for m in SOCIAL_METRICS}

_PAPER = {"SR": ("", "higher", 3), "CR": ("", "lower", 3), "TR": ("", "lower", 3), "NT": ("s", "lower", 2),
          "PL": ("m", "lower", 2), "MP": ("m", "higher", 2), "FF": ("", "lower", 3)}
"""HiCrowd's metrics (`crowdzoo.eval.metrics`): unit, which way is better, digits."""

OFFLINE_NOTE = ("offline: replayed pedestrians follow their recorded tracks and do not react to the robot, so its "
                "impact on them is zero by construction; no counterfactual was run")
NO_COUNTERFACTUAL_NOTE = "the counterfactual crowd was not run (SocialMetrics(counterfactual=False))"


def metric_label(name: str) -> str:
    """A metric's name as figures show it: words, unit and an arrow for the better direction, e.g.
    ``"personal space time (s) ↓"``."""
    if name in _PAPER:
        unit, better, _ = _PAPER[name]
    elif name in _BY_NAME:
        m = _BY_NAME[name]
        unit, better = m.unit, m.better
    else:
        raise ValueError(f"unknown metric {name!r}; valid metrics are {known_metrics()}")
    text = name if name in _PAPER or name == "SPL" else name.replace("_", " ")
    if unit:
        text += f" ({unit})"
    return text + {"higher": " ↑", "lower": " ↓", None: ""}[better]


def known_metrics() -> list[str]:
    """HiCrowd's seven and the social metrics, in table order."""
    return [*_PAPER, *_BY_NAME]


# ---------------------------------------------------------------------------------------------- geometry


def _wrap(a):
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def time_to_collision(rel_pos: np.ndarray, rel_vel: np.ndarray, distance: float) -> np.ndarray:
    """Time (s) until the centre distance falls below `distance` at constant velocities, elementwise.

    Args:
        rel_pos: (..., 2) pedestrian minus robot position (m). rel_vel: (..., 2) pedestrian minus robot velocity
            (m/s). distance: the collision distance d_c (m).

    Returns:
        (...) float64: 0 when already closer than `distance`, inf when the two separate or pass wide.
    """
    p = np.asarray(rel_pos, dtype=np.float64)
    u = np.asarray(rel_vel, dtype=np.float64)
    c = p[..., 0] ** 2 + p[..., 1] ** 2 - distance**2
    b = p[..., 0] * u[..., 0] + p[..., 1] * u[..., 1]
    a = u[..., 0] ** 2 + u[..., 1] ** 2
    disc = b * b - a * c
    hit = (b < 0.0) & (disc >= 0.0) & (a > 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.where(hit, (-b - np.sqrt(np.maximum(disc, 0.0))) / np.where(a > 0.0, a, 1.0), np.inf)
    return np.where(c < 0.0, 0.0, tau)


def in_group_space(robot: np.ndarray, pos: np.ndarray, labels: np.ndarray, radius: float) -> np.ndarray:
    """Whether each env's robot centre lies in the space of one of its pedestrian groups of two or more: the
    convex hull of the members' discs, i.e. within `radius` of the hull of their centres.

    Args:
        robot: (B, 2) robot centres (m). pos: (B, K, 2) pedestrian centres (m). labels: (B, K) int group labels
            per env (`crowdzoo.control.grouping.group_labels_batch`), −1 for none. radius: pedestrian radius (m).

    Returns:
        (B,) bool.

    Outside a hull its nearest point lies on an edge, a segment between two members, and no member segment is
    nearer (they all lie in the hull): the distance is the smallest point–segment distance over member pairs.
    Inside (groups of three or more) the directions from the robot to the members leave no gap of π or more.
    """
    robot = np.asarray(robot, dtype=np.float64)
    pos = np.asarray(pos, dtype=np.float64)
    labels = np.asarray(labels)
    B, K = labels.shape
    out = np.zeros(B, bool)
    valid = labels >= 0
    if K < 2 or valid.sum() < 2:
        return out
    gid = np.where(valid, np.arange(B)[:, None] * K + labels, 0)
    size = np.bincount(gid[valid], minlength=B * K)
    member = valid & (size[gid] >= 2)
    same = (labels[:, :, None] == labels[:, None, :]) & member[:, :, None] & member[:, None, :]
    bi, ii, jj = np.nonzero(same & np.triu(np.ones((K, K), bool), 1))
    if bi.size == 0:
        return out
    a = pos[bi, ii]
    d = pos[bi, jj] - a
    w = robot[bi] - a
    dd = (d * d).sum(axis=1)
    t = np.clip(np.where(dd > 0.0, (w * d).sum(axis=1) / np.where(dd > 0.0, dd, 1.0), 0.0), 0.0, 1.0)
    gap = w - t[:, None] * d
    out[bi[np.hypot(gap[:, 0], gap[:, 1]) <= radius]] = True
    big = member & (size[gid] >= 3)
    if big.any():
        eb, en = np.nonzero(big)
        g = gid[eb, en]
        rel = pos[eb, en] - robot[eb]
        phi = np.arctan2(rel[:, 1], rel[:, 0])
        order = np.lexsort((phi, g))
        g, phi = g[order], phi[order]
        first = np.r_[True, g[1:] != g[:-1]]
        last = np.r_[g[1:] != g[:-1], True]
        gaps = np.r_[np.diff(phi), 0.0]
        gaps[last] = phi[first] + 2.0 * np.pi - phi[last]  # the wrap-around gap of each group
        widest = np.zeros(B * K)
        np.maximum.at(widest, g, gaps)
        inside = np.unique(g[widest[g] < np.pi])
        out[inside // K] = True
    return out


# ---------------------------------------------------------------------------------------------- the recorder


class SocialMetrics(Recorder):
    """The recorder that computes the social metrics of every episode (definitions in the module docstring).

    After the loop, ``values[k]`` is episode k's dict (the record's ``social``). With `counterfactual` (the
    default) online (ORCA) worlds get their robot-free twin for the pedestrian impact; `keep_counterfactual`
    also keeps each episode's counterfactual crowd in ``counterfactual_tracks[k]`` = (positions (T+1, n, 2),
    velocities (T+1, n, 2), active (T+1, n)).

    It implements ``step_batch`` (all env slots of a world step at once), which `crowdzoo.eval.runner` calls in
    place of ``step``.
    """

    def __init__(self, *, counterfactual: bool = True, keep_counterfactual: bool = False) -> None:
        self.counterfactual = bool(counterfactual)
        self.keep_counterfactual = bool(keep_counterfactual)
        self.values: dict[int, dict] = {}
        self.counterfactual_tracks: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._world = None

    # ------------------------------------------------------------------ state
    def _setup(self, world) -> None:
        B = world.num_envs
        cfg = world.config
        self._world = world
        self._dt = cfg.world.dt
        self._s = cfg.social
        self._window = int(round(cfg.social.progress_window / cfg.world.dt))
        f = lambda v=0.0: np.full(B, v, np.float64)  # noqa: E731
        self._v, self._w, self._a = f(), f(), f()
        self._acc = {k: f() for k in ("a_sum", "a_max", "al_sum", "al_max", "j_sum", "j_max")}
        self._theta, self._turn, self._need, self._straight = f(), f(), f(), f()
        self._ref, self._streak, self._stuck = f(), np.zeros(B, np.int64), np.zeros(B, bool)
        self._intimate, self._personal = np.zeros(B, np.int64), np.zeros(B, np.int64)
        self._ttc, self._dsum, self._dcount = f(np.inf), f(), np.zeros(B, np.int64)
        self._inside, self._intrusions, self._inside_steps = (np.zeros(B, bool), np.zeros(B, np.int64),
                                                             np.zeros(B, np.int64))
        self._cf = None
        if self.counterfactual and getattr(world.humans, "name", None) == "orca":
            from crowdzoo.core.world import World
            from crowdzoo.humans import make_behaviour

            self._cf = World(B, make_behaviour("orca", cfg), cfg, robot_present=False)
        self._n_cap = -1
        self._ensure(world.N)
        self._open_tracks: dict[int, list] = {}

    def _ensure(self, N: int) -> None:
        """Per-pedestrian arrays with room for N pedestrians (new rows zero, old ones kept)."""
        if self._cf is None or N <= self._n_cap:
            return
        B = self._world.num_envs
        old = None if self._n_cap < 0 else self._ped
        n0 = max(self._n_cap, 0)
        self._ped = {
            "L": np.zeros((B, N)), "Lc": np.zeros((B, N)), "tau": np.zeros((B, N), np.int64),
            "tauc": np.zeros((B, N), np.int64), "dv": np.zeros((B, N)), "seen": np.zeros((B, N), bool),
            "p": np.zeros((B, N, 2)), "pc": np.zeros((B, N, 2)), "act": np.zeros((B, N), bool),
            "actc": np.zeros((B, N), bool),
        }
        if old is not None:
            for k, v in old.items():
                self._ped[k][:, :n0] = v
        self._n_cap = N

    # ------------------------------------------------------------------ the protocol
    def begin(self, world, b, k, episode):
        if world is not self._world:
            self._setup(world)
        pose = world.robot_pose[b]
        goal = world.robot_goal[b]
        start = np.asarray(episode.robot_start, dtype=np.float64)
        self._v[b] = self._w[b] = self._a[b] = 0.0
        for v in self._acc.values():
            v[b] = 0.0
        self._theta[b] = pose[2]
        self._turn[b] = 0.0
        self._need[b] = abs(float(_wrap(math.atan2(goal[1] - start[1], goal[0] - start[0]) - pose[2])))
        self._straight[b] = math.hypot(goal[0] - start[0], goal[1] - start[1])
        self._ref[b] = math.hypot(goal[0] - pose[0], goal[1] - pose[1])
        self._streak[b] = 0
        self._stuck[b] = False
        self._intimate[b] = self._personal[b] = 0
        self._ttc[b] = np.inf
        self._dsum[b] = 0.0
        self._dcount[b] = 0
        self._inside[b] = False
        self._intrusions[b] = self._inside_steps[b] = 0
        if self._cf is not None:
            self._cf.reset([episode], [b])
            self._ensure(world.N)
            P = self._ped
            for key in ("L", "Lc", "dv"):
                P[key][b] = 0.0
            P["tau"][b] = P["tauc"][b] = 0
            for key, src in (("p", world.human_pos), ("act", world.human_active), ("pc", self._cf.human_pos),
                             ("actc", self._cf.human_active)):
                P[key][b] = 0
                P[key][b, :src.shape[1]] = src[b]
            P["seen"][b] = P["act"][b] | P["actc"][b]
            if self.keep_counterfactual:
                m = episode.num_humans
                self._open_tracks[b] = (k, [self._cf.human_pos[b, :m].copy()], [self._cf.human_vel[b, :m].copy()],
                                        [self._cf.human_active[b, :m].copy()])

    def step(self, world, b, k, events):
        raise TypeError("SocialMetrics steps every env slot of a world step at once: the episode loop calls its "
                        "step_batch(world, live, episodes, events)")

    def step_batch(self, world, live: np.ndarray, episodes, events) -> None:
        """All slots `live` (B,) bool made a step of their episodes (`episodes` (B,) their indices, −1 none)."""
        dt, s, cfg = self._dt, self._s, world.config
        L = np.asarray(live, bool)
        pose, ctrl = world.robot_pose, world.robot_control
        v, w = ctrl[:, 0], ctrl[:, 1]
        a = (v - self._v) / dt
        al = (w - self._w) / dt
        j = (a - self._a) / dt
        acc = self._acc
        for key, x in (("a", np.abs(a)), ("al", np.abs(al)), ("j", np.abs(j))):
            acc[key + "_sum"] += np.where(L, x, 0.0)
            acc[key + "_max"] = np.where(L, np.maximum(acc[key + "_max"], x), acc[key + "_max"])
        self._v = np.where(L, v, self._v)
        self._w = np.where(L, w, self._w)
        self._a = np.where(L, a, self._a)
        self._turn += np.where(L, np.abs(_wrap(pose[:, 2] - self._theta)), 0.0)
        self._theta = np.where(L, pose[:, 2], self._theta)

        gap = world.robot_goal - pose[:, :2]
        d_goal = np.hypot(gap[:, 0], gap[:, 1])
        better = d_goal <= self._ref - s.progress_distance
        self._ref = np.where(L & better, d_goal, self._ref)
        self._streak = np.where(L, np.where(better, 0, self._streak + 1), self._streak)
        self._stuck |= L & (self._streak >= self._window)

        hp, hv, act = world.human_pos, world.human_vel, world.human_active
        rel = hp - pose[:, None, :2]
        centre = np.where(act, np.hypot(rel[..., 0], rel[..., 1]), np.inf)
        edge = (centre - cfg.robot.radius - world.human_radius).min(axis=1, initial=np.inf)
        self._intimate += L & (edge < s.intimate_distance)
        self._personal += L & (edge < s.personal_distance)
        nearest = centre.min(axis=1, initial=np.inf)
        seen = L & np.isfinite(nearest)
        self._dsum += np.where(seen, nearest, 0.0)
        self._dcount += seen
        vr = np.stack([v * np.cos(pose[:, 2]), v * np.sin(pose[:, 2])], axis=-1)
        ttc = np.where(act, time_to_collision(rel, hv - vr[:, None], cfg.world.collision_distance), np.inf)
        self._ttc = np.where(L, np.minimum(self._ttc, ttc.min(axis=1, initial=np.inf)), self._ttc)

        inside = self._group_space(pose, hp, hv, act & (centre < cfg.world.observation_radius), cfg)
        self._intrusions += L & inside & ~self._inside
        self._inside_steps += L & inside
        self._inside = np.where(L, inside, self._inside)

        if self._cf is not None:
            self._step_counterfactual(world, L)

    def _group_space(self, pose, hp, hv, near, cfg) -> np.ndarray:
        """(B,) whether each robot is in the space of a group of the pedestrians `near` (B, N) it."""
        from crowdzoo.control.grouping import group_labels_batch

        count = near.sum(axis=1)
        K = int(count.max(initial=0))
        if K < 2:
            return np.zeros(near.shape[0], bool)
        idx = np.argsort(~near, axis=1, kind="stable")[:, :K]  # the near ones first, in index order
        cpos = np.take_along_axis(hp, idx[..., None], axis=1)
        cvel = np.take_along_axis(hv, idx[..., None], axis=1)
        cmask = np.take_along_axis(near, idx, axis=1)
        labels = group_labels_batch(cpos, cvel, cmask, cfg.grouping)
        return in_group_space(pose[:, :2], cpos, labels, cfg.world.human_radius)

    def _step_counterfactual(self, world, L: np.ndarray) -> None:
        cf, P = self._cf, self._ped
        cf.step(np.zeros((cf.num_envs, 2)))
        if cf.N != world.N or not np.array_equal(cf.t[L], world.t[L]):
            raise RuntimeError("the counterfactual crowd fell out of step with the world")
        n = world.N
        hp, hv, act = world.human_pos, world.human_vel, world.human_active
        cp, cv, cact = cf.human_pos, cf.human_vel, cf.human_active
        walk = P["act"][:, :n] & L[:, None]
        walkc = P["actc"][:, :n] & L[:, None]
        step = hp - P["p"][:, :n]
        stepc = cp - P["pc"][:, :n]
        P["L"][:, :n] += np.where(walk, np.hypot(step[..., 0], step[..., 1]), 0.0)
        P["Lc"][:, :n] += np.where(walkc, np.hypot(stepc[..., 0], stepc[..., 1]), 0.0)
        P["tau"][:, :n] += walk
        P["tauc"][:, :n] += walkc
        dv = hv - cv
        P["dv"][:, :n] = np.where(walk & walkc, np.maximum(P["dv"][:, :n], np.hypot(dv[..., 0], dv[..., 1])),
                                  P["dv"][:, :n])
        Lc = L[:, None]
        P["seen"][:, :n] |= Lc & (act | cact)
        P["p"][:, :n] = np.where(Lc[..., None], hp, P["p"][:, :n])
        P["pc"][:, :n] = np.where(Lc[..., None], cp, P["pc"][:, :n])
        P["act"][:, :n] = np.where(Lc, act, P["act"][:, :n])
        P["actc"][:, :n] = np.where(Lc, cact, P["actc"][:, :n])
        for b in (np.flatnonzero(L).tolist() if self._open_tracks else ()):
            if b in self._open_tracks:
                _, pos, vel, on = self._open_tracks[b]
                m = pos[0].shape[0]
                pos.append(cp[b, :m].copy())
                vel.append(cv[b, :m].copy())
                on.append(cact[b, :m].copy())

    def end(self, world, b, k, record):
        dt = self._dt
        T = max(int(record.steps), 1)
        p = float(record.path_length)
        ell = float(self._straight[b])
        acc = self._acc
        out = {
            "SPL": (1.0 if ell == 0.0 else ell / max(p, ell)) if record.outcome == "success" else 0.0,
            "time_stalled": record.stopped_steps * dt,
            "failure_to_progress": int(self._stuck[b]),
            "accel_mean": float(acc["a_sum"][b] / T),
            "accel_max": float(acc["a_max"][b]),
            "ang_accel_mean": float(acc["al_sum"][b] / T),
            "ang_accel_max": float(acc["al_max"][b]),
            "jerk": float(acc["j_sum"][b] / T),
            "jerk_max": float(acc["j_max"][b]),
            "path_irregularity": float(max(0.0, self._turn[b] - self._need[b]) / p) if p > 0.0 else None,
            "intimate_space_time": int(self._intimate[b]) * dt,
            "personal_space_time": int(self._personal[b]) * dt,
            "min_ttc": float(self._ttc[b]) if math.isfinite(self._ttc[b]) else None,
            "mean_min_distance": float(self._dsum[b] / self._dcount[b]) if self._dcount[b] else None,
            "group_intrusions": int(self._intrusions[b]),
            "group_intrusion_time": int(self._inside_steps[b]) * dt,
        }
        if self._cf is not None:
            out["ped_impact"] = self._impact(world, b, record)
            self._cf.done[b] = True  # the slot's episode is over: its twin waits for the next one
            if b in self._open_tracks:
                _, pos, vel, on = self._open_tracks.pop(b)
                self.counterfactual_tracks[k] = (np.array(pos), np.array(vel), np.array(on))
        else:
            out["ped_impact"] = None
            out["ped_impact_note"] = (OFFLINE_NOTE if getattr(world.humans, "name", None) == "replay"
                                      else NO_COUNTERFACTUAL_NOTE)
        self.values[k] = out

    def _impact(self, world, b: int, record) -> dict:
        """Episode b's pedestrian impact over its T steps (module docstring), from its own n pedestrians."""
        cf, P, dt = self._cf, self._ped, self._dt
        if cf.t[b] != world.t[b]:
            raise RuntimeError("the counterfactual crowd fell out of step with the world")
        n = int(world.num_humans[b])
        tol = world.config.orca.goal_tolerance
        present = P["seen"][b, :n]
        goal = world.human_goal[b, :n]

        def remaining(pos):  # signed: ≤ 0 for the ones that left, whose position stays where they left
            g = goal - pos
            return np.where(present, np.hypot(g[:, 0], g[:, 1]) - tol, 0.0)

        r = remaining(world.human_pos[b, :n])
        rc = remaining(cf.human_pos[b, :n])
        L, Lc = P["L"][b, :n], P["Lc"][b, :n]
        tau, tauc = P["tau"][b, :n] * dt, P["tauc"][b, :n] * dt
        vpref = world.human_pref_speed[b, :n]
        walking = present & (vpref >= world.config.grouping.static_speed)
        safe_v = np.where(walking, vpref, 1.0)
        both = present & (tau > 0) & (tauc > 0)
        speed = np.where(both, L / np.where(both, tau, 1.0), 0.0)
        speedc = np.where(both, Lc / np.where(both, tauc, 1.0), 0.0)
        return {
            "pedestrians": int(present.sum()),
            "ped_extra_path": float(np.sum(np.where(present, (L + r) - (Lc + rc), 0.0))),
            "ped_extra_time": float(np.sum(np.where(walking, (tau + r / safe_v) - (tauc + rc / safe_v), 0.0))),
            "ped_speed_loss": float(np.sum(speedc - speed) / both.sum()) if both.any() else None,
            "ped_yielded": int(np.sum(present & (P["dv"][b, :n] > world.config.social.yield_speed))),
        }


# ---------------------------------------------------------------------------------------------- aggregates


def _social_of(r) -> dict | None:
    if isinstance(r, Mapping):
        return r.get("social")
    return getattr(r, "social", None)


def social_values(records: Sequence) -> dict[str, np.ndarray] | None:
    """The per-episode value of every social metric of `records` (`EpisodeRecord`s or their JSON dicts) as
    (n,) float64 arrays, NaN where undefined; None unless every record has its ``social`` dict. The ped_* metrics
    are left out when no record has a pedestrian impact (offline runs)."""
    socials = [_social_of(r) for r in records]
    if not socials or any(s is None for s in socials):
        return None
    impact = [s.get("ped_impact") for s in socials]
    names = [m.name for m in SOCIAL_METRICS if m.name not in IMPACT_METRICS or any(i is not None for i in impact)]
    out = {}
    for name in names:
        col = [(i or {}).get(name) if name in IMPACT_METRICS else s.get(name) for s, i in zip(socials, impact)]
        out[name] = np.array([np.nan if x is None else float(x) for x in col], np.float64)
    return out


def aggregate_social(records: Sequence) -> dict[str, float]:
    """The aggregate of every social metric: the mean of its defined per-episode values (NaN if none); {} when
    the records carry no social values."""
    values = social_values(records)
    if values is None:
        return {}
    out = {}
    for name, col in values.items():
        col = col[np.isfinite(col)]
        out[name] = float(np.mean(col)) if col.size else float("nan")
    return out


def _fmt(name: str, v) -> str:
    if v is None or not math.isfinite(v):
        return "–"
    digits = _BY_NAME[name].digits if name in _BY_NAME else _PAPER[name][2]
    return f"{v:.{digits}f}"


def format_social_table(rows: dict[str, dict[str, float]], title: str | None = None,
                        intervals: dict[str, dict] | None = None) -> str:
    """The social metrics as a markdown table, one row per metric and one column per method, each cell with its
    95 % interval when `intervals` ({method: {metric: [lo, hi]}}) has it. Metrics no method has are left out."""
    names = [m.name for m in SOCIAL_METRICS if any(m.name in r for r in rows.values())]
    lines = [f"**{title}**\n"] if title else []
    lines.append("| metric | unit | " + " | ".join(rows) + " |")
    lines.append("|---|---|" + "---:|" * len(rows))
    for name in names:
        cells = []
        for method, m in rows.items():
            cell = _fmt(name, m.get(name))
            ci = ((intervals or {}).get(method) or {}).get(name)
            if ci is not None:
                cell += f" [{_fmt(name, ci[0])}, {_fmt(name, ci[1])}]"
            cells.append(cell)
        better = {"higher": " ↑", "lower": " ↓", None: ""}[_BY_NAME[name].better]
        lines.append(f"| {name}{better} | {_BY_NAME[name].unit} | " + " | ".join(cells) + " |")
    if intervals:
        lines.append("\n[95 % intervals: Wilson for failure_to_progress, bootstrap over episodes for the others; "
                     "definitions in crowdzoo.eval.social]")
    return "\n".join(lines)

"""The episode loop: a robot policy on a fixed list of episodes, with metrics and optional per-step recorders.

B envs run together in one World; each env takes the next episode from the list when its current one ends.
Every env is computed independently, so the records do not depend on B (given a policy whose batched output
equals its per-row output, as all crowdzoo policies are written to guarantee).

This is crowdzoo's one episode loop: ``crowdzoo eval`` and its ``--video``, ``crowdzoo render``, ``crowdzoo
figure``, the trainers' validation curves and both backends run through `evaluate`. What they keep beyond the
records comes from recorders (`crowdzoo.eval.recorders`): objects the loop shows each env's state after its
reset and after every step::

    from crowdzoo.eval.recorders import EpisodeRuns, Frames

    runs, video = EpisodeRuns(), Frames(index=0)
    result = evaluate(policy, episodes, recorders=[runs, video])
    result.records[0].outcome == runs.runs[0].outcome   # the same episode, seen twice
    write_video(video.frames, "ep0.gif")

With ``social=True`` (``crowdzoo eval``) the `crowdzoo.eval.social.SocialMetrics` recorder also runs: each record
gains its ``social`` dict and the metrics the social aggregates (SPL, personal_space_time, min_ttc, ...; on
online settings the pedestrian impact against a robot-free twin of the crowd stepped in lockstep).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from crowdzoo.config import DEFAULT, Config
from crowdzoo.eval.metrics import EpisodeRecord, aggregate
from crowdzoo.core.episode import Episode


@dataclass
class EvalResult:
    records: list[EpisodeRecord]
    metrics: dict[str, float]
    trajectories: dict[int, np.ndarray] = field(default_factory=dict)
    """Episode index -> robot poses (T+1, 3), when requested."""


def evaluate(
    policy,
    episodes: Sequence[Episode],
    *,
    human_policy: str = "orca",
    backend: str = "kinematic",
    config: Config = DEFAULT,
    num_envs: int = 16,
    progress: bool = False,
    keep_trajectories: bool = False,
    recorders: Sequence = (),
    desc: str | None = None,
    social: bool = False,
) -> EvalResult:
    """Run `policy` on every episode of `episodes` and return per-episode records and the metrics.

    Args:
        policy: a robot policy (`crowdzoo.policies.base.RobotPolicy`): ``reset(env_ids)``, ``act(obs (B, D))``.
        episodes: the episodes, run in order; record k is episode k's.
        human_policy: "orca" (online) or "replay" (offline).
        backend: "kinematic" or "mujoco".
        config: constants (default `crowdzoo.config.DEFAULT`).
        num_envs: B, episodes run side by side (at most len(episodes)); the records do not depend on it.
        progress: show a tqdm bar: episodes done, or with a single episode its steps.
        keep_trajectories: also return each episode's robot poses (`EvalResult.trajectories`).
        recorders: objects with ``begin(world, b, k, episode)``, ``step(world, b, k, events)`` and
            ``end(world, b, k, record)`` (`crowdzoo.eval.recorders.Recorder`), called for env slot b running
            episode k after its reset, after each of its steps and once it ended (a recorder with
            ``step_batch(world, live, episodes, events)`` gets that once per world step instead of ``step``).
            They only read the world.
        desc: the progress bar's label (default "eval <policy name>").
        social: also compute the social-navigation metrics (`crowdzoo.eval.social`): ``record.social`` per
            episode and their aggregates in the metrics. Off by default (the trainers' curves); the records'
            other fields and HiCrowd's seven metrics are the same either way.
    """
    from crowdzoo.envs.options import EnvOptions
    from crowdzoo.eval.recorders import RobotPaths

    n = len(episodes)
    if n == 0:
        raise ValueError("no episodes to evaluate")
    B = max(1, min(int(num_envs), n))
    opts = EnvOptions(human_policy=human_policy, backend=backend, config=config,
                      max_humans_observed=config.world.max_humans_observed)
    opts.check()
    paths = RobotPaths() if keep_trajectories else None
    recorders = [*recorders, *([paths] if paths is not None else [])]
    if social:
        from crowdzoo.eval.social import SocialMetrics

        social_rec = SocialMetrics()
        recorders.append(social_rec)
    world = opts.make_world(B)
    try:
        records = _run(world, policy, episodes, B, config, recorders,
                       _progress_bar(progress, desc or f"eval {getattr(policy, 'name', 'policy')}", episodes))
    finally:
        close = getattr(world, "close", None)  # the MuJoCo world frees its renderers' GL contexts
        if close is not None:
            close()
    trajectories = paths.trajectories() if paths is not None else {}
    if social:
        for k, rec in enumerate(records):
            rec.social = social_rec.values[k]
    return EvalResult(records, aggregate(records), trajectories)


def _progress_bar(progress: bool, desc: str, episodes: Sequence[Episode]):
    """A tqdm bar over the episodes, or over the control steps of a single episode; None without `progress`."""
    if not progress:
        return None
    from tqdm import tqdm

    if len(episodes) == 1:
        return tqdm(total=episodes[0].max_steps, desc=desc, unit="step")
    return tqdm(total=len(episodes), desc=desc, unit="ep")


def _takes_waypoint(policy) -> bool:
    """Whether ``policy.act`` takes ``waypoint=`` (B, 2) robot-frame points (m): on maps the loop passes the
    robot's roadmap route there (`crowdzoo.core.world.World.robot_waypoints`), as the ORCA baseline reads it."""
    import inspect

    try:
        return "waypoint" in inspect.signature(policy.act).parameters
    except (TypeError, ValueError, AttributeError):
        return False


def _run(world, policy, episodes: Sequence[Episode], B: int, config: Config, recorders: list,
         bar) -> list[EpisodeRecord]:
    """The loop itself: every episode of `episodes` in the B envs of `world`, records in episode order."""
    n = len(episodes)
    stop = config.world.stop_speed
    steps_bar = bar is not None and n == 1
    next_ep = 0
    slot_ep = np.full(B, -1)
    acc_len = np.zeros(B)
    acc_min = np.full(B, np.inf)
    acc_steps = np.zeros(B, np.int64)
    acc_stop = np.zeros(B, np.int64)
    records: dict[int, EpisodeRecord] = {}

    def start(ids: np.ndarray) -> np.ndarray:
        nonlocal next_ep
        ids = ids[: max(0, n - next_ep)]
        if ids.size == 0:
            return ids
        eps = [episodes[next_ep + j] for j in range(ids.size)]
        slot_ep[ids] = np.arange(next_ep, next_ep + ids.size)
        next_ep += ids.size
        world.reset(eps, ids)
        acc_len[ids] = 0.0
        acc_min[ids] = world.min_human_distance()[ids]
        acc_steps[ids] = 0
        acc_stop[ids] = 0
        policy.reset(ids)
        for b, ep in zip(ids.tolist(), eps):
            for rec in recorders:
                rec.begin(world, b, int(slot_ep[b]), ep)
        return ids

    takes_waypoint = _takes_waypoint(policy)
    try:
        start(np.arange(B))
        running = slot_ep >= 0
        while running.any():
            obs, _ = world.observe()
            if takes_waypoint and getattr(world, "any_map", False):
                # the robot's roadmap route on a map (`World.robot_waypoints`); elsewhere the observed goal
                waypoint = np.where(world.has_map[:, None], world.robot_waypoints("robot"),
                                    obs[:, 4:6].astype(np.float64))
                action = np.asarray(policy.act(obs, waypoint=waypoint), dtype=np.float64)
            else:
                action = np.asarray(policy.act(obs), dtype=np.float64)
            if action.shape != (B, 2) or not np.all(np.isfinite(action[running])):
                raise ValueError(f"policy {getattr(policy, 'name', policy)!r} returned an invalid action batch "
                                 f"{action.shape}")
            action = np.where(running[:, None], action, 0.0)
            ev = world.step(action)
            live = ev.active & running
            acc_len += np.where(live, ev.path_length, 0.0)
            acc_min = np.where(live, np.minimum(acc_min, ev.min_distance), acc_min)
            acc_steps += live
            acc_stop += live & (world.robot_control[:, 0] < stop)
            for rec in recorders:
                step_batch = getattr(rec, "step_batch", None)
                if step_batch is not None:
                    step_batch(world, live, slot_ep.copy(), ev)
                else:
                    for b in np.flatnonzero(live).tolist():
                        rec.step(world, b, int(slot_ep[b]), ev)
            if steps_bar and live.any():
                bar.update(1)
            finished = np.flatnonzero(live & ev.done)
            for b in finished:
                outcome = "collision" if ev.collision[b] else ("success" if ev.goal[b] else "timeout")
                k = int(slot_ep[b])
                records[k] = EpisodeRecord(
                    episode=episodes[k].name if hasattr(episodes[k], "name") else str(k),
                    outcome=outcome,
                    collision_with=(("human" if ev.collision_human[b] else "obstacle") if ev.collision[b]
                                    else None),
                    on_map=bool(len(getattr(episodes[k], "obstacles", ()))),
                    time=float(world.t[b] * config.world.dt),
                    path_length=float(acc_len[b]),
                    min_distance=float(acc_min[b]),
                    steps=int(acc_steps[b]),
                    stopped_steps=int(acc_stop[b]),
                )
                for rec in recorders:
                    rec.end(world, int(b), k, records[k])
                slot_ep[b] = -1
            if finished.size:
                if steps_bar:
                    bar.total = bar.n  # the episode ended before its time limit: the bar ends full
                    bar.refresh()
                elif bar is not None:
                    bar.update(finished.size)
                start(finished)
            running = slot_ep >= 0
    finally:
        if bar is not None:
            bar.close()
    return [records[k] for k in range(n)]

"""Batched evaluation of a robot policy on a fixed list of episodes.

B envs run together in one World; each env takes the next episode from the list when its current one ends.
Every env is computed independently, so the records do not depend on B (given a policy whose batched output
equals its per-row output, as all crowdzoo policies are written to guarantee).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from crowdzoo.config import DEFAULT, Config
from crowdzoo.eval.metrics import EpisodeRecord, aggregate
from crowdzoo.scenarios.episode import Episode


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
) -> EvalResult:
    """Run `policy` on every episode of `episodes` and return per-episode records and the metrics."""
    from crowdzoo.envs.options import EnvOptions

    n = len(episodes)
    if n == 0:
        raise ValueError("no episodes to evaluate")
    B = max(1, min(int(num_envs), n))
    opts = EnvOptions(human_policy=human_policy, backend=backend, config=config,
                      max_humans_observed=config.world.max_humans_observed)
    opts.check()
    world = opts.make_world(B)
    stop = config.world.stop_speed
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, desc=f"eval {getattr(policy, 'name', 'policy')}", unit="ep")

    next_ep = 0
    slot_ep = np.full(B, -1)
    acc_len = np.zeros(B)
    acc_min = np.full(B, np.inf)
    acc_steps = np.zeros(B, np.int64)
    acc_stop = np.zeros(B, np.int64)
    paths: dict[int, list] = {}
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
        if keep_trajectories:
            for b in ids:
                paths[int(slot_ep[b])] = [world.robot_pose[b].copy()]
        return ids

    start(np.arange(B))
    running = slot_ep >= 0
    while running.any():
        obs, _ = world.observe()
        action = np.asarray(policy.act(obs), dtype=np.float64)
        if action.shape != (B, 2) or not np.all(np.isfinite(action[running])):
            raise ValueError(f"policy {getattr(policy, 'name', policy)!r} returned an invalid action batch {action.shape}")
        action = np.where(running[:, None], action, 0.0)
        ev = world.step(action)
        live = ev.active & running
        acc_len += np.where(live, ev.path_length, 0.0)
        acc_min = np.where(live, np.minimum(acc_min, ev.min_distance), acc_min)
        acc_steps += live
        acc_stop += live & (world.robot_control[:, 0] < stop)
        if keep_trajectories:
            for b in np.flatnonzero(live):
                paths[int(slot_ep[b])].append(world.robot_pose[b].copy())
        finished = np.flatnonzero(live & ev.done)
        for b in finished:
            outcome = "collision" if ev.collision[b] else ("success" if ev.goal[b] else "timeout")
            k = int(slot_ep[b])
            records[k] = EpisodeRecord(
                episode=episodes[k].name if hasattr(episodes[k], "name") else str(k),
                outcome=outcome,
                time=float(world.t[b] * config.world.dt),
                path_length=float(acc_len[b]),
                min_distance=float(acc_min[b]),
                steps=int(acc_steps[b]),
                stopped_steps=int(acc_stop[b]),
            )
            slot_ep[b] = -1
        if finished.size:
            if bar is not None:
                bar.update(finished.size)
            start(finished)
        running = slot_ep >= 0
    if bar is not None:
        bar.close()
    ordered = [records[k] for k in range(n)]
    trajectories = {k: np.array(v) for k, v in paths.items()} if keep_trajectories else {}
    return EvalResult(ordered, aggregate(ordered), trajectories)

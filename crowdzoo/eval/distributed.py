"""Evaluation sharded over Ray tasks: ``crowdzoo eval ... --workers N [--address ADDR]``.

The episodes are cut into contiguous shards; each Ray task builds the policy by name, runs its shard through the one
episode loop (`crowdzoo.eval.runner.evaluate`) and returns the records, which are put back in episode order and
aggregated as a single process would. Every env of the loop is computed independently and every crowdzoo policy acts
row by row, so the per-episode records equal a single-process run bit for bit; shards hold whole batches of
``num_envs`` episodes so that each batch has the size it would have had in one process. Ray is optional
(``pip install "crowdzoo[ray]"``): a local cluster of N CPUs is started here and shut down afterwards, or an
existing one is joined with ``address``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence

from crowdzoo.config import DEFAULT, Config
from crowdzoo.core.episode import Episode
from crowdzoo.eval.metrics import aggregate
from crowdzoo.eval.runner import EvalResult

RAY_HINT = 'evaluation on several workers needs Ray: pip install "crowdzoo[ray]"'


def shard_bounds(n: int, workers: int, batch: int) -> list[tuple[int, int]]:
    """Contiguous [start, stop) shards of `n` episodes for `workers` tasks, each a whole number of `batch`-sized
    batches (the last takes the rest), at most one shard per batch."""
    if n < 1 or workers < 1 or batch < 1:
        raise ValueError(f"need n, workers and batch ≥ 1, got {n}, {workers}, {batch}")
    batches = -(-n // batch)
    per = -(-batches // workers)  # batches per shard
    return [(s * batch, min(n, (s + per) * batch)) for s in range(0, batches, per)]


@contextlib.contextmanager
def ray_cluster(workers: int, address: str | None = None, hint: str = RAY_HINT):
    """Ray, connected for the duration of the block: to the cluster at `address`, or to a local cluster of
    `workers` CPUs started here; one already initialised is used as it is. Only a cluster this call connected to
    is shut down at the end, so callers that bring their own keep it. Yields the `ray` module."""
    try:
        import ray
    except ImportError as exc:
        raise ModuleNotFoundError(hint) from exc
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=int(workers), include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def _run_shard(name: str, kwargs: dict, episodes: list[Episode], eval_kwargs: dict):
    import torch

    from crowdzoo.eval.runner import evaluate
    from crowdzoo.policies.base import make_policy

    torch.set_num_threads(1)
    return evaluate(make_policy(name, **kwargs), episodes, **eval_kwargs).records


def evaluate_sharded(policy_name: str, policy_kwargs: dict, episodes: Sequence[Episode], *, workers: int,
                     address: str | None = None, human_policy: str = "orca", backend: str = "kinematic",
                     config: Config = DEFAULT, num_envs: int = 16, progress: bool = False,
                     social: bool = False) -> EvalResult:
    """`evaluate` of policy `policy_name` (built in each task with `policy_kwargs`) over `workers` Ray tasks.

    Returns the same `EvalResult` (records in episode order, metrics) as one process would.
    """
    if int(workers) < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    episodes = [episodes[i] for i in range(len(episodes))]
    if not episodes:
        raise ValueError("no episodes to evaluate")
    with ray_cluster(workers, address) as ray:
        task = ray.remote(num_cpus=1)(_run_shard)
        eval_kwargs = {"human_policy": human_policy, "backend": backend, "config": config, "num_envs": num_envs,
                       "social": social}
        bounds = shard_bounds(len(episodes), int(workers), max(1, min(int(num_envs), len(episodes))))
        pending = {task.remote(policy_name, policy_kwargs, episodes[a:b], eval_kwargs): (a, b) for a, b in bounds}
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(episodes), desc=f"eval {policy_name} ({workers} workers)", unit="ep")
        done: dict[int, list] = {}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            a, b = pending.pop(ready[0])
            done[a] = ray.get(ready[0])
            if bar is not None:
                bar.update(b - a)
        if bar is not None:
            bar.close()
    records = [r for a in sorted(done) for r in done[a]]
    return EvalResult(records, aggregate(records))

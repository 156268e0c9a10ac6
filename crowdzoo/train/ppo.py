"""rsl-rl 5 PPO inside the trainer scaffold (HiCrowd ``--algo ppo`` and CrowdAttn).

`make_runner` builds an `OnPolicyRunner` subclass whose `Logger` is `RunLogger`: rsl-rl's own logger (its reward
and episode-length buffers, and the episode statistics the env reports in ``extras["episode"]``, see
`crowdzoo.envs.rsl_rl.RslRlVecEnv`), writing into the run's TensorBoard folder at transition counts instead of
printing a console report, and calling the trainer's ``on_iteration(transitions)`` after every PPO update (where
the trainer moves the progress bar and records curve points). One ``runner.learn(iterations)`` call then trains
the whole budget.
"""

from __future__ import annotations

import contextlib
import io
import statistics
from collections.abc import Callable

_CLASSES: dict = {}


def _classes():
    if _CLASSES:
        return _CLASSES["runner"], _CLASSES["logger"]
    import torch
    from rsl_rl.runners import OnPolicyRunner
    from rsl_rl.utils.logger import Logger

    class RunLogger(Logger):
        """rsl-rl's `Logger` with the scaffold's TensorBoard writer as its sink.

        `process_env_step` (rsl-rl's) buffers the rewards, the episode lengths and ``extras["episode"]``; `log`,
        called by the runner after each update, writes their means and the losses at the transitions collected so
        far (``train/*``, ``loss/*``, ``policy/*``) and hands over to ``on_iteration``. No console report and no
        git snapshot: the scaffold's progress bar and run folder stand for them.

        rsl-rl buffers only while its logger has a writer, and its runner saves its own model files whenever it
        has one; so the scaffold's writer is lent to rsl-rl's `process_env_step` only, `writer` stays None
        otherwise, and the run's checkpoints are the scaffold's (policy.pt, policy_last.pt).
        """

        def __init__(self, writer, on_iteration: Callable[[int, dict], None], per_iteration: int, **kwargs):
            super().__init__(log_dir=None, **kwargs)
            self._sink, self._on_iteration, self._per_iteration = writer, on_iteration, int(per_iteration)
            self.episodes = 0
            """Training episodes that ended, counted from the env's ``extras["episode"]["success"]``."""

        def init_logging_writer(self) -> None:
            self.writer = None

        def process_env_step(self, rewards, dones, extras, intrinsic_rewards=None) -> None:
            self.writer = self._sink
            try:
                super().process_env_step(rewards, dones, extras, intrinsic_rewards)
            finally:
                self.writer = None

        def log(self, it: int, start_it: int, total_it: int, collect_time: float, learn_time: float,
                loss_dict: dict, learning_rate: float, action_std: torch.Tensor, rnd_weight=None, **_) -> None:
            n = (it + 1) * self._per_iteration
            stats = {}
            for key in dict.fromkeys(k for ep in self.ep_extras for k in ep):
                parts = [torch.as_tensor(ep[key], dtype=torch.float32).reshape(-1) for ep in self.ep_extras if key in ep]
                values = torch.cat(parts) if parts else torch.zeros(0)
                if key == "success":
                    self.episodes += int(values.numel())
                if values.numel():
                    stats[key] = float(values.mean())
                    self._sink.add_scalar(f"train/{key}", stats[key], n)
            self.ep_extras.clear()
            w = self._sink
            if self.rewbuffer:  # the last 100 training episodes, as rsl-rl reports them
                w.add_scalar("train/episode_return", statistics.mean(self.rewbuffer), n)
                w.add_scalar("train/episode_length", statistics.mean(self.lenbuffer), n)
            for key, value in loss_dict.items():
                w.add_scalar(f"loss/{key}", value, n)
            w.add_scalar("loss/learning_rate", learning_rate, n)
            w.add_scalar("policy/action_std", float(action_std.detach().mean()), n)
            self._on_iteration(n, stats)

    class CurveRunner(OnPolicyRunner):
        """rsl-rl's `OnPolicyRunner` logging through `RunLogger` (the scaffold's writer and per-update hook)."""

        def __init__(self, env, train_cfg: dict, *, writer, on_iteration: Callable[[int, dict], None],
                     device: str = "cpu"):
            with contextlib.redirect_stdout(io.StringIO()):  # the model summaries rsl-rl prints on construction
                super().__init__(env, train_cfg, log_dir=None, device=device)
            self.logger = RunLogger(writer, on_iteration, train_cfg["num_steps_per_env"] * env.num_envs,
                                    cfg=self.cfg, env_cfg=self.env.cfg, num_envs=self.env.num_envs,
                                    is_distributed=self.is_distributed, gpu_world_size=self.gpu_world_size,
                                    gpu_global_rank=self.gpu_global_rank, device=self.device)

    _CLASSES.update(runner=CurveRunner, logger=RunLogger)
    return CurveRunner, RunLogger


def make_runner(env, train_cfg: dict, *, writer, on_iteration: Callable[[int, dict], None], device: str = "cpu"):
    """An rsl-rl `OnPolicyRunner` (subclass) on rsl-rl env `env` with configuration `train_cfg`, whose logger writes
    to `writer` and calls ``on_iteration(transitions, episode_stats)`` after every PPO update."""
    runner_cls, _ = _classes()
    return runner_cls(env, train_cfg, writer=writer, on_iteration=on_iteration, device=device)


def per_iteration(num_envs: int, train_cfg: dict) -> int:
    """Transitions one PPO update collects: envs × steps per env."""
    return int(num_envs) * int(train_cfg["num_steps_per_env"])


def gradient_steps(train_cfg: dict, iterations: int) -> int:
    """PPO's minibatch gradient steps after `iterations` updates: iterations × epochs × minibatches."""
    a = train_cfg["algorithm"]
    return int(iterations) * int(a["num_learning_epochs"]) * int(a["num_mini_batches"])

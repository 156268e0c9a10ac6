"""rsl-rl (version 5) adapter: any crowdzoo Gymnasium vector env as an `rsl_rl.env.VecEnv`.

rsl-rl 5 expects TensorDict observations and reads time-limit truncations from `extras["time_outs"]`, so that
PPO bootstraps the value at a timeout but not at a goal or collision (terminated ≠ truncated all the way to the
trainer). The wrapped env must autoreset in the same step (crowdzoo's vector envs do).

Observation groups: "policy" (the actor's input) and "critic" (the same vector); select them in the runner's
`obs_groups`. Actions from the policy are unbounded Gaussian samples; they are clipped to the env's action box.

Episode statistics follow rsl-rl's extras convention: ``extras["episode"]`` holds, for the episodes that ended
in the step, their ``success``, ``collision`` and ``timeout`` flags, which rsl-rl's `Logger` averages per update.
"""

from __future__ import annotations

import numpy as np

try:
    import torch
    from rsl_rl.env import VecEnv
    from tensordict import TensorDict
except ImportError as exc:  # pragma: no cover
    raise ImportError(
        'the rsl-rl adapter needs the training extra: pip install "crowdzoo[train]"'
    ) from exc


class RslRlVecEnv(VecEnv):
    """Wrap `venv` (a `gymnasium.vector.VectorEnv` with same-step autoreset) for rsl-rl's `OnPolicyRunner`."""

    def __init__(self, venv, device: str = "cpu", max_episode_length: int = 1000):
        self.venv = venv
        self.num_envs = venv.num_envs
        self.num_actions = int(np.prod(venv.single_action_space.shape))
        self.max_episode_length = int(max_episode_length)
        self.device = device
        self.cfg = {}
        self._low = torch.as_tensor(venv.single_action_space.low, dtype=torch.float32, device=device)
        self._high = torch.as_tensor(venv.single_action_space.high, dtype=torch.float32, device=device)
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=device)
        obs, _ = venv.reset()
        self._obs = self._wrap(obs)

    def _wrap(self, obs: np.ndarray) -> TensorDict:
        t = torch.as_tensor(np.asarray(obs, np.float32), device=self.device)
        return TensorDict({"policy": t, "critic": t}, batch_size=[self.num_envs], device=self.device)

    def seed(self, seed: int) -> None:
        obs, _ = self.venv.reset(seed=int(seed))
        self._obs = self._wrap(obs)
        self.episode_length_buf.zero_()

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor):
        a = torch.clamp(actions.detach().to(self.device), self._low, self._high)
        obs, reward, terminated, truncated, infos = self.venv.step(a.cpu().numpy().astype(np.float64))
        done = np.logical_or(terminated, truncated)
        self.episode_length_buf += 1
        self.episode_length_buf[torch.as_tensor(done, device=self.device)] = 0
        self._obs = self._wrap(obs)
        extras = {
            "time_outs": torch.as_tensor(truncated & ~terminated, dtype=torch.float32, device=self.device),
            "episode": self._episode_stats(infos, done),
        }
        return (
            self._obs,
            torch.as_tensor(np.asarray(reward, np.float32), device=self.device),
            torch.as_tensor(done, dtype=torch.float32, device=self.device),
            extras,
        )

    @staticmethod
    def _episode_stats(infos: dict, done: np.ndarray) -> dict:
        """rsl-rl's ``extras["episode"]``: for the episodes that ended in this step, 1-D tensors of their outcome
        flags ``success``, ``collision`` and ``timeout`` (0/1), or {} when none ended. rsl-rl's `Logger` averages
        each over an update's rollout and logs it as ``Episode/<name>``."""
        ended = np.flatnonzero(done)
        if ended.size == 0:
            return {}
        final = infos.get("final_info", infos)
        return {name: torch.as_tensor(np.asarray(final[key])[ended], dtype=torch.float32)
                for name, key in (("success", "goal"), ("collision", "collision"), ("timeout", "timeout"))
                if key in final}

    def close(self) -> None:
        self.venv.close()

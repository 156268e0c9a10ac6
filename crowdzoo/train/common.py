"""Training helpers below the scaffold (`crowdzoo.train.scaffold.TrainRun` uses them; nothing here knows a method).

- `seed_everything`, `torch_threads`: determinism by seed, one torch thread by default (2 shared cores);
- `evenly_spaced`, `EpisodeView`: the learning curve's episodes, evenly spaced episodes of the *val* split (the
  train split trains whole; the test split is never seen in training);
- `tensorboard_writer`, `progress_bar`: logging with lazy imports;
- `EpisodeTracker`, `SB3VecEnv`: episode returns, and a stable-baselines3 `VecEnv` adapter of any crowdzoo
  Gymnasium vector env (terminated vs truncated reach SB3 as `infos[i]["TimeLimit.truncated"]` with
  `infos[i]["terminal_observation"]`);
- `save_checkpoint`, `load_checkpoint`: re-exported from `crowdzoo.checkpoint`.

The curve itself runs through eval's one episode loop (`crowdzoo.eval.runner.evaluate`), called by the
scaffold.
"""

from __future__ import annotations

import os
import random
import time
from collections.abc import Sequence

import numpy as np

from crowdzoo.checkpoint import load_checkpoint, save_checkpoint  # noqa: F401  (re-exported)

TRAIN_EXTRA_HINT = 'training needs the train extra: pip install "crowdzoo[train]"'


def _torch():
    from crowdzoo._optional import require

    return require("torch", TRAIN_EXTRA_HINT)


# ---------------------------------------------------------------------------------------------------- seeding


def torch_threads(n: int = 1) -> None:
    """Set torch's intra-op threads (1 by default: two threads ran up to 50× slower on 2 shared cores)."""
    _torch().set_num_threads(int(n))


def seed_everything(seed: int) -> None:
    """Seed Python's, NumPy's and torch's global generators with `seed` (an int ≥ 0)."""
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    random.seed(int(seed))
    np.random.seed(int(seed) % 2**32)
    _torch().manual_seed(int(seed))


# ---------------------------------------------------------------------------------------------------- episodes


class EpisodeView(Sequence):
    """A lazy subset of an episode sequence (e.g. `get_episodes(...)`): `episodes[indices[i]]`, itself a Sequence."""

    def __init__(self, episodes: Sequence, indices):
        n = len(episodes)
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise ValueError(f"episode indices must lie in [0, {n})")
        self._episodes, self.indices = episodes, idx

    def __len__(self) -> int:
        return int(self.indices.size)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        i = int(i)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"episode index {i} out of range for {len(self)} episodes")
        return self._episodes[int(self.indices[i])]


def evenly_spaced_indices(n: int, k: int) -> np.ndarray:
    """`k` evenly spaced indices of ``range(n)``, in increasing order: ⌊(i + ½) n / k⌋ for i < k, so a sequence
    ordered by scene (ETH-UCY's: eth, hotel, univ, zara1, zara2) contributes every scene. ValueError unless
    1 ≤ k ≤ n."""
    n, k = int(n), int(k)
    if not 1 <= k <= n:
        raise ValueError(f"cannot pick {k} evenly spaced episodes of {n}; ask for 1 to {n}")
    return np.floor((np.arange(k) + 0.5) * n / k).astype(np.int64)


def evenly_spaced(episodes: Sequence, k: int) -> EpisodeView:
    """`k` evenly spaced episodes of `episodes`, in order (`evenly_spaced_indices`), as a lazy view: the curve's
    episodes, taken from the val split."""
    return EpisodeView(episodes, evenly_spaced_indices(len(episodes), k))


# ---------------------------------------------------------------------------------------------------- logging


def progress_bar(total: int, desc: str, *, disable: bool = False, unit: str = "tr"):
    """A tqdm bar over `total` units (transitions by default)."""
    from tqdm import tqdm

    return tqdm(total=int(total), desc=desc, unit=unit, disable=disable, dynamic_ncols=True, smoothing=0.05)


class _NoWriter:
    def add_scalar(self, *args, **kwargs) -> None:
        pass

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


def tensorboard_writer(log_dir: str | os.PathLike | None):
    """A `torch.utils.tensorboard.SummaryWriter` on `log_dir`, or a no-op writer when it is None or
    TensorBoard is not installed (a warning says so)."""
    if log_dir is None:
        return _NoWriter()
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # pragma: no cover
        import warnings

        warnings.warn("tensorboard is not installed; no TensorBoard logs are written (pip install tensorboard)")
        return _NoWriter()
    return SummaryWriter(log_dir=str(log_dir), flush_secs=30)


class EpisodeTracker:
    """Per-env running return and length; `update` returns the episodes that ended in this step."""

    def __init__(self, num_envs: int):
        self.ret = np.zeros(num_envs)
        self.len = np.zeros(num_envs, np.int64)
        self.start = np.full(num_envs, time.monotonic())

    def update(self, reward: np.ndarray, done: np.ndarray) -> list[tuple[int, float, int]]:
        self.ret += reward
        self.len += 1
        out = [(int(b), float(self.ret[b]), int(self.len[b])) for b in np.flatnonzero(done)]
        self.ret[done] = 0.0
        self.len[done] = 0
        return out


# ---------------------------------------------------------------------------------------------------- SB3 adapter


def _sb3_vec_env_base():
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError as exc:  # pragma: no cover
        raise ModuleNotFoundError(TRAIN_EXTRA_HINT) from exc
    return VecEnv


def SB3VecEnv(venv):
    """A stable-baselines3 `VecEnv` over a crowdzoo Gymnasium vector env `venv` (SAME_STEP autoreset).

    SB3 gets `done = terminated | truncated` and, for a finished env i, `infos[i]["terminal_observation"]` (the
    final observation, from `infos["final_obs"]`) and `infos[i]["TimeLimit.truncated"]` = truncated and not
    terminated, so its replay buffer bootstraps at a time limit but not at a goal or a collision. Each per-env
    info dict holds the env's scalar infos (the final ones for a finished env) and, at an episode end,
    `"episode": {"r": return, "l": length, "t": seconds}` as SB3's Monitor would.
    """
    return _make_sb3_class()(venv)


_SB3_CLASS = None


def _make_sb3_class():
    global _SB3_CLASS
    if _SB3_CLASS is not None:
        return _SB3_CLASS
    VecEnv = _sb3_vec_env_base()

    class _CrowdSB3VecEnv(VecEnv):
        def __init__(self, venv):
            self.venv = venv
            self._actions = None
            self._tracker = EpisodeTracker(venv.num_envs)
            self._t0 = time.monotonic()
            super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

        def reset(self):
            seed = self._seeds[0]
            obs, _ = self.venv.reset(seed=seed)
            self._reset_seeds()
            self._reset_options()
            self._tracker = EpisodeTracker(self.num_envs)
            return np.asarray(obs, np.float32)

        def step_async(self, actions):
            self._actions = np.asarray(actions)

        def step_wait(self):
            obs, reward, terminated, truncated, infos = self.venv.step(self._actions)
            done = np.logical_or(terminated, truncated)
            n = self.num_envs
            final = infos.get("final_info", {})
            out = []
            for i in range(n):
                src = final if (done[i] and final) else infos
                d = {k: v[i].item() if hasattr(v[i], "item") else v[i] for k, v in src.items()
                     if isinstance(v, np.ndarray) and v.shape[:1] == (n,) and v.ndim == 1 and not k.startswith("_")}
                out.append(d)
            for b, ret, length in self._tracker.update(np.asarray(reward, np.float64), done):
                out[b]["terminal_observation"] = np.asarray(infos["final_obs"][b], np.float32)
                out[b]["TimeLimit.truncated"] = bool(truncated[b] and not terminated[b])
                out[b]["episode"] = {"r": ret, "l": length, "t": round(time.monotonic() - self._t0, 6)}
            return np.asarray(obs, np.float32), np.asarray(reward, np.float32), done, out

        def close(self):
            self.venv.close()

        def get_attr(self, attr_name, indices=None):
            idx = list(self._get_indices(indices))
            value = None if attr_name == "render_mode" else getattr(self.venv, attr_name)
            return [value for _ in idx]

        def set_attr(self, attr_name, value, indices=None):
            setattr(self.venv, attr_name, value)

        def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
            idx = list(self._get_indices(indices))
            result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
            return [result for _ in idx]

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False for _ in self._get_indices(indices)]

    _SB3_CLASS = _CrowdSB3VecEnv
    return _SB3_CLASS


def arg(args, name: str, default):
    """`args.name`, or `default` where the command line left it out (None)."""
    v = getattr(args, name, None)
    return default if v is None else v

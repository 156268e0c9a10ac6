"""The options every crowdzoo env takes, checked in one place."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from crowdzoo.config import DEFAULT, Config
from crowdzoo.humans import HUMAN_POLICIES
from crowdzoo.scenarios import DATASETS, SPLITS

BACKENDS = ("kinematic", "mujoco")
RENDER_MODES = ("rgb_array", "human")


@dataclass(frozen=True)
class EnvOptions:
    """Options of `crowdzoo.parallel_env`, `crowdzoo.env`, `crowdzoo.vector_env` and ``crowdzoo/Crowd-v0``
    (which takes HiCrowd's `setting` in place of `human_policy`)."""

    dataset: str = "synthetic"
    """Episode source: "synthetic" (two opposing flows) or "eth_ucy" (needs the data folder)."""
    human_policy: str = "orca"
    """Built-in pedestrian behaviour: "orca" (online, reactive) or "replay" (offline, recorded tracks)."""
    backend: str = "kinematic"
    """Robot motion and collision test: "kinematic" (exact unicycle, centre distance) or "mujoco"."""
    max_humans_observed: int = DEFAULT.world.max_humans_observed
    """K, the number of pedestrian slots in the robot observation (nearest first, masked)."""
    max_humans: int = 200
    """Capacity of `possible_agents`: robot_0 and human_0 … human_{max_humans−1}. An episode with more
    pedestrians raises ValueError."""
    render_mode: str | None = None
    """None, "rgb_array" (frames as (H, W, 3) uint8) or "human" (a matplotlib window). The vector env draws
    nothing and takes None only."""
    split: str = "train"
    """Which episode set to draw from: "train" or "test"."""
    data_dir: str | None = None
    """ETH-UCY data folder (else CROWDZOO_DATA, else the default; see crowdzoo.scenarios.data_dir)."""
    episodes: Any = None
    """An explicit sequence of `Episode` objects to draw from instead of `dataset`/`split`."""
    config: Config = DEFAULT
    """All constants (the paper's by default); `max_humans_observed` overrides config.world's K."""

    @classmethod
    def from_kwargs(cls, kwargs: dict[str, Any]) -> "EnvOptions":
        valid = sorted(f.name for f in fields(cls))
        unknown = sorted(set(kwargs) - set(valid))
        if unknown:
            raise TypeError(f"unknown option(s) {unknown}; valid options are {valid}")
        opts = cls(**kwargs)
        opts.check()
        return opts

    def check(self) -> None:
        choices = {
            "dataset": (self.dataset, DATASETS),
            "human_policy": (self.human_policy, HUMAN_POLICIES),
            "backend": (self.backend, BACKENDS),
            "split": (self.split, SPLITS),
            "render_mode": (self.render_mode, (None,) + RENDER_MODES),
        }
        for key, (value, valid) in choices.items():
            if value not in valid:
                raise ValueError(f"unknown {key} {value!r}; valid values are {list(valid)}")
        if not isinstance(self.max_humans_observed, int) or self.max_humans_observed < 0:
            raise ValueError(f"max_humans_observed must be a non-negative int, got {self.max_humans_observed!r}")
        if not isinstance(self.max_humans, int) or self.max_humans < 0:
            raise ValueError(f"max_humans must be a non-negative int, got {self.max_humans!r}")
        if not isinstance(self.config, Config):
            raise TypeError(f"config must be a crowdzoo.config.Config, got {type(self.config).__name__}")

    @property
    def resolved_config(self) -> Config:
        """`config` with K set from `max_humans_observed`."""
        return self.config.replace(world=self.config.world.replace(max_humans_observed=self.max_humans_observed))

    def episode_set(self):
        if self.episodes is not None:
            return self.episodes
        from crowdzoo.scenarios import get_episodes

        return get_episodes(self.dataset, self.split, data_dir=self.data_dir, config=self.resolved_config)

    def make_world(self, num_envs: int):
        from crowdzoo.humans import make_behaviour

        cfg = self.resolved_config
        humans = make_behaviour(self.human_policy, cfg)
        if self.backend == "mujoco":
            from crowdzoo.mujoco.world import MujocoWorld

            return MujocoWorld(num_envs, humans, cfg)
        from crowdzoo.core.world import World

        return World(num_envs, humans, cfg)

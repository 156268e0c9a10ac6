"""One protocol for robot policies, and the registry `crowdzoo eval --policy NAME` reads.

A robot policy maps a batch of robot observations (`crowdzoo.core.observation`, robot frame) to unicycle
controls. It sees only the observation, never the world's internals, so the same object runs in the kinematic
world, in the MuJoCo backend and on a real robot.
"""

from __future__ import annotations

from typing import Callable, Protocol

import numpy as np


class RobotPolicy(Protocol):
    name: str

    def reset(self, env_ids: np.ndarray | None = None) -> None:
        """Forget any internal state of the given envs (all when None): a new episode starts there."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Controls for a batch. obs: (B, 6 + 5K) float32 -> (B, 2) (v m/s, ω rad/s)."""


_REGISTRY: dict[str, Callable[..., RobotPolicy]] = {}


def register(name: str):
    def deco(factory):
        _REGISTRY[name] = factory
        return factory

    return deco


BUILTIN = {
    "straight": "crowdzoo.policies.baselines",
    "orca": "crowdzoo.policies.baselines",
    "mpc": "crowdzoo.policies.mpc_policy",
    "mpc-nearest": "crowdzoo.policies.mpc_policy",
    "mpc-carrot": "crowdzoo.policies.mpc_policy",
    "mpc-margin": "crowdzoo.policies.mpc_policy",
    "mpc-lookahead": "crowdzoo.policies.mpc_policy",
    "mpc-plan": "crowdzoo.policies.mpc_policy",
    "hicrowd": "crowdzoo.policies.hicrowd",
    "sarl": "crowdzoo.policies.sarl",
    "crowdattn": "crowdzoo.policies.crowdattn",
}
"""Built-in policy name -> the module that registers it (imported on first use, so the rule-based policies
need no torch)."""


def policy_names() -> list[str]:
    return sorted(set(BUILTIN) | set(_REGISTRY))


def policy_factory(name: str) -> Callable[..., RobotPolicy]:
    """The factory (usually the class) registered as `name`, importing its module on first use."""
    if name not in _REGISTRY and name in BUILTIN:
        from crowdzoo._optional import import_train_module

        import_train_module(BUILTIN[name], f"policy {name!r}")
    if name not in _REGISTRY:
        raise ValueError(f"unknown policy {name!r}; valid policies are {policy_names()}")
    return _REGISTRY[name]


def make_policy(name: str, **kwargs) -> RobotPolicy:
    """The robot policy registered as `name`; keyword arguments go to its factory."""
    return policy_factory(name)(**kwargs)

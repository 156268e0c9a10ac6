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


POLICIES: dict[str, tuple[str, dict]] = {
    "straight": ("crowdzoo.policies.baselines:StraightPolicy", {}),
    "orca": ("crowdzoo.policies.baselines:OrcaRobotPolicy", {}),
    "mpc": ("crowdzoo.policies.mpc_policy:MPCPolicy", {"follow": "goal", "cost": "paper"}),
    "mpc-nearest": ("crowdzoo.policies.mpc_policy:MPCPolicy", {"follow": "goal", "cost": "nearest"}),
    "mpc-carrot": ("crowdzoo.policies.mpc_policy:MPCPolicy", {"follow": "carrot", "cost": "nearest"}),
    "mpc-margin": ("crowdzoo.policies.mpc_policy:MPCPolicy", {"follow": "carrot", "cost": "margin"}),
    "mpc-lookahead": ("crowdzoo.policies.mpc_policy:MPCPolicy", {"follow": "carrot", "cost": "lookahead"}),
    "mpc-plan": ("crowdzoo.policies.mpc_policy:MPCPolicy", {"follow": "plan", "cost": "lookahead"}),
    "hicrowd": ("crowdzoo.policies.hicrowd:HiCrowdPolicy", {}),
    "sarl": ("crowdzoo.policies.sarl:SARLPolicy", {}),
    "crowdattn": ("crowdzoo.policies.crowdattn:CrowdAttnPolicy", {}),
}
"""The one table of policy names: name -> ("module:factory", preset keyword arguments). A preset is its factory
with those arguments (``mpc-plan`` is ``MPCPolicy(follow="plan", cost="lookahead")``); keyword arguments given to
`make_policy` override them. Modules are imported on first use, so the rule-based policies need no torch.
`register` adds a name of your own."""

_FACTORIES: dict[str, Callable[..., RobotPolicy]] = {}


def register(name: str, factory: Callable[..., RobotPolicy] | None = None, **preset):
    """Add policy `name` built by `factory` (a class or function) with `preset` keyword arguments; usable as a
    decorator (``@register("mine")``). A built-in name cannot be taken."""
    if name in POLICIES:
        raise ValueError(f"policy {name!r} is built in; pick another name")

    def deco(f):
        _FACTORIES[name] = f
        _PRESETS[name] = dict(preset)
        return f

    return deco if factory is None else deco(factory)


_PRESETS: dict[str, dict] = {}


def policy_names() -> list[str]:
    return sorted(set(POLICIES) | set(_FACTORIES))


def policy_factory(name: str) -> Callable[..., RobotPolicy]:
    """The factory (usually the class) of policy `name`, importing its module on first use."""
    if name in POLICIES:
        target, _ = POLICIES[name]
        module, attr = target.split(":")
        from crowdzoo._optional import import_train_module

        return getattr(import_train_module(module, f"policy {name!r}"), attr)
    if name in _FACTORIES:
        return _FACTORIES[name]
    raise ValueError(f"unknown policy {name!r}; valid policies are {policy_names()}")


def policy_preset(name: str) -> dict:
    """The preset keyword arguments of policy `name` (a copy)."""
    policy_factory(name)
    return dict(POLICIES[name][1] if name in POLICIES else _PRESETS[name])


def make_policy(name: str, **kwargs) -> RobotPolicy:
    """The robot policy `name` (see `POLICIES`): its factory called with its preset, `kwargs` overriding it.

    ``make_policy("mpc", follow="goal", cost="margin")`` composes an MPC that has no name of its own.
    """
    policy = policy_factory(name)(**{**policy_preset(name), **kwargs})
    try:
        policy.name = name
    except AttributeError:  # pragma: no cover - a factory whose objects refuse attributes keep their own name
        pass
    return policy

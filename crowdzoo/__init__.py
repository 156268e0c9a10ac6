"""crowdzoo: robot navigation in dense crowds.

A batched PettingZoo crowd world (the robot and every pedestrian are agents), RVO2-exact ORCA pedestrians,
the synthetic two-flow dataset and ETH-UCY, HiCrowd and its baselines.

Entry points:
    crowdzoo.parallel_env(**options)   a pettingzoo.ParallelEnv
    crowdzoo.env(**options)            the AEC form (parallel_to_aec + OrderEnforcingWrapper)
    crowdzoo.raw_env(**options)        the AEC form without the order-enforcing wrapper
    crowdzoo.vector_env(num_envs, **options)   a batched robot-only gymnasium.vector.VectorEnv
    gymnasium.make("crowdzoo/Crowd-v0", setting=..., **options)   the robot as a single-agent gymnasium.Env
                                       (registered on `import crowdzoo`; see crowdzoo.envs.gym_env)
    crowdzoo.make_policy(name, **options)      a robot policy, e.g. make_policy("mpc", follow="plan", cost="margin")
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["parallel_env", "env", "raw_env", "vector_env", "make_policy", "__version__"]


def parallel_env(**options):
    """The crowd world as a `pettingzoo.ParallelEnv`; see `crowdzoo.envs.crowd_env.CrowdParallelEnv`."""
    from crowdzoo.envs.crowd_env import CrowdParallelEnv

    return CrowdParallelEnv(**options)


def raw_env(**options):
    """The AEC form of `parallel_env` (PettingZoo's parallel_to_aec, `CrowdAECEnv`), without the order-enforcing
    wrapper."""
    from crowdzoo.envs.crowd_env import CrowdAECEnv

    return CrowdAECEnv(parallel_env(**options))


def env(**options):
    """The AEC form of `parallel_env`: `parallel_to_aec` + `OrderEnforcingWrapper`."""
    from pettingzoo.utils.wrappers import OrderEnforcingWrapper

    return OrderEnforcingWrapper(raw_env(**options))


def vector_env(num_envs: int = 8, **options):
    """A batched robot-only `gymnasium.vector.VectorEnv`; see `crowdzoo.envs.vector.CrowdVectorEnv`."""
    from crowdzoo.envs.vector import CrowdVectorEnv

    return CrowdVectorEnv(num_envs=num_envs, **options)


def make_policy(name: str, **options):
    """A robot policy by name; see `crowdzoo.policies.base.POLICIES` (the MPC presets compose where the MPC aims,
    ``follow``, with its safety cost, ``cost``)."""
    from crowdzoo.policies.base import make_policy as _make

    return _make(name, **options)


def _register_gymnasium_ids() -> None:
    """Register crowdzoo's Gymnasium ids (`crowdzoo.envs.gym_env.ENV_ID`) unless they are already."""
    from gymnasium.envs.registration import register, registry

    if "crowdzoo/Crowd-v0" not in registry:
        register(id="crowdzoo/Crowd-v0", entry_point="crowdzoo.envs.gym_env:CrowdGymEnv")


_register_gymnasium_ids()

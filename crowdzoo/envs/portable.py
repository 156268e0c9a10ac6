"""Pickling the envs' worlds with the standard library.

The kinematic `crowdzoo.core.world.World` pickles as it is. A `crowdzoo.mujoco.world.MujocoWorld` holds one
`crowdzoo.mujoco.sim.MujocoCrowdSim` per env (and a cache of them), and each sim keeps a reference to the
`mujoco` module and its GL renderers, which `pickle` cannot copy (``TypeError: cannot pickle 'module' object``).
An env pickles `portable_world(world)` in the world's place: for the MuJoCo world, a stand-in that pickles every
sim without those two fields (its compiled `MjModel` and `MjData`, which mujoco pickles, and its buffers go as
they are) and rebuilds the world with the module attached again and no renderer yet (one is made on the next
`render`). A copy goes on bit for bit where the original would (tests/test_gym_env.py).

The env adapters own this because they are what users pickle (`copy.deepcopy`, process pools, Ray); the sim
could carry the same rule itself as `__getstate__` / `__setstate__`.
"""

from __future__ import annotations

from typing import Any

SIM_UNPICKLABLE = ("_mj", "_renderers")
"""Fields of a `MujocoCrowdSim` that do not pickle: the `mujoco` module and the GL renderers."""


def portable_world(world: Any) -> Any:
    """What an env pickles for `world`: the world itself, or for a MuJoCo world the stand-in that rebuilds it."""
    return _PortableWorld(world) if hasattr(world, "sims") else world


class _PortableWorld:
    """Pickles as the MuJoCo world it wraps, each sim once (a sim is in `sims` and in its env's cache)."""

    def __init__(self, world: Any):
        self.world = world

    def __reduce__(self):
        w = self.world
        proxies: dict[int, _PortableSim] = {}

        def portable(sim):
            if sim is None:
                return None
            if id(sim) not in proxies:
                proxies[id(sim)] = _PortableSim(sim)
            return proxies[id(sim)]

        state = dict(vars(w))
        state["sims"] = [portable(s) for s in w.sims]
        state["_sim_cache"] = [{cap: portable(s) for cap, s in cache.items()} for cache in w._sim_cache]
        return _rebuild, (type(w), state)


class _PortableSim:
    """Pickles as the sim it wraps, without the fields of `SIM_UNPICKLABLE`."""

    def __init__(self, sim: Any):
        self.sim = sim

    def __reduce__(self):
        state = {k: v for k, v in vars(self.sim).items() if k not in SIM_UNPICKLABLE}
        return _rebuild_sim, (type(self.sim), state)


def _rebuild(cls: type, state: dict) -> Any:
    obj = cls.__new__(cls)
    obj.__dict__.update(state)
    return obj


def _rebuild_sim(cls: type, state: dict) -> Any:
    from crowdzoo.mujoco.scene import import_mujoco

    obj = _rebuild(cls, state)
    obj._mj = import_mujoco()
    obj._renderers = {}
    return obj

"""Views of the crowd world for libraries that need a fixed set of agents.

`crowdzoo.parallel_env`'s agents join and leave: a pedestrian is in `agents` only while it is in the scene
(`CrowdParallelEnv`, Agents). PettingZoo allows that, but two libraries assume otherwise:

- SuperSuit 3.11's `pettingzoo_env_to_vec_env_v1` needs an observation for every possible agent at every step.
  Its `black_death_v3` does not cover a crowd: it pads only the agents that were there at `reset` (a pedestrian
  who joins later is missing, and `MarkovVectorEnv` raises "environment has agent death"), and it ends the
  episode only when every agent is terminated *and* truncated (`terminations & truncations`), which never
  happens here.
- TorchRL 0.15's `PettingZooWrapper` reads every possible agent's observation and info at `reset` (KeyError for
  a pedestrian who has not entered yet), and turns every info value into a tensor (TypeError for the robot's
  `episode_id`, a str).

`FixedAgentsParallelEnv` is the smallest view that serves both: a fixed set of slots for the whole episode. It
adds no agent and no physics; an empty slot is the env's own masked observation (`CrowdParallelEnv.observe`:
zeros, in-scene flag 0).

    import crowdzoo
    from crowdzoo.envs.wrappers import FixedAgentsParallelEnv

    env = FixedAgentsParallelEnv(crowdzoo.parallel_env(max_humans=40))              # robot_0 + 40 slots
    robot = FixedAgentsParallelEnv(crowdzoo.parallel_env(), agents=["robot_0"])    # the robot alone
"""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Number
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from crowdzoo.envs.crowd_env import ROBOT, CrowdParallelEnv


def numeric_info(info: dict[str, Any]) -> dict[str, Any]:
    """`info` without its non-numeric entries (the robot's `episode_id`, a str; `episode_index` names the same
    episode). Bools, numbers and numeric arrays stay."""
    return {k: v for k, v in info.items()
            if isinstance(v, (bool, Number, np.bool_)) or (isinstance(v, np.ndarray) and v.dtype.kind in "biuf")}


class FixedAgentsParallelEnv(ParallelEnv):
    """A `CrowdParallelEnv` in which the same agents live from `reset` to the robot's end.

    `agents` is `possible_agents` (all of the env's, or the subset `agents`, which must hold `robot_0`) from
    `reset` until the robot terminates or is truncated; then every slot ends with the robot's flags and `agents`
    empties. Every step returns an observation, a reward, flags and an info for every slot:

    - a pedestrian slot that is not in the scene (not entered yet, or gone after its exit step) observes zeros (its
      in-scene flag, observation index 10, is 0), gets reward 0 and is neither terminated nor truncated; its
      action is dropped. A pedestrian who leaves early is therefore not terminated here: its slot stays, empty.
      An action for a name that is not a slot raises ValueError.
    - infos are the env's with the non-numeric entries left out (`numeric_info`); an empty slot's info is {}.

    Spaces, `state()`, `render()` and `close()` are the env's; `env` is the wrapped env (`unwrapped` is this
    view, so libraries that read `unwrapped.possible_agents`, as skrl does, see the slots). Pickles as the env
    does (SuperSuit copies it with cloudpickle).
    """

    def __init__(self, env: CrowdParallelEnv, agents: Sequence[str] | None = None):
        self.env = env
        names = list(env.possible_agents if agents is None else agents)
        for a in names:
            env.observation_space(a)  # KeyError naming it for a name that is not a possible agent
        if ROBOT not in names:
            raise ValueError(f"agents must include {ROBOT!r}, whose end ends the episode; got {names[:5]}")
        self.possible_agents = names
        self.agents: list[str] = []
        self.observation_spaces = {a: env.observation_space(a) for a in names}
        self.action_spaces = {a: env.action_space(a) for a in names}
        self.metadata = env.metadata
        self.render_mode = env.render_mode

    @property
    def state_space(self):
        return self.env.state_space

    def observation_space(self, agent: str):
        return self.observation_spaces[agent]

    def action_space(self, agent: str):
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        return self._fill(obs), {a: numeric_info(infos.get(a, {})) for a in self.agents}

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        unknown = sorted(str(a) for a in actions if a not in self.observation_spaces)
        if unknown:
            raise ValueError(f"actions given for agents that are not slots of this view: {unknown[:5]}")
        live = set(self.env.agents)
        obs, rewards, terms, truncs, infos = self.env.step({a: u for a, u in actions.items() if a in live})
        slots = self.agents
        if self.env.agents:
            terminations = dict.fromkeys(slots, False)
            truncations = dict.fromkeys(slots, False)
        else:  # the robot's end: every slot ends with its flags
            terminations = dict.fromkeys(slots, bool(terms[ROBOT]))
            truncations = dict.fromkeys(slots, bool(truncs[ROBOT]))
        out = (self._fill(obs), {a: float(rewards.get(a, 0.0)) for a in slots}, terminations, truncations,
               {a: numeric_info(infos.get(a, {})) for a in slots})
        if not self.env.agents:
            self.agents = []
        return out

    def _fill(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """An observation for every slot: the env's, or its masked one (`observe`) for an empty slot."""
        return {a: obs[a] if a in obs else self.env.observe(a) for a in self.possible_agents}

    def state(self) -> np.ndarray:
        return self.env.state()

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()

"""RLlib (ray[rllib] 2.61, new API stack) adapter: `crowdzoo.parallel_env` as an RLlib `MultiAgentEnv`.

    import crowdzoo
    from crowdzoo.envs.rllib import CrowdRLlibEnv

    env = CrowdRLlibEnv(crowdzoo.parallel_env(human_policy="orca"))                      # robot_0 learns
    env = CrowdRLlibEnv(crowdzoo.parallel_env(human_policy="orca"), pedestrians="agents")  # pedestrians act too

The single-agent ``crowdzoo/Crowd-v0`` needs no adapter (``docs/rllib.md``). This one exists because RLlib's
own `ParallelPettingZooEnv` does not carry a crowd whose agents change:

1. It reads `agents` once, at a reset in its constructor, and takes them as `possible_agents` and as the keys of
   its spaces. A pedestrian who enters later, or the crowd of the next episode, is then unknown to RLlib: its env
   check raises "agent_ids that are not the names of the agents in the env", and a `MultiAgentEpisode` has no
   space for the newcomer. `CrowdRLlibEnv` takes `possible_agents` (robot_0, human_0 … human_{max_humans−1})
   and their spaces from the PettingZoo env, and keeps `agents` as the agents of the last step's dicts (which
   RLlib's env check compares the dicts with, so it holds the agents that just left, too).
2. RLlib asks every agent in the observation dict for an action, while a crowdzoo pedestrian follows its
   built-in behaviour (`human_policy`) only when it is given none. With ``pedestrians="builtin"`` (the default)
   RLlib sees `robot_0` alone and the pedestrians walk by ORCA or replay; with ``pedestrians="agents"`` every
   pedestrian in the scene is an RLlib agent (a preferred velocity, m/s, world frame; reward 0: crowdzoo gives
   pedestrians no reward of their own).
3. Its `render()` passes a render mode to the PettingZoo env's `render()`, which takes none.

Terminations and truncations keep crowdzoo's meaning (goal and collision terminate, the time limit truncates),
and ``"__all__"`` is set over the agents RLlib sees, as `ParallelPettingZooEnv` sets it.
"""

from __future__ import annotations

from typing import Any

try:
    import gymnasium as gym
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
except ImportError as exc:  # pragma: no cover
    raise ImportError('the RLlib adapter needs the rllib extra: pip install "crowdzoo[rllib]"') from exc

from crowdzoo.envs.crowd_env import ROBOT

PEDESTRIANS = ("builtin", "agents")
"""`CrowdRLlibEnv`'s choices: pedestrians on their built-in behaviour, or pedestrians as RLlib agents."""


class CrowdRLlibEnv(ParallelPettingZooEnv):
    """RLlib's `ParallelPettingZooEnv` of a `CrowdParallelEnv`, with agents that join and leave (module docstring).

    Args:
        env: a `crowdzoo.parallel_env(...)` (`crowdzoo.envs.crowd_env.CrowdParallelEnv`).
        pedestrians: "builtin" (RLlib sees robot_0 only; the pedestrians follow `human_policy`) or "agents"
            (RLlib sees robot_0 and every pedestrian in the scene, and must act for each).
    """

    def __init__(self, env: Any, pedestrians: str = "builtin"):
        if pedestrians not in PEDESTRIANS:
            raise ValueError(f"unknown pedestrians {pedestrians!r}; valid values are {list(PEDESTRIANS)}")
        super().__init__(env)
        self.pedestrians = pedestrians
        names = list(env.possible_agents) if pedestrians == "agents" else [ROBOT]
        self.possible_agents = names
        self._agent_ids = set(names)
        self.observation_spaces = {a: env.observation_space(a) for a in names}
        self.action_spaces = {a: env.action_space(a) for a in names}
        self.observation_space = gym.spaces.Dict(self.observation_spaces)
        self.action_space = gym.spaces.Dict(self.action_spaces)
        self.agents = [a for a in env.agents if a in self._agent_ids]

    def _keep(self, d: dict) -> dict:
        return d if self.pedestrians == "agents" else {a: v for a, v in d.items() if a in self._agent_ids}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, infos = self.par_env.reset(seed=seed, options=options)
        obs = self._keep(obs)
        self.agents = list(obs)
        return obs, self._keep(infos or {})

    def step(self, action_dict):
        obs, rewards, terms, truncs, infos = (self._keep(d) for d in self.par_env.step(action_dict))
        terms["__all__"] = all(terms.values())
        truncs["__all__"] = all(truncs.values())
        self.agents = list(obs)
        return obs, rewards, terms, truncs, infos

    def render(self):
        return self.par_env.render()

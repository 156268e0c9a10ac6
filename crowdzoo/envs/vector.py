"""A batched, robot-only Gymnasium vector env: one World of B envs, pedestrians driven internally."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from crowdzoo.core.observation import observation_dim
from crowdzoo.envs.crowd_env import navigation_reward
from crowdzoo.envs.options import EnvOptions


class CrowdVectorEnv(VectorEnv):
    """B robot navigation envs stepped together.

    ## Description
    The robot's side of `crowdzoo.parallel_env`, batched for training and fast evaluation: all B envs live in
    one `crowdzoo.core.World`, so a step is a handful of array operations and one ORCA call for the whole batch.
    Pedestrians follow the built-in behaviour (`human_policy`).

    ## Action Space
    Box([0, −3.14], [1, 3.14]) per env: (v m/s, ω rad/s); out-of-range values are clipped. Batched: (B, 2).
    NaN, inf or a wrong shape raises ValueError naming the env.

    ## Observation Space
    Box(6 + 5K) float32 per env, the robot observation of `crowdzoo.core.observation`. Batched: (B, 6 + 5K).

    ## Rewards
    As `crowdzoo.parallel_env`'s robot: λ_d · progress + goal reward / collision penalty.

    ## Starting State
    `reset(seed=s)` gives env i its own generator (`SeedSequence(s).spawn(B)[i]`), which draws its episodes
    from the set. `reset(options={"episodes": [i_0, ..., i_{B-1}]})` starts the given episode indices.

    ## Episode End
    terminated = goal or collision, truncated = time limit. Autoreset is same-step
    (`AutoresetMode.SAME_STEP`): a finished env returns the first observation of its next episode, with the
    final observation in `infos["final_obs"]` and the final info in `infos["final_info"]`. `infos` hold per-env
    arrays `collision`, `goal`, `timeout`, `min_distance`, `path_length`, `speed`, `episode_index`.

    ## Arguments
    `crowdzoo.vector_env(num_envs=8, **options)`, with the options of `crowdzoo.parallel_env`.

    ## Version History
    - v0: initial release.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 8, **options: Any):
        self.options = EnvOptions.from_kwargs(options)
        self.config = self.options.resolved_config
        self.num_envs = int(num_envs)
        self.world = self.options.make_world(self.num_envs)
        self._episodes = self.options.episode_set()
        K = self.config.world.max_humans_observed
        r = self.config.robot
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (observation_dim(K),), np.float32)
        self.single_action_space = spaces.Box(
            np.array([r.v_min, -r.omega_max], np.float32), np.array([r.v_max, r.omega_max], np.float32)
        )
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.num_envs, observation_dim(K)), np.float32)
        self.action_space = spaces.Box(
            np.tile(self.single_action_space.low, (self.num_envs, 1)),
            np.tile(self.single_action_space.high, (self.num_envs, 1)),
        )
        self._rngs = [np.random.default_rng(s) for s in np.random.SeedSequence().spawn(self.num_envs)]
        self.episode_index = np.zeros(self.num_envs, np.int64)

    def _draw(self, env_ids) -> list:
        eps = []
        for b in env_ids:
            i = int(self._rngs[b].integers(len(self._episodes)))
            self.episode_index[b] = i
            eps.append(self._episodes[i])
        return eps

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(self.num_envs)]
        ids = np.arange(self.num_envs)
        options = options or {}
        if "episodes" in options:
            idx = np.asarray(options["episodes"], dtype=np.int64)
            if idx.shape != (self.num_envs,):
                raise ValueError(f"options['episodes'] must list {self.num_envs} episode indices")
            self.episode_index[:] = idx
            self.world.reset([self._episodes[int(i)] for i in idx], ids)
        else:
            self.world.reset(self._draw(ids), ids)
        obs, _ = self.world.observe()
        return obs, self._infos(None)

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        bad = ~np.all(np.isfinite(a), axis=1)
        if bad.any():
            raise ValueError(f"actions for env(s) {np.flatnonzero(bad).tolist()} hold NaN or inf")
        events = self.world.step(a)
        reward = navigation_reward(events, self.config.reward).astype(np.float64)
        terminated = events.terminated.copy()
        truncated = events.timeout.copy()
        obs, _ = self.world.observe()
        infos = self._infos(events)
        done = np.flatnonzero(terminated | truncated)
        if done.size:
            infos["final_obs"] = obs.copy()
            infos["final_info"] = {k: v.copy() for k, v in infos.items() if k != "final_obs"}
            infos["_final_obs"] = terminated | truncated
            infos["_final_info"] = terminated | truncated
            self.world.reset(self._draw(done), done)
            obs, _ = self.world.observe()
            infos["episode_index"] = self.episode_index.copy()
        return obs, reward, terminated, truncated, infos

    def _infos(self, events) -> dict[str, np.ndarray]:
        w = self.world
        B = self.num_envs
        info = {
            "speed": w.robot_control[:, 0].copy(),
            "episode_index": self.episode_index.copy(),
            "min_distance": w.min_human_distance(),
        }
        if hasattr(w, "contact_infos"):  # physics backend: contact force (N) and the pedestrians touched
            info.update(w.contact_infos())
        if events is None:
            info.update(collision=np.zeros(B, bool), goal=np.zeros(B, bool), timeout=np.zeros(B, bool),
                        path_length=np.zeros(B))
        else:
            info.update(collision=events.collision.copy(), goal=events.goal.copy(), timeout=events.timeout.copy(),
                        path_length=events.path_length.copy(), min_distance=events.min_distance.copy())
        return info

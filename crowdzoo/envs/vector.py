"""A batched, robot-only Gymnasium vector env: one World of B envs, pedestrians driven internally."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from crowdzoo.envs.crowd_env import navigation_reward, robot_action_space, robot_observation_space, uses_scan
from crowdzoo.envs.options import EnvOptions

AUTORESET_MODES = (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP)
"""The autoreset modes `CrowdVectorEnv` offers (SAME_STEP, the default, and NEXT_STEP)."""


def parse_autoreset_mode(value: AutoresetMode | str) -> AutoresetMode:
    """`value` as an `AutoresetMode` of `AUTORESET_MODES`: the enum, its value ("SameStep", "NextStep") or its
    name in any case ("same_step", "next_step"); else ValueError listing the valid ones."""
    if isinstance(value, AutoresetMode):
        mode = value
    else:
        by_name = {m.name.lower(): m for m in AutoresetMode} | {m.value.lower(): m for m in AutoresetMode}
        mode = by_name.get(str(value).lower())
    if mode not in AUTORESET_MODES:
        raise ValueError(f"autoreset_mode must be one of {[m.name for m in AUTORESET_MODES]}, got {value!r}")
    return mode


class CrowdVectorEnv(VectorEnv):
    """B robot navigation envs stepped together.

    ## Description
    The robot's side of `crowdzoo.parallel_env`, batched for training and fast evaluation: all B envs live in
    one `crowdzoo.core.World`, so a step is a handful of array operations and one ORCA call for the whole batch.
    Pedestrians follow the built-in behaviour (`human_policy`).

    ## Action Space
    Box([0, −3.14], [1, 3.14]) per env: (v m/s, ω rad/s); out-of-range values are clipped. Batched: (B, 2).
    NaN, inf or a wrong shape raises ValueError naming the env (under NEXT_STEP, the action of an env that is
    being reset is ignored and not checked).

    ## Observation Space
    Box(6 + 5K) float32 per env, the robot observation of `crowdzoo.core.observation`, with the finite bounds of
    `crowdzoo.envs.crowd_env.robot_observation_space` (speed, turn rate, heading, pedestrian positions within
    r_obs, mask); on the map datasets followed by the range scan, Box(6 + 5K + S) (S = `WorldConfig.scan_beams`,
    ranges in [0, r_obs] m). Batched: (B, 6 + 5K) or (B, 6 + 5K + S).

    ## Rewards
    As `crowdzoo.parallel_env`'s robot: λ_d · progress + goal reward / collision penalty.

    ## Starting State
    `reset(seed=s)` gives env i its own generator (`SeedSequence(s).spawn(B)[i]`), which draws its episodes
    from the set. `reset(options={"episodes": [i_0, ..., i_{B-1}]})` starts the given episode indices.

    ## Episode End
    terminated = goal or collision, truncated = time limit. `autoreset_mode` (the attribute and
    `metadata["autoreset_mode"]`) says how a finished env starts its next episode:

    - `AutoresetMode.SAME_STEP` (default): the finishing step returns the first observation of the next
      episode, with the final observation in `infos["final_obs"]` and the final info in `infos["final_info"]`
      (masks `_final_obs`, `_final_info`); the other `infos` arrays hold the finished episode's values, except
      `episode_index`, which names the new episode.
    - `AutoresetMode.NEXT_STEP`: the finishing step returns the final observation and info; the next `step`
      ignores that env's action and returns the first observation of its next episode, reward 0, not
      terminated, not truncated, with that episode's first info. Each env draws the same episodes as under
      SAME_STEP.

    `infos` hold per-env arrays: `collision`, `collision_human`, `collision_obstacle` (the robot's disc on an
    obstacle edge), `goal`, `timeout` (bool); `speed` (m/s); `episode_index`;
    per step, `path_length` (m travelled in the step) and `min_distance` (m, robot–pedestrian centre distance
    after it, inf with nobody in the scene); over the episode so far, `episode_path_length` (m) and
    `episode_min_distance` (m, the reset state included), which at an episode's end are `crowdzoo eval`'s PL
    and MP of it. The MuJoCo backend adds `contact_force` (N) and `contact_humans`.

    ## Arguments
    `crowdzoo.vector_env(num_envs=8, *, autoreset_mode=AutoresetMode.SAME_STEP, **options)`, with the options of
    `crowdzoo.parallel_env`; `render_mode` must be None (the vector env draws nothing: render one env with
    `crowdzoo.parallel_env(render_mode=...)` or `gymnasium.make("crowdzoo/Crowd-v0", render_mode=...)`).
    NEXT_STEP is offered by this class's own `step`; a subclass with its own step loop (HiCrowd's decision env)
    offers SAME_STEP only. The env pickles with the standard library (both backends).

    ## Version History
    - v1: `autoreset_mode` attribute and NEXT_STEP autoreset beside SAME_STEP; a `render_mode` is refused
      instead of rendering nothing; finite observation bounds; `episode_path_length` and
      `episode_min_distance` in `infos`; the env pickles (MuJoCo too). Rewards, observations and the dynamics
      are unchanged.
    - v0: initial release.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 8, *, autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
                 **options: Any):
        self.options = EnvOptions.from_kwargs(options)
        if self.options.render_mode is not None:
            raise ValueError(
                f"the vector env draws no frames, render_mode must be None (got {self.options.render_mode!r}); "
                "render one env with crowdzoo.parallel_env(render_mode=...) or "
                "gymnasium.make('crowdzoo/Crowd-v0', render_mode=...)")
        mode = parse_autoreset_mode(autoreset_mode)
        if mode is not AutoresetMode.SAME_STEP and type(self).step is not CrowdVectorEnv.step:
            raise ValueError(f"{type(self).__name__} offers only AutoresetMode.SAME_STEP, got {mode}")
        self.autoreset_mode = mode
        """How a finished env starts its next episode (see Episode End)."""
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.render_mode = None
        self.config = self.options.resolved_config
        self.num_envs = int(num_envs)
        self.world = self.options.make_world(self.num_envs)
        self.scan = uses_scan(self.options)
        """Whether the robot observes the range scan (the map datasets)."""
        self.world.scan = self.scan
        self._episodes = self.options.episode_set()
        self.single_observation_space = robot_observation_space(self.config, self.scan)
        self.single_action_space = robot_action_space(self.config)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs = [np.random.default_rng(s) for s in np.random.SeedSequence().spawn(self.num_envs)]
        self.episode_index = np.zeros(self.num_envs, np.int64)
        self._path_total = np.zeros(self.num_envs)
        self._min_total = np.full(self.num_envs, np.inf)
        self._pending = np.zeros(self.num_envs, bool)  # NEXT_STEP: envs the next step resets

    def _draw(self, env_ids) -> list:
        eps = []
        for b in env_ids:
            i = int(self._rngs[b].integers(len(self._episodes)))
            self.episode_index[b] = i
            eps.append(self._episodes[i])
        return eps

    def _start(self, env_ids: np.ndarray) -> None:
        """Reset envs `env_ids` to their next drawn episodes (and their episode totals)."""
        self.world.reset(self._draw(env_ids), env_ids)
        self._path_total[env_ids] = 0.0
        self._min_total[env_ids] = self.world.min_human_distance()[env_ids]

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
            self._path_total[:] = 0.0
            self._min_total[:] = self.world.min_human_distance()
        else:
            self._start(ids)
        self._pending[:] = False
        obs, _ = self.world.observe()
        return obs, self._infos(None)

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        pending = self._pending
        any_pending = pending.any()
        if any_pending:
            pending = pending.copy()
            # the actions of envs being reset are ignored (not checked): finished envs are frozen in the world
            bad = ~np.all(np.isfinite(a), axis=1) & ~pending
            a = np.where(pending[:, None], 0.0, a)
        else:
            bad = None
        if bad is not None and bad.any():
            raise ValueError(f"actions for env(s) {np.flatnonzero(bad).tolist()} hold NaN or inf")
        try:
            events = self.world.step(a)  # checks the actions before changing anything
        except ValueError:
            bad = ~np.all(np.isfinite(a), axis=1)
            if bad.any():
                raise ValueError(f"actions for env(s) {np.flatnonzero(bad).tolist()} hold NaN or inf") from None
            raise
        active = events.active
        if any_pending or not active.all():
            self._path_total += np.where(active, events.path_length, 0.0)
            self._min_total = np.where(active, np.minimum(self._min_total, events.min_distance), self._min_total)
        else:
            self._path_total += events.path_length
            np.minimum(self._min_total, events.min_distance, out=self._min_total)
        reward = navigation_reward(events, self.config.reward)
        terminated = events.terminated  # a new array: the events' arrays are this step's own
        truncated = events.timeout.copy()  # infos["timeout"] holds the events' own
        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            if any_pending:
                self._start(np.flatnonzero(pending))
            obs, _ = self.world.observe()
            infos = self._infos(events, fresh=pending if any_pending else None)
            self._pending = terminated | truncated
            return obs, reward, terminated, truncated, infos
        obs, _ = self.world.observe()
        infos = self._infos(events)
        done = terminated | truncated
        if done.any():
            infos["final_obs"] = obs.copy()
            infos["final_info"] = {k: v.copy() for k, v in infos.items() if k != "final_obs"}
            infos["_final_obs"] = done.copy()
            infos["_final_info"] = done.copy()
            self._start(np.flatnonzero(done))
            obs, _ = self.world.observe()
            infos["episode_index"] = self.episode_index.copy()
        return obs, reward, terminated, truncated, infos

    def _infos(self, events, fresh: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Per-env infos of the last step (`events`; None after a reset). Envs marked `fresh` (B,) were just
        reset: theirs are their new episode's first infos."""
        w = self.world
        B = self.num_envs
        info = {
            "speed": w.robot_control[:, 0].copy(),
            "episode_index": self.episode_index.copy(),
            "min_distance": w.min_human_distance() if events is None else None,
        }
        if hasattr(w, "contact_infos"):  # physics backend: contact force (N) and the pedestrians touched
            info.update(w.contact_infos())
        if events is None:
            info.update(collision=np.zeros(B, bool), collision_human=np.zeros(B, bool),
                        collision_obstacle=np.zeros(B, bool), goal=np.zeros(B, bool), timeout=np.zeros(B, bool),
                        path_length=np.zeros(B))
        else:
            # The events' arrays are this step's own (nothing else holds them): no copies needed. Right after a
            # step, events.min_distance is the world's min_human_distance() for every env.
            min_d = events.min_distance if fresh is None else np.where(fresh, w.min_human_distance(),
                                                                       events.min_distance)
            info.update(collision=events.collision, collision_human=events.collision_human,
                        collision_obstacle=events.collision_obstacle, goal=events.goal, timeout=events.timeout,
                        path_length=events.path_length, min_distance=min_d)
        info.update(episode_path_length=self._path_total.copy(), episode_min_distance=self._min_total.copy())
        return info


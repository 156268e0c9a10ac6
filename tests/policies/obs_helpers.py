"""Robot observations for the learned-policy tests (SARL, CrowdAttn): random crowds with padding."""

from __future__ import annotations

import math

import numpy as np

from crowdzoo.config import DEFAULT
from crowdzoo.core.observation import observation_dim, split_observation

K = DEFAULT.world.max_humans_observed


def random_obs(rng, B, K=K, observed=None):
    """Flat robot observations with `observed[b]` pedestrians in the first slots (the rest padding: zeros, mask 0)."""
    obs = np.zeros((B, observation_dim(K)), np.float32)
    obs[:, 0] = rng.uniform(0, 1, B)
    obs[:, 1] = rng.uniform(-1, 1, B)
    th = rng.uniform(-math.pi, math.pi, B)
    obs[:, 2], obs[:, 3] = np.cos(th), np.sin(th)
    obs[:, 4:6] = rng.uniform(-6, 6, (B, 2))
    observed = rng.integers(0, K + 1, B) if observed is None else np.asarray(observed)
    parts = split_observation(obs)
    for b in range(B):
        n = int(observed[b])
        parts.humans[b, :n, 0:2] = rng.uniform(-5, 5, (n, 2))
        parts.humans[b, :n, 2:4] = rng.uniform(-1.5, 1.5, (n, 2))
        parts.mask[b, :n] = 1.0
    return obs


def garble_padding(rng, obs):
    """A copy of `obs` with random values in every padding row (mask 0)."""
    out = obs.copy()
    parts = split_observation(out)
    pad = parts.mask < 0.5
    parts.humans[pad] = rng.uniform(-50, 50, (int(pad.sum()), 4))
    return out

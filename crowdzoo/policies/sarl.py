"""SARL: socially attentive deep V-learning (Chen, Liu, Kreiss, Alahi, "Crowd-Robot Interaction: Crowd-aware
Robot Navigation with Attention-based Deep Reinforcement Learning", ICRA 2019).

The robot keeps a value network V(s) of the joint robot–crowd state and acts by a one-step lookahead over a
discrete unicycle action set: each action a is simulated for one step (robot on its exact arc, observed
pedestrians at constant velocity), scored by r(s, a) + γ^(Δt·v_pref) V(s'), and the best is taken. All actions of
all envs are scored in one forward pass of the value network over the (env, action) pairs. When acting (no
gradients) that pass runs the per-pedestrian layers on the observed pedestrians of the non-terminal next states
only (padding is most rows: 63 % on synthetic online); the values are the full pass's bit for bit
(`tests/policies/test_sarl_batched.py`), so the chosen actions are too.

Value network (paper Sec. IV, Fig. 3), all per pedestrian i, from the flat robot observation only:

* joint state s_i = [robot state, human i], rotated into the frame whose x axis points from the robot to its
  goal (CrowdNav's ``rotate``): robot (d_g, v, ω, v_x, v_y, cos θ, sin θ), human (p_x, p_y, v_x, v_y, d_i);
* pairwise interaction  e_i = ψ_e(s_i)  (mlp1, 150-100, ReLU),  h_i = ψ_h(e_i)  (mlp2, 100-50);
* attention  α_i = ψ_α([e_i, ē])  (100-100-1) with ē the mean of e over the *observed* pedestrians, softmax over
  the observed pedestrians only (padding gets weight exactly 0 and its rows are zeroed on input);
* crowd feature c = Σ α_i h_i, value  V = f_v([robot state, c])  (mlp3, 150-100-100-1).

With nobody observed, c = 0 and V depends on the robot state alone. The paper's optional local map (LM-SARL's
occupancy map of the other pedestrians around each pedestrian) is omitted: the paper's SARL row has it off and
its LM-SARL variant gains little; this is plain SARL.

The checkpoint for dataset ``d`` and setting ``s`` is ``policies/sarl/<d>_<s>.pt``; train it with
``crowdzoo train sarl --dataset d --setting s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crowdzoo.config import DEFAULT, Config, _Config
from crowdzoo.core.observation import HUMAN_DIM, ROBOT_DIM
from crowdzoo.core.robot import SMALL_HALF_TURN
from crowdzoo.humans import SETTINGS

try:
    import torch
    from torch import nn
except ImportError as exc:  # pragma: no cover
    raise ImportError('the SARL policy needs torch: pip install "crowdzoo[train]"') from exc

DATASETS = ("synthetic", "eth_ucy")


@dataclass(frozen=True)
class SARLConfig(_Config):
    """SARL's network, action set, reward and training constants. Defaults are CrowdNav's (the authors' code,
    `crowd_nav/configs/policy.config`, `env.config`, `train.config`) unless a docstring says otherwise."""

    mlp1_dims: tuple[int, ...] = (150, 100)
    """ψ_e: joint state -> interaction embedding e_i. CrowdNav: 150, 100."""
    mlp2_dims: tuple[int, ...] = (100, 50)
    """ψ_h: e_i -> pairwise feature h_i. CrowdNav: 100, 50."""
    attention_dims: tuple[int, ...] = (100, 100, 1)
    """ψ_α: [e_i, ē] -> attention score. CrowdNav: 100, 100, 1 (with_global_state = true)."""
    mlp3_dims: tuple[int, ...] = (150, 100, 100, 1)
    """f_v: [robot state, crowd feature] -> V. CrowdNav: 150, 100, 100, 1."""
    speed_samples: int = 5
    """Speeds (e^{(i+1)/5} − 1)/(e − 1)·v_max, i = 0..4 (exponentially spaced). CrowdNav: 5."""
    rotation_samples: int = 16
    """Turn rates evenly spaced in [−ω_max, ω_max] (CrowdNav's rotation-constrained unicycle set has 16 rotations;
    crowdzoo spans the robot's |ω| ≤ ω_max over one dt instead of CrowdNav's ±π/4 per step). Plus one stop."""
    gamma: float = 0.9
    """Discount per second at v_pref: a step of Δt is discounted by γ^(Δt·v_pref). CrowdNav: 0.9."""
    success_reward: float = 1.0
    """Reward on reaching the goal. CrowdNav: 1."""
    collision_penalty: float = -0.25
    """Reward on a collision. CrowdNav: −0.25."""
    discomfort_dist: float = 0.2
    """Surface gap (m) under which the discomfort penalty applies. CrowdNav: 0.2."""
    discomfort_penalty_factor: float = 0.5
    """Discomfort reward (gap − discomfort_dist)·factor·Δt. CrowdNav: 0.5."""
    il_episodes: int = 3000
    """Imitation-learning episodes from the ORCA demonstrator. CrowdNav: 3000."""
    il_epochs: int = 50
    """Imitation-learning epochs over the demonstrations. CrowdNav: 50."""
    il_learning_rate: float = 0.01
    """Imitation-learning rate (SGD, momentum 0.9). CrowdNav: 0.01."""
    rl_learning_rate: float = 0.001
    """RL learning rate (SGD, momentum 0.9). CrowdNav: 0.001."""
    batch_size: int = 100
    """Minibatch size. CrowdNav: 100."""
    capacity: int = 100_000
    """Replay memory capacity (states). CrowdNav: 100000."""
    epsilon_start: float = 0.5
    """ε-greedy exploration at the start of RL. CrowdNav: 0.5."""
    epsilon_end: float = 0.1
    """ε after the decay. CrowdNav: 0.1."""
    epsilon_decay: int = 4000
    """Episodes over which ε decays linearly. CrowdNav: 4000 (crowdzoo scales it to small budgets)."""
    target_update_interval: int = 50
    """Episodes between target-network updates. CrowdNav: 50."""
    train_batches: int = 100
    """Gradient steps per sampled episode. CrowdNav: 100."""
    rl_transitions: int = 500_000
    """RL training transitions per (dataset × setting), as trained for the HiCrowd comparison: 5×10^5."""



SELF_DIM = 7
"""Robot part of the rotated joint state: d_g, v, ω, v_x, v_y, cos θ, sin θ (goal frame)."""
HUMAN_FEATURES = 5
"""Human part of the rotated joint state: p_x, p_y, v_x, v_y, d (goal frame)."""


# ---------------------------------------------------------------------------------------------------------------
# Features, network


def _split(obs: "torch.Tensor") -> tuple["torch.Tensor", "torch.Tensor", "torch.Tensor"]:
    """(…, 6+5K) -> robot (…, 6), humans (…, K, 4), mask (…, K) with padded rows zeroed."""
    D = obs.shape[-1]
    rest = D - ROBOT_DIM
    if rest < 0 or rest % (HUMAN_DIM + 1):
        raise ValueError(f"obs: last dimension {D} does not match 6 + 5K")
    K = rest // (HUMAN_DIM + 1)
    robot = obs[..., :ROBOT_DIM]
    humans = obs[..., ROBOT_DIM : ROBOT_DIM + HUMAN_DIM * K].reshape(*obs.shape[:-1], K, HUMAN_DIM)
    mask = (obs[..., ROBOT_DIM + HUMAN_DIM * K :] > 0.5).to(obs.dtype)
    humans = humans * mask[..., None]
    return robot, humans, mask


def joint_state(obs: "torch.Tensor") -> tuple["torch.Tensor", "torch.Tensor", "torch.Tensor"]:
    """SARL's rotated joint state from flat robot observations.

    obs: (…, 6+5K) float, robot frame. Returns self (…, SELF_DIM), humans (…, K, HUMAN_FEATURES), mask (…, K);
    all in the frame whose x axis points at the goal (robot at the origin); padded rows are zero.
    """
    robot, humans, mask = _split(obs)
    v, w, gx, gy = robot[..., 0], robot[..., 1], robot[..., 4], robot[..., 5]
    dg = torch.sqrt(gx * gx + gy * gy)
    a = torch.atan2(gy, gx)
    c, s = torch.cos(a), torch.sin(a)
    # robot velocity (v, 0) in the robot frame, and its heading, seen from the goal frame (rotated by −a)
    self_state = torch.stack([dg, v, w, v * c, -v * s, c, -s], dim=-1)
    cc, ss = c[..., None], s[..., None]
    px, py, vx, vy = humans.unbind(-1)
    hp = torch.stack(
        [cc * px + ss * py, -ss * px + cc * py, cc * vx + ss * vy, -ss * vx + cc * vy, torch.sqrt(px * px + py * py)],
        dim=-1,
    ) * mask[..., None]
    return self_state, hp, mask


def _mlp(dims: list[int], last_relu: bool) -> "nn.Sequential":
    layers: list[nn.Module] = []
    for i in range(len(dims) - 1):
        layers.append(nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2 or last_relu:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class SARLValueNetwork(nn.Module):
    """V(s) of SARL (Chen et al. 2019, Sec. IV-B). forward(obs (…, 6+5K)) -> (…,) value; any K (≥ 0)."""

    def __init__(self, cfg: SARLConfig = SARLConfig()):
        super().__init__()
        joint = SELF_DIM + HUMAN_FEATURES
        self.mlp1 = _mlp([joint, *cfg.mlp1_dims], last_relu=True)
        self.mlp2 = _mlp([cfg.mlp1_dims[-1], *cfg.mlp2_dims], last_relu=False)
        self.attention = _mlp([2 * cfg.mlp1_dims[-1], *cfg.attention_dims], last_relu=False)
        self.mlp3 = _mlp([SELF_DIM + cfg.mlp2_dims[-1], *cfg.mlp3_dims], last_relu=False)
        self.crowd_dim = cfg.mlp2_dims[-1]

    def forward(self, obs: "torch.Tensor", return_attention: bool = False):
        self_state, hp, mask = joint_state(obs)
        K = hp.shape[-2]
        lead = self_state.shape[:-1]
        if K == 0:
            crowd = self_state.new_zeros(*lead, self.crowd_dim)
            weights = self_state.new_zeros(*lead, 0)
        else:
            x = torch.cat([self_state[..., None, :].expand(*lead, K, SELF_DIM), hp], dim=-1)
            if torch.is_grad_enabled():
                hidden, h = self._pedestrians_full(x, mask)
            else:
                hidden, h = self._pedestrians_observed(x, mask)
            # the score layer (one output) on every row, padding included: its per-row arithmetic depends on the
            # row's place in the batch, and this keeps every row where the full layout has it
            score = self.attention[-1](hidden).squeeze(-1)
            score = torch.where(mask > 0, score, torch.full_like(score, -1e30))
            weights = torch.softmax(score, dim=-1) * mask  # all padding -> all zero
            crowd = (weights[..., None] * h).sum(-2)
        value = self.mlp3(torch.cat([self_state, crowd], dim=-1)).squeeze(-1)
        return (value, weights) if return_attention else value

    def _attention_bias(self, e: "torch.Tensor", mask: "torch.Tensor") -> "torch.Tensor":
        """W_ē ē + b of ψ_α's first layer, ē the mean of e_i over the observed pedestrians. e: (…, K, 100) with
        padding rows zeroed -> (…, 100). ψ_α([e_i, ē]) = W_e e_i + (W_ē ē + b): ē is multiplied once per state."""
        count = mask.sum(-1, keepdim=True)  # (…, 1)
        mean = e.sum(-2) / count.clamp(min=1.0)
        first = self.attention[0]
        return mean @ first.weight[:, e.shape[-1]:].T + first.bias

    def _pedestrians_full(self, x: "torch.Tensor", mask: "torch.Tensor"):
        """ψ_α's last hidden layer (…, K, H) and h_i = ψ_h(e_i) (…, K, 50) on every pedestrian row, padding
        included (training: gradients flow as they always have)."""
        e = self.mlp1(x)  # (…, K, 100)
        h = self.mlp2(e)  # (…, K, 50)
        first = self.attention[0]
        pre = e @ first.weight[:, : e.shape[-1]].T + self._attention_bias(e * mask[..., None], mask)[..., None, :]
        return self.attention[1:-1](pre), h

    def _pedestrians_observed(self, x: "torch.Tensor", mask: "torch.Tensor"):
        """The same two tensors computed on the observed rows only (acting): padding rows, often most of them, are
        0 and never reach the value (masked out of ē, weight exactly 0 in c). Every observed row is the full
        pass's number, bit for bit (`tests/policies/test_sarl_batched.py`)."""
        lead, K = x.shape[:-2], x.shape[-2]
        flat = mask.reshape(-1) > 0
        keep = flat.nonzero().squeeze(-1)  # (M,) observed rows of the (…·K) rows
        rows = x.reshape(-1, x.shape[-1])[keep]  # (M, 12)
        e_c = self.mlp1(rows)  # (M, 100)
        h_c = self.mlp2(e_c)  # (M, 50)

        def scatter(y):  # (M, C) -> (…, K, C), zeros at the padding
            out = y.new_zeros(flat.shape[0], y.shape[-1])
            out[keep] = y
            return out.reshape(*lead, K, y.shape[-1])

        e = scatter(e_c)
        bias = self._attention_bias(e, mask).reshape(-1, e_c.shape[-1])  # (…, 100) -> (S, 100)
        first = self.attention[0]
        pre_c = e_c @ first.weight[:, : e_c.shape[-1]].T + bias[keep // K]
        return scatter(self.attention[1:-1](pre_c)), scatter(h_c)


# ---------------------------------------------------------------------------------------------------------------
# Action set and one-step lookahead


def unicycle_action_set(cfg: SARLConfig, config: Config = DEFAULT) -> np.ndarray:
    """CrowdNav's rotation-constrained unicycle action set within crowdzoo's limits. Returns (A, 2) (v, ω).

    Speeds (e^{(i+1)/n} − 1)/(e − 1)·v_max for i < n = `speed_samples`, times `rotation_samples` turn rates evenly
    spaced in [−ω_max, ω_max], plus the stop action (0, 0) first: A = 1 + n·m (81 by default).
    """
    n, m = cfg.speed_samples, cfg.rotation_samples
    if n < 1 or m < 1:
        raise ValueError(f"speed_samples and rotation_samples must be ≥ 1, got {n}, {m}")
    r = config.robot
    speeds = (np.exp((np.arange(n) + 1) / n) - 1.0) / (math.e - 1.0) * r.v_max
    rot = np.linspace(-r.omega_max, r.omega_max, m) if m > 1 else np.zeros(1)
    grid = np.stack(np.meshgrid(speeds, rot, indexing="ij"), -1).reshape(-1, 2)
    return np.concatenate([np.zeros((1, 2)), grid]).astype(np.float64)


def crowdnav_reward(gap: np.ndarray, goal: np.ndarray, collision: np.ndarray, cfg: SARLConfig, dt: float):
    """CrowdNav's reward (Chen et al. 2019, Sec. III-A): success_reward at the goal, collision_penalty on a collision,
    else (gap − discomfort_dist)·factor·dt while the surface gap to the nearest pedestrian is under discomfort_dist.

    gap: (…) m, nearest centre distance minus d_c (inf with nobody); goal, collision: (…) bool. Returns (…)."""
    disc = np.where(gap < cfg.discomfort_dist, (gap - cfg.discomfort_dist) * cfg.discomfort_penalty_factor * dt, 0.0)
    return np.where(collision, cfg.collision_penalty, np.where(goal, cfg.success_reward, disc))


def lookahead(obs: "torch.Tensor", actions: "torch.Tensor", cfg: SARLConfig, config: Config = DEFAULT):
    """Simulate every action one step from every observation (batched).

    obs: (B, 6+5K) robot frame; actions: (A, 2) (v m/s, ω rad/s).
    Returns next_obs (B, A, 6+5K), reward (B, A) (`crowdnav_reward`), terminal (B, A) bool (goal or collision).
    """
    dt = config.world.dt
    robot, humans, mask = _split(obs)
    B, K = mask.shape
    A = actions.shape[0]
    v, w = actions[:, 0], actions[:, 1]
    half = 0.5 * w * dt
    small = half.abs() < SMALL_HALF_TURN  # the world's exact arc (`crowdzoo.core.robot.arc`), batched over actions
    safe = torch.where(small, torch.ones_like(half), half)
    sinc = torch.where(small, 1.0 - half * half / 6.0, torch.sin(half) / safe)
    chord = v * dt * sinc
    x, y, th = chord * torch.cos(half), chord * torch.sin(half), w * dt  # (A,)
    c, s = torch.cos(th), torch.sin(th)

    def to_new(px, py):  # robot-frame points (B, …) -> next robot frame (B, A, …)
        extra = (1,) * (px.dim() - 1)
        dx = px[:, None] - x.view(1, A, *extra)
        dy = py[:, None] - y.view(1, A, *extra)
        cc, ss = c.view(1, A, *extra), s.view(1, A, *extra)
        return cc * dx + ss * dy, -ss * dx + cc * dy

    gx, gy = to_new(robot[:, 4], robot[:, 5])  # (B, A)
    hx = humans[..., 0] + humans[..., 2] * dt
    hy = humans[..., 1] + humans[..., 3] * dt
    nhx, nhy = to_new(hx, hy)  # (B, A, K)
    cc, ss = c.view(1, A, 1), s.view(1, A, 1)
    hvx, hvy = humans[..., 2][:, None], humans[..., 3][:, None]
    nvx, nvy = cc * hvx + ss * hvy, -ss * hvx + cc * hvy
    m = mask[:, None].expand(B, A, K)
    ch, sh = robot[:, 2:3], robot[:, 3:4]  # world heading, rotated by θ
    new_robot = torch.stack(
        [v.expand(B, A), w.expand(B, A), ch * c - sh * s, sh * c + ch * s, gx, gy], dim=-1
    )
    new_h = torch.stack([nhx, nhy, nvx, nvy], dim=-1) * m[..., None]
    next_obs = torch.cat([new_robot, new_h.reshape(B, A, K * HUMAN_DIM), m], dim=-1)
    dist = torch.sqrt(nhx * nhx + nhy * nhy)
    dist = torch.where(m > 0, dist, torch.full_like(dist, math.inf))
    dmin = dist.min(-1).values if K else torch.full((B, A), math.inf, dtype=obs.dtype)
    gap = dmin - config.world.collision_distance
    collision = gap < 0
    goal = torch.sqrt(gx * gx + gy * gy) < config.world.goal_radius
    disc = torch.where(gap < cfg.discomfort_dist, (gap - cfg.discomfort_dist) * cfg.discomfort_penalty_factor * dt,
                       torch.zeros_like(gap))
    reward = torch.where(collision, torch.full_like(gap, cfg.collision_penalty),
                         torch.where(goal, torch.full_like(gap, cfg.success_reward), disc))
    return next_obs, reward, collision | goal



def step_discount(cfg: SARLConfig, config: Config = DEFAULT) -> float:
    """γ^(Δt·v_pref): CrowdNav's discount of one step of Δt at the preferred speed v_pref = v_max."""
    return cfg.gamma ** (config.world.dt * config.robot.v_max)


def greedy_action_values(model: SARLValueNetwork, obs: "torch.Tensor", actions: "torch.Tensor", cfg: SARLConfig,
                         config: Config = DEFAULT) -> "torch.Tensor":
    """r(s, a) + γ̄ V(s'_a) for every action, one forward pass for all (B·A) next states. Returns (B, A)."""
    next_obs, reward, terminal = lookahead(obs, actions, cfg, config)
    if not torch.is_grad_enabled():
        # acting: a terminal next state's V is multiplied by 0 below, so its pedestrians are left out of the
        # observed rows (`SARLValueNetwork._pedestrians_observed`): its mask columns are zeroed
        K = (obs.shape[-1] - ROBOT_DIM) // (HUMAN_DIM + 1)
        keep = torch.ones(next_obs.shape[-1], dtype=torch.bool)
        keep[next_obs.shape[-1] - K:] = False
        next_obs = torch.where(terminal[..., None] & ~keep, torch.zeros_like(next_obs), next_obs)
    value = model(next_obs)
    return reward + step_discount(cfg, config) * value * (~terminal).to(value.dtype)


# ---------------------------------------------------------------------------------------------------------------
# Checkpoints: crowdzoo's common format (`crowdzoo.train.common`): {"format", "version", "kind", "state", "meta"},
# a plain dict of tensors plus JSON-like metadata, read with torch.load(weights_only=True)


def default_checkpoint(method: str, dataset: str, setting: str) -> Path:
    """`policies/<method>/<dataset>_<setting>.pt` of the shipped policies folder."""
    from crowdzoo.paths import policies_dir

    return policies_dir() / method / f"{dataset}_{setting}.pt"


def save_checkpoint(path: str | Path, method: str, state_dict: dict, meta: dict) -> Path:
    """Write `state_dict` and `meta` as a crowdzoo checkpoint of kind `method` (atomic; parents created)."""
    from crowdzoo.checkpoint import save_checkpoint as _save

    return _save(path, dict(state_dict), meta, kind=method)


def load_checkpoint(path: str | Path | None, method: str, dataset: str, setting: str) -> tuple[dict, dict, Path]:
    """(state, meta, path) of a `method` checkpoint: `path`, else the default one of `dataset` × `setting`.

    Missing file: FileNotFoundError naming it and the train command. Corrupt, foreign or another method's file:
    ValueError naming it.
    """
    from crowdzoo.checkpoint import load_checkpoint as _load

    if dataset not in DATASETS:
        raise ValueError(f"dataset must be one of {list(DATASETS)}, got {dataset!r}")
    if setting not in SETTINGS:
        raise ValueError(f"setting must be one of {list(SETTINGS)}, got {setting!r}")
    p = Path(path) if path is not None else default_checkpoint(method, dataset, setting)
    hint = (f"train one with `crowdzoo train {method} --dataset {dataset} --setting {setting}` and pass "
            "--checkpoint RUN/policy.pt (Python: checkpoint=...; RUN: the folder it prints)")
    state, meta = _load(p, kind=method, hint=hint)
    return state, meta, p


def load_state(model: "nn.Module", state_dict: dict, path: Path, method: str) -> None:
    try:
        model.load_state_dict(state_dict, strict=True)
    except RuntimeError as exc:
        raise ValueError(f"{method} checkpoint {path} does not match the network: {exc}") from exc


# ---------------------------------------------------------------------------------------------------------------
# The policy


class SARLPolicy:
    """SARL robot policy: greedy one-step lookahead on a trained value network (Chen et al., ICRA 2019).

    Args:
        checkpoint: path of a `crowdzoo train sarl` checkpoint; default `policies/sarl/<dataset>_<setting>.pt`.
        dataset, setting: pick the default checkpoint.
        model: a value network to use instead of a checkpoint (training uses this).
        sarl: SARL constants (read from the checkpoint when loading one).
        config: crowdzoo constants (limits, dt, d_c).
        epsilon: probability of a uniformly random action per env (exploration during training; 0 at test).
        seed: seed of the exploration generator.
    """

    name = "sarl"

    def __init__(self, checkpoint: str | Path | None = None, dataset: str = "synthetic", setting: str = "online",
                 *, model: SARLValueNetwork | None = None, sarl: SARLConfig | None = None,
                 config: Config = DEFAULT, epsilon: float = 0.0, seed: int = 0):
        torch.set_num_threads(1)
        self.config = config
        if model is None:
            state, meta, path = load_checkpoint(checkpoint, "sarl", dataset, setting)
            sarl = SARLConfig.from_dict(meta.get("sarl", {}))
            model = SARLValueNetwork(sarl)
            load_state(model, state, path, "sarl")
            self.meta = meta
        else:
            self.meta, path = {}, None
        self.checkpoint = path
        """The checkpoint file the weights came from (None for an in-memory model)."""
        self.sarl = sarl or SARLConfig()
        self.model = model.eval()
        self.actions_np = unicycle_action_set(self.sarl, config)
        self.actions = torch.as_tensor(self.actions_np, dtype=torch.float32)
        self.epsilon = float(epsilon)
        self.rng = np.random.default_rng(seed)

    def reset(self, env_ids=None) -> None:
        pass

    def action_values(self, obs: np.ndarray) -> np.ndarray:
        """r(s, a) + γ̄ V(s'_a) for every env and action. obs: (B, 6+5K) -> (B, A)."""
        o = torch.as_tensor(np.asarray(obs, np.float32))
        with torch.no_grad():
            return greedy_action_values(self.model, o, self.actions, self.sarl, self.config).numpy()

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        if obs.ndim != 2:
            raise ValueError(f"obs must have shape (B, 6+5K), got {obs.shape}")
        idx = self.action_values(obs).argmax(-1)
        if self.epsilon > 0:
            explore = self.rng.random(len(idx)) < self.epsilon
            idx = np.where(explore, self.rng.integers(len(self.actions_np), size=len(idx)), idx)
        return self.actions_np[idx].copy()

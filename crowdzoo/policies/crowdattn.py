"""CrowdAttn: intention-aware robot crowd navigation with an attention-based interaction graph (Liu, Chang,
Huang, Tsai, Driggs-Campbell, "Intention Aware Robot Crowd Navigation with Attention-Based Interaction Graph",
ICRA 2023; the authors' code is CrowdNav++).

Network (paper Sec. IV-B, Fig. 2), from the flat robot observation only (robot frame, masked pedestrians):

* spatial edges: for each observed pedestrian its position relative to the robot now and at the
  `pred_steps` predicted future times (2·(1 + pred_steps) = 12 numbers). **Predictor: constant velocity**
  (p + v·kΔ, Δ = `pred_interval`): the paper's pretrained GST trajectory predictor cannot be fetched;
* human–human attention: an MLP embedding of the spatial edges and multi-head self-attention among the observed
  pedestrians (key padding masked), followed by a linear layer;
* robot node + temporal edge: (goal_x, goal_y, |goal|, v, ω) embedded by an MLP;
* robot–human attention: scaled dot product between the robot embedding and each pedestrian's embedding,
  softmax over the observed pedestrians only (padding weight exactly 0; nobody observed -> a zero crowd vector);
* a GRU recurrent core over [robot embedding, attended crowd] (hidden state per env, reset at episode start),
  then the actor head (Gaussian over a holonomic velocity) and the critic head (value).

The action is a holonomic velocity (v_x, v_y) in the robot frame, mapped to the unicycle exactly as the paper
does: v = ‖(v_x, v_y)‖ and ω = the turning angle between the heading (0 in the robot frame) and the velocity, over
one dt, both clipped (`crowdzoo.core.robot.holonomic_to_unicycle`).

Training is PPO through rsl-rl 5 (`crowdzoo.train.crowdattn`); the actor and the critic are `CrowdAttnModel`s,
an rsl-rl `RNNModel` whose latent is this attention graph followed by the GRU. Checkpoint for dataset ``d`` and
setting ``s``: ``policies/crowdattn/<d>_<s>.pt``, trained by ``crowdzoo train crowdattn --dataset d --setting s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crowdzoo.config import DEFAULT, Config, _Config
from crowdzoo.core.observation import HUMAN_DIM, ROBOT_DIM
from crowdzoo.core.robot import holonomic_to_unicycle
from crowdzoo.policies.sarl import load_checkpoint, load_state

try:
    import torch
    from torch import nn
except ImportError as exc:  # pragma: no cover
    raise ImportError('the CrowdAttn policy needs torch: pip install "crowdzoo[train]"') from exc


@dataclass(frozen=True)
class CrowdAttnConfig(_Config):
    """CrowdAttn's network and predictor sizes. The paper's (CrowdNav++) values are in the docstrings; crowdzoo's
    defaults shrink the widest layers so that PPO trains on a CPU (documented in the model cards)."""

    pred_steps: int = 5
    """Predicted future positions per pedestrian. CrowdNav++: 5."""
    pred_interval: float = 0.25
    """Time between predicted positions (s). CrowdNav++: its env step, 0.25 s (horizon 1.25 s)."""
    edge_embed_dims: tuple[int, ...] = (128, 128)
    """Spatial-edge embedding MLP before self-attention. CrowdNav++: 128, 512."""
    attn_heads: int = 4
    """Heads of the human–human self-attention. CrowdNav++: 8."""
    human_dim: int = 128
    """Pedestrian embedding after self-attention. CrowdNav++: 256."""
    robot_dim: int = 128
    """Robot-node embedding. CrowdNav++: 256."""
    attention_size: int = 64
    """Query/key size of the robot–human attention. CrowdNav++: 64."""
    embedding_size: int = 64
    """Embeddings of the robot node and the attended crowd fed to the GRU. CrowdNav++: 64 each."""



GRU_HIDDEN = 128
"""GRU hidden size. CrowdNav++: human_node_rnn_size 128."""
HEAD_DIMS = (256, 256)
"""Actor and critic MLP heads (tanh). CrowdNav++: two tanh layers of 256."""
ROBOT_FEATURES = 5
"""Robot node + temporal edge: goal_x, goal_y, |goal|, v, ω (robot frame)."""


def crowd_inputs(obs: "torch.Tensor", cfg: CrowdAttnConfig):
    """Robot node and spatial edges from flat robot observations (constant-velocity prediction).

    obs: (…, 6+5K) robot frame. Returns robot (…, 5), edges (…, K, 2·(1+pred_steps)) m, mask (…, K) in {0, 1};
    rows of padded slots are zero.
    """
    D = obs.shape[-1]
    rest = D - ROBOT_DIM
    if rest < 0 or rest % (HUMAN_DIM + 1):
        raise ValueError(f"obs: last dimension {D} does not match 6 + 5K")
    K = rest // (HUMAN_DIM + 1)
    r = obs[..., :ROBOT_DIM]
    humans = obs[..., ROBOT_DIM : ROBOT_DIM + HUMAN_DIM * K].reshape(*obs.shape[:-1], K, HUMAN_DIM)
    mask = (obs[..., ROBOT_DIM + HUMAN_DIM * K :] > 0.5).to(obs.dtype)
    humans = humans * mask[..., None]
    gx, gy = r[..., 4], r[..., 5]
    robot = torch.stack([gx, gy, torch.sqrt(gx * gx + gy * gy), r[..., 0], r[..., 1]], dim=-1)
    t = torch.arange(cfg.pred_steps + 1, dtype=obs.dtype) * cfg.pred_interval  # (P+1,)
    pos = humans[..., None, 0:2] + humans[..., None, 2:4] * t[:, None]  # (…, K, P+1, 2)
    edges = pos.reshape(*pos.shape[:-2], 2 * (cfg.pred_steps + 1)) * mask[..., None]
    return robot, edges, mask


class AttnGraphEncoder(nn.Module):
    """The spatio-temporal attention graph up to the GRU input: obs (…, 6+5K) -> (…, 2·embedding_size)."""

    def __init__(self, cfg: CrowdAttnConfig = CrowdAttnConfig()):
        super().__init__()
        self.cfg = cfg
        edge_in = 2 * (cfg.pred_steps + 1)
        dims = [edge_in, *cfg.edge_embed_dims]
        layers: list[nn.Module] = []
        for a, b in zip(dims[:-1], dims[1:]):
            layers += [nn.Linear(a, b), nn.ReLU()]
        self.edge_embed = nn.Sequential(*layers)
        d = cfg.edge_embed_dims[-1]
        if d % cfg.attn_heads:
            raise ValueError(f"edge_embed_dims[-1]={d} must be divisible by attn_heads={cfg.attn_heads}")
        self.qkv = nn.Linear(d, 3 * d)
        self.attn_out = nn.Linear(d, d)
        self.human_linear = nn.Sequential(nn.Linear(d, cfg.human_dim), nn.ReLU())
        self.robot_linear = nn.Sequential(nn.Linear(ROBOT_FEATURES, cfg.robot_dim), nn.ReLU())
        self.robot_query = nn.Linear(cfg.robot_dim, cfg.attention_size)
        self.human_key = nn.Linear(cfg.human_dim, cfg.attention_size)
        self.robot_embed = nn.Sequential(nn.Linear(cfg.robot_dim, cfg.embedding_size), nn.ReLU())
        self.crowd_embed = nn.Sequential(nn.Linear(cfg.human_dim, cfg.embedding_size), nn.ReLU())
        self.out_dim = 2 * cfg.embedding_size

    @staticmethod
    def _masked_softmax(score: "torch.Tensor", mask: "torch.Tensor") -> "torch.Tensor":
        """Softmax over the last axis restricted to mask == 1; a row with no valid entry gives all zeros."""
        score = torch.where(mask > 0, score, torch.full_like(score, -1e30))
        return torch.softmax(score, dim=-1) * mask

    def forward(self, obs: "torch.Tensor", return_attention: bool = False):
        cfg = self.cfg
        robot, edges, mask = crowd_inputs(obs, cfg)
        lead = robot.shape[:-1]
        K = edges.shape[-2]
        r = self.robot_linear(robot)  # (…, R)
        if K == 0:
            crowd = r.new_zeros(*lead, cfg.human_dim)
            w = r.new_zeros(*lead, 0)
        else:
            # human–human multi-head self-attention over observed pedestrians
            e = self.edge_embed(edges)  # (…, K, d)
            H = cfg.attn_heads
            d = e.shape[-1]
            q, k, v = self.qkv(e).view(*lead, K, 3, H, d // H).unbind(-3)  # (…, K, H, d/H)
            s = torch.einsum("...ihc,...jhc->...hij", q, k) / math.sqrt(d // H)  # (…, H, K, K)
            a = self._masked_softmax(s, mask[..., None, None, :])
            z = torch.einsum("...hij,...jhc->...ihc", a, v).reshape(*lead, K, d)
            h = self.human_linear(self.attn_out(z)) * mask[..., None]  # (…, K, human_dim)
            # robot–human attention (CrowdNav++'s temperature: number of edges / sqrt(attention size))
            score = (self.human_key(h) * self.robot_query(r)[..., None, :]).sum(-1)
            score = score * (K / math.sqrt(cfg.attention_size))
            w = self._masked_softmax(score, mask)
            crowd = (w[..., None] * h).sum(-2)
        out = torch.cat([self.robot_embed(r), self.crowd_embed(crowd)], dim=-1)
        return (out, w) if return_attention else out


def _rsl_model_class():
    """`CrowdAttnModel`, built lazily so that importing this module does not need rsl-rl."""
    global CrowdAttnModel
    if "CrowdAttnModel" in globals():
        return CrowdAttnModel
    try:
        from rsl_rl.models import RNNModel
        from rsl_rl.modules import RNN
    except ImportError as exc:  # pragma: no cover
        raise ImportError('CrowdAttn training needs rsl-rl: pip install "crowdzoo[train]"') from exc

    class _CrowdAttnModel(RNNModel):
        """rsl-rl 5 recurrent model: attention graph -> GRU -> MLP head (actor: Gaussian; critic: value).

        Pass as ``{"class_name": "crowdzoo.policies.crowdattn:CrowdAttnModel", "attn": {...}, ...}`` in the
        runner's actor / critic config; `attn` holds `CrowdAttnConfig` fields.
        """

        def __init__(self, obs, obs_groups, obs_set, output_dim, hidden_dims=HEAD_DIMS, activation="tanh",
                     obs_normalization=False, distribution_cfg=None, rnn_type="gru", rnn_hidden_dim=GRU_HIDDEN,
                     rnn_num_layers=1, attn: dict | None = None):
            if obs_normalization:
                raise ValueError("CrowdAttnModel reads raw observations (its masks); obs_normalization must be False")
            super().__init__(obs, obs_groups, obs_set, output_dim, hidden_dims, activation, False,
                             distribution_cfg, rnn_type, rnn_hidden_dim, rnn_num_layers)
            self.encoder = AttnGraphEncoder(CrowdAttnConfig.from_dict(attn))
            self.rnn = RNN(self.encoder.out_dim, rnn_hidden_dim, rnn_num_layers, rnn_type)

        def get_latent(self, obs, masks=None, hidden_state=None):
            x = torch.cat([obs[g] for g in self.obs_groups], dim=-1)
            return self.rnn(self.encoder(x), masks, hidden_state).squeeze(0)

    _CrowdAttnModel.__name__ = _CrowdAttnModel.__qualname__ = "CrowdAttnModel"
    CrowdAttnModel = _CrowdAttnModel
    return CrowdAttnModel


def __getattr__(name):  # `crowdzoo.policies.crowdattn:CrowdAttnModel` for rsl-rl's resolve_callable
    if name == "CrowdAttnModel":
        return _rsl_model_class()
    raise AttributeError(name)


class CrowdAttnNet(nn.Module):
    """Inference network of a trained actor: encoder -> GRU -> actor head -> mean holonomic velocity.

    Parameter names match the rsl-rl actor's state dict (encoder.*, rnn.rnn.*, mlp.*, distribution.*), so an actor
    checkpoint loads directly. step(obs (B, D), h (1, B, GRU_HIDDEN)) -> (velocity (B, 2) m/s robot frame, h').
    """

    def __init__(self, cfg: CrowdAttnConfig = CrowdAttnConfig(), hidden_dims=HEAD_DIMS, rnn_hidden=GRU_HIDDEN,
                 activation: str = "tanh"):
        super().__init__()
        self.encoder = AttnGraphEncoder(cfg)
        self.rnn = nn.Module()
        self.rnn.rnn = nn.GRU(self.encoder.out_dim, rnn_hidden)
        act = {"tanh": nn.Tanh, "elu": nn.ELU, "relu": nn.ReLU}[activation]
        dims = [rnn_hidden, *hidden_dims]
        layers: list[nn.Module] = []
        for a, b in zip(dims[:-1], dims[1:]):
            layers += [nn.Linear(a, b), act()]
        layers.append(nn.Linear(dims[-1], 2))
        self.mlp = nn.Sequential(*layers)
        self.rnn_hidden = rnn_hidden

    def step(self, obs: "torch.Tensor", h: "torch.Tensor"):
        z = self.encoder(obs)
        out, h = self.rnn.rnn(z[None], h)
        return self.mlp(out[0]), h


def velocity_to_control(velocity: np.ndarray, config: Config = DEFAULT) -> np.ndarray:
    """CrowdAttn's action mapping: robot-frame holonomic velocity (B, 2) m/s -> unicycle (v, ω) (B, 2): v = norm,
    ω = angle between the heading (0 in the robot frame) and the velocity over dt, both clipped."""
    velocity = np.asarray(velocity, np.float64)
    if velocity.ndim != 2 or velocity.shape[-1] != 2:
        raise ValueError(f"velocity must have shape (B, 2), got {velocity.shape}")
    return holonomic_to_unicycle(velocity, np.zeros(len(velocity)), config.world.dt, config.robot)


class CrowdAttnPolicy:
    """CrowdAttn robot policy (Liu et al., ICRA 2023): deterministic (mean) action of the trained actor.

    Keeps one GRU hidden state per env; `reset(env_ids)` zeroes those envs' states (call it at episode start).
    The batch size is fixed by the first `act` call after construction or a full `reset()`.

    Args:
        checkpoint: a `crowdzoo train crowdattn` checkpoint; default `policies/crowdattn/<dataset>_<setting>.pt`.
        dataset, setting: pick the default checkpoint.
        config: crowdzoo constants (dt, limits).
    """

    name = "crowdattn"

    def __init__(self, checkpoint: str | Path | None = None, dataset: str = "synthetic", setting: str = "online",
                 *, config: Config = DEFAULT, net: CrowdAttnNet | None = None):
        torch.set_num_threads(1)
        self.config = config
        if net is None:
            state, meta, path = load_checkpoint(checkpoint, "crowdattn", dataset, setting)
            net = CrowdAttnNet(CrowdAttnConfig.from_dict(meta.get("attn")), tuple(meta.get("hidden_dims", HEAD_DIMS)),
                               int(meta.get("rnn_hidden", GRU_HIDDEN)), meta.get("activation", "tanh"))
            state = {k: v for k, v in state.items() if not k.startswith("distribution.")}
            load_state(net, state, path, "crowdattn")
            self.meta = meta
        else:
            self.meta, path = {}, None
        self.checkpoint = path
        """The checkpoint file the weights came from (None for an in-memory model)."""
        self.net = net.eval()
        self.h: torch.Tensor | None = None

    def reset(self, env_ids=None) -> None:
        if env_ids is None or self.h is None:
            self.h = None
            return
        self.h[:, torch.as_tensor(np.asarray(env_ids, np.int64))] = 0.0

    def velocity(self, obs: np.ndarray) -> np.ndarray:
        """Mean holonomic velocity (B, 2) m/s in the robot frame; advances the hidden states."""
        obs = np.asarray(obs, np.float32)
        if obs.ndim != 2:
            raise ValueError(f"obs must have shape (B, 6+5K), got {obs.shape}")
        B = len(obs)
        if self.h is None:
            self.h = torch.zeros(1, B, self.net.rnn_hidden)
        elif self.h.shape[1] != B:
            raise ValueError(f"obs holds {B} envs but the policy's hidden state has {self.h.shape[1]}; call reset()")
        with torch.no_grad():
            v, self.h = self.net.step(torch.as_tensor(obs), self.h)
        return v.numpy().astype(np.float64)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return velocity_to_control(self.velocity(obs), self.config)

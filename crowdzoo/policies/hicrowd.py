"""HiCrowd, deployable: a learned follow-point actor above the sampling MPC (Zhu et al., "HiCrowd", Sec. III).

Every `MPCConfig.steps_per_decision` (10) control steps of an env, the actor maps the robot observation to a
follow point (deterministic: the mean action); in between, the point is held fixed in the world and the MPC
tracks it (`crowdzoo.control.follow.hold_follow_point` / `held_follow_point`, the very functions the training env
runs). The policy sees only observations, never the world, so it runs as well in the kinematic world as in the
MuJoCo backend or on a robot.

Batch = single: the actor is evaluated row by row (one (1, D) forward per env that needs a new follow point),
so a row's follow point never depends on the other rows of the batch (a batched matmul may round differently
for different batch sizes); the MPC is per-env already. A decision costs one small forward per env.

Checkpoints (`policies/hicrowd/<dataset>_<setting>.pt`, written by `crowdzoo train hicrowd`) hold the actor's
weights as plain tensors and its architecture in the metadata (`actor_spec`): an MLP (Linear + activation),
then either `tanh` scaled to the follow-point square (SAC) or a clip to it (PPO's Gaussian mean). With
``"prior": "goal"`` the network's output is a residual on a fixed goal prior (`prior_offset`): the untrained
actor aims at the goal like the `mpc` baseline, and training learns where to deviate from it. ``"carrot"``
aims 1 m ahead towards the goal instead, so that the MPC drives through it (`CARROT_DISTANCE`). ``"plan"`` aims
where the space-time planner (`crowdzoo.control.planner`) has the robot in 2 s, on a path that stays clear of
the observed pedestrians' constant-velocity predictions for 3 s; that actor takes the robot observation with the
plan's point appended (`with_plan`), which the policy computes itself, once per decision, as the training env does.
An actor spec's ``"hold"`` (`crowdzoo.config.FOLLOW_HOLDS`, default "point") says what a decision holds: the follow
point, or (``"residual"``, plan prior only) its offset from the plan prior, which is then planned again every step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from crowdzoo.config import DEFAULT, FOLLOW_HOLDS, Config, MPCCost, mpc_cost
from crowdzoo.control.follow import (CARROT_DISTANCE, PLAN_FEATURES, append_plan, goal_prior_point,
                                     held_follow_point, hold_follow_point, mpc_control, plan_prior_point)
from crowdzoo.control.mpc import SamplingMPC
from crowdzoo.core.observation import observation_dim
from crowdzoo.humans import SETTINGS

CHECKPOINT_KIND = "hicrowd"
ACTIVATIONS = ("relu", "elu", "tanh")
OUTPUTS = ("tanh", "clip")
PRIORS = ("none", "goal", "carrot", "plan")
PRIOR_MIN_DISTANCE = {"goal": 0.0, "carrot": CARROT_DISTANCE}
"""The goal priors' `goal_prior_point` min_distance (m)."""


def prior_point(obs, spec: dict):
    """The follow point (B, 2) (m) of the prior of `spec` for actor inputs `obs` (B, D), torch or numpy: the
    point that `with_plan` appended ("plan"), or `goal_prior_point` ("goal", "carrot")."""
    if spec["prior"] == "plan":
        return obs[:, -PLAN_FEATURES:]
    return goal_prior_point(obs, float(spec["bound"]), PRIOR_MIN_DISTANCE[spec["prior"]])


def prior_offset(obs, spec: dict):
    """What the actor adds to its network output before `output`, given observations (B, D) (torch or numpy).

    "none": 0. Otherwise the prior's follow point p (`prior_point`: "goal", "carrot" with min_distance
    `CARROT_DISTANCE`, or the space-time plan's point, "plan") in the output's pre-activation units,
    atanh(p / bound) for "tanh" and p for "clip". A network that outputs 0 thus aims the MPC at the goal, as the
    `mpc` baseline does ("goal"), 1 m ahead towards it ("carrot"), or where the planner would be in its follow
    time ("plan"), and learning starts from there and moves the follow point towards flows and gaps (a residual
    policy).
    """
    prior = spec.get("prior", "none")
    if prior == "none":
        return 0.0
    bound = float(spec["bound"])
    p = prior_point(obs, spec)
    if spec["output"] == "clip":
        return p
    if isinstance(obs, np.ndarray):
        return np.arctanh(p / bound)
    return (p / bound).atanh()


def checkpoint_cost(meta: dict) -> MPCCost:
    """The MPC cost a checkpoint's metadata records: ``"mpc_cost"`` ({"preset", **fields}, `MPCCost.to_record`) or,
    in checkpoints written before the cost had a type, the `SamplingMPC` keyword arguments ``"mpc_options"``."""
    recorded = meta.get("mpc_cost", meta.get("mpc_options"))
    try:
        return mpc_cost(recorded or None)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"the checkpoint's MPC cost {recorded!r} is invalid: {exc}") from exc


def default_checkpoint(dataset: str, setting: str) -> Path:
    """Where the shipped checkpoint of (`dataset`, `setting`) lives: policies/hicrowd/<dataset>_<setting>.pt."""
    from crowdzoo.paths import policies_dir

    return policies_dir() / "hicrowd" / f"{dataset}_{setting}.pt"


def train_command(dataset: str, setting: str) -> str:
    return (f"train one with `crowdzoo train hicrowd --algo sac --dataset {dataset} --setting {setting}` and pass "
            "--checkpoint RUN/policy.pt (Python: checkpoint=...; RUN: the folder it prints)")


def check_actor_spec(spec: dict) -> dict:
    """Validate an actor architecture {"obs_dim", "hidden", "activation", "output", "bound"}; returns it."""
    if not isinstance(spec, dict):
        raise ValueError(f"actor_spec must be a dict, got {type(spec).__name__}")
    missing = [k for k in ("obs_dim", "hidden", "activation", "output", "bound") if k not in spec]
    if missing:
        raise ValueError(f"actor_spec lacks {missing}")
    if spec["activation"] not in ACTIVATIONS:
        raise ValueError(f"actor_spec activation must be one of {ACTIVATIONS}, got {spec['activation']!r}")
    if spec["output"] not in OUTPUTS:
        raise ValueError(f"actor_spec output must be one of {OUTPUTS}, got {spec['output']!r}")
    if not (isinstance(spec["obs_dim"], int) and spec["obs_dim"] > 0):
        raise ValueError(f"actor_spec obs_dim must be a positive int, got {spec['obs_dim']!r}")
    if not all(isinstance(h, int) and h > 0 for h in spec["hidden"]):
        raise ValueError(f"actor_spec hidden must list positive ints, got {spec['hidden']!r}")
    if not (float(spec["bound"]) > 0):
        raise ValueError(f"actor_spec bound must be > 0, got {spec['bound']!r}")
    if spec.get("prior", "none") not in PRIORS:
        raise ValueError(f"actor_spec prior must be one of {PRIORS}, got {spec.get('prior')!r}")
    if spec.get("prior") == "plan":
        planner_config(spec)
    if spec.get("hold", "point") not in FOLLOW_HOLDS:
        raise ValueError(f"actor_spec hold must be one of {FOLLOW_HOLDS}, got {spec.get('hold')!r}")
    if spec.get("hold") == "residual" and spec.get("prior") != "plan":
        raise ValueError("actor_spec hold 'residual' needs the plan prior (prior 'plan')")
    return spec


def planner_config(spec: dict):
    """The `PlannerConfig` recorded in an actor spec with the "plan" prior (`spec["planner"]`)."""
    from crowdzoo.control.planner import PlannerConfig

    d = spec.get("planner")
    if not isinstance(d, dict):
        raise ValueError(f"actor_spec with the plan prior needs a 'planner' dict, got {d!r}")
    return PlannerConfig.from_dict(d).check()


def build_actor(spec: dict, state: dict | None = None):
    """The actor network of `spec` (torch `nn.Sequential` of Linear/activation, last Linear has 2 outputs),
    loaded with `state` {"net.<i>.weight"/"net.<i>.bias": tensor} when given."""
    import torch

    check_actor_spec(spec)
    act = {"relu": torch.nn.ReLU, "elu": torch.nn.ELU, "tanh": torch.nn.Tanh}[spec["activation"]]
    dims = [spec["obs_dim"], *spec["hidden"], 2]
    layers = []
    for i in range(len(dims) - 1):
        layers.append(torch.nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2:
            layers.append(act())
    net = torch.nn.Sequential(*layers)
    if state is not None:
        own = {k[len("net."):]: v for k, v in state.items() if k.startswith("net.")}
        try:
            net.load_state_dict(own, strict=True)
        except RuntimeError as exc:
            raise ValueError(f"actor weights do not match the architecture {spec}: {exc}") from exc
    net.eval()
    return net


def actor_state(net) -> dict:
    """{"net.<i>.weight": tensor, ...} of an actor from `build_actor`, for `save_checkpoint`."""
    return {f"net.{k}": v.detach().clone() for k, v in net.state_dict().items()}


def actor_follow_points(net, spec: dict, obs: np.ndarray) -> np.ndarray:
    """Deterministic follow points (B, 2) (m, robot frame) of observations `obs` (B, D), row by row."""
    import torch

    obs = np.asarray(obs, np.float32)
    out = np.empty((obs.shape[0], 2))
    bound = float(spec["bound"])
    with torch.inference_mode():
        for b in range(obs.shape[0]):
            x = torch.from_numpy(obs[b : b + 1])
            y = (net(x) + prior_offset(x, spec))[0].double().numpy()
            out[b] = bound * np.tanh(y) if spec["output"] == "tanh" else np.clip(y, -bound, bound)
    return out


class HiCrowdPolicy:
    """HiCrowd's robot policy: learned follow points, tracked by the sampling MPC.

    Args:
        checkpoint: a checkpoint file; default `policies/hicrowd/<dataset>_<setting>.pt`.
        dataset, setting: pick the default checkpoint ("synthetic"/"eth_ucy", "online"/"offline").
        config: constants (K, r_obs, the MPC's); must match those the checkpoint was trained with.
        actor, actor_spec: an in-memory actor (from `build_actor`) instead of a checkpoint (used in training).
        cost: the MPC's safety cost (an `MPCCost` or a preset name of `crowdzoo.config.MPC_COSTS`); default: the
            one recorded in the checkpoint (the paper's for an in-memory actor).
        hold: what a decision holds (`crowdzoo.config.FOLLOW_HOLDS`); default: the actor spec's ("point" where it
            names none). Another value than the one it was trained with is an ablation.
    """

    name = "hicrowd"

    def __init__(self, checkpoint=None, dataset: str = "synthetic", setting: str = "online", *,
                 config: Config = DEFAULT, actor=None, actor_spec: dict | None = None,
                 cost: MPCCost | str | None = None, hold: str | None = None):
        if setting not in SETTINGS:
            raise ValueError(f"unknown setting {setting!r}; valid settings are {sorted(SETTINGS)}")
        self.config = config
        self.meta: dict = {}
        self.checkpoint: Path | None = None
        """The checkpoint file the weights came from (None for an in-memory actor)."""
        if actor is not None:
            if actor_spec is None:
                raise ValueError("actor_spec is required with actor")
            self.spec = check_actor_spec(actor_spec)
            self.actor = actor
        else:
            from crowdzoo.checkpoint import load_checkpoint

            path = Path(checkpoint) if checkpoint is not None else default_checkpoint(dataset, setting)
            hint = train_command(dataset, setting) if checkpoint is None else None
            state, self.meta = load_checkpoint(path, kind=CHECKPOINT_KIND, hint=hint)
            self.checkpoint = path
            try:
                self.spec = check_actor_spec(self.meta.get("actor_spec"))
            except ValueError as exc:
                raise ValueError(f"checkpoint {path}: {exc}") from exc
            try:
                self.actor = build_actor(self.spec, state)
            except ValueError as exc:
                raise ValueError(f"checkpoint {path}: {exc}") from exc
            if cost is None:
                cost = checkpoint_cost(self.meta)
        K = config.world.max_humans_observed
        self.planner = None
        """The space-time planner of the "plan" prior (`plan_prior_point`), None for the other priors."""
        extra = 0
        if self.spec.get("prior") == "plan":
            from crowdzoo.control.planner import SpaceTimePlanner

            self.planner = SpaceTimePlanner(planner_config(self.spec), config.robot, config.world)
            extra = PLAN_FEATURES
        beams = int(config.world.scan_beams)
        fits = {observation_dim(K) + extra: 0, observation_dim(K, beams) + extra: beams}
        if self.spec["obs_dim"] not in fits:
            raise ValueError(f"the actor takes observations of length {self.spec['obs_dim']}, but K = {K} gives "
                             f"{observation_dim(K) + extra} (or {observation_dim(K, beams) + extra} with a "
                             f"{beams}-beam scan); use the config it was trained with")
        self.scan_beams = fits[self.spec["obs_dim"]]
        """Range-scan beams the actor reads (0: an obstacle-free dataset; `WorldConfig.scan_beams` on a map)."""
        self.obs_dim = observation_dim(K, self.scan_beams)
        """Length of the robot observations `act` takes (6 + 5K, plus the scan on a map)."""
        self.cost = mpc_cost(cost)
        """The MPC's safety cost (`MPCCost`)."""
        self.mpc = SamplingMPC(config.mpc, config.robot, config.world.dt, cost=self.cost)
        self.hold = self.spec.get("hold", "point") if hold is None else hold
        """What a decision holds (`crowdzoo.config.FOLLOW_HOLDS`)."""
        if self.hold not in FOLLOW_HOLDS:
            raise ValueError(f"unknown hold {self.hold!r}; valid holds are {list(FOLLOW_HOLDS)}")
        if self.hold == "residual" and self.planner is None:
            raise ValueError("hold 'residual' needs an actor with the plan prior")
        self.period = int(config.mpc.steps_per_decision)
        self._count = np.zeros(0, np.int64)
        self._anchor = np.zeros((0, 2))

    def _ensure(self, B: int) -> None:
        if self._count.shape[0] != B:
            self._count = np.zeros(B, np.int64)
            self._anchor = np.zeros((B, 2))

    def reset(self, env_ids=None) -> None:
        """Start new episodes in `env_ids` (all when None): their next `act` queries the actor."""
        if env_ids is None:
            self._count[:] = 0
        else:
            ids = np.asarray(env_ids, dtype=np.int64).reshape(-1)
            ids = ids[ids < self._count.shape[0]]
            self._count[ids] = 0

    def follow_points(self, obs: np.ndarray, plan: np.ndarray | None = None) -> np.ndarray:
        """The actor's deterministic follow points for robot observations `obs` (B, `obs_dim`): (B, 2) m, robot
        frame. With the "plan" prior the planner's point is appended first (`with_plan`), as in training; `plan`
        (B, 2) gives it where it is already planned for these observations."""
        if self.planner is not None:
            if plan is None:
                plan = plan_prior_point(obs, self.planner, float(self.spec["bound"]))
            obs = append_plan(obs, plan)
        return actor_follow_points(self.actor, self.spec, obs)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Controls (B, 2) (v m/s, ω rad/s) for observations `obs` (B, 6 + 5K, + S scan beams on a map: the MPC
        and the plan prior then treat the scan's hits as static obstacles)."""
        obs = np.asarray(obs, np.float32)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            where = ("a map dataset (with a range scan)" if self.scan_beams else
                     "an obstacle-free dataset (no range scan)")
            raise ValueError(f"obs must have shape (B, {self.obs_dim}), got {obs.shape}: this actor was trained on "
                             f"{where}")
        B = obs.shape[0]
        self._ensure(B)
        new = np.flatnonzero(self._count % self.period == 0)
        ref = None  # what the anchor is held on: the goal, or the plan prior of every step ("residual")
        if self.hold == "residual":
            ref = plan_prior_point(obs, self.planner, float(self.spec["bound"]))
        if new.size and ref is None:
            self._anchor[new] = hold_follow_point(obs[new], self.follow_points(obs[new]))
        elif new.size:
            self._anchor[new] = hold_follow_point(obs[new], self.follow_points(obs[new], ref[new]), ref[new])
        self._count += 1
        return mpc_control(self.mpc, obs, held_follow_point(obs, self._anchor, ref))

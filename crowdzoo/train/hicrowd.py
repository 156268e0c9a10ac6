"""Train HiCrowd's follow-point policy: SAC (stable-baselines3, the paper's) or PPO (rsl-rl-lib 5).

    crowdzoo train hicrowd --algo sac|ppo --dataset synthetic|eth_ucy --setting offline|online
        [--lambda-f X] [--transitions N] [--seed S] [--num-envs B] [--out DIR] [--eval-episodes E]
        [--heldout spread|time]
        [--prior goal|carrot|plan|none] [--cost paper|nearest|margin|lookahead]
        [--safety all|nearest] [--safety-weight W] [--margin M] [--margin-weight K] [--lookahead S]
        [--lookahead-weight W]

A transition is one high-level decision (`crowdzoo.envs.hicrowd.HiCrowdDecisionEnv`: a follow point, then 10
MPC control steps). SAC uses HiCrowd's settings (`SACConfig`: γ 0.99, batch 256, learning rates 3e-4 actor,
1e-3 critic, 1e-3 entropy temperature, 100k transitions) and one gradient step per transition. The episodes
come from the *train* split; E evenly spaced episodes of it are held out for the learning curve (success rate
and return of the deterministic policy, measured every transitions/10 and at the end), never the test set.
On ETH-UCY those can share pedestrians with training episodes; ``--heldout time`` holds out the end of each
recording's train range instead and trains only on the episodes before it (`common.split_heldout`).

The run folder (`--out`, default runs/hicrowd/<dataset>_<setting>_<algo>_seed<S>) receives:
    policy.pt      the actor at the best learning-curve point (`SELECTION`; plain tensors + metadata; what
                   `crowdzoo eval --policy hicrowd --checkpoint` reads); policy_last.pt the final actor
    curve.json     the learning curve;  curve.png its figure
    train.json     settings, wall time and transitions per second
    tb/            TensorBoard logs (held-out curve, training episodes, losses)
Copy policy.pt to policies/hicrowd/<dataset>_<setting>.pt to make it the default of `--policy hicrowd`.

Deterministic by seed on one torch thread (the default; `torch.set_num_threads(1)`).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from crowdzoo.config import DEFAULT, MPC_COSTS, Config, MPCCost, mpc_cost
from crowdzoo.envs.hicrowd import SETTINGS, make_hicrowd_env
from crowdzoo.policies.hicrowd import CHECKPOINT_KIND, actor_follow_points, actor_state, build_actor
from crowdzoo.train import common

ALGOS = ("sac", "ppo")
SELECTION = ("best held-out success rate, ties broken by return, over the learning-curve points after the "
             "initial one (latest wins ties); policy_last.pt keeps the final weights")
"""Which weights policy.pt keeps (as `crowdzoo.train.sarl.SELECTION`): the held-out slice is train-split
episodes, never the test set."""


@dataclass
class HiCrowdTrainOptions:
    """Everything a HiCrowd training run depends on (the CLI fills the first block; tests shrink the rest)."""

    algo: str = "sac"
    """"sac" (stable-baselines3, the paper's) or "ppo" (rsl-rl-lib 5)."""
    dataset: str = "synthetic"
    setting: str = "online"
    """"online" (ORCA pedestrians) or "offline" (replayed tracks)."""
    lambda_follow: float | None = None
    """λ_f; default `RewardConfig.lambda_follow`."""
    transitions: int | None = None
    """Training transitions (decisions); default `SACConfig.transitions` (100k)."""
    seed: int = 0
    num_envs: int | None = None
    """Envs stepped together; default 4 (SAC) or 16 (PPO)."""
    out: str | None = None
    eval_episodes: int = 50
    """Held-out train-split episodes per learning-curve point."""
    heldout: str = "spread"
    """How the held-out slice is cut (`crowdzoo.train.common.split_heldout`): "spread" (evenly spaced) or "time"
    (ETH-UCY: the end of each recording's train range, sharing no time step with the training episodes)."""
    eval_points: int = 10
    """Learning-curve points after the initial one (every transitions / eval_points)."""
    data_dir: str | None = None
    backend: str = "kinematic"
    quiet: bool = False
    config: Config = DEFAULT

    hidden: tuple[int, ...] = (128, 128)
    """Hidden layers of the actor and the critic(s). The paper does not give them; 128×128 takes 7.7 ms per SAC
    gradient step on one core against 14 ms for 256×256, which is what brings 100k transitions near 20 minutes."""
    batch_size: int | None = None
    """SAC minibatch; default `SACConfig.batch_size` (256)."""
    learning_starts: int | None = None
    """SAC: random-action transitions before learning; default min(1000, transitions // 10)."""
    buffer_size: int | None = None
    """SAC replay capacity; default the number of transitions."""
    ppo_steps_per_env: int = 32
    """PPO: decisions per env per rollout."""
    ppo_epochs: int = 5
    ppo_minibatches: int = 4
    ppo_learning_rate: float = 3e-4
    ppo_entropy_coef: float = 0.005
    ppo_init_std: float = 1.0
    """PPO: initial std (m) of the Gaussian follow point."""
    ent_coef_init: float = 0.01
    """SAC: initial entropy temperature α, then tuned (lr 1e-3, SB3's target entropy −2). The paper does not give
    it. SB3's default of 1.0 pays far more for entropy than a decision earns (≤ 1 m of progress), and a
    tanh-squashed Gaussian has the most entropy at a pre-tanh mean of 0: the actor first unlearns its goal prior
    and aims at the robot itself (held-out success 0.64 -> 0.24 over the first 10k transitions)."""
    actor_warmup: int = 0
    """SAC: transitions (after the random ones) in which only the critics and α learn and the actor keeps its
    initial weights. With the goal prior the untrained actor is about as good as the MPC baseline, and its first
    updates against a fresh critic lower the held-out success (0.64 -> 0.32 at 10k on synthetic online). A 10k
    warm-up only postponed that dip (0.64 at 10k, 0.44 at 20k, against 0.46 without), so the default is 0."""
    prior: str = "goal"
    """SAC actor prior (`crowdzoo.policies.hicrowd.prior_offset`): "goal" learns a residual on aiming at the goal
    (capped at 4 m), "carrot" on aiming at least 1 m ahead towards it, "plan" on the space-time planner's point
    (`crowdzoo.control.planner`, `PlannerConfig` defaults; the observations carry that point), "none" learns the
    follow point from scratch. PPO always uses "none"."""
    prior_anchor: float = 0.0
    """SAC with a prior: weight (per m²) of an L2 anchor that pulls the deterministic follow point towards the
    prior's point, w · mean ‖f(s) − p(s)‖² over each actor minibatch, added to SAC's actor loss (the critics and α
    are untouched). 0 is plain SAC. A residual policy needs it where the prior is already good: without it the
    actor's first updates, against critics fitted on random follow points, fall far below its prior (ETH-UCY
    online, carrot prior: held-out success 0.68 -> 0.35-0.48 over the first 10k transitions)."""
    cost: MPCCost = MPC_COSTS["paper"]
    """The MPC's safety cost in training (`crowdzoo.config.MPCCost`), recorded in the checkpoint for deployment."""
    torch_threads: int = 1

    def resolved(self) -> "HiCrowdTrainOptions":
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; valid algos are {list(ALGOS)}")
        if self.setting not in SETTINGS:
            raise ValueError(f"unknown setting {self.setting!r}; valid settings are {sorted(SETTINGS)}")
        o = HiCrowdTrainOptions(**{k: getattr(self, k) for k in self.__dataclass_fields__})
        cfg = o.config
        if o.lambda_follow is not None:
            cfg = cfg.replace(reward=cfg.reward.replace(lambda_follow=float(o.lambda_follow)))
        o.config = cfg
        o.lambda_follow = cfg.reward.lambda_follow
        o.transitions = int(o.transitions if o.transitions is not None else cfg.sac.transitions)
        if o.transitions < 1:
            raise ValueError(f"transitions must be ≥ 1, got {o.transitions}")
        o.num_envs = int(o.num_envs or (4 if o.algo == "sac" else 16))
        if o.num_envs < 1:
            raise ValueError(f"num_envs must be ≥ 1, got {o.num_envs}")
        if o.eval_episodes < 1 or o.eval_points < 1:
            raise ValueError("eval_episodes and eval_points must be ≥ 1")
        common.check_heldout_mode(o.heldout)
        o.batch_size = int(o.batch_size or cfg.sac.batch_size)
        o.learning_starts = int(o.learning_starts if o.learning_starts is not None
                                else min(1000, o.transitions // 10))
        o.buffer_size = int(o.buffer_size or max(o.transitions, 1))
        from crowdzoo.policies.hicrowd import PRIORS

        if o.actor_warmup < 0:
            raise ValueError(f"actor_warmup must be ≥ 0, got {o.actor_warmup}")
        o.actor_warmup = min(int(o.actor_warmup), max(0, o.transitions // 5))
        if not (o.ent_coef_init > 0 and math.isfinite(o.ent_coef_init)):
            raise ValueError(f"ent_coef_init must be a positive number, got {o.ent_coef_init}")
        if o.prior not in PRIORS:
            raise ValueError(f"unknown prior {o.prior!r}; valid priors are {list(PRIORS)}")
        if not (o.prior_anchor >= 0 and math.isfinite(o.prior_anchor)):
            raise ValueError(f"prior_anchor must be a number ≥ 0, got {o.prior_anchor}")
        if o.prior_anchor > 0 and (o.algo != "sac" or o.prior == "none"):
            raise ValueError("prior_anchor needs --algo sac and a prior (goal, carrot or plan) to anchor to")
        if o.algo == "ppo":
            o.prior = "none"
        o.out = o.out or f"runs/hicrowd/{o.dataset}_{o.setting}_{o.algo}_seed{o.seed}"
        return o


# ---------------------------------------------------------------------------------------------------- envs


def _envs(o: HiCrowdTrainOptions):
    """(training env on the train split minus the held-out slice, held-out env with one env per episode,
    the training episodes)."""
    from crowdzoo.scenarios import get_episodes

    episodes = get_episodes(o.dataset, "train", data_dir=o.data_dir, config=o.config)
    train_eps, held_out = common.split_heldout(episodes, o.eval_episodes, o.heldout)
    kw = dict(setting=o.setting, cost=o.cost, config=o.config, backend=o.backend,
              max_humans_observed=o.config.world.max_humans_observed, planner=_planner(o))
    env = make_hicrowd_env(o.num_envs, episodes=train_eps, **kw)
    return env, make_hicrowd_env(len(held_out), episodes=held_out, **kw), train_eps


def _planner(o: HiCrowdTrainOptions):
    """The `PlannerConfig` of the "plan" prior (its observations carry the planner's point), else None."""
    if o.prior != "plan":
        return None
    from crowdzoo.control.planner import PlannerConfig

    return PlannerConfig()


def _actor_spec(o: HiCrowdTrainOptions, env, output: str, activation: str) -> dict:
    spec = {"obs_dim": int(env.single_observation_space.shape[0]), "hidden": [int(h) for h in o.hidden],
            "activation": activation, "output": output, "bound": float(env.follow_bound), "prior": o.prior}
    if env.planner is not None:  # the planner whose point the observations carry
        spec["planner"] = env.planner.config.to_dict()
    return spec


def _meta(o: HiCrowdTrainOptions, spec: dict, transitions: int, wall: float) -> dict:
    from crowdzoo import __version__

    return {
        "method": "hicrowd", "algo": o.algo, "dataset": o.dataset, "setting": o.setting,
        "lambda_follow": float(o.lambda_follow), "transitions": int(transitions), "seed": int(o.seed),
        "num_envs": int(o.num_envs), "wall_time_s": float(wall), "actor_spec": spec,
        "prior": o.prior, "mpc_cost": o.cost.to_record(), "max_humans_observed": int(o.config.world.max_humans_observed),
        "crowdzoo_version": __version__,
    }


class _Run:
    """Bookkeeping shared by both algorithms: progress bar, TensorBoard, learning curve, timings."""

    def __init__(self, o: HiCrowdTrainOptions, eval_env):
        self.o = o
        self.out = Path(o.out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.writer = common.tensorboard_writer(self.out / "tb")
        label = f"{o.algo.upper()} λ_f={o.lambda_follow:g}"
        self.curve = common.LearningCurve(label, self.writer)
        self.eval_env = eval_env
        self.bar = common.progress_bar(o.transitions, f"hicrowd {o.algo} {o.dataset}/{o.setting}", disable=o.quiet)
        self.t0 = time.perf_counter()
        self.eval_time = 0.0
        self.every = max(1, math.ceil(o.transitions / o.eval_points))
        self.next_eval = 0
        self.train_episodes = 0
        self.best: dict = {"score": None, "transitions": 0, "state": None}

    def maybe_eval(self, transitions: int, net, spec, force: bool = False) -> None:
        if not force and transitions < self.next_eval:
            return
        t = time.perf_counter()
        res = common.evaluate_heldout(self.eval_env, lambda obs: actor_follow_points(net, spec, obs))
        self.eval_time += time.perf_counter() - t
        self.curve.add(transitions, res, wall_time=time.perf_counter() - self.t0)
        # SELECTION: the latest wins ties; the untrained actor (transitions 0) only until a trained point exists
        score = (res["success_rate"], res["return"]) if transitions > 0 else (-math.inf, -math.inf)
        if self.best["score"] is None or score >= self.best["score"]:
            self.best.update(score=score, transitions=int(transitions), state=actor_state(net))
        self.bar.set_postfix(SR=f"{res['success_rate']:.2f}", ret=f"{res['return']:.2f}")
        while self.next_eval <= transitions:
            self.next_eval += self.every

    def log_episodes(self, transitions: int, episodes: list, infos: dict) -> None:
        final = infos.get("final_info", infos)
        for b, ret, length in episodes:
            self.train_episodes += 1
            self.writer.add_scalar("train/episode_return", ret, transitions)
            self.writer.add_scalar("train/episode_decisions", length, transitions)
            self.writer.add_scalar("train/success", float(final["goal"][b]), transitions)
            self.writer.add_scalar("train/collision", float(final["collision"][b]), transitions)

    def finish(self, net, spec, transitions: int) -> dict:
        self.maybe_eval(transitions, net, spec, force=not self.curve.points or self.curve.points[-1]["transitions"] != transitions)
        self.bar.close()
        wall = time.perf_counter() - self.t0
        o = self.o
        meta = {**_meta(o, spec, transitions, wall), "selection": SELECTION, "selected_at": self.best["transitions"]}
        path = common.save_checkpoint(self.out / "policy.pt", self.best["state"], meta, kind=CHECKPOINT_KIND)
        common.save_checkpoint(self.out / "policy_last.pt", actor_state(net), {**meta, "selected_at": int(transitions)},
                               kind=CHECKPOINT_KIND)
        title = (f"HiCrowd {o.algo.upper()}, {o.dataset} {o.setting}: held-out train episodes ({o.eval_episodes}"
                 + (", time-disjoint)" if o.heldout == "time" else ")"))
        self.curve.save(self.out / "curve.json", self.out / "curve.png", title=title)
        summary = {
            "options": {k: v for k, v in asdict(o).items() if k != "config"},
            "transitions": int(transitions),
            "wall_time_s": wall,
            "eval_time_s": self.eval_time,
            "transitions_per_s": transitions / max(wall - self.eval_time, 1e-9),
            "train_episodes": self.train_episodes,
            "final": self.curve.points[-1],
            "selected_at": self.best["transitions"],
            "checkpoint": str(path),
        }
        (self.out / "train.json").write_text(json.dumps(summary, indent=1, default=str))
        self.writer.close()
        return summary


# ---------------------------------------------------------------------------------------------------- SAC


def _sac_class():
    from stable_baselines3 import SAC
    from stable_baselines3.common.utils import update_learning_rate

    class HiCrowdSAC(SAC):
        """SB3's SAC with one learning rate per optimizer (actor, critic, entropy temperature), as HiCrowd.

        SB3 sets every optimizer to its single `learning_rate` schedule at each update; here each optimizer keeps
        the rate given in `set_learning_rates`.
        """

        optimizer_lrs: dict

        def set_learning_rates(self, actor: float, critic: float, entropy: float) -> None:
            self.optimizer_lrs = {id(self.actor.optimizer): float(actor), id(self.critic.optimizer): float(critic)}
            if self.ent_coef_optimizer is not None:
                self.optimizer_lrs[id(self.ent_coef_optimizer)] = float(entropy)
            for opt in self._optimizers():
                update_learning_rate(opt, self.optimizer_lrs[id(opt)])

        def _optimizers(self) -> list:
            opts = [self.actor.optimizer, self.critic.optimizer]
            return opts + ([self.ent_coef_optimizer] if self.ent_coef_optimizer is not None else [])

        actor_warmup: int = 0
        """No actor updates (learning rate 0) before this many transitions."""

        def _update_learning_rate(self, optimizers) -> None:
            lrs = getattr(self, "optimizer_lrs", {})
            for opt in optimizers if isinstance(optimizers, list) else [optimizers]:
                if opt is self.actor.optimizer and self.num_timesteps < self.actor_warmup:
                    update_learning_rate(opt, 0.0)
                elif id(opt) in lrs:
                    update_learning_rate(opt, lrs[id(opt)])
                else:
                    update_learning_rate(opt, self.lr_schedule(self._current_progress_remaining))
            self.logger.record("train/learning_rate", lrs.get(id(self.actor.optimizer), 0.0))

    return HiCrowdSAC


def _prior_policy_class(spec: dict):
    """SB3's SAC `MlpPolicy` whose actor adds `prior_offset` (spec's prior) to the Gaussian mean before the
    tanh squashing, so the deterministic action is exactly `actor_follow_points` of the same weights."""
    from stable_baselines3.sac.policies import Actor, SACPolicy

    import torch

    from crowdzoo.policies.hicrowd import prior_offset, prior_point

    class PriorActor(Actor):
        anchor_obs = None
        """The observations of the last forward pass that builds a graph (SAC's actor-loss minibatch)."""

        def get_action_dist_params(self, obs):
            mean, log_std, kwargs = super().get_action_dist_params(obs)
            if torch.is_grad_enabled():
                self.anchor_obs = obs
            return mean + prior_offset(obs, spec), log_std, kwargs

        def anchor_loss(self, weight: float):
            """weight · mean ‖f − p‖² of the deterministic follow point f and the prior's p on `anchor_obs` (m²)."""
            obs = self.anchor_obs
            mean, _, _ = super().get_action_dist_params(obs)  # the residual, pre-tanh
            p = prior_point(obs, spec)
            f = spec["bound"] * torch.tanh(mean + prior_offset(obs, spec))
            return weight * ((f - p) ** 2).sum(-1).mean()

    class PriorSACPolicy(SACPolicy):
        def make_actor(self, features_extractor=None):
            kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
            return PriorActor(**kwargs).to(self.device)

    return PriorSACPolicy


def make_sac(o: HiCrowdTrainOptions, env):
    """The SB3 SAC model of options `o` (resolved) on HiCrowd decision env `env`, learning rates per optimizer."""
    sac = o.config.sac
    vec = common.SB3VecEnv(env)
    spec = _actor_spec(o, env, "tanh", "relu")
    model = _sac_class()(
        "MlpPolicy" if o.prior == "none" else _prior_policy_class(spec), vec,
        learning_rate=sac.lr_actor, gamma=sac.gamma, batch_size=o.batch_size, buffer_size=o.buffer_size,
        learning_starts=o.learning_starts, train_freq=1, gradient_steps=o.num_envs,
        ent_coef=f"auto_{float(o.ent_coef_init)!r}",
        policy_kwargs={"net_arch": list(o.hidden)}, seed=o.seed, device="cpu", verbose=0,
    )
    model.set_learning_rates(sac.lr_actor, sac.lr_critic, sac.lr_entropy)
    model.actor_warmup = int(o.learning_starts + o.actor_warmup)
    if o.prior_anchor > 0:
        _anchor(model.actor, float(o.prior_anchor))
    return model


def _anchor(actor, weight: float) -> None:
    """Add `PriorActor.anchor_loss` to SAC's actor gradient: SB3 calls the actor optimizer's step right after
    backpropagating its actor loss, so the anchor's gradient is accumulated there, on the same minibatch, and
    both are applied in one Adam step."""
    opt = actor.optimizer
    step = opt.step

    def anchored_step(*args, **kwargs):
        if actor.anchor_obs is not None:
            actor.anchor_loss(weight).backward()
            actor.anchor_obs = None
        return step(*args, **kwargs)

    opt.step = anchored_step


def sac_actor(model, spec: dict):
    """The deterministic SAC actor as a `build_actor` network: tanh(μ(latent_π(obs))) · r_obs."""
    a = model.actor
    linears = [m for m in a.latent_pi if hasattr(m, "weight")] + [a.mu]
    net = build_actor(spec)
    own = [m for m in net if hasattr(m, "weight")]
    if len(own) != len(linears):
        raise ValueError(f"SAC actor has {len(linears)} linear layers, the spec {len(own)}")
    import torch

    with torch.no_grad():
        for dst, src in zip(own, linears):
            dst.weight.copy_(src.weight)
            dst.bias.copy_(src.bias)
    return net


def train_sac(o: HiCrowdTrainOptions) -> dict:
    from stable_baselines3.common.callbacks import BaseCallback

    env, eval_env, _ = _envs(o)
    model = make_sac(o, env)
    spec = _actor_spec(o, env, "tanh", "relu")
    lo, hi = env.single_action_space.low, env.single_action_space.high
    if not (np.allclose(lo, -spec["bound"]) and np.allclose(hi, spec["bound"])):
        raise ValueError("the follow-point box must be symmetric for the tanh actor")
    run = _Run(o, eval_env)

    class Callback(BaseCallback):
        def _on_training_start(self) -> None:
            run.maybe_eval(0, sac_actor(model, spec), spec, force=True)

        def _on_step(self) -> bool:
            n = int(self.num_timesteps)
            run.bar.update(n - run.bar.n)
            infos = self.locals["infos"]
            dones = self.locals["dones"]
            eps = [(b, infos[b]["episode"]["r"], infos[b]["episode"]["l"]) for b in np.flatnonzero(dones)]
            for b, ret, length in eps:
                run.train_episodes += 1
                run.writer.add_scalar("train/episode_return", ret, n)
                run.writer.add_scalar("train/success", float(infos[b].get("goal", 0)), n)
                run.writer.add_scalar("train/collision", float(infos[b].get("collision", 0)), n)
            if n >= run.next_eval and n < o.transitions:
                run.maybe_eval(n, sac_actor(model, spec), spec)
            return True

    model.learn(total_timesteps=o.transitions, callback=Callback(), progress_bar=False)
    return run.finish(sac_actor(model, spec), spec, int(model.num_timesteps))


# ---------------------------------------------------------------------------------------------------- PPO


def ppo_config(o: HiCrowdTrainOptions) -> dict:
    """The rsl-rl 5 `OnPolicyRunner` configuration of options `o` (resolved)."""
    return {
        "num_steps_per_env": int(o.ppo_steps_per_env),
        "save_interval": 10**9,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "check_for_nan": True,
        "algorithm": {
            "class_name": "PPO", "num_learning_epochs": int(o.ppo_epochs), "num_mini_batches": int(o.ppo_minibatches),
            "clip_param": 0.2, "gamma": float(o.config.sac.gamma), "lam": 0.95, "value_loss_coef": 1.0,
            "entropy_coef": float(o.ppo_entropy_coef), "learning_rate": float(o.ppo_learning_rate),
            "max_grad_norm": 1.0, "schedule": "adaptive", "desired_kl": 0.01,
        },
        "actor": {
            "class_name": "MLPModel", "hidden_dims": list(o.hidden), "activation": "elu", "obs_normalization": False,
            "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": float(o.ppo_init_std)},
        },
        "critic": {"class_name": "MLPModel", "hidden_dims": list(o.hidden), "activation": "elu",
                   "obs_normalization": False},
    }


def ppo_actor(runner, spec: dict):
    """The PPO actor's mean (rsl-rl `MLPModel.mlp`) as a `build_actor` network (clipped to the square)."""
    mlp = runner.alg.get_policy().mlp
    state = {f"net.{k}": v for k, v in mlp.state_dict().items()}
    return build_actor(spec, state)


def train_ppo(o: HiCrowdTrainOptions) -> dict:
    from rsl_rl.runners import OnPolicyRunner

    from crowdzoo.envs.rsl_rl import RslRlVecEnv

    env, eval_env, train_eps = _envs(o)
    spec = _actor_spec(o, env, "clip", "elu")
    longest = max(train_eps[i].max_steps for i in range(min(len(train_eps), 64)))  # a sample suffices
    venv = RslRlVecEnv(env, max_episode_length=math.ceil(longest / o.config.mpc.steps_per_decision))
    venv.seed(o.seed)
    with contextlib.redirect_stdout(io.StringIO()):
        runner = OnPolicyRunner(venv, ppo_config(o), log_dir=None, device="cpu")
    run = _Run(o, eval_env)
    losses: dict = {}
    update = runner.alg.update

    def logged_update():
        d = update()
        losses.clear()
        losses.update(d)
        return d

    runner.alg.update = logged_update
    tracker = common.EpisodeTracker(env.num_envs)
    env_step = env.step

    stepped = [0]  # transitions so far (the progress bar does not count when --quiet disables it)

    def recorded_step(actions):  # training-episode statistics for TensorBoard
        out = env_step(actions)
        stepped[0] += env.num_envs
        run.log_episodes(stepped[0], tracker.update(out[1], out[2] | out[3]), out[4])
        return out

    env.step = recorded_step
    per_iter = o.ppo_steps_per_env * env.num_envs
    iters = max(1, math.ceil(o.transitions / per_iter))
    run.maybe_eval(0, ppo_actor(runner, spec), spec, force=True)
    done = 0
    for _ in range(iters):
        runner.learn(1)
        done += per_iter
        run.bar.update(min(done, o.transitions) - run.bar.n)
        for k, v in losses.items():
            run.writer.add_scalar(f"loss/{k}", v, done)
        run.writer.add_scalar("policy/action_std", float(runner.alg.get_policy().output_std.detach().mean()), done)
        if done < o.transitions:
            run.maybe_eval(done, ppo_actor(runner, spec), spec)
    return run.finish(ppo_actor(runner, spec), spec, done)


# ---------------------------------------------------------------------------------------------------- entry


def train(o: HiCrowdTrainOptions) -> dict:
    """Run one training (options resolved here) and return its summary (train.json's content)."""
    o = o.resolved()
    common.torch_threads(o.torch_threads)
    common.seed_everything(o.seed)
    return train_sac(o) if o.algo == "sac" else train_ppo(o)


def options_from_args(args) -> HiCrowdTrainOptions:
    """`crowdzoo train hicrowd` arguments -> options (None = the default)."""
    o = HiCrowdTrainOptions(
        algo=args.algo or "sac", dataset=args.dataset, setting=args.setting, lambda_follow=args.lambda_f,
        transitions=args.transitions, seed=int(args.seed or 0), num_envs=args.num_envs, out=args.out,
        data_dir=getattr(args, "data_dir", None), backend=getattr(args, "backend", None) or "kinematic",
        quiet=bool(getattr(args, "quiet", False)),
    )
    if getattr(args, "eval_episodes", None) is not None:
        o.eval_episodes = int(args.eval_episodes)
    if getattr(args, "heldout", None) is not None:
        o.heldout = args.heldout
    if getattr(args, "prior", None) is not None:
        if o.algo != "sac":
            raise ValueError(f"--prior applies to SAC only; PPO learns the follow point from scratch (got --algo {o.algo})")
        o.prior = args.prior
    if getattr(args, "prior_anchor", None) is not None:
        o.prior_anchor = float(args.prior_anchor)
    if getattr(args, "mpc_cost", None) is not None:  # the CLI resolves --cost and its field flags to an MPCCost
        o.cost = mpc_cost(args.mpc_cost)
    return o


def main(args) -> int:
    summary = train(options_from_args(args))
    final = summary["final"]
    print(f"hicrowd {summary['options']['algo']}: {summary['transitions']} transitions in "
          f"{summary['wall_time_s']:.0f} s ({summary['transitions_per_s']:.1f}/s without evaluation); held-out "
          f"success {final['success_rate']:.2f}, return {final['return']:.2f}")
    print(f"policy.pt keeps the weights at {summary['selected_at']} transitions (best held-out point)")
    print(f"wrote {summary['checkpoint']} (+ policy_last.pt, curve.png, curve.json, train.json, tb/ in {Path(summary['checkpoint']).parent})")
    o = summary["options"]
    print(f"to make it the default: cp {summary['checkpoint']} policies/hicrowd/{o['dataset']}_{o['setting']}.pt")
    return 0

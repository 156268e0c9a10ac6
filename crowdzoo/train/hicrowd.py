"""Train HiCrowd's follow-point policy: SAC (stable-baselines3, the paper's) or PPO (rsl-rl-lib 5).

    crowdzoo train hicrowd --algo sac|ppo --dataset synthetic|eth_ucy --setting offline|online
        [--lambda-f X] [--transitions N] [--seed S] [--num-envs B] [--out DIR] [--eval-episodes E]
        [--prior goal|carrot|plan|none] [--prior-anchor W] [--cost paper|nearest|margin|lookahead]
        [--safety all|nearest] [--safety-weight W] [--margin M] [--margin-weight K] [--lookahead S]
        [--lookahead-weight W]

A transition is one high-level decision (`crowdzoo.envs.hicrowd.HiCrowdDecisionEnv`: a follow point, then 10
MPC control steps). SAC uses HiCrowd's settings (`SACConfig`: γ 0.99, batch 256, learning rates 3e-4 actor,
1e-3 critic, 1e-3 entropy temperature, 100k transitions) and one gradient step per transition.

Everything around the learner is the trainer scaffold's (`crowdzoo.train.scaffold.TrainRun`): training on the
whole train split, the curve (the deployable `HiCrowdPolicy` of the current actor, run on `--eval-episodes`
evenly spaced episodes of the val split through `crowdzoo.eval.runner.evaluate`), the kept point
(`crowdzoo.train.scaffold.SELECTION`), the run folder ``runs/hicrowd/<dataset>_<setting>_<time>/`` and its
model card. The libraries' own extension
points carry the rest: SAC is `HiCrowdSAC` (an SB3 `SAC` subclass) with an SB3 callback (`_CurveCallback`) and
SB3's TensorBoard logger (``tb/sac_1``); PPO is rsl-rl's runner with the scaffold's logger
(`crowdzoo.train.ppo`).

Deterministic by seed on one torch thread (the default; `torch.set_num_threads(1)`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from crowdzoo.config import DEFAULT, FOLLOW_HOLDS, MPC_COSTS, Config, MPCCost, mpc_cost
from crowdzoo.envs.hicrowd import SETTINGS, make_hicrowd_env
from crowdzoo.policies.hicrowd import CHECKPOINT_KIND, HiCrowdPolicy, actor_state, build_actor
from crowdzoo.train import scaffold

ALGOS = ("sac", "ppo")

RECIPES: dict[str, dict] = {
    "recommended": {"prior": "plan", "prior_anchor": 1.0, "cost": "lookahead", "hold": "point"},
    "paper": {"prior": "goal", "prior_anchor": 0.0, "cost": "paper", "hold": "point"},
}
"""Named HiCrowd recipes (``crowdzoo train hicrowd --recipe NAME``; single flags override their fields).
``recommended``: the best recipe on the validation split, the residual on the space-time plan prior anchored to it
(w = 1 per m²) over the lookahead MPC cost (`docs/results.md`, "Selection"). ``paper``: HiCrowd's own equations,
a residual on the goal prior over the paper's J_safe. PPO learns the follow point from scratch (prior "none", no
anchor) under either; the recipe's cost applies to both algorithms."""


@dataclass
class HiCrowdTrainOptions:
    """Everything a HiCrowd training run depends on (the CLI fills the first block; tests shrink the rest).

    Where a default departs from the paper or was chosen by a sweep, `docs/experiments.md` ("Training recipes")
    gives the runs behind it.
    """

    algo: str = "sac"
    """"sac" (stable-baselines3, the paper's) or "ppo" (rsl-rl-lib 5)."""
    dataset: str = "synthetic"
    setting: str = "online"
    """"online" (ORCA pedestrians) or "offline" (replayed tracks)."""
    lambda_follow: float | None = None
    """λ_f; default `RewardConfig.lambda_follow`."""
    transitions: int | None = None
    """Training transitions (decisions), a multiple of the collection unit (`unit`); default
    `SACConfig.transitions` (100k), rounded to whole PPO updates for PPO."""
    seed: int = 0
    num_envs: int | None = None
    """Envs stepped together; default 4 (SAC) or 16 (PPO)."""
    out: str | None = None
    """The run folder; default runs/hicrowd/<dataset>_<setting>_<YYYYmmdd-HHMMSS> (`scaffold.run_folder`)."""
    eval_episodes: int = 100
    """Validation episodes per curve point, evenly spaced in the val split (`crowdzoo.train.common.evenly_spaced`);
    100 of the 476-500 val episodes tell a 0.99 point from a 0.95 one, at about 3 s a point."""
    eval_points: int = 10
    """Curve points after the start (every transitions / eval_points, and at the end)."""
    data_dir: str | None = None
    backend: str = "kinematic"
    quiet: bool = False
    config: Config = DEFAULT
    recipe: str = "recommended"
    """The named recipe (`RECIPES`) that gives `prior`, `prior_anchor` and `cost` where they are None."""

    hidden: tuple[int, ...] = (128, 128)
    """Hidden layers of the actor and the critic(s) (the paper gives none; 128×128 for CPU speed)."""
    batch_size: int | None = None
    """SAC minibatch; default `SACConfig.batch_size` (256)."""
    learning_starts: int | None = None
    """SAC: random-action transitions before the first gradient step; default min(1000, transitions // 10)."""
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
    """SAC: initial entropy temperature α, then tuned (lr 1e-3, SB3's target entropy −2). Small, because SB3's
    default of 1.0 pays more for entropy than a decision earns and pulls the actor off its prior."""
    actor_warmup: int = 0
    """SAC: transitions after the random ones in which the actor's learning rate is 0 while the critics and α
    learn (at most transitions // 5)."""
    prior: str | None = None
    """SAC actor prior (default: the recipe's) (`crowdzoo.policies.hicrowd.prior_offset`): the actor learns a residual on aiming at the goal
    ("goal", capped at 4 m), at least 1 m ahead towards it ("carrot"), at the space-time planner's point ("plan",
    `PlannerConfig` defaults; the observations carry that point), or the follow point from scratch ("none"). PPO
    always uses "none"."""
    prior_anchor: float | None = None
    """SAC with a prior (default: the recipe's): weight w (per m²) of an L2 anchor w · mean ‖f(s) − p(s)‖² between the deterministic follow
    point and the prior's, added to SAC's actor loss on each actor minibatch (the critics and α are untouched);
    0 is plain SAC. It keeps a good prior from being unlearned against critics fitted on random follow points."""
    hold: str | None = None
    """What a decision holds for its control steps (`crowdzoo.config.FOLLOW_HOLDS`; default: the recipe's): the
    follow point ("point") or, with the plan prior, its offset from the prior replanned every step ("residual")."""
    cost: MPCCost | None = None
    """The MPC's safety cost in training (`crowdzoo.config.MPCCost`; default: the recipe's), recorded in the
    checkpoint for deployment."""
    torch_threads: int = 1

    def unit(self) -> tuple[int, str]:
        """(transitions collected at once, in words): B envs (SAC) or B envs × S steps (one PPO update)."""
        if self.algo == "ppo":
            return self.num_envs * self.ppo_steps_per_env, (f"{self.num_envs} envs × {self.ppo_steps_per_env} "
                                                            "decisions per PPO update")
        return self.num_envs, f"{self.num_envs} envs stepped together"

    def resolved(self) -> "HiCrowdTrainOptions":
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; valid algos are {list(ALGOS)}")
        if self.setting not in SETTINGS:
            raise ValueError(f"unknown setting {self.setting!r}; valid settings are {sorted(SETTINGS)}")
        o = HiCrowdTrainOptions(**{k: getattr(self, k) for k in self.__dataclass_fields__})
        if o.recipe not in RECIPES:
            raise ValueError(f"unknown recipe {o.recipe!r}; valid recipes are {sorted(RECIPES)}")
        recipe = RECIPES[o.recipe]
        if o.algo == "ppo":  # PPO learns the follow point from scratch: the recipe's prior and anchor do not apply
            recipe = {**recipe, "prior": "none", "prior_anchor": 0.0}
        o.prior = recipe["prior"] if o.prior is None else o.prior
        if o.prior_anchor is None:  # the recipe's anchor, where there is a prior to anchor to
            o.prior_anchor = 0.0 if o.prior == "none" else recipe["prior_anchor"]
        o.prior_anchor = float(o.prior_anchor)
        o.cost = mpc_cost(recipe["cost"] if o.cost is None else o.cost)
        o.hold = recipe["hold"] if o.hold is None else o.hold
        cfg = o.config
        if o.lambda_follow is not None:
            cfg = cfg.replace(reward=cfg.reward.replace(lambda_follow=float(o.lambda_follow)))
        o.config = cfg
        o.lambda_follow = cfg.reward.lambda_follow
        o.num_envs = int(o.num_envs or (4 if o.algo == "sac" else 16))
        if o.num_envs < 1:
            raise ValueError(f"num_envs must be ≥ 1, got {o.num_envs}")
        unit, unit_text = o.unit()
        o.transitions = (scaffold.whole_units(cfg.sac.transitions, unit) if o.transitions is None
                         else scaffold.check_budget(o.transitions, unit, unit_text))
        if o.eval_episodes < 1 or o.eval_points < 1:
            raise ValueError("eval_episodes and eval_points must be ≥ 1")
        o.batch_size = int(o.batch_size or cfg.sac.batch_size)
        o.learning_starts = int(o.learning_starts if o.learning_starts is not None
                                else min(1000, o.transitions // 10))
        o.buffer_size = int(o.buffer_size or max(o.transitions, 1))
        from crowdzoo.policies.hicrowd import PRIORS

        if o.actor_warmup < 0:
            raise ValueError(f"actor_warmup must be ≥ 0, got {o.actor_warmup}")
        o.actor_warmup = min(int(o.actor_warmup), max(0, o.transitions // 5))
        if o.algo == "sac" and not (o.transitions > o.learning_starts
                                    and o.transitions >= o.learning_starts + o.actor_warmup):
            raise ValueError(f"SAC would take no actor gradient step in {o.transitions} transitions (learning starts "
                             f"after {o.learning_starts}, the actor after {o.learning_starts + o.actor_warmup}); "
                             "train for more transitions")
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
        if o.hold not in FOLLOW_HOLDS:
            raise ValueError(f"unknown hold {o.hold!r}; valid holds are {list(FOLLOW_HOLDS)}")
        if o.hold == "residual" and o.prior != "plan":
            raise ValueError("hold 'residual' holds the offset from the plan prior: it needs --algo sac --prior plan")
        return o


# ---------------------------------------------------------------------------------------------------- the command


def cost_flags(record, default: str = "paper") -> list[tuple[str, object]]:
    """The ``crowdzoo train hicrowd`` flags of an MPC cost: a recorded ``{"preset": name or None, **fields}``
    (`MPCCost.to_record`), an older checkpoint's bare fields (``mpc_options``), an `MPCCost` or None. A named
    preset is ``--cost NAME`` (nothing for `default`, the preset the command would use anyway); an unnamed cost
    is ``--cost`` of the preset it differs least from plus one flag per differing field."""
    cost = mpc_cost(record or None)
    name = cost.preset
    if name is not None:
        return [] if name == default else [("--cost", name)]
    mine = cost.to_dict()

    def differing(preset: str) -> list[str]:
        ref = MPC_COSTS[preset].to_dict()
        return [k for k in mine if mine[k] != ref[k]]

    nearest = min(MPC_COSTS, key=lambda k: len(differing(k)))  # the first preset wins ties
    flags: list[tuple[str, object]] = [] if nearest == default else [("--cost", nearest)]
    return flags + [(f"--{k.replace('_', '-')}", mine[k] if isinstance(mine[k], str) else float(mine[k]))
                    for k in differing(nearest)]


CLI_FIELDS = ("algo", "dataset", "setting", "lambda_follow", "transitions", "seed", "num_envs", "out",
              "eval_episodes", "data_dir", "backend", "quiet", "recipe", "prior", "prior_anchor", "hold", "cost")
"""`HiCrowdTrainOptions` fields the command line sets; the others are set in code only."""


def command_line(raw: HiCrowdTrainOptions, o: HiCrowdTrainOptions) -> str:
    """The ``crowdzoo train hicrowd ...`` line of options `raw` (as given) and `o` (resolved): the dataset and
    setting, then only the flags whose values differ from the defaults, so the recommended recipe's line is
    ``crowdzoo train hicrowd --dataset D --setting S [--seed K]``."""
    d = HiCrowdTrainOptions()
    base = HiCrowdTrainOptions(algo=o.algo, recipe=o.recipe).resolved()  # what the recipe alone gives
    flags: list[tuple[str, object]] = []
    if o.algo != d.algo:
        flags.append(("--algo", o.algo))
    flags += [("--dataset", o.dataset), ("--setting", o.setting)]
    if raw.transitions is not None and o.transitions != d.resolved().transitions:
        flags.append(("--transitions", o.transitions))
    if o.seed != d.seed:
        flags.append(("--seed", o.seed))
    if o.recipe != d.recipe:
        flags.append(("--recipe", o.recipe))
    if raw.num_envs is not None:
        flags.append(("--num-envs", o.num_envs))
    if o.eval_episodes != d.eval_episodes:
        flags.append(("--eval-episodes", o.eval_episodes))
    if o.lambda_follow != DEFAULT.reward.lambda_follow:
        flags.append(("--lambda-f", float(o.lambda_follow)))
    if o.algo == "sac" and o.prior != base.prior:
        flags.append(("--prior", o.prior))
    if o.prior_anchor != base.prior_anchor:
        flags.append(("--prior-anchor", float(o.prior_anchor)))
    if o.hold != base.hold:
        flags.append(("--hold", o.hold))
    flags += cost_flags(o.cost, default=base.cost.preset or "paper")
    if o.data_dir is not None:
        flags.append(("--data-dir", str(o.data_dir)))
    if o.backend != d.backend:
        flags.append(("--backend", o.backend))
    return scaffold.command_line("hicrowd", flags)


def code_only(raw: HiCrowdTrainOptions) -> list[str]:
    """The options `raw` sets away from their defaults that no command-line flag sets ("hidden=(16, 16)", ...)."""
    d = HiCrowdTrainOptions()
    out = [f"{f.name}={getattr(raw, f.name)!r}" for f in fields(raw)
           if f.name not in CLI_FIELDS and f.name != "config" and getattr(raw, f.name) != getattr(d, f.name)]
    if raw.config.replace(reward=raw.config.reward.replace(lambda_follow=DEFAULT.reward.lambda_follow)) != DEFAULT:
        out.append("config≠DEFAULT")
    return out


# ---------------------------------------------------------------------------------------------------- the card


def _algorithm(opts: dict) -> str:
    hidden = "×".join(str(h) for h in opts["hidden"])
    if opts["algo"] == "ppo":
        return (f"PPO (rsl-rl-lib 5 `OnPolicyRunner`): {opts['num_envs']} envs × {opts['ppo_steps_per_env']} "
                f"decisions per update, {opts['ppo_epochs']} epochs × {opts['ppo_minibatches']} minibatches, "
                f"lr {opts['ppo_learning_rate']:g}, entropy {opts['ppo_entropy_coef']:g}, initial std "
                f"{opts['ppo_init_std']:g}, {hidden} ELU MLPs")
    warm = f", then {opts['actor_warmup']} with the actor frozen" if opts.get("actor_warmup") else ""
    return (f"SAC (stable-baselines3), `HiCrowdSAC`: γ 0.99, batch {opts['batch_size']}, lr 3e-4 actor / 1e-3 "
            f"critic / 1e-3 entropy, initial α {opts.get('ent_coef_init', 0.01):g}, one gradient step per "
            f"transition, {opts['num_envs']} envs, {hidden} ReLU MLPs, {opts['learning_starts']} random transitions "
            f"first{warm}")


def _prior(opts: dict) -> str:
    if opts.get("prior") == "goal":
        return ("residual on the goal prior (`prior: goal`): follow point = 5 m · tanh(net(obs) + atanh(p/5)), p the "
                "goal capped at 4 m; the untrained actor aims where the MPC baseline does")
    if opts.get("prior") == "carrot":
        return ("residual on the carrot prior (`prior: carrot`): follow point = 5 m · tanh(net(obs) + atanh(p/5)), p "
                "towards the goal at its distance clipped to [1, 4] m; the untrained actor aims the MPC 1 m ahead "
                "near the goal, so that it drives through the goal instead of hovering outside its radius")
    if opts.get("prior") == "plan":
        from crowdzoo.control.planner import PlannerConfig

        c = PlannerConfig()
        return ("residual on the space-time plan prior (`prior: plan`): follow point = 5 m · tanh(net(obs) + "
                f"atanh(p/5)), p where `SpaceTimePlanner` (`crowdzoo/control/planner.py`: {c.horizon:g} s ahead in "
                f"{c.step:g} s steps on {c.cell * 100:g} cm cells, clearance {c.clearance:g} m + {c.growth:g} m/s · t "
                f"from each observed pedestrian's constant-velocity prediction) has the robot after {c.follow_time:g} s, "
                "the carrot where the goal is closer than that or no position stays clear; the observation carries p "
                "in two more entries, and the deployed policy computes it itself once per decision")
    return "the network's output clipped to the ±5 m square (`prior: none`): it starts from no knowledge of the goal"


def _actor(opts: dict) -> str:
    text = _prior(opts)
    w = float(opts.get("prior_anchor") or 0.0)
    if w > 0:
        text += (f"; anchored to the prior (`--prior-anchor {w:g}`): SAC's actor loss gains "
                 f"{w:g} · mean ‖f − p‖² (m²) over each minibatch")
    if opts.get("hold") == "residual":
        text += ("; the residual f − p is held for the decision (`--hold residual`) while p is planned again "
                 "before every control step")
    return text


def _mpc(record) -> str:
    """The card's MPC line for a cost record (`MPCCost.to_record`), older bare fields (``mpc_options``) or None."""
    c = mpc_cost(record or None)
    name = f"the `{c.preset}` cost" if c.preset else "an unnamed cost"
    flags = " ".join(f"{f} {v:g}" if isinstance(v, float) else f"{f} {v}" for f, v in cost_flags(c)) or "default"
    who = "the nearest pedestrian" if c.safety == "nearest" else "each observed pedestrian"
    text = f"{name} (`crowdzoo.config.MPCCost`, flags: {flags}; recorded in the checkpoint): per step {who} costs "
    text += f"{c.safety_weight:g}·exp(d_c − d)"
    if c.margin > 0 and c.margin_weight > 0:
        text += f" + {c.margin_weight:g}·max(0, {c.margin:g} m − d)"
    if c.lookahead > 0:
        whose = "the worst pedestrian's" if c.safety == "nearest" else "each pedestrian's"
        text += (f"; each plan is also charged, as one more horizon step (weight {c.lookahead_weight:g}), for that "
                 f"term at {whose} closest approach over the {c.lookahead:g} s after the horizon, the robot going on "
                 "straight at its last speed")
    return text


def card_rows(opts: dict) -> list[tuple[str, str]]:
    """The HiCrowd lines of a run's model card, from its recorded options (train.json's ``options``; older runs'
    ``mpc_options`` in place of ``cost`` are read too)."""
    cost = opts.get("cost", opts.get("mpc_cost", opts.get("mpc_options")))
    return [
        ("algorithm", _algorithm(opts)),
        ("actor", _actor(opts)),
        ("MPC", _mpc(cost)),
        ("reward", "r_goal (+10 on arrival, −10 on a collision, which ends the episode) + 1·r_dist (m of progress) "
                   "+ λ_f·r_follow (seconds spent following a goal-compatible flow), each summed over the 10 control "
                   f"steps of a decision (`RewardConfig`); λ_f = {opts['lambda_follow']:g}"),
        ("action", "a follow point in the robot frame, in the square ±r_obs = ±5 m, held fixed in the world for 10 "
                   "control steps of the sampling MPC"),
    ]


# ---------------------------------------------------------------------------------------------------- envs, meta


def _planner(o: HiCrowdTrainOptions):
    """The `PlannerConfig` of the "plan" prior (its observations carry the planner's point), else None."""
    if o.prior != "plan":
        return None
    from crowdzoo.control.planner import PlannerConfig

    return PlannerConfig()


def _train_env(o: HiCrowdTrainOptions, episodes):
    """The decision env of the training episodes."""
    return make_hicrowd_env(o.num_envs, episodes=episodes, setting=o.setting, cost=o.cost, config=o.config,
                            backend=o.backend, max_humans_observed=o.config.world.max_humans_observed,
                            planner=_planner(o), hold=o.hold)


def _actor_spec(o: HiCrowdTrainOptions, env, output: str, activation: str) -> dict:
    spec = {"obs_dim": int(env.single_observation_space.shape[0]), "hidden": [int(h) for h in o.hidden],
            "activation": activation, "output": output, "bound": float(env.follow_bound), "prior": o.prior,
            "hold": env.hold}
    if env.planner is not None:  # the planner whose point the observations carry
        spec["planner"] = env.planner.config.to_dict()
    return spec


def _options_record(o: HiCrowdTrainOptions) -> dict:
    d = {k: v for k, v in asdict(o).items() if k not in ("config", "cost")}
    d["hidden"] = list(o.hidden)
    d["cost"] = o.cost.to_record()
    return d


def _meta(o: HiCrowdTrainOptions, spec: dict) -> dict:
    """The checkpoint metadata HiCrowdPolicy reads (the scaffold adds the run's)."""
    return {"algo": o.algo, "lambda_follow": float(o.lambda_follow), "num_envs": int(o.num_envs),
            "actor_spec": spec, "prior": o.prior, "mpc_cost": o.cost.to_record(),
            "max_humans_observed": int(o.config.world.max_humans_observed)}


def _run(raw: HiCrowdTrainOptions, o: HiCrowdTrainOptions, episodes=None,
         val_episodes=None) -> tuple[scaffold.TrainRun, list[str]]:
    """The scaffold of a run, and the options set in code only (`code_only`)."""
    unit, unit_text = o.unit()
    extra = code_only(raw)
    return scaffold.TrainRun(
        "hicrowd", dataset=o.dataset, setting=o.setting, transitions=o.transitions, unit=unit, unit_text=unit_text,
        seed=o.seed, eval_episodes=o.eval_episodes, eval_points=o.eval_points, out=o.out,
        data_dir=o.data_dir, config=o.config, quiet=o.quiet, command=command_line(raw, o), backend=o.backend,
        label=f"HiCrowd {o.algo.upper()}", options=_options_record(o), episodes=episodes,
        val_episodes=val_episodes,
        torch_threads=o.torch_threads,
    ), extra


def _deploy(o: HiCrowdTrainOptions, spec: dict, net_fn):
    """A zero-argument builder of the deployable `HiCrowdPolicy` of the current weights (`net_fn()`)."""
    return lambda: HiCrowdPolicy(actor=net_fn(), actor_spec=spec, config=o.config, cost=o.cost)


def _finish(run: scaffold.TrainRun, o: HiCrowdTrainOptions, spec: dict, net_fn, steps: int, extra: list[str]) -> dict:
    notes = ([f"Options set in code, which the command line does not set (`HiCrowdTrainOptions`): {', '.join(extra)}."]
             if extra else [])
    return run.finish(actor_state(net_fn()), kind=CHECKPOINT_KIND, meta=_meta(o, spec),
                      rows=card_rows(_options_record(o)), final=(_deploy(o, spec, net_fn), steps), notes=notes)


# ---------------------------------------------------------------------------------------------------- SAC

_SAC_CLASS = None


def _sac_class():
    global _SAC_CLASS
    if _SAC_CLASS is not None:
        return _SAC_CLASS
    from stable_baselines3 import SAC
    from stable_baselines3.common.utils import update_learning_rate

    class HiCrowdSAC(SAC):
        """SB3's SAC with HiCrowd's learning rate per optimizer, an optional actor warm-up and prior anchor.

        Args (besides SAC's): learning_rates (actor, critic, entropy temperature); actor_warmup: the actor's
        learning rate is 0 before this many transitions; prior_anchor: weight of `PriorActor.anchor_loss`.

        The overrides are SB3's designed ones: `_setup_model` (after SAC's own: set the rates, register the
        anchor), `_update_learning_rate` (SB3 would set every optimizer to one schedule at each update) and
        `train` (SAC's gradient steps, then count the actor's). The anchor is a torch step pre-hook on the
        actor's optimizer: SB3 calls that optimizer's `step` right after backpropagating SAC's actor loss, so the
        hook adds the anchor's gradient on the same minibatch and both are applied in one Adam step.
        """

        def __init__(self, *args, learning_rates: tuple[float, float, float], actor_warmup: int = 0,
                     prior_anchor: float = 0.0, **kwargs):
            self.learning_rates = tuple(float(x) for x in learning_rates)
            self.actor_warmup = int(actor_warmup)
            self.prior_anchor = float(prior_anchor)
            self.actor_gradient_steps = 0
            """Gradient steps that changed the actor (after learning starts and the warm-up)."""
            super().__init__(*args, **kwargs)

        def _setup_model(self) -> None:
            super()._setup_model()
            for opt in self._optimizers():
                update_learning_rate(opt, self._rate(opt, nominal=True))
            if self.prior_anchor > 0:
                self.actor.optimizer.register_step_pre_hook(self._add_anchor_gradient)

        def _optimizers(self) -> list:
            opts = [self.actor.optimizer, self.critic.optimizer]
            return opts + ([self.ent_coef_optimizer] if self.ent_coef_optimizer is not None else [])

        def _rate(self, opt, nominal: bool = False) -> float:
            """The learning rate of optimizer `opt` now (the actor's is 0 in its warm-up unless `nominal`)."""
            actor, critic, entropy = self.learning_rates
            if opt is self.actor.optimizer:
                return 0.0 if self.num_timesteps < self.actor_warmup and not nominal else actor
            return critic if opt is self.critic.optimizer else entropy

        def _update_learning_rate(self, optimizers) -> None:
            for opt in optimizers if isinstance(optimizers, list) else [optimizers]:
                update_learning_rate(opt, self._rate(opt))
            self.logger.record("train/learning_rate", self._rate(self.actor.optimizer))

        def _add_anchor_gradient(self, optimizer, args, kwargs) -> None:
            obs = self.actor.anchor_obs
            if obs is not None:
                self.actor.anchor_loss(self.prior_anchor).backward()
                self.actor.anchor_obs = None

        def train(self, gradient_steps: int, batch_size: int = 64) -> None:
            super().train(gradient_steps, batch_size)
            if self._rate(self.actor.optimizer) > 0:
                self.actor_gradient_steps += int(gradient_steps)

    _SAC_CLASS = HiCrowdSAC
    return HiCrowdSAC


def _prior_policy_class(spec: dict):
    """SB3's SAC `MlpPolicy` whose actor adds `prior_offset` (spec's prior) to the Gaussian mean before the
    tanh squashing, so the deterministic action is exactly `actor_follow_points` of the same weights."""
    import torch
    from stable_baselines3.sac.policies import Actor, SACPolicy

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


def make_sac(o: HiCrowdTrainOptions, env, tensorboard_log: str | None = None):
    """The SB3 SAC model (`HiCrowdSAC`) of options `o` (resolved) on HiCrowd decision env `env`; SB3's logger
    writes to `tensorboard_log` when given."""
    from crowdzoo.train.common import SB3VecEnv

    sac = o.config.sac
    spec = _actor_spec(o, env, "tanh", "relu")
    return _sac_class()(
        "MlpPolicy" if o.prior == "none" else _prior_policy_class(spec), SB3VecEnv(env),
        learning_rates=(sac.lr_actor, sac.lr_critic, sac.lr_entropy),
        actor_warmup=int(o.learning_starts + o.actor_warmup), prior_anchor=float(o.prior_anchor),
        learning_rate=sac.lr_actor, gamma=sac.gamma, batch_size=o.batch_size, buffer_size=o.buffer_size,
        learning_starts=o.learning_starts, train_freq=1, gradient_steps=o.num_envs,
        ent_coef=f"auto_{float(o.ent_coef_init)!r}", policy_kwargs={"net_arch": list(o.hidden)}, seed=o.seed,
        device="cpu", verbose=0, tensorboard_log=tensorboard_log,
    )


def sac_actor(model, spec: dict):
    """The deterministic SAC actor as a `build_actor` network: tanh(μ(latent_π(obs))) · r_obs."""
    import torch

    a = model.actor
    linears = [m for m in a.latent_pi if hasattr(m, "weight")] + [a.mu]
    net = build_actor(spec)
    own = [m for m in net if hasattr(m, "weight")]
    if len(own) != len(linears):
        raise ValueError(f"SAC actor has {len(linears)} linear layers, the spec {len(own)}")
    with torch.no_grad():
        for dst, src in zip(own, linears):
            dst.weight.copy_(src.weight)
            dst.bias.copy_(src.bias)
    return net


def _curve_callback(run: scaffold.TrainRun, model, deploy, state):
    """An SB3 callback that feeds the scaffold: the start point, the progress bar, training episodes, curve
    points when due (the final point comes from `TrainRun.finish`, after SB3's last gradient steps)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class _CurveCallback(BaseCallback):
        def _on_training_start(self) -> None:
            run.point(0, deploy, gradient_steps=model.actor_gradient_steps, state=state)

        def _on_step(self) -> bool:
            n = int(self.num_timesteps)  # after this env step, before its gradient steps
            run.advance(n)
            infos, dones = self.locals["infos"], self.locals["dones"]
            for b in np.flatnonzero(dones):
                ep = infos[b].get("episode", {})
                run.episode(n, success=bool(infos[b].get("goal", 0)), collision=bool(infos[b].get("collision", 0)),
                            ret=ep.get("r"), length=ep.get("l"))
            if run.due(n):
                run.point(n, deploy, gradient_steps=model.actor_gradient_steps, state=state)
            return True

    return _CurveCallback()


def _has_tensorboard() -> bool:
    import importlib.util

    return importlib.util.find_spec("tensorboard") is not None


def train_sac(raw: HiCrowdTrainOptions, o: HiCrowdTrainOptions, episodes=None, val_episodes=None) -> dict:
    run, extra = _run(raw, o, episodes, val_episodes)
    with run:
        env = _train_env(o, run.train)
        spec = _actor_spec(o, env, "tanh", "relu")
        lo, hi = env.single_action_space.low, env.single_action_space.high
        if not (np.allclose(lo, -spec["bound"]) and np.allclose(hi, spec["bound"])):
            raise ValueError("the follow-point box must be symmetric for the tanh actor")
        model = make_sac(o, env, tensorboard_log=str(run.out / "tb") if _has_tensorboard() else None)

        def net():
            return sac_actor(model, spec)

        callback = _curve_callback(run, model, _deploy(o, spec, net), lambda: actor_state(net()))
        model.learn(total_timesteps=o.transitions, callback=callback, progress_bar=False, tb_log_name="sac")
        model.logger.dump(model.num_timesteps)  # SB3 writes its log every 4 episodes: the rest, since the last one
        if int(model.num_timesteps) != o.transitions:  # pragma: no cover - the budget is whole env steps
            raise RuntimeError(f"SAC trained {model.num_timesteps} transitions, not {o.transitions}")
        return _finish(run, o, spec, net, model.actor_gradient_steps, extra)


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


def train_ppo(raw: HiCrowdTrainOptions, o: HiCrowdTrainOptions, episodes=None, val_episodes=None) -> dict:
    from crowdzoo.envs.rsl_rl import RslRlVecEnv
    from crowdzoo.train import ppo

    run, extra = _run(raw, o, episodes, val_episodes)
    with run:
        env = _train_env(o, run.train)
        spec = _actor_spec(o, env, "clip", "elu")
        longest = max(run.train[i].max_steps for i in range(min(len(run.train), 64)))  # a sample suffices
        venv = RslRlVecEnv(env, max_episode_length=math.ceil(longest / o.config.mpc.steps_per_decision))
        venv.seed(o.seed)
        cfg = ppo_config(o)
        per = ppo.per_iteration(env.num_envs, cfg)
        runner = None

        def net():
            return ppo_actor(runner, spec)

        deploy, state = _deploy(o, spec, net), (lambda: actor_state(net()))

        def on_iteration(n: int, stats: dict) -> None:
            run.advance(n)
            if run.due(n):
                run.point(n, deploy, gradient_steps=ppo.gradient_steps(cfg, n // per), state=state)

        runner = ppo.make_runner(venv, cfg, writer=run.writer, on_iteration=on_iteration)
        run.point(0, deploy, gradient_steps=0, state=state)
        iterations = o.transitions // per
        runner.learn(iterations)
        run.train_episodes = runner.logger.episodes
        return _finish(run, o, spec, net, ppo.gradient_steps(cfg, iterations), extra)


# ---------------------------------------------------------------------------------------------------- entry


def train(o: HiCrowdTrainOptions, *, episodes=None, val_episodes=None) -> dict:
    """Run one training (options resolved here) and return its summary (train.json's content). `episodes`
    replaces the dataset's train split and `val_episodes` its val split, whose evenly spaced episodes the curve
    runs on (tests pass a few hand-made episodes)."""
    r = o.resolved()
    return (train_sac if r.algo == "sac" else train_ppo)(o, r, episodes, val_episodes)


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
    if getattr(args, "recipe", None) is not None:
        o.recipe = args.recipe
    if getattr(args, "prior", None) is not None:
        if o.algo != "sac":
            raise ValueError(f"--prior applies to SAC only; PPO learns the follow point from scratch (got --algo {o.algo})")
        o.prior = args.prior
    if getattr(args, "prior_anchor", None) is not None:
        o.prior_anchor = float(args.prior_anchor)
    if getattr(args, "hold", None) is not None:
        o.hold = args.hold
    if getattr(args, "mpc_cost", None) is not None:  # the CLI resolves --cost and its field flags to an MPCCost
        o.cost = mpc_cost(args.mpc_cost)
    return o


def main(args) -> int:
    scaffold.report(train(options_from_args(args)))
    return 0

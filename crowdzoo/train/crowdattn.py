"""Train CrowdAttn with PPO (rsl-rl 5 `OnPolicyRunner`) on crowdzoo (Liu et al., ICRA 2023 / CrowdNav++).

``crowdzoo train crowdattn --dataset synthetic --setting online [--transitions N] [--seed S] [--out DIR]``

* Env: `crowdzoo.vector_env` wrapped by `HolonomicCrowdEnv` (action = robot-frame holonomic velocity, mapped to
  (v, ω) by `crowdzoo.policies.crowdattn.velocity_to_control`; reward = CrowdNav++'s, see `crowdnav_pp_reward`),
  then `crowdzoo.envs.rsl_rl.RslRlVecEnv`. Timeouts bootstrap (rsl-rl's ``time_outs``), goals and collisions do not.
* Actor and critic: `crowdzoo.policies.crowdattn:CrowdAttnModel` (attention graph -> GRU -> tanh MLP head),
  each with its own encoder and GRU (rsl-rl keeps actor and critic separate; CrowdNav++ shares the base).
* PPO: CrowdNav++'s clip 0.2, 5 epochs, 2 minibatches, 30 steps per env per update, γ 0.99, λ 0.95, 16 envs,
  value coefficient 0.5, max grad norm 0.5; a fixed learning rate of 3e-4 instead of CrowdNav++'s 4e-5, which
  learns too slowly for a CPU budget (rsl-rl's adaptive-KL schedule made the policy collapse and recover in turn
  in trial runs); entropy coefficient 0.005.
* Budget: exactly `--transitions` (a multiple of the 16 envs × 30 steps of one PPO update), trained in one
  ``runner.learn`` call; rsl-rl's logger is the scaffold's (`crowdzoo.train.ppo`).

The rest is the trainer scaffold's (`crowdzoo.train.scaffold.TrainRun`): training on the whole train split,
the curve on `--eval-episodes` (default 20) evenly spaced episodes of the val split (the deterministic
`CrowdAttnPolicy` of the current actor through `crowdzoo.eval.runner.evaluate`), the kept point
(`crowdzoo.train.scaffold.SELECTION`) and the run folder ``runs/crowdattn/<dataset>_<setting>_<time>/`` (`--out`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from crowdzoo.config import DEFAULT, Config
from crowdzoo.core.observation import split_observation
from crowdzoo.humans import SETTINGS
from crowdzoo.policies.crowdattn import (
    GRU_HIDDEN,
    HEAD_DIMS,
    CrowdAttnConfig,
    CrowdAttnNet,
    CrowdAttnPolicy,
    velocity_to_control,
)
from crowdzoo.train import scaffold
from crowdzoo.train.common import arg

DEFAULT_TRANSITIONS = 100_000
"""PPO transitions when `--transitions` is not given, rounded to whole PPO updates (99,840 with 16 envs); the
paper trains 5×10^5 per dataset × setting."""
DEFAULT_NUM_ENVS = 16
"""CrowdNav++: 16 parallel envs."""
DEFAULT_EVAL_EPISODES = 20
CURVE_POINTS = 10

PPO = {
    "class_name": "PPO",
    "num_learning_epochs": 5,
    "num_mini_batches": 2,
    "clip_param": 0.2,
    "gamma": 0.99,
    "lam": 0.95,
    "value_loss_coef": 0.5,
    "entropy_coef": 0.005,
    "learning_rate": 3e-4,
    "max_grad_norm": 0.5,
    "schedule": "fixed",
    "desired_kl": 0.01,
}
"""rsl-rl PPO settings (CrowdNav++'s where it has them; see the module docstring)."""
STEPS_PER_ENV = 30
"""Rollout length per env per PPO update. CrowdNav++: num_steps 30."""


# ---------------------------------------------------------------------------------------------------------------
# env wrapper


@dataclass(frozen=True)
class CrowdNavPPReward:
    """CrowdNav++'s reward terms (`crowd_sim_var_num` + `crowd_sim_pred`): goal, collision, discomfort, potential,
    and the penalty for entering the predicted future positions of pedestrians."""

    success_reward: float = 10.0
    """CrowdNav++: 10."""
    collision_penalty: float = -20.0
    """CrowdNav++: −20."""
    discomfort_dist: float = 0.25
    """Surface gap (m) of the danger zone. CrowdNav++: 0.25."""
    discomfort_penalty_factor: float = 10.0
    """(gap − discomfort_dist)·factor·dt inside the danger zone. CrowdNav++: 10."""
    potential_factor: float = 2.0
    """Potential reward factor × (decrease of the goal distance, m). CrowdNav++: 2."""


def crowdnav_pp_reward(infos: dict, next_obs: np.ndarray, cfg: CrowdAttnConfig, config: Config = DEFAULT,
                       r: CrowdNavPPReward = CrowdNavPPReward()) -> np.ndarray:
    """CrowdNav++ reward of one step for B envs. infos: the vector env's per-env arrays (goal, collision,
    min_distance, progress); next_obs: (B, 6+5K) observations after the step (before any autoreset).

    collision -> collision_penalty; goal -> success_reward; else discomfort inside the danger zone, else
    potential_factor·progress; plus min_k collision_penalty / 2^(k+1) over prediction steps k = 1..P at which the
    robot lies within d_c of an observed pedestrian's constant-velocity predicted position. Returns (B,).
    """
    dt, dc = config.world.dt, config.world.collision_distance
    gap = infos["min_distance"] - dc
    base = np.where(gap < r.discomfort_dist, (gap - r.discomfort_dist) * r.discomfort_penalty_factor * dt,
                    r.potential_factor * infos["progress"])
    base = np.where(infos["goal"], r.success_reward, base)
    base = np.where(infos["collision"], r.collision_penalty, base)
    parts = split_observation(np.asarray(next_obs, np.float64))
    t = np.arange(1, cfg.pred_steps + 1) * cfg.pred_interval  # (P,)
    fut = parts.humans[..., None, 0:2] + parts.humans[..., None, 2:4] * t[:, None]  # (B, K, P, 2)
    inside = (np.hypot(fut[..., 0], fut[..., 1]) < dc) & (parts.mask[..., None] > 0.5)  # (B, K, P)
    coef = r.collision_penalty / 2.0 ** np.arange(2, cfg.pred_steps + 2)
    future = np.min(np.where(inside, coef, 0.0), axis=(1, 2)) if inside.size else np.zeros(len(base))
    return base + np.where(infos["collision"] | infos["goal"], 0.0, future)


class HolonomicCrowdEnv(VectorEnv):
    """A crowdzoo vector env whose action is CrowdAttn's: a robot-frame holonomic velocity (B, 2) m/s in
    [−v_max, v_max]², mapped to (v, ω) by `velocity_to_control` (v = norm, ω = turning angle / dt, clipped).
    The reward is CrowdNav++'s (`crowdnav_pp_reward`) unless `reward="crowdzoo"`. Observations, infos and
    same-step autoreset are the wrapped env's."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, venv, cfg: CrowdAttnConfig = CrowdAttnConfig(), reward: str = "crowdnav++"):
        if reward not in ("crowdnav++", "crowdzoo"):
            raise ValueError(f"reward must be 'crowdnav++' or 'crowdzoo', got {reward!r}")
        self.venv, self.cfg, self.reward_kind = venv, cfg, reward
        self.config = venv.config
        self.num_envs = venv.num_envs
        vm = self.config.robot.v_max
        self.single_observation_space = venv.single_observation_space
        self.observation_space = venv.observation_space
        self.single_action_space = spaces.Box(-vm, vm, (2,), np.float32)
        self.action_space = spaces.Box(-vm, vm, (self.num_envs, 2), np.float32)

    def reset(self, *, seed=None, options=None):
        return self.venv.reset(seed=seed, options=options)

    def step(self, actions):
        a = np.asarray(actions, np.float64)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        world = self.venv.world
        before = np.hypot(*(world.robot_goal - world.robot_pose[:, :2]).T)
        obs, reward, term, trunc, infos = self.venv.step(velocity_to_control(a, self.config))
        if self.reward_kind == "crowdnav++":
            done = term | trunc
            final = infos.get("final_obs", obs) if done.any() else obs
            nxt = np.where(done[:, None], final, obs)
            ev = {k: infos[k] for k in ("goal", "collision", "min_distance")}
            # progress of the step: infos carry no progress, recompute it from the pre-step goal distance
            ev["progress"] = before - np.hypot(nxt[:, 4], nxt[:, 5])
            reward = crowdnav_pp_reward(ev, nxt, self.cfg, self.config)
        return obs, reward, term, trunc, infos

    def close(self):
        self.venv.close()


# ---------------------------------------------------------------------------------------------------------------


def runner_config(cfg: CrowdAttnConfig) -> dict:
    model = {
        "class_name": "crowdzoo.policies.crowdattn:CrowdAttnModel",
        "hidden_dims": list(HEAD_DIMS),
        "activation": "tanh",
        "rnn_type": "gru",
        "rnn_hidden_dim": GRU_HIDDEN,
        "rnn_num_layers": 1,
        "attn": cfg.to_dict(),
    }
    return {
        "algorithm": dict(PPO),
        "actor": {**model, "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 0.5}},
        "critic": dict(model),
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "num_steps_per_env": STEPS_PER_ENV,
        "save_interval": 10**9,
        "check_for_nan": True,
    }


def policy_from_actor(actor, cfg: CrowdAttnConfig, config: Config = DEFAULT) -> CrowdAttnPolicy:
    net = CrowdAttnNet(cfg, HEAD_DIMS, GRU_HIDDEN, "tanh")
    state = {k: v for k, v in actor.state_dict().items() if not k.startswith("distribution.")}
    net.load_state_dict(state, strict=True)
    return CrowdAttnPolicy(net=net, config=config)


def _card_rows(cfg: CrowdAttnConfig, B: int) -> list[tuple[str, str]]:
    ppo = ", ".join(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}" for k, v in PPO.items() if k != "class_name")
    return [
        ("method", "CrowdAttn (Liu et al., ICRA 2023): human–human self-attention, robot–human attention, GRU, tanh "
                   f"heads {list(HEAD_DIMS)}; separate actor and critic (`crowdzoo/policies/crowdattn.py`)"),
        ("trajectory predictor", f"constant velocity ({cfg.pred_steps} future positions every {cfg.pred_interval:g} s); "
                                 "the paper's GST predictor is not available to crowdzoo"),
        ("action", "holonomic velocity in the robot frame → v = norm, ω = turning angle / dt, clipped "
                   "(`velocity_to_control`)"),
        ("PPO", f"rsl-rl-lib 5 `OnPolicyRunner`, {B} envs × {STEPS_PER_ENV} steps per update: {ppo}"),
        ("reward (training)", "CrowdNav++'s: +10 goal, −20 collision, discomfort within 0.25 m gap, 2 × goal progress, "
                              "predicted-intrusion penalty −20/2^(k+1) (`crowdnav_pp_reward`)"),
    ]


def train(args, config: Config = DEFAULT, cfg: CrowdAttnConfig = CrowdAttnConfig(), *, episodes=None,
          val_episodes=None) -> dict:
    """One CrowdAttn training run of `crowdzoo train crowdattn` arguments `args`; returns its summary.
    `episodes` and `val_episodes` replace the dataset's train and val splits (`scaffold.TrainRun`)."""
    import crowdzoo
    from crowdzoo.envs.rsl_rl import RslRlVecEnv
    from crowdzoo.train import ppo

    scaffold.check_kinematic(args, "crowdattn")
    B = int(arg(args, "num_envs", DEFAULT_NUM_ENVS))
    train_cfg = runner_config(cfg)
    per = ppo.per_iteration(B, train_cfg)
    run = scaffold.TrainRun.from_args(
        "crowdattn", args, default_transitions=DEFAULT_TRANSITIONS, unit=per,
        unit_text=f"{B} envs × {STEPS_PER_ENV} steps per PPO update", default_eval_episodes=DEFAULT_EVAL_EPISODES,
        eval_points=CURVE_POINTS, episodes=episodes, val_episodes=val_episodes, config=config, label="CrowdAttn", options={"num_envs": B, "steps_per_env": STEPS_PER_ENV, "ppo": dict(PPO),
                                    "attn": cfg.to_dict()},
    )
    seed, transitions = run.seed, run.transitions
    with run:
        venv = crowdzoo.vector_env(B, episodes=run.train, human_policy=SETTINGS[run.setting], config=config)
        venv.reset(seed=seed)
        env = RslRlVecEnv(HolonomicCrowdEnv(venv, cfg))
        env.seed(seed)
        runner = None

        def deploy():  # the deterministic policy of the current actor
            return policy_from_actor(runner.alg.get_policy(), cfg, config)

        def state():
            return {k: v.detach().clone() for k, v in runner.alg.get_policy().state_dict().items()}

        def on_iteration(n: int, stats: dict) -> None:
            run.advance(n)
            if run.due(n):
                run.point(n, deploy, gradient_steps=ppo.gradient_steps(train_cfg, n // per), state=state)

        runner = ppo.make_runner(env, train_cfg, writer=run.writer, on_iteration=on_iteration)
        run.point(0, deploy, gradient_steps=0, state=state)
        iterations = transitions // per
        runner.learn(iterations)
        run.train_episodes = runner.logger.episodes
        meta = {
            "attn": cfg.to_dict(), "hidden_dims": list(HEAD_DIMS), "rnn_hidden": GRU_HIDDEN, "activation": "tanh",
            "predictor": "constant velocity", "num_envs": B, "ppo": {k: v for k, v in PPO.items() if k != "class_name"},
            "steps_per_env": STEPS_PER_ENV, "reward": "crowdnav++",
        }
        return run.finish(state(), kind="crowdattn", meta=meta, rows=_card_rows(cfg, B),
                          final=(deploy, ppo.gradient_steps(train_cfg, iterations)))


def main(args) -> int:
    scaffold.report(train(args))
    return 0

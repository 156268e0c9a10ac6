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
* Episodes: the train split minus the last `--eval-episodes` (held out for the learning curve: SR and return of
  the deterministic policy vs transitions).

The checkpoint keeps the best learning-curve point (`crowdzoo.train.sarl.SELECTION`). Outputs in `--out`
(default `policies/crowdattn/`): ``<dataset>_<setting>.pt`` (the actor's weights + metadata),
``…_curve.csv`` and ``…_curve.png``.
"""

from __future__ import annotations

import contextlib
import io
import time
from dataclasses import dataclass

import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from crowdzoo.config import DEFAULT, Config
from crowdzoo.core.observation import split_observation
from crowdzoo.policies.crowdattn import (
    GRU_HIDDEN,
    HEAD_DIMS,
    CrowdAttnConfig,
    CrowdAttnNet,
    CrowdAttnPolicy,
    velocity_to_control,
)
from crowdzoo.policies.sarl import save_checkpoint
from crowdzoo.train.common import RunSetup
from crowdzoo.train.sarl import SELECTION, SETTINGS, heldout_eval, score, write_curve

DEFAULT_TRANSITIONS = 100_000
"""PPO transitions when `--transitions` is not given (the paper trains 5×10^5 per dataset × setting here)."""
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


def main(args) -> int:
    from rsl_rl.runners import OnPolicyRunner

    import crowdzoo
    from crowdzoo.envs.rsl_rl import RslRlVecEnv

    torch.set_num_threads(1)
    config = DEFAULT
    cfg = CrowdAttnConfig()
    run = RunSetup(args, "crowdattn", settings=SETTINGS, default_transitions=DEFAULT_TRANSITIONS,
                   default_num_envs=DEFAULT_NUM_ENVS, default_eval_episodes=DEFAULT_EVAL_EPISODES, config=config)
    dataset, setting, transitions, seed, B = run.dataset, run.setting, run.transitions, run.seed, run.num_envs
    log, stem, train_eps, held = run.log, run.stem, run.train, run.heldout
    torch.manual_seed(seed)
    np.random.seed(seed)

    venv = crowdzoo.vector_env(B, episodes=train_eps, human_policy=SETTINGS[setting], config=config)
    venv.reset(seed=seed)
    env = RslRlVecEnv(HolonomicCrowdEnv(venv, cfg))
    env.seed(seed)
    train_cfg = runner_config(cfg)
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink):
        runner = OnPolicyRunner(env, train_cfg, log_dir=None, device="cpu")
    per_it = B * STEPS_PER_ENV
    iterations = max(1, -(-transitions // per_it))
    chunk = max(1, iterations // CURVE_POINTS)
    curve = []
    best = {"score": None, "transitions": 0, "state": None}
    t0 = time.time()

    def evaluate_point(n: int) -> None:
        pol = policy_from_actor(runner.alg.get_policy(), cfg, config)
        res = heldout_eval(pol, held, SETTINGS[setting], config)
        res = {"transitions": n, **res, "wall_s": round(time.time() - t0, 1)}
        curve.append(res)
        if best["score"] is None or score(res) >= best["score"]:
            best.update(score=score(res), transitions=n, state={
                k: v.detach().clone() for k, v in runner.alg.get_policy().state_dict().items()})
        log(f"[{n:>8d} transitions] held-out SR {res['success_rate']:.3f} CR {res['collision_rate']:.3f} "
            f"TR {res['timeout_rate']:.3f} return {res['return']:.2f} ({res['wall_s']:.0f} s)")

    log(f"CrowdAttn {dataset}/{setting}: PPO, {iterations} iterations × {per_it} transitions ({B} envs)")
    evaluate_point(0)
    done_it = 0
    while done_it < iterations:
        n = min(chunk, iterations - done_it)
        with contextlib.redirect_stdout(sink if getattr(args, "quiet", False) else io.StringIO()):
            runner.learn(n)
        runner.current_learning_iteration += 1
        done_it += n
        evaluate_point(done_it * per_it)
    wall = time.time() - t0
    meta = {
        "selected_at": best["transitions"],
        "selection": SELECTION,
        "attn": cfg.to_dict(),
        "hidden_dims": list(HEAD_DIMS),
        "rnn_hidden": GRU_HIDDEN,
        "activation": "tanh",
        "predictor": "constant velocity",
        "dataset": dataset,
        "setting": setting,
        "seed": seed,
        "transitions": done_it * per_it,
        "num_envs": B,
        "ppo": {k: v for k, v in PPO.items() if k != "class_name"},
        "steps_per_env": STEPS_PER_ENV,
        "reward": "crowdnav++",
        "wall_time_s": round(wall, 1),
        "curve": curve,
        "heldout": run.heldout_mode,
        "command": f"crowdzoo train crowdattn --dataset {dataset} --setting {setting} --transitions {transitions} "
                   f"--seed {seed}{run.heldout_flag}",
    }
    path = save_checkpoint(f"{stem}.pt", "crowdattn", best["state"], meta)
    write_curve(curve, stem, f"CrowdAttn {dataset}/{setting}",
                tb_dir=None if getattr(args, "out", None) is None else stem.parent / f"tb_{dataset}_{setting}")
    log(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB) after {wall:.0f} s; curve in {stem}_curve.csv")
    return 0

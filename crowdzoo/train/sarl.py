"""Train SARL on crowdzoo: imitation learning from the ORCA robot, then deep V-learning (Chen et al., ICRA 2019).

``crowdzoo train sarl --dataset synthetic --setting online [--transitions N] [--seed S] [--out DIR]``

1. **Imitation learning** (CrowdNav's ``il_episodes``, ``il_epochs``, ``il_learning_rate``): the `orca` robot
   policy drives B envs of the kinematic world; each visited state's value target is its discounted CrowdNav
   return Σ_t γ^(t·Δt·v_pref) r_t; the value network is regressed on them (SGD, momentum 0.9, MSE).
2. **Deep V-learning**: ε-greedy one-step lookahead (ε 0.5 -> 0.1) collects transitions into a replay memory
   that also holds the demonstrations; each minibatch regresses V(s_t) on r_t + γ̄ V_target(s_{t+1}) (no bootstrap
   at a goal or collision, bootstrap at a timeout), with a target network refreshed every 50 episodes.

Rewards are CrowdNav's (`crowdzoo.policies.sarl.crowdnav_reward`: 1 at the goal, −0.25 on a collision, the
discomfort term within 0.2 m of surface gap), computed from the world's events; the collision test is crowdzoo's
(centre distance < d_c). Episodes: the dataset's train split minus the last `--eval-episodes` (default 20),
which are held out for the learning curve (SR and returns of the greedy policy vs RL transitions).

Budget: the paper's 5×10^5 RL transitions are beyond a CPU session; `--transitions N` trains N RL transitions and
scales the IL episodes (3000 × N / 5×10^5, at least 4), the ε decay (over min(4000 episodes, N/2 transitions))
and the gradient steps (`GRAD_STEPS_PER_TRANSITION` instead of CrowdNav's 100 batches per episode) with it.
The checkpoint keeps the best learning-curve point (`SELECTION`). Outputs in `--out` (default `policies/sarl/`):
``<dataset>_<setting>.pt``, ``…_curve.csv/json/png``; TensorBoard scalars in ``tb_<dataset>_<setting>/`` when
`--out` is given.
"""

from __future__ import annotations

import copy
import csv
import time
from pathlib import Path

import numpy as np
import torch

from crowdzoo.config import DEFAULT, Config
from crowdzoo.humans import SETTINGS
from crowdzoo.policies.sarl import (
    SARLConfig,
    SARLPolicy,
    SARLValueNetwork,
    crowdnav_reward,
    save_checkpoint,
    step_discount,
)
from crowdzoo.train.common import RunSetup

DEFAULT_TRANSITIONS = 40_000
"""RL transitions when `--transitions` is not given: what two shared CPU cores train in about ten minutes."""
GRAD_STEPS_PER_TRANSITION = 0.25
"""Minibatch updates per collected transition (CrowdNav: 100 per ~50-step episode ≈ 2; cut for CPU time)."""
DEFAULT_NUM_ENVS = 16
DEFAULT_EVAL_EPISODES = 20
CURVE_POINTS = 5


# ---------------------------------------------------------------------------------------------------------------
# helpers shared with crowdzoo.train.crowdattn


def heldout_eval(policy, episodes, human_policy: str, config: Config = DEFAULT, sarl: SARLConfig = SARLConfig()):
    """Run `policy` once on each episode (all side by side). Returns SR, CR, TR, the mean crowdzoo return
    (λ_d·progress + goal reward / collision penalty) with its std, and the mean discounted CrowdNav return."""
    from crowdzoo.envs.crowd_env import navigation_reward
    from crowdzoo.envs.options import EnvOptions

    eps = [episodes[i] for i in range(len(episodes))]
    world = EnvOptions(human_policy=human_policy, config=config,
                       max_humans_observed=config.world.max_humans_observed).make_world(len(eps))
    world.reset(eps)
    policy.reset(np.arange(len(eps)))
    B = len(eps)
    ret = np.zeros(B)
    dret = np.zeros(B)
    disc = np.ones(B)
    outcome = np.zeros(B, np.int64)  # 0 timeout, 1 success, 2 collision
    g = step_discount(sarl, config)
    while not world.done.all():
        obs, _ = world.observe()
        live = ~world.done
        ev = world.step(np.where(live[:, None], policy.act(obs), 0.0))
        ret += np.where(live, navigation_reward(ev, config.reward), 0.0)
        gap = ev.min_distance - config.world.collision_distance
        r = crowdnav_reward(gap, ev.goal, ev.collision, sarl, config.world.dt)
        dret += np.where(live, disc * r, 0.0)
        disc = np.where(live, disc * g, disc)
        outcome = np.where(ev.goal & live, 1, np.where(ev.collision & live, 2, outcome))
    return {
        "success_rate": float(np.mean(outcome == 1)),
        "collision_rate": float(np.mean(outcome == 2)),
        "timeout_rate": float(np.mean(outcome == 0)),
        "return": float(ret.mean()),
        "return_std": float(ret.std()),
        "discounted_return": float(dret.mean()),
    }


def write_curve(curve: list[dict], stem: Path, label: str, tb_dir=None) -> None:
    """`stem`_curve.csv, `stem`_curve.json and `stem`_curve.png (SR and return vs transitions), plus TensorBoard
    scalars under `tb_dir` when given (`crowdzoo.train.common.LearningCurve`)."""
    from crowdzoo.train.common import LearningCurve, tensorboard_writer

    if not curve:
        return
    keys = list(curve[0])
    with open(f"{stem}_curve.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(curve)
    writer = tensorboard_writer(tb_dir)
    lc = LearningCurve(label, writer)
    for c in curve:
        lc.add(c["transitions"], {k: v for k, v in c.items() if k not in ("transitions", "wall_s")}, c.get("wall_s"))
    try:
        lc.save(f"{stem}_curve.json", f"{stem}_curve.png", title=f"{label}: held-out train episodes")
    except Exception as exc:  # a figure is a convenience; never lose a trained checkpoint over it
        print(f"(learning-curve figure skipped: {exc})")
    writer.close()


SELECTION = "best held-out success rate, ties broken by return, over the learning-curve points (latest wins ties)"
"""Which snapshot the checkpoint keeps: RL with ε-greedy exploration can lose what IL taught, so the trainer keeps the
weights of the best learning-curve point on the held-out train episodes (never the test set)."""


def score(res: dict) -> tuple[float, float]:
    """Order of learning-curve points for `SELECTION` (higher is better)."""
    return (res["success_rate"], res["return"])


# ---------------------------------------------------------------------------------------------------------------
# replay memory


class Memory:
    """Ring buffer of transitions (s, r, s', terminal); s and s' are flat robot observations (C, D)."""

    def __init__(self, capacity: int, dim: int):
        self.obs = torch.zeros(capacity, dim)
        self.next_obs = torch.zeros(capacity, dim)
        self.reward = torch.zeros(capacity)
        self.terminal = torch.zeros(capacity)
        self.capacity, self.size, self.pos = capacity, 0, 0

    def push(self, obs, reward, next_obs, terminal) -> None:
        n = len(obs)
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx] = torch.as_tensor(obs, dtype=torch.float32)
        self.next_obs[idx] = torch.as_tensor(next_obs, dtype=torch.float32)
        self.reward[idx] = torch.as_tensor(reward, dtype=torch.float32)
        self.terminal[idx] = torch.as_tensor(terminal, dtype=torch.float32)
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.capacity, self.size + n)

    def sample(self, rng: np.random.Generator, n: int):
        idx = torch.as_tensor(rng.integers(self.size, size=n))
        return self.obs[idx], self.reward[idx], self.next_obs[idx], self.terminal[idx]


# ---------------------------------------------------------------------------------------------------------------
# the two phases


def _step_reward(infos, sarl: SARLConfig, config: Config):
    gap = infos["min_distance"] - config.world.collision_distance
    return crowdnav_reward(gap, infos["goal"], infos["collision"], sarl, config.world.dt)


def collect_demonstrations(venv, episodes: int, sarl: SARLConfig, config: Config, memory: Memory):
    """Run the ORCA robot until `episodes` episodes end; push transitions to `memory`. Returns (states (M, D),
    discounted returns (M,)) for imitation learning."""
    from crowdzoo.policies.baselines import OrcaRobotPolicy

    expert = OrcaRobotPolicy(config)
    g = step_discount(sarl, config)
    B = venv.num_envs
    obs, _ = venv.reset()
    traj_obs = [[] for _ in range(B)]
    traj_r = [[] for _ in range(B)]
    states, values = [], []
    done_eps = 0
    while done_eps < episodes:
        nobs, _, term, trunc, infos = venv.step(expert.act(obs))
        r = _step_reward(infos, sarl, config)
        done = term | trunc
        nxt = np.where(done[:, None], infos.get("final_obs", nobs), nobs)
        memory.push(obs, r, nxt, term)
        for b in range(B):
            traj_obs[b].append(obs[b])
            traj_r[b].append(r[b])
            if done[b]:
                rs = np.asarray(traj_r[b])
                ret = np.zeros(len(rs))
                acc = 0.0
                for t in range(len(rs) - 1, -1, -1):
                    acc = rs[t] + g * acc
                    ret[t] = acc
                states.append(np.asarray(traj_obs[b]))
                values.append(ret)
                traj_obs[b], traj_r[b] = [], []
                done_eps += 1
        obs = nobs
    return np.concatenate(states).astype(np.float32), np.concatenate(values).astype(np.float32)


def imitation_learning(model, states, values, sarl: SARLConfig, rng, epochs: int, log=print):
    opt = torch.optim.SGD(model.parameters(), lr=sarl.il_learning_rate, momentum=0.9)
    X, Y = torch.as_tensor(states), torch.as_tensor(values)
    n = len(X)
    for ep in range(epochs):
        perm = torch.as_tensor(rng.permutation(n))
        total = 0.0
        for i in range(0, n, sarl.batch_size):
            j = perm[i : i + sarl.batch_size]
            loss = torch.nn.functional.mse_loss(model(X[j]), Y[j])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(j)
        if ep == 0 or ep == epochs - 1 or (ep + 1) % 10 == 0:
            log(f"IL epoch {ep + 1}/{epochs}: loss {total / n:.5f}")


def main(args) -> int:
    torch.set_num_threads(1)
    config = DEFAULT
    sarl = SARLConfig()
    run = RunSetup(args, "sarl", settings=SETTINGS, default_transitions=DEFAULT_TRANSITIONS,
                   default_num_envs=DEFAULT_NUM_ENVS, default_eval_episodes=DEFAULT_EVAL_EPISODES, config=config)
    dataset, setting, transitions, seed, B = run.dataset, run.setting, run.transitions, run.seed, run.num_envs
    log, stem, train_eps, held = run.log, run.stem, run.train, run.heldout
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    import crowdzoo

    venv = crowdzoo.vector_env(B, episodes=train_eps, human_policy=SETTINGS[setting], config=config)
    venv.reset(seed=seed)
    K = config.world.max_humans_observed
    from crowdzoo.core.observation import observation_dim

    memory = Memory(sarl.capacity, observation_dim(K))
    model = SARLValueNetwork(sarl)
    t0 = time.time()

    # 1. imitation learning
    il_episodes = int(min(sarl.il_episodes, max(4, round(sarl.il_episodes * transitions / sarl.rl_transitions))))
    log(f"SARL {dataset}/{setting}: IL on {il_episodes} ORCA episodes ({B} envs)")
    states, values = collect_demonstrations(venv, il_episodes, sarl, config, memory)
    imitation_learning(model, states, values, sarl, rng, sarl.il_epochs, log)
    il_time = time.time() - t0

    # 2. deep V-learning
    policy = SARLPolicy(model=model, sarl=sarl, config=config, seed=seed)
    target = copy.deepcopy(model).eval()
    opt = torch.optim.SGD(model.parameters(), lr=sarl.rl_learning_rate, momentum=0.9)
    g = step_discount(sarl, config)
    mean_len = max(1.0, len(states) / il_episodes)
    decay_transitions = min(sarl.epsilon_decay * mean_len, transitions / 2)
    eval_every = max(1, transitions // CURVE_POINTS)
    curve = []
    best = {"score": None, "transitions": 0, "state": None}

    def evaluate_point(n_trans: int) -> None:
        model.eval()
        policy.epsilon = 0.0
        res = heldout_eval(policy, held, SETTINGS[setting], config, sarl)
        res = {"transitions": n_trans, **res, "wall_s": round(time.time() - t0, 1)}
        curve.append(res)
        if best["score"] is None or score(res) >= best["score"]:
            best.update(score=score(res), transitions=n_trans,
                        state={k: v.detach().clone() for k, v in model.state_dict().items()})
        log(f"[{n_trans:>8d} RL transitions] held-out SR {res['success_rate']:.3f} CR {res['collision_rate']:.3f} "
            f"return {res['return']:.2f} discounted {res['discounted_return']:.3f} ({res['wall_s']:.0f} s)")

    evaluate_point(0)
    obs, _ = venv.reset(seed=seed + 1)
    n_trans, episodes_done, last_target, grad_debt, next_eval = 0, 0, 0, 0.0, eval_every
    while n_trans < transitions:
        policy.epsilon = sarl.epsilon_end + (sarl.epsilon_start - sarl.epsilon_end) * max(
            0.0, 1.0 - n_trans / decay_transitions)
        model.eval()
        action = policy.act(obs)
        nobs, _, term, trunc, infos = venv.step(action)
        done = term | trunc
        r = _step_reward(infos, sarl, config)
        nxt = np.where(done[:, None], infos.get("final_obs", nobs), nobs)
        memory.push(obs, r, nxt, term)
        obs = nobs
        n_trans += B
        episodes_done += int(done.sum())
        grad_debt += B * GRAD_STEPS_PER_TRANSITION
        model.train()
        while grad_debt >= 1.0:
            s, rew, s2, terminal = memory.sample(rng, sarl.batch_size)
            with torch.no_grad():
                y = rew + g * target(s2) * (1.0 - terminal)
            loss = torch.nn.functional.mse_loss(model(s), y)
            opt.zero_grad()
            loss.backward()
            opt.step()
            grad_debt -= 1.0
        if episodes_done - last_target >= sarl.target_update_interval:
            target.load_state_dict(model.state_dict())
            last_target = episodes_done
        if n_trans >= next_eval or n_trans >= transitions:
            evaluate_point(n_trans)
            next_eval += eval_every
    wall = time.time() - t0
    model.eval()
    meta = {
        "selected_at": best["transitions"],
        "selection": SELECTION,
        "sarl": sarl.to_dict(),
        "dataset": dataset,
        "setting": setting,
        "seed": seed,
        "rl_transitions": n_trans,
        "il_episodes": il_episodes,
        "il_states": int(len(states)),
        "rl_episodes": episodes_done,
        "num_envs": B,
        "grad_steps_per_transition": GRAD_STEPS_PER_TRANSITION,
        "wall_time_s": round(wall, 1),
        "il_time_s": round(il_time, 1),
        "curve": curve,
        "heldout": run.heldout_mode,
        "command": f"crowdzoo train sarl --dataset {dataset} --setting {setting} --transitions {transitions} "
                   f"--seed {seed}{run.heldout_flag}",
    }
    path = save_checkpoint(f"{stem}.pt", "sarl", best["state"], meta)
    write_curve(curve, stem, f"SARL {dataset}/{setting}",
                tb_dir=None if getattr(args, "out", None) is None else stem.parent / f"tb_{dataset}_{setting}")
    log(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB) after {wall:.0f} s; curve in {stem}_curve.csv")
    return 0

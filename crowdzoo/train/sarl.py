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
(centre distance < d_c). Episodes: the dataset's whole train split; the learning curve (the greedy policy's
metrics vs RL transitions) runs on `--eval-episodes` (default 20) evenly spaced episodes of its val split.

Budget: the paper's 5×10^5 RL transitions are beyond a CPU session; `--transitions N` trains exactly N RL
transitions (a multiple of the B envs stepped together) and scales the IL episodes (3000 × N / 5×10^5, at least
4), the ε decay (over min(4000 episodes, N/2 transitions)) and the gradient steps (`GRAD_STEPS_PER_TRANSITION`
instead of CrowdNav's 100 batches per episode) with it.

The rest is the trainer scaffold's (`crowdzoo.train.scaffold.TrainRun`): training on the whole train split,
the curve on `--eval-episodes` (default 20) evenly spaced episodes of the val split (the greedy `SARLPolicy` of
the current weights through `crowdzoo.eval.runner.evaluate`; its start is the network after imitation
learning), the kept point (`crowdzoo.train.scaffold.SELECTION`) and the run folder
``runs/sarl/<dataset>_<setting>_<time>/`` (`--out`).
"""

from __future__ import annotations

import copy
import time

import numpy as np
import torch

from crowdzoo.config import DEFAULT, Config
from crowdzoo.humans import SETTINGS
from crowdzoo.policies.sarl import SARLConfig, SARLPolicy, SARLValueNetwork, crowdnav_reward, step_discount
from crowdzoo.train import scaffold
from crowdzoo.train.common import EpisodeTracker, arg

DEFAULT_TRANSITIONS = 40_000
"""RL transitions when `--transitions` is not given (rounded to whole env steps): what two shared CPU cores train
in about ten minutes."""
GRAD_STEPS_PER_TRANSITION = 0.25
"""Minibatch updates per collected transition (CrowdNav: 100 per ~50-step episode ≈ 2; cut for CPU time)."""
DEFAULT_NUM_ENVS = 16
DEFAULT_EVAL_EPISODES = 20
CURVE_POINTS = 5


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


def imitation_learning(model, states, values, sarl: SARLConfig, rng, epochs: int, writer=None) -> int:
    """Regress `model` on the demonstrations' discounted returns (SGD with momentum, MSE) for `epochs` epochs;
    the epoch losses go to TensorBoard ``il/loss`` (step: epoch). Returns the gradient steps taken."""
    opt = torch.optim.SGD(model.parameters(), lr=sarl.il_learning_rate, momentum=0.9)
    X, Y = torch.as_tensor(states), torch.as_tensor(values)
    n = len(X)
    steps = 0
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
            steps += 1
        if writer is not None:
            writer.add_scalar("il/loss", total / n, ep + 1)
    return steps


def _card_rows(sarl: SARLConfig, il_episodes: int, il_states: int, decay: float) -> list[tuple[str, str]]:
    return [
        ("method", "SARL (Chen et al., ICRA 2019): a value network with crowd attention (`SARLValueNetwork`), greedy "
                   "one-step lookahead over the unicycle action set (`crowdzoo/policies/sarl.py`)"),
        ("imitation learning", f"{il_episodes} episodes of the ORCA robot ({il_states:,} states), {sarl.il_epochs} "
                               f"epochs, SGD lr {sarl.il_learning_rate:g} with momentum 0.9; the curve starts "
                               "after it"),
        ("deep V-learning", f"ε-greedy {sarl.epsilon_start:g} → {sarl.epsilon_end:g} over {decay:,.0f} transitions, "
                            f"{GRAD_STEPS_PER_TRANSITION:g} minibatch updates (batch {sarl.batch_size}) per transition, "
                            f"SGD lr {sarl.rl_learning_rate:g}, target network every {sarl.target_update_interval} "
                            "episodes"),
        ("reward (training)", f"CrowdNav's: +{sarl.success_reward:g} at the goal, {sarl.collision_penalty:g} on a "
                              f"collision, discomfort within {sarl.discomfort_dist:g} m of surface gap"),
    ]


def train(args, config: Config = DEFAULT, sarl: SARLConfig = SARLConfig(), *, episodes=None,
          val_episodes=None) -> dict:
    """One SARL training run of `crowdzoo train sarl` arguments `args`; returns its summary (train.json).
    `episodes` and `val_episodes` replace the dataset's train and val splits (`scaffold.TrainRun`)."""
    scaffold.check_kinematic(args, "sarl")
    B = int(arg(args, "num_envs", DEFAULT_NUM_ENVS))
    run = scaffold.TrainRun.from_args(
        "sarl", args, default_transitions=DEFAULT_TRANSITIONS, unit=B, unit_text=f"{B} envs stepped together",
        default_eval_episodes=DEFAULT_EVAL_EPISODES, eval_points=CURVE_POINTS, episodes=episodes,
        val_episodes=val_episodes, config=config, label="SARL",
        options={"num_envs": B, "grad_steps_per_transition": GRAD_STEPS_PER_TRANSITION, "sarl": sarl.to_dict()},
    )
    with run:
        return _train(run, B, run.seed, config, sarl)


def _train(run: scaffold.TrainRun, B: int, seed: int, config: Config, sarl: SARLConfig) -> dict:
    import crowdzoo
    from crowdzoo.core.observation import observation_dim

    transitions = run.transitions
    rng = np.random.default_rng(seed)
    venv = crowdzoo.vector_env(B, episodes=run.train, human_policy=SETTINGS[run.setting], config=config)
    venv.reset(seed=seed)
    memory = Memory(sarl.capacity, observation_dim(config.world.max_humans_observed))
    model = SARLValueNetwork(sarl)
    t0 = time.time()

    # 1. imitation learning
    il_episodes = int(min(sarl.il_episodes, max(4, round(sarl.il_episodes * transitions / sarl.rl_transitions))))
    run.bar.set_postfix_str(f"imitation learning ({il_episodes} ORCA episodes)")
    states, values = collect_demonstrations(venv, il_episodes, sarl, config, memory)
    grad_steps = imitation_learning(model, states, values, sarl, rng, sarl.il_epochs, run.writer)
    il_time = time.time() - t0

    # 2. deep V-learning
    policy = SARLPolicy(model=model, sarl=sarl, config=config, seed=seed)
    target = copy.deepcopy(model).eval()
    opt = torch.optim.SGD(model.parameters(), lr=sarl.rl_learning_rate, momentum=0.9)
    g = step_discount(sarl, config)
    mean_len = max(1.0, len(states) / il_episodes)
    decay_transitions = min(sarl.epsilon_decay * mean_len, transitions / 2)

    def deploy():  # the greedy policy of the current weights
        return SARLPolicy(model=copy.deepcopy(model), sarl=sarl, config=config)

    def state():
        return {k: v.detach().clone() for k, v in model.state_dict().items()}

    run.point(0, deploy, gradient_steps=grad_steps, state=state)
    obs, _ = venv.reset(seed=seed + 1)
    tracker = EpisodeTracker(B)
    n_trans, episodes_done, last_target, grad_debt = 0, 0, 0, 0.0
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
        final = infos.get("final_info", infos)
        for b, ret, length in tracker.update(r, done):
            run.episode(n_trans, success=bool(final["goal"][b]), collision=bool(final["collision"][b]), ret=ret,
                        length=length)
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
            grad_steps += 1
            grad_debt -= 1.0
        if episodes_done - last_target >= sarl.target_update_interval:
            target.load_state_dict(model.state_dict())
            last_target = episodes_done
        run.advance(n_trans)
        if run.due(n_trans):
            model.eval()
            run.point(n_trans, deploy, gradient_steps=grad_steps, state=state)
    model.eval()
    meta = {
        "sarl": sarl.to_dict(), "rl_transitions": n_trans, "il_episodes": il_episodes, "il_states": int(len(states)),
        "rl_episodes": episodes_done, "num_envs": B, "grad_steps_per_transition": GRAD_STEPS_PER_TRANSITION,
        "il_time_s": round(il_time, 1),
    }
    return run.finish(state(), kind="sarl", meta=meta, rows=_card_rows(sarl, il_episodes, len(states),
                                                                        decay_transitions),
                      final=(deploy, grad_steps))


def main(args) -> int:
    scaffold.report(train(args))
    return 0

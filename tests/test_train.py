"""HiCrowd training: SAC (stable-baselines3) and PPO (rsl-rl) smoke runs, the SB3 adapter, checkpoints."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
pytest.importorskip("rsl_rl")

from crowdzoo.config import DEFAULT  # noqa: E402
from crowdzoo.envs.hicrowd import make_hicrowd_env  # noqa: E402
from crowdzoo.policies.hicrowd import (  # noqa: E402
    CARROT_DISTANCE, PRIOR_MIN_DISTANCE, HiCrowdPolicy, actor_follow_points, goal_prior_point)
from crowdzoo.core.episode import Episode  # noqa: E402
from crowdzoo.train import common  # noqa: E402
from crowdzoo.train.hicrowd import (  # noqa: E402
    HiCrowdTrainOptions, _actor_spec, _planner, make_sac, ppo_actor, ppo_config, sac_actor, train,
)

TINY = dict(transitions=96, num_envs=4, eval_episodes=2, eval_points=2, hidden=(16, 16), batch_size=16,
            learning_starts=24, quiet=True, ppo_steps_per_env=8, ppo_minibatches=2, ppo_epochs=2)


def empty_episode(goal=(20.0, 0.0), limit=1.5, pedestrian=False):
    T = int(round(limit / 0.1)) + 1
    N = 1 if pedestrian else 0
    pos = np.zeros((T, N, 2))
    vel = np.zeros((T, N, 2))
    if pedestrian:  # overtakes the robot from behind at 5 m/s: a certain collision
        pos[:, 0, 0] = -1.0 + 5.0 * 0.1 * np.arange(T)
        vel[:, 0, 0] = 5.0
    return Episode(
        name="e", dataset="test", scene="test", seed=0, dt=0.1, robot_start=np.zeros(2),
        robot_goal=np.array(goal, float), robot_heading=0.0, time_limit=limit, human_positions=pos,
        human_velocities=vel, human_active=np.ones((T, N), bool), human_goals=pos[-1], human_pref_speed=np.full(N, 5.0),
    )


# ------------------------------------------------------------------------------------------------ config
@pytest.mark.parametrize("prior", ["goal", "carrot", "plan", "none"])
def test_default_sac_carries_the_papers_settings(prior):
    sac = DEFAULT.sac
    assert (sac.gamma, sac.batch_size, sac.lr_actor, sac.lr_critic, sac.lr_entropy, sac.transitions) == (
        0.99, 256, 3e-4, 1e-3, 1e-3, 100_000)
    o = HiCrowdTrainOptions().resolved()
    assert o.transitions == sac.transitions and o.batch_size == sac.batch_size
    o = HiCrowdTrainOptions(transitions=64, num_envs=2, eval_episodes=2, learning_starts=8, batch_size=8,
                            hidden=(8,), quiet=True, prior=prior).resolved()
    env = make_hicrowd_env(2, setting="online", episodes=[empty_episode(limit=30.0)], planner=_planner(o))
    model = make_sac(o, env)
    assert model.gamma == sac.gamma and model.batch_size == 8

    def lrs():
        return (model.actor.optimizer.param_groups[0]["lr"], model.critic.optimizer.param_groups[0]["lr"],
                model.ent_coef_optimizer.param_groups[0]["lr"])

    assert lrs() == (sac.lr_actor, sac.lr_critic, sac.lr_entropy)
    model.learn(total_timesteps=24)  # SB3 would reset every optimizer to one rate at each update
    assert lrs() == (sac.lr_actor, sac.lr_critic, sac.lr_entropy)
    # the exported actor is SB3's deterministic action
    spec = _actor_spec(o, env, "tanh", "relu")
    obs = np.random.default_rng(0).normal(size=(5, spec["obs_dim"])).astype(np.float32)
    want, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(actor_follow_points(sac_actor(model, spec), spec, obs), want, atol=1e-5)
    if prior != "none":  # a zero network aims where the prior does: the goal (at most 4 m away), ≥ 1 m ahead, or
        net = sac_actor(model, spec)  # at the plan's point, which the observation carries in its last two entries
        for m in net:
            if hasattr(m, "weight"):
                m.weight.data.zero_()
                m.bias.data.zero_()
        want = obs[:, -2:] if prior == "plan" else goal_prior_point(obs, spec["bound"], PRIOR_MIN_DISTANCE[prior])
        np.testing.assert_allclose(actor_follow_points(net, spec, obs), want, atol=1e-5)
        assert ("planner" in spec) == (prior == "plan")


def test_goal_and_carrot_prior_points():
    obs = np.zeros((3, 6 + 5 * DEFAULT.world.max_humans_observed), np.float32)
    obs[:, 4:6] = [[0.3, 0.4], [0.0, -2.0], [30.0, 40.0]]  # goals 0.5 m, 2 m and 50 m away
    goal = goal_prior_point(obs, 5.0)
    carrot = goal_prior_point(obs, 5.0, CARROT_DISTANCE)
    np.testing.assert_allclose(goal, [[0.3, 0.4], [0.0, -2.0], [2.4, 3.2]], atol=1e-6)  # capped at 4 m
    np.testing.assert_allclose(carrot, [[0.6, 0.8], [0.0, -2.0], [2.4, 3.2]], atol=1e-6)  # at least 1 m ahead
    np.testing.assert_allclose(goal_prior_point(torch.from_numpy(obs), 5.0, CARROT_DISTANCE).numpy(), carrot, atol=1e-6)


def test_sac_actor_waits_for_the_critic_during_warmup():
    o = HiCrowdTrainOptions(transitions=200, num_envs=2, eval_episodes=2, learning_starts=8, batch_size=8,
                            hidden=(8,), quiet=True, actor_warmup=30).resolved()  # (the default is 0)
    env = make_hicrowd_env(2, setting="online", episodes=[empty_episode(limit=30.0)])
    model = make_sac(o, env)
    actor0 = [p.detach().clone() for p in model.actor.parameters()]
    critic0 = [p.detach().clone() for p in model.critic.parameters()]
    model.learn(total_timesteps=30)  # 8 random + 22 warm-up transitions
    assert all(torch.equal(a, b) for a, b in zip(actor0, model.actor.parameters()))
    assert not all(torch.equal(a, b) for a, b in zip(critic0, model.critic.parameters()))
    model.learn(total_timesteps=20, reset_num_timesteps=False)
    assert not all(torch.equal(a, b) for a, b in zip(actor0, model.actor.parameters()))
    assert model.actor.optimizer.param_groups[0]["lr"] == DEFAULT.sac.lr_actor


def test_prior_anchor_holds_the_actor_near_its_prior():
    """The anchor's gradient reaches SAC's actor step: with a large weight the follow point stays at the prior's,
    without it the same seed wanders off."""
    env = make_hicrowd_env(2, setting="online", episodes=[empty_episode(limit=30.0)])
    drift = {}
    for w in (0.0, 100.0):
        torch.manual_seed(0)
        o = HiCrowdTrainOptions(transitions=120, num_envs=2, eval_episodes=2, learning_starts=20, batch_size=16,
                                hidden=(16,), quiet=True, prior="carrot", prior_anchor=w).resolved()
        model = make_sac(o, env)
        model.learn(total_timesteps=120)
        spec = _actor_spec(o, env, "tanh", "relu")
        obs = model.replay_buffer.observations[:60].reshape(-1, env.single_observation_space.shape[0])
        f = actor_follow_points(sac_actor(model, spec), spec, obs)
        p = goal_prior_point(obs, spec["bound"], PRIOR_MIN_DISTANCE["carrot"])
        drift[w] = float(np.linalg.norm(f - p, axis=1).mean())
    assert drift[100.0] < 0.5 and drift[100.0] < drift[0.0] / 4  # measured: 0.20 m against 2.25 m
    for bad in (dict(prior_anchor=-1.0), dict(prior_anchor=1.0, prior="none"), dict(prior_anchor=1.0, algo="ppo")):
        with pytest.raises(ValueError, match="prior_anchor"):
            HiCrowdTrainOptions(**{**TINY, **bad}).resolved()


# ------------------------------------------------------------------------------------------------ SB3 adapter
def test_sb3_adapter_separates_truncation_from_termination():
    env = make_hicrowd_env(2, setting="offline", episodes=[empty_episode(), empty_episode(pedestrian=True)])
    vec = common.SB3VecEnv(env)
    vec.seed(0)
    vec.reset()
    env.reset(options={"episodes": [0, 1]})  # env 0: runs into its time limit; env 1: is run over
    seen = {}
    for _ in range(3):
        obs, rew, done, infos = vec.step(np.array([[0.0, 3.0], [3.0, 0.0]], np.float32))
        assert obs.dtype == np.float32 and obs.shape == (2, env.single_observation_space.shape[0])
        for i in np.flatnonzero(done):
            seen.setdefault(int(i), infos[i])
    assert set(seen) == {0, 1}
    assert seen[0]["TimeLimit.truncated"] is True and seen[0]["timeout"]
    assert seen[1]["TimeLimit.truncated"] is False and seen[1]["collision"]
    for i in (0, 1):
        assert seen[i]["terminal_observation"].shape == obs.shape[1:]
        assert "r" in seen[i]["episode"] and seen[i]["episode"]["l"] >= 1
    assert seen[1]["episode"]["r"] < DEFAULT.reward.collision_penalty + 1


# ------------------------------------------------------------------------------------------------ smoke runs
@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_training_smoke_saves_a_loadable_policy(algo, tmp_path):
    summary = train(HiCrowdTrainOptions(algo=algo, out=str(tmp_path / algo), seed=3, **TINY))
    out = tmp_path / algo
    assert summary["transitions"] >= TINY["transitions"]
    for name in ("policy.pt", "policy_last.pt", "curve.json", "curve.png", "train.json"):
        assert (out / name).is_file(), name
    assert any((out / "tb").iterdir())
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out / "tb"))
    events.Reload()
    steps = [e.step for e in events.Scalars("train/episode_return")]
    assert steps and max(steps) > 0 and steps == sorted(steps)  # training episodes at their transition counts
    curve = json.loads((out / "curve.json").read_text())
    # policy.pt keeps the best held-out point (latest wins ties), policy_last.pt the final weights
    scores = [(p["success_rate"], p["return"]) for p in curve["points"]]
    best = max(range(1, len(scores)), key=lambda i: (scores[i], i))  # never the untrained actor
    assert summary["selected_at"] == curve["points"][best]["transitions"]
    sel, meta = common.load_checkpoint(out / "policy.pt", kind="hicrowd")
    last, _ = common.load_checkpoint(out / "policy_last.pt", kind="hicrowd")
    assert meta["selected_at"] == summary["selected_at"]
    same = all(torch.equal(sel[k], last[k]) for k in sel)
    assert same == (best == len(scores) - 1)
    assert curve["transitions"][0] == 0 and curve["transitions"][-1] == summary["transitions"]
    assert all(0.0 <= x <= 1.0 for x in curve["success_rate"]) and len(curve["return"]) == len(curve["transitions"])
    assert (out / "policy.pt").stat().st_size < 5_000_000
    pol = HiCrowdPolicy(checkpoint=out / "policy.pt")
    assert pol.meta["algo"] == algo and pol.meta["transitions"] == summary["transitions"]
    obs = make_hicrowd_env(3, setting="online").reset(seed=0)[0]
    a = pol.act(obs)
    assert a.shape == (3, 2) and np.all(np.isfinite(a))
    assert np.all(np.abs(pol.follow_points(obs)) <= DEFAULT.world.observation_radius)


def test_ppo_exported_actor_is_the_runner_mean(tmp_path):
    from rsl_rl.runners import OnPolicyRunner

    from crowdzoo.envs.rsl_rl import RslRlVecEnv

    o = HiCrowdTrainOptions(algo="ppo", **TINY).resolved()
    env = make_hicrowd_env(2, setting="online", episodes=[empty_episode(limit=30.0)])
    venv = RslRlVecEnv(env)
    runner = OnPolicyRunner(venv, ppo_config(o), log_dir=None, device="cpu")
    spec = _actor_spec(o, env, "clip", "elu")
    obs = venv.get_observations()
    with torch.inference_mode():
        mean = runner.get_inference_policy()(obs).numpy()
    got = actor_follow_points(ppo_actor(runner, spec), spec, obs["policy"].numpy())
    np.testing.assert_allclose(got, np.clip(mean, -spec["bound"], spec["bound"]), atol=1e-5)


def test_training_is_deterministic_by_seed(tmp_path):
    kw = {**TINY, "transitions": 48, "eval_points": 1}
    a = train(HiCrowdTrainOptions(out=str(tmp_path / "a"), seed=5, **kw))
    b = train(HiCrowdTrainOptions(out=str(tmp_path / "b"), seed=5, **kw))
    sa, _ = common.load_checkpoint(tmp_path / "a" / "policy.pt", kind="hicrowd")
    sb, _ = common.load_checkpoint(tmp_path / "b" / "policy.pt", kind="hicrowd")
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k
    assert a["final"]["return"] == b["final"]["return"]


def test_cli_train_runs(tmp_path, capsys):
    from crowdzoo.cli import main

    rc = main(["train", "hicrowd", "--algo", "sac", "--transitions", "24", "--num-envs", "2", "--eval-episodes",
               "1", "--out", str(tmp_path / "cli"), "--quiet", "--setting", "offline", "--cost", "margin",
               "--prior", "carrot", "--lookahead", "2", "--lookahead-weight", "1.5"])
    assert rc == 0
    assert (tmp_path / "cli" / "policy.pt").is_file()
    assert "policies/hicrowd/synthetic_offline.pt" in capsys.readouterr().out
    pol = HiCrowdPolicy(checkpoint=tmp_path / "cli" / "policy.pt")  # the checkpoint carries its MPC and prior
    assert pol.meta["mpc_cost"] == {"preset": None, "safety": "nearest", "safety_weight": 0.1, "margin": 0.6,
                                    "margin_weight": 20.0, "lookahead": 2.0, "lookahead_weight": 1.5}
    assert (pol.mpc.safety, pol.mpc.safety_weight, pol.mpc.margin, pol.mpc.margin_weight) == ("nearest", 0.1, 0.6, 20.0)
    assert (pol.mpc.lookahead, pol.mpc.lookahead_weight) == (2.0, 1.5)
    assert pol.meta["actor_spec"]["prior"] == "carrot"
    capsys.readouterr()
    assert main(["train", "hicrowd", "--algo", "ppo", "--prior", "carrot", "--out", str(tmp_path / "p")]) == 2
    assert "--prior applies to SAC only" in capsys.readouterr().err
    assert main(["train", "sarl", "--lambda-f", "1", "--out", str(tmp_path / "x")]) == 2
    assert "only apply to hicrowd" in capsys.readouterr().err
    assert main(["train", "sarl", "--prior-anchor", "1", "--out", str(tmp_path / "x")]) == 2
    assert "--prior-anchor" in capsys.readouterr().err
    assert main(["train", "crowdattn", "--margin", "0.6", "--out", str(tmp_path / "x")]) == 2
    assert "--margin" in capsys.readouterr().err
    assert main(["train", "hicrowd", "--margin", "-1", "--transitions", "8", "--out", str(tmp_path / "m")]) != 0
    assert "margin must be finite and ≥ 0" in capsys.readouterr().err
    assert main(["train", "sarl", "--cost", "lookahead", "--out", str(tmp_path / "x")]) == 2
    assert "--cost" in capsys.readouterr().err



def test_cli_train_with_the_plan_prior(tmp_path):
    """`--prior plan`: the training observations carry the planner's point, the checkpoint records the planner, and
    the loaded policy plans for itself from plain robot observations."""
    from crowdzoo.cli import main
    from crowdzoo.control.planner import PlannerConfig

    out = tmp_path / "plan"
    assert main(["train", "hicrowd", "--transitions", "48", "--num-envs", "2", "--eval-episodes", "2", "--quiet",
                 "--setting", "offline", "--prior", "plan", "--prior-anchor", "1", "--out", str(out)]) == 0
    pol = HiCrowdPolicy(checkpoint=out / "policy.pt")
    assert pol.spec["prior"] == "plan" and pol.planner.config == PlannerConfig()
    assert pol.spec["obs_dim"] == pol.obs_dim + 2
    assert json.loads((out / "train.json").read_text())["options"]["prior"] == "plan"
    obs = make_hicrowd_env(3, setting="offline").reset(seed=0)[0]
    assert obs.shape[1] == pol.obs_dim
    a = pol.act(obs)
    assert a.shape == (3, 2) and np.all(np.isfinite(a))

# ------------------------------------------------------------------------------------------------ checkpoints
def test_checkpoint_errors_name_the_file(tmp_path):
    state = {"w": torch.arange(6.0).reshape(2, 3)}
    path = common.save_checkpoint(tmp_path / "ok.pt", state, {"a": [1, 2.5, "x", None]}, kind="hicrowd")
    s, meta = common.load_checkpoint(path, kind="hicrowd")
    assert torch.equal(s["w"], state["w"]) and meta == {"a": [1, 2.5, "x", None]}
    with pytest.raises(ValueError, match=r"ok\.pt.*'hicrowd'.*'sarl'"):
        common.load_checkpoint(path, kind="sarl")
    raw = path.read_bytes()
    (tmp_path / "trunc.pt").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ValueError, match=r"trunc\.pt is corrupt or truncated"):
        common.load_checkpoint(tmp_path / "trunc.pt", kind="hicrowd")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match=r"junk\.pt"):
        HiCrowdPolicy(checkpoint=tmp_path / "junk.pt")
    torch.save({"w": torch.zeros(2)}, tmp_path / "other.pt")  # a torch file, not ours
    with pytest.raises(ValueError, match=r"other\.pt is not a crowdzoo checkpoint"):
        common.load_checkpoint(tmp_path / "other.pt", kind="hicrowd")
    with pytest.raises(FileNotFoundError, match=r"missing\.pt"):
        common.load_checkpoint(tmp_path / "missing.pt", kind="hicrowd", hint="train it")
    with pytest.raises(TypeError, match="JSON-like"):
        common.save_checkpoint(tmp_path / "x.pt", state, {"a": object()}, kind="hicrowd")
    assert not (tmp_path / "x.pt").exists()


def test_heldout_split_never_overlaps():
    eps = list(range(10))
    tr, ho = common.split_heldout(eps, 3)
    assert list(ho) == [1, 5, 8] and ho[-1] == 8  # evenly spaced: every part of an ordered set is represented
    assert sorted(list(tr) + list(ho)) == eps and len(tr) == 7
    with pytest.raises(ValueError):
        common.split_heldout(eps, 10)
    with pytest.raises(ValueError, match=r"valid modes are \['spread', 'time'\]"):
        common.split_heldout(eps, 3, "last")
    with pytest.raises(ValueError, match="needs recorded episodes"):  # synthetic crowds are independent draws
        common.split_heldout(eps, 3, "time")


def test_time_heldout_shares_no_time_step_with_training(eth_ucy_dir, tmp_path):
    """`--heldout time` on ETH-UCY: every held-out window lies in the last 20 % of its recording's train range,
    no training episode of that recording reaches into it, each recording gets its share, and the run records
    the mode."""
    from crowdzoo.scenarios import get_episodes

    eps = get_episodes("eth_ucy", "train", data_dir=str(eth_ucy_dir))
    tr, ho = common.split_heldout(eps, 100, "time")
    again = common.split_heldout(eps, 100, "time")
    assert np.array_equal(tr.indices, again[0].indices) and np.array_equal(ho.indices, again[1].indices)
    ranges = eps.step_ranges()
    assert len(ho) == 100 and not set(tr.indices) & set(ho.indices)
    assert 0.6 * len(eps) < len(tr) < len(eps) - 100  # the episodes straddling each cut are dropped
    for h in ho.indices:
        rec, a, b = ranges[h]
        for t in tr.indices:
            r2, a2, b2 = ranges[t]
            assert r2 != rec or b2 < a, (ranges[h], ranges[t])
    scenes = ("eth", "hotel", "univ", "zara1", "zara2")
    assert {sc: sum(eps[int(i)].scene == sc for i in ho.indices) for sc in scenes} == dict.fromkeys(scenes, 20)
    with pytest.raises(ValueError, match="fewer than its share"):
        common.split_heldout(eps, 300, "time")

    from crowdzoo.cli import main

    out = tmp_path / "eth"
    assert main(["train", "hicrowd", "--algo", "sac", "--dataset", "eth_ucy", "--data-dir", str(eth_ucy_dir),
                 "--transitions", "16", "--num-envs", "2", "--eval-episodes", "5", "--heldout", "time", "--quiet",
                 "--out", str(out)]) == 0
    assert json.loads((out / "train.json").read_text())["options"]["heldout"] == "time"

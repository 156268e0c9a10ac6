"""HiCrowd training: SAC (stable-baselines3) and PPO (rsl-rl) smoke runs, the SB3 adapter, checkpoints."""

from __future__ import annotations

import json
import re
from pathlib import Path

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
def _best_index(points):
    """SELECTION, written out: the best SR among trained points, then the lower NT, the latest on full ties."""
    def nt(p):
        return p["NT"] if p["NT"] is not None and np.isfinite(p["NT"]) else np.inf

    trained = [i for i, p in enumerate(points) if p["gradient_steps"] > 0]
    return max(trained, key=lambda i: (points[i]["SR"], -nt(points[i]), i))


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_training_smoke_saves_a_loadable_policy(algo, tmp_path):
    summary = train(HiCrowdTrainOptions(algo=algo, out=str(tmp_path / algo), seed=3, **TINY))
    out = tmp_path / algo
    assert summary["transitions"] == TINY["transitions"]  # exactly the budget
    for name in ("policy.pt", "policy_last.pt", "curve.json", "curve.png", "train.json", "policy.md"):
        assert (out / name).is_file(), name
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out / "tb"))
    events.Reload()
    steps = [e.step for e in events.Scalars("train/episode_return")]
    assert steps and max(steps) > 0 and steps == sorted(steps)  # training episodes at their transition counts
    assert [e.step for e in events.Scalars("val/SR")][0] == 0
    if algo == "ppo":  # rsl-rl's logger, writing through the scaffold: the env's extras["episode"] and the losses
        assert {"train/success", "train/collision", "loss/surrogate", "policy/action_std"} <= set(events.Tags()["scalars"])
    else:  # SB3's own logger, beside the scaffold's scalars
        sb3 = EventAccumulator(str(out / "tb" / "sac_1"))
        sb3.Reload()
        assert "train/actor_loss" in sb3.Tags()["scalars"]
    curve = json.loads((out / "curve.json").read_text())
    points = curve["points"]
    assert points[0]["transitions"] == 0 and points[0]["gradient_steps"] == 0  # the untrained start
    assert points[-1]["transitions"] == summary["transitions"]
    assert [p["gradient_steps"] for p in points] == sorted(p["gradient_steps"] for p in points)
    best = _best_index(points)
    assert summary["selected_at"] == points[best]["transitions"] and summary["selected"]["gradient_steps"] > 0
    sel, meta = common.load_checkpoint(out / "policy.pt", kind="hicrowd")
    last, last_meta = common.load_checkpoint(out / "policy_last.pt", kind="hicrowd")
    assert meta["selected_at"] == summary["selected_at"] and meta["command"] == summary["command"]
    same = all(torch.equal(sel[k], last[k]) for k in sel)
    assert same == (best == len(points) - 1)
    assert all(0.0 <= x <= 1.0 for x in curve["SR"]) and len(curve["NT"]) == len(curve["transitions"])
    assert (out / "policy.pt").stat().st_size < 5_000_000
    pol = HiCrowdPolicy(checkpoint=out / "policy.pt")
    assert pol.meta["algo"] == algo and pol.meta["transitions"] == summary["transitions"]
    obs = make_hicrowd_env(3, setting="online").reset(seed=0)[0]
    a = pol.act(obs)
    assert a.shape == (3, 2) and np.all(np.isfinite(a))
    assert np.all(np.abs(pol.follow_points(obs)) <= DEFAULT.world.observation_radius)
    # the curve is eval's episode loop with the deployable policy: the final point is `crowdzoo eval` of
    # policy_last.pt on the evenly spaced val episodes
    from crowdzoo.eval.runner import evaluate
    from crowdzoo.scenarios import get_episodes

    val = common.evenly_spaced(get_episodes("synthetic", "val"), TINY["eval_episodes"])
    res = evaluate(HiCrowdPolicy(checkpoint=out / "policy_last.pt"), val, human_policy="orca")
    for k in ("SR", "CR", "TR", "PL"):
        assert res.metrics[k] == pytest.approx(points[-1][k], nan_ok=True), k
    assert summary["val"] == {"episodes": 2, "of": 500} and summary["train_split_episodes"] == 3000
    assert "heldout" not in summary and "heldout" not in meta and meta["val_episodes"] == 2
    card = (out / "policy.md").read_text()
    assert summary["command"] in card and "**kept**" in card and "policies/" not in card
    assert "2 validation episodes" in card and "held-out" not in card


def test_sac_short_run_never_keeps_an_untrained_actor(tmp_path):
    """The short-run bug: with learning_starts = transitions // 10 and a curve point every transitions / 10, the
    first "trained" point came before SAC's first gradient step. Each point now carries the gradient steps
    behind its weights (SB3 trains after an env step once num_timesteps > learning_starts), and policy.pt never
    keeps a point without any, even when that point scores best."""
    B, T = 4, 80
    o = HiCrowdTrainOptions(transitions=T, num_envs=B, eval_episodes=2, eval_points=10, hidden=(16, 16),
                            batch_size=16, quiet=True, out=str(tmp_path / "r"), seed=1)
    assert o.resolved().learning_starts == T // 10 == 8  # the default that made the bug
    summary = train(o)
    points = json.loads((tmp_path / "r" / "curve.json").read_text())["points"]
    ls = 8
    for p in points:  # SB3's schedule: B gradient steps after each env step k with k > learning_starts
        n = p["transitions"]
        want = B * len([k for k in range(B, n + (B if n == T else 0), B) if k > ls])
        assert p["gradient_steps"] == want, p
    assert points[1]["transitions"] == 8 and points[1]["gradient_steps"] == 0  # the point the bug kept
    assert summary["selected"]["gradient_steps"] > 0
    # policy.pt differs from the untrained actor (SB3 seeds it: rebuilt with the same seed and spec)
    common.seed_everything(1)
    r = o.resolved()
    env = make_hicrowd_env(B, setting="online", episodes=[empty_episode(limit=30.0)], planner=_planner(r))
    spec = _actor_spec(r, env, "tanh", "relu")
    untrained = {f"net.{k}": v for k, v in sac_actor(make_sac(r, env), spec).state_dict().items()}
    sel, _ = common.load_checkpoint(tmp_path / "r" / "policy.pt", kind="hicrowd")
    assert sel.keys() == untrained.keys() and not all(torch.equal(sel[k], untrained[k]) for k in sel)
    with pytest.raises(ValueError, match="no actor gradient step"):
        HiCrowdTrainOptions(transitions=8, num_envs=4, learning_starts=8).resolved()


def test_selection_rule():
    from crowdzoo.train.scaffold import select

    def pt(n, g, sr, nt):
        return {"transitions": n, "gradient_steps": g, "SR": sr, "NT": nt}

    # the untrained start and a point before the first gradient step score best, but are never kept
    pts = [pt(0, 0, 0.9, 10.0), pt(300, 0, 0.9, 9.0), pt(600, 40, 0.5, 12.0), pt(900, 80, 0.6, 12.0)]
    s = select(pts)
    assert s.index == 3 and "no trained point beat the untrained start (SR 0.90, NT 10.0 s" in s.warning
    assert "policy.pt keeps the best trained point (SR 0.60, NT 12.0 s at 900 transitions)" in s.warning
    # ties on SR go to the lower NT, full ties to the latest; a trained point beating the start: no warning
    pts = [pt(0, 0, 0.5, 10.0), pt(1, 1, 0.8, 11.0), pt(2, 2, 0.8, 10.5), pt(3, 3, 0.8, 10.5), pt(4, 4, 0.7, 9.0)]
    s = select(pts)
    assert s.index == 3 and s.warning is None
    nan = float("nan")  # NT is NaN without successes: it ranks below any NT
    assert select([pt(0, 0, 0.0, nan), pt(1, 1, 0.0, nan), pt(2, 2, 0.0, nan)]).index == 2
    assert select([pt(0, 0, 0.0, nan), pt(1, 1, 0.2, 30.0), pt(2, 2, 0.2, nan)]).index == 1
    # a trained start (SARL after imitation learning) may be kept, with the warning
    s = select([pt(0, 100, 0.7, 10.0), pt(1, 110, 0.6, 9.0)])
    assert s.index == 0 and s.warning.startswith("no trained point beat the start (") and "keeps the start" in s.warning
    with pytest.raises(ValueError, match="nothing can be kept"):
        select([pt(0, 0, 1.0, 5.0)])


def test_run_folder_budget_and_crash(tmp_path, monkeypatch):
    from crowdzoo.paths import policies_dir
    from crowdzoo.train import scaffold

    monkeypatch.chdir(tmp_path)
    path = scaffold.run_folder("sarl", "eth_ucy", "online")
    assert path.parent == Path("runs/sarl") and re.fullmatch(r"eth_ucy_online_\d{8}-\d{6}", path.name)
    path.mkdir(parents=True)
    assert scaffold.run_folder("sarl", "eth_ucy", "online").name.startswith(path.name)
    with pytest.raises(ValueError, match="inside the shipped policies folder"):
        scaffold.run_folder("hicrowd", "synthetic", "online", policies_dir() / "hicrowd" / "mine")
    with pytest.raises(ValueError, match=r"--transitions 100 is not a multiple of 480 .*ask for 480$"):
        scaffold.check_budget(100, 480, "16 envs × 30 steps per PPO update")
    with pytest.raises(ValueError, match="ask for 960 or 1,440"):
        scaffold.check_budget(1000, 480, "x")
    assert scaffold.whole_units(100_000, 480) == 99_840
    # a crash leaves a readable run folder and re-raises
    eps = [empty_episode(limit=1.0) for _ in range(4)]
    run = scaffold.TrainRun("hicrowd", dataset="synthetic", setting="online", transitions=8, unit=4, unit_text="4 envs",
                            seed=0, eval_episodes=1, command="crowdzoo train hicrowd", label="x", out="crash",
                            quiet=True, episodes=eps[:3], val_episodes=eps[3:])
    with pytest.raises(RuntimeError, match="boom"):
        with run:
            raise RuntimeError("boom")
    failed = json.loads((tmp_path / "crash" / "train.json").read_text())
    assert failed["status"] == "failed: RuntimeError: boom" and (tmp_path / "crash" / "curve.json").is_file()
    with pytest.raises(ValueError, match="already holds a run"):
        scaffold.run_folder("hicrowd", "synthetic", "online", "crash")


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


def test_rsl_rl_adapter_reports_episodes_in_extras():
    """rsl-rl's extras convention: "time_outs" for bootstrapping, "episode" with the ended episodes' outcomes."""
    from crowdzoo.envs.rsl_rl import RslRlVecEnv

    env = make_hicrowd_env(2, setting="offline", episodes=[empty_episode(), empty_episode(pedestrian=True)])
    venv = RslRlVecEnv(env)
    env.reset(options={"episodes": [0, 1]})  # env 0 runs into its time limit; env 1 is run over
    first = {}  # env -> the outcome of its first episode
    for _ in range(3):
        _, _, done, extras = venv.step(torch.tensor([[0.0, 3.0], [3.0, 0.0]]))
        ep = extras["episode"]
        assert (ep == {}) == (not done.any())
        ended = torch.nonzero(done > 0).flatten()
        if ep:
            assert ep["success"].shape == ended.shape
            assert torch.equal(extras["time_outs"][ended], ep["timeout"])  # timeouts bootstrap, nothing else
            for j, b in enumerate(ended.tolist()):
                first.setdefault(b, {k: v[j].item() for k, v in ep.items()})
        assert torch.all(extras["time_outs"][done == 0] == 0)
    assert first == {0: {"success": 0.0, "collision": 0.0, "timeout": 1.0},
                     1: {"success": 0.0, "collision": 1.0, "timeout": 0.0}}


def test_training_is_deterministic_by_seed_and_unperturbed_by_curve_points(tmp_path):
    kw = {**TINY, "transitions": 48, "seed": 5}
    a = train(HiCrowdTrainOptions(**{**kw, "out": str(tmp_path / "a"), "eval_points": 1}))
    b = train(HiCrowdTrainOptions(**{**kw, "out": str(tmp_path / "b"), "eval_points": 1}))
    c = train(HiCrowdTrainOptions(**{**kw, "out": str(tmp_path / "c"), "eval_points": 4}))
    for name in ("policy.pt", "policy_last.pt"):
        sa, _ = common.load_checkpoint(tmp_path / "a" / name, kind="hicrowd")
        sb, _ = common.load_checkpoint(tmp_path / "b" / name, kind="hicrowd")
        assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa), name
    assert a["final"]["SR"] == b["final"]["SR"] and a["final"]["PL"] == b["final"]["PL"]
    # more curve points, the same training: evaluation leaves the random generators as it found them
    sa, _ = common.load_checkpoint(tmp_path / "a" / "policy_last.pt", kind="hicrowd")
    sc, _ = common.load_checkpoint(tmp_path / "c" / "policy_last.pt", kind="hicrowd")
    assert all(torch.equal(sa[k], sc[k]) for k in sa) and len(c["card_rows"]) and c["final"]["PL"] == a["final"]["PL"]


def test_cost_flags_round_trip_through_the_cli():
    import shlex

    from crowdzoo.cli import _cost, build_parser
    from crowdzoo.config import MPC_COSTS, mpc_cost
    from crowdzoo.train.hicrowd import cost_flags

    assert cost_flags(MPC_COSTS["paper"].to_record()) == []
    assert cost_flags(MPC_COSTS["margin"].to_record()) == [("--cost", "margin")]
    odd = mpc_cost("margin", lookahead=2.0, lookahead_weight=1.5)
    assert cost_flags(odd.to_record()) == [("--cost", "margin"), ("--lookahead", 2.0), ("--lookahead-weight", 1.5)]
    assert cost_flags({"safety": "nearest", "margin": 0.6}) == [("--cost", "nearest"), ("--margin", 0.6)]  # mpc_options
    for cost in (*MPC_COSTS.values(), odd, mpc_cost(None, safety_weight=0.3), mpc_cost("lookahead", margin=0.7)):
        words = ["train", "hicrowd"] + [str(w) for f in cost_flags(cost.to_record()) for w in f]
        got = _cost(build_parser().parse_args(shlex.split(" ".join(words))))
        assert (got or MPC_COSTS["paper"]) == cost


def test_cli_train_runs(tmp_path, capsys):
    from crowdzoo.cli import build_parser, main
    from crowdzoo.train.hicrowd import options_from_args

    rc = main(["train", "hicrowd", "--algo", "sac", "--transitions", "24", "--num-envs", "2", "--eval-episodes",
               "1", "--out", str(tmp_path / "cli"), "--quiet", "--setting", "offline", "--cost", "margin",
               "--prior", "carrot", "--lookahead", "2", "--lookahead-weight", "1.5"])
    assert rc == 0
    assert (tmp_path / "cli" / "policy.pt").is_file()
    printed = capsys.readouterr()
    assert f"wrote {tmp_path / 'cli'}/" in printed.out and "policy.pt keeps the point" in printed.out
    assert "policies/" not in printed.out + printed.err and "cp " not in printed.out  # never a shipped file
    pol = HiCrowdPolicy(checkpoint=tmp_path / "cli" / "policy.pt")  # the checkpoint carries its MPC and prior
    assert pol.meta["mpc_cost"] == {"preset": None, "safety": "nearest", "safety_weight": 0.1, "margin": 0.6,
                                    "margin_weight": 20.0, "lookahead": 2.0, "lookahead_weight": 1.5}
    assert (pol.mpc.safety, pol.mpc.safety_weight, pol.mpc.margin, pol.mpc.margin_weight) == ("nearest", 0.1, 0.6, 20.0)
    assert (pol.mpc.lookahead, pol.mpc.lookahead_weight) == (2.0, 1.5)
    assert pol.meta["actor_spec"]["prior"] == "carrot"
    # the recorded command is the run's: parsed again, it gives the same options
    command = pol.meta["command"]
    assert command.startswith("crowdzoo train hicrowd --dataset synthetic --setting offline "
                              "--transitions 24 --num-envs 2 --eval-episodes 1 --prior carrot --cost margin")
    args = build_parser().parse_args(command.split()[1:])
    from crowdzoo.cli import _cost

    args.mpc_cost = _cost(args)
    again = options_from_args(args).resolved()
    assert (again.cost, again.prior, again.transitions, again.num_envs, again.eval_episodes, again.setting) == (
        pol.cost, "carrot", 24, 2, 1, "offline")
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
    assert main(["train", "hicrowd", "--transitions", "30", "--out", str(tmp_path / "odd")]) == 2
    assert "not a multiple of 4 (4 envs stepped together)" in capsys.readouterr().err
    from crowdzoo.paths import policies_dir

    assert main(["train", "hicrowd", "--transitions", "8", "--out", str(policies_dir() / "hicrowd" / "x")]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if "compiling numba kernels" not in line]
    assert len(err) == 1 and "inside the shipped policies folder" in err[0]  # beside the first-run notice, if any
    assert not (policies_dir() / "hicrowd" / "x").exists()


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


def test_hicrowd_trains_and_deploys_on_a_map(tmp_path):
    """On a map the actor reads the range scan: a run on doorway trains on observations with the scan, and the loaded
    policy drives the world as its decision env did, from the world's own observations; obstacle-free observations
    are refused with what the actor was trained on."""
    from crowdzoo.cli import main
    from crowdzoo.control.planner import PlannerConfig
    from crowdzoo.core.observation import observation_dim
    from crowdzoo.envs.options import EnvOptions
    from crowdzoo.policies.hicrowd import actor_follow_points

    out = tmp_path / "door"
    assert main(["train", "hicrowd", "--dataset", "doorway", "--transitions", "48", "--num-envs", "2",
                 "--eval-episodes", "2", "--quiet", "--setting", "offline", "--out", str(out)]) == 0
    pol = HiCrowdPolicy(checkpoint=out / "policy.pt")
    K, beams = DEFAULT.world.max_humans_observed, DEFAULT.world.scan_beams
    assert pol.scan_beams == beams and pol.obs_dim == observation_dim(K, beams)
    assert pol.spec["obs_dim"] == pol.obs_dim + 2

    env = make_hicrowd_env(1, setting="offline", dataset="doorway", split="val", planner=PlannerConfig(),
                           cost=pol.cost)
    o, _ = env.reset(options={"episodes": [3]})
    for _ in range(3):
        o, *_ = env.step(actor_follow_points(pol.actor, pol.spec, o))
    opts = EnvOptions(dataset="doorway", human_policy="replay", split="val")
    world = opts.make_world(1)
    world.reset([opts.episode_set()[3]])
    pol.reset()
    for _ in range(3 * DEFAULT.mpc.steps_per_decision):
        world.step(pol.act(world.observe()[0]))
    np.testing.assert_array_equal(world.robot_pose, env.world.robot_pose)
    with pytest.raises(ValueError, match="trained on a map dataset"):
        pol.act(np.zeros((1, observation_dim(K)), np.float32))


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


def test_evenly_spaced_picks_in_order():
    assert list(common.evenly_spaced_indices(10, 3)) == [1, 5, 8]  # every part of an ordered set is represented
    assert list(common.evenly_spaced_indices(4, 4)) == [0, 1, 2, 3]
    view = common.evenly_spaced(list("abcdefghij"), 3)
    assert list(view) == ["b", "f", "i"] and view[-1] == "i" and len(view) == 3
    for k in (0, 11):
        with pytest.raises(ValueError, match="ask for 1 to 10"):
            common.evenly_spaced_indices(10, k)


def test_curve_runs_on_evenly_spaced_val_episodes_disjoint_from_training(tmp_path, monkeypatch):
    """Every curve point runs exactly the `eval_episodes` evenly spaced episodes of the val split, training gets the
    whole train split, and the two share no episode (their names carry the split: synthetic/val/0049 vs
    synthetic/train/...)."""
    import crowdzoo.eval.runner as runner
    import crowdzoo.train.hicrowd as hicrowd
    from crowdzoo.scenarios import get_episodes

    curve_names, trained_on = [], []
    evaluate, train_env = runner.evaluate, hicrowd._train_env

    def spy_evaluate(policy, episodes, **kw):
        curve_names.append([ep.name for ep in episodes])
        return evaluate(policy, episodes, **kw)

    def spy_train_env(o, episodes):
        trained_on.append(episodes)
        return train_env(o, episodes)

    monkeypatch.setattr(runner, "evaluate", spy_evaluate)
    monkeypatch.setattr(hicrowd, "_train_env", spy_train_env)
    summary = train(HiCrowdTrainOptions(**{**TINY, "eval_episodes": 5, "transitions": 48}, out=str(tmp_path / "r")))
    val = get_episodes("synthetic", "val")
    want = [val[i].name for i in (50, 150, 250, 350, 450)]
    assert want == [f"synthetic/val/{i:04d}" for i in (50, 150, 250, 350, 450)]
    points = json.loads((tmp_path / "r" / "curve.json").read_text())["points"]
    assert len(curve_names) == len(points) >= 2 and all(n == want for n in curve_names)
    (train_eps,) = trained_on
    train_names = {ep.name for ep in train_eps}
    assert len(train_names) == len(get_episodes("synthetic", "train")) == 3000  # the whole train split
    assert not train_names & set(want) and all(n.startswith("synthetic/train/") for n in train_names)
    assert summary["val"] == {"episodes": 5, "of": 500}
    with pytest.raises(ValueError, match="the synthetic val split has only 500 episodes"):
        train(HiCrowdTrainOptions(**{**TINY, "eval_episodes": 501}, out=str(tmp_path / "big")))


def test_eth_ucy_curve_draws_every_scene_of_the_val_split(eth_ucy_dir, tmp_path):
    """ETH-UCY's val split is ordered by scene: ten evenly spaced episodes come from all five scenes, and none is a
    training episode."""
    from crowdzoo.scenarios import get_episodes
    from crowdzoo.train import scaffold

    run = scaffold.TrainRun("hicrowd", dataset="eth_ucy", setting="offline", transitions=8, unit=4, unit_text="4 envs",
                            seed=0, eval_episodes=10, command="crowdzoo train hicrowd", label="x", quiet=True,
                            data_dir=str(eth_ucy_dir), out=str(tmp_path / "eth"))
    val = get_episodes("eth_ucy", "val", data_dir=str(eth_ucy_dir))
    names = [ep.name for ep in run.val]
    assert names == [val[int(i)].name for i in common.evenly_spaced_indices(len(val), 10)]
    assert {ep.scene for ep in run.val} == {"eth", "hotel", "univ", "zara1", "zara2"}
    assert all(n.startswith("eth_ucy/val/") for n in names)
    assert len(run.train) == len(get_episodes("eth_ucy", "train", data_dir=str(eth_ucy_dir)))
    assert not {ep.name for ep in run.train} & set(names)


def test_a_checkpoint_with_pickled_objects_is_refused_without_torchs_advice(tmp_path):
    """torch's weights-only error advises `weights_only=False`, which would run the file's code: crowdzoo never
    passes that advice on."""
    from fractions import Fraction

    import torch

    torch.save({"format": "crowdzoo-checkpoint", "obj": Fraction(1, 3)}, tmp_path / "evil.pt")
    with pytest.raises(ValueError) as err:
        common.load_checkpoint(tmp_path / "evil.pt", kind="hicrowd")
    msg = str(err.value)
    assert "pickled objects" in msg and "weights_only" not in msg and "\n" not in msg


def test_the_default_command_trains_the_recommended_recipe_and_paper_is_one_flag():
    """`crowdzoo train hicrowd` with no recipe flag trains the recommended recipe (the plan prior anchored to it
    over the lookahead cost); `--recipe paper` is HiCrowd's equations; single flags override a recipe's parts and
    the recorded command names only what differs from its recipe."""
    from crowdzoo.config import MPC_COSTS
    from crowdzoo.train.hicrowd import RECIPES, command_line

    rec = HiCrowdTrainOptions().resolved()
    assert (rec.recipe, rec.prior, rec.prior_anchor, rec.cost) == ("recommended", "plan", 1.0, MPC_COSTS["lookahead"])
    paper = HiCrowdTrainOptions(recipe="paper").resolved()
    assert (paper.prior, paper.prior_anchor, paper.cost) == ("goal", 0.0, MPC_COSTS["paper"])
    assert "--recipe paper" in command_line(HiCrowdTrainOptions(recipe="paper"), paper)
    # the recommended recipe's line is the bare command, which the model cards print
    for d, s in (("synthetic", "online"), ("eth_ucy", "offline")):
        raw = HiCrowdTrainOptions(dataset=d, setting=s)
        assert command_line(raw, raw.resolved()) == f"crowdzoo train hicrowd --dataset {d} --setting {s}"
    raw = HiCrowdTrainOptions(seed=2, transitions=100_000)
    assert command_line(raw, raw.resolved()) == "crowdzoo train hicrowd --dataset synthetic --setting online --seed 2"
    assert "--prior" not in command_line(HiCrowdTrainOptions(), rec) and "--cost" not in command_line(HiCrowdTrainOptions(), rec)
    mixed_raw = HiCrowdTrainOptions(cost=MPC_COSTS["margin"])
    assert "--cost margin" in command_line(mixed_raw, mixed_raw.resolved())
    ppo = HiCrowdTrainOptions(algo="ppo").resolved()
    assert (ppo.prior, ppo.prior_anchor, ppo.cost) == ("none", 0.0, MPC_COSTS[RECIPES["recommended"]["cost"]])
    with pytest.raises(ValueError, match="valid recipes"):
        HiCrowdTrainOptions(recipe="best").resolved()
    assert rec.hold == "point" and paper.hold == "point"
    held = HiCrowdTrainOptions(hold="residual")
    assert command_line(held, held.resolved()).endswith("--hold residual")
    with pytest.raises(ValueError, match="--prior plan"):
        HiCrowdTrainOptions(recipe="paper", hold="residual").resolved()
    with pytest.raises(ValueError, match="valid holds"):
        HiCrowdTrainOptions(hold="world").resolved()


def test_seeds_run_side_by_side_on_ray_as_they_would_alone(tmp_path):
    """`crowdzoo train hicrowd --seeds 3,4 --workers 2`: each seed is a run of its own, and a seed trains the same
    weights on a Ray worker as in this process."""
    pytest.importorskip("ray")
    from crowdzoo.cli import main
    from crowdzoo.train.seeds import parse_seeds

    base = ["train", "hicrowd", "--algo", "sac", "--transitions", "32", "--num-envs", "4", "--eval-episodes", "2",
            "--quiet"]
    assert main(base + ["--seeds", "3,4", "--workers", "2", "--out", str(tmp_path / "s")]) == 0
    summary = json.loads((tmp_path / "s" / "seeds.json").read_text())
    assert [r["seed"] for r in summary["seeds"]] == [3, 4] and summary["best_seed"] in (3, 4)
    assert main(base + ["--seed", "4", "--out", str(tmp_path / "alone")]) == 0
    a, _ = common.load_checkpoint(tmp_path / "s" / "seed4" / "policy_last.pt", kind="hicrowd")
    b, _ = common.load_checkpoint(tmp_path / "alone" / "policy_last.pt", kind="hicrowd")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(ValueError, match="distinct"):
        parse_seeds("1,1")
    assert main(base + ["--workers", "2", "--out", str(tmp_path / "x")]) == 2

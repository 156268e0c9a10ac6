"""CrowdAttn (Liu et al., ICRA 2023): attention graph with masks, GRU state, action mapping, rsl-rl model, training."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("rsl_rl")

from crowdzoo.config import DEFAULT  # noqa: E402
from crowdzoo.core.observation import observation_dim, split_observation  # noqa: E402
from crowdzoo.policies.crowdattn import (  # noqa: E402
    CrowdAttnConfig,
    CrowdAttnNet,
    CrowdAttnPolicy,
    crowd_inputs,
    velocity_to_control,
)
from crowdzoo.policies.sarl import save_checkpoint  # noqa: E402

from obs_helpers import K, garble_padding, random_obs  # noqa: E402


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return CrowdAttnNet().eval()


def test_constant_velocity_predictions_in_the_edges():
    cfg = CrowdAttnConfig()
    obs = random_obs(np.random.default_rng(0), 4, observed=[0, 1, 3, K])
    robot, edges, mask = crowd_inputs(torch.as_tensor(obs), cfg)
    parts = split_observation(obs)
    assert robot.shape == (4, 5) and edges.shape == (4, K, 2 * (cfg.pred_steps + 1)) and mask.shape == (4, K)
    b, i, k = 3, 2, cfg.pred_steps
    expect = parts.humans[b, i, 0:2] + parts.humans[b, i, 2:4] * k * cfg.pred_interval
    np.testing.assert_allclose(edges[b, i, 2 * k : 2 * k + 2].numpy(), expect, rtol=1e-5)
    assert torch.all(edges[mask == 0] == 0)


def test_encoder_shapes_masks_and_empty_crowd(net):
    enc = net.encoder
    rng = np.random.default_rng(1)
    obs = random_obs(rng, 6, observed=[0, 1, 2, 4, K, 0])
    out, w = enc(torch.as_tensor(obs), return_attention=True)
    assert out.shape == (6, enc.out_dim) and torch.isfinite(out).all()
    mask = torch.as_tensor(split_observation(obs).mask)
    assert torch.all(w[mask == 0] == 0)
    torch.testing.assert_close(w.sum(-1)[1:5], torch.ones(4))
    assert w[0].sum() == 0 and w[5].sum() == 0
    # with nobody observed the crowd half of the GRU input is the embedding of a zero crowd vector, and equals
    # the K = 0 encoding
    zero = enc.crowd_embed(torch.zeros(enc.cfg.human_dim))
    torch.testing.assert_close(out[0, enc.cfg.embedding_size :], zero)
    torch.testing.assert_close(out[0], enc(torch.as_tensor(obs[:1, :6]))[0])
    # leading (T, B) dimensions, as rsl-rl's recurrent update feeds them
    assert enc(torch.as_tensor(obs).view(2, 3, -1)).shape == (2, 3, enc.out_dim)


def test_padding_rows_change_nothing(net):
    rng = np.random.default_rng(2)
    obs = random_obs(rng, 8)
    g = garble_padding(rng, obs)
    assert not np.array_equal(obs, g)
    with torch.no_grad():
        assert torch.equal(net.encoder(torch.as_tensor(obs)), net.encoder(torch.as_tensor(g)))
    a, b = CrowdAttnPolicy(net=net), CrowdAttnPolicy(net=net)
    for _ in range(3):
        np.testing.assert_array_equal(a.act(obs), b.act(g))


def test_action_mapping_is_the_papers():
    dt, r = DEFAULT.world.dt, DEFAULT.robot
    vel = np.array([
        [0.8, 0.0],  # straight ahead
        [math.cos(0.2) * 0.5, math.sin(0.2) * 0.5],  # small turn to the left: ω = 0.2 / dt
        [0.0, -0.7],  # to the right: turn clipped to −ω_max
        [3.0, 4.0],  # too fast: v clipped to v_max
        [0.0, 0.0],  # stop, no turn
    ])
    u = velocity_to_control(vel)
    np.testing.assert_allclose(u[0], [0.8, 0.0])
    np.testing.assert_allclose(u[1], [0.5, 0.2 / dt], rtol=1e-9)
    np.testing.assert_allclose(u[2], [0.7, -r.omega_max])
    np.testing.assert_allclose(u[3], [r.v_max, r.omega_max])
    np.testing.assert_allclose(u[4], [0.0, 0.0])
    with pytest.raises(ValueError, match="velocity"):
        velocity_to_control(np.zeros(2))


def test_holonomic_env_steps_the_mapped_action():
    import crowdzoo
    from crowdzoo.train.crowdattn import HolonomicCrowdEnv

    a_env = HolonomicCrowdEnv(crowdzoo.vector_env(3), reward="crowdzoo")
    b_env = crowdzoo.vector_env(3)
    oa, _ = a_env.reset(seed=5)
    ob, _ = b_env.reset(seed=5)
    np.testing.assert_array_equal(oa, ob)
    rng = np.random.default_rng(0)
    for _ in range(4):
        v = rng.uniform(-1, 1, (3, 2))
        ra = a_env.step(v)
        rb = b_env.step(velocity_to_control(v))
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_array_equal(ra[1], rb[1])
    assert a_env.single_action_space.shape == (2,)


def test_crowdnav_pp_reward_terms():
    from crowdzoo.train.crowdattn import CrowdNavPPReward, crowdnav_pp_reward

    r, cfg = CrowdNavPPReward(), CrowdAttnConfig()
    obs = np.zeros((4, observation_dim(1)), np.float32)
    obs[:, 4] = 5.0
    obs[3, 6:10] = (1.0, 0.0, -2.0, 0.0)  # heading at the robot: at it after 0.5 s (prediction step 2)
    obs[3, 10] = 1.0
    infos = {"goal": np.array([True, False, False, False]), "collision": np.array([False, True, False, False]),
             "min_distance": np.array([3.0, 0.3, 3.0, 1.0]), "progress": np.array([0.1, 0.1, 0.07, 0.05])}
    out = crowdnav_pp_reward(infos, obs, cfg)
    assert out[0] == pytest.approx(r.success_reward)
    assert out[1] == pytest.approx(r.collision_penalty)
    assert out[2] == pytest.approx(r.potential_factor * 0.07)
    # steps 2 (0.5 s, 0 m away) and 3 (0.75 s, 0.5 m: not inside d_c) -> the worst is step 2's −20/2^3
    assert out[3] == pytest.approx(r.potential_factor * 0.05 + r.collision_penalty / 2**3)


def test_hidden_state_per_env_and_reset(net):
    rng = np.random.default_rng(3)
    seq = [random_obs(rng, 3) for _ in range(4)]
    pol = CrowdAttnPolicy(net=net)
    for o in seq[:3]:
        pol.act(o)
    before = pol.h.clone()
    pol.reset(np.array([1]))
    assert torch.all(pol.h[:, 1] == 0) and torch.equal(pol.h[:, [0, 2]], before[:, [0, 2]])
    got = pol.act(seq[3])
    fresh = CrowdAttnPolicy(net=net).act(seq[3][1:2])  # env 1 starts a new episode: as a fresh policy
    np.testing.assert_allclose(got[1], fresh[0], atol=1e-6)
    # recurrence matters: env 0's action depends on its history
    assert not np.allclose(got[0], CrowdAttnPolicy(net=net).act(seq[3][0:1])[0])
    with pytest.raises(ValueError, match="reset"):
        pol.act(seq[0][:2])


def test_batched_equals_single(net):
    rng = np.random.default_rng(4)
    seq = [random_obs(rng, 4) for _ in range(3)]
    batch = CrowdAttnPolicy(net=net)
    singles = [CrowdAttnPolicy(net=net) for _ in range(4)]
    for o in seq:
        a = batch.act(o)
        s = np.concatenate([p.act(o[i : i + 1]) for i, p in enumerate(singles)])
        np.testing.assert_allclose(a, s, atol=1e-6)


def test_rsl_rl_model_rollout_equals_update_mode():
    """PPO recomputes log-probs over padded trajectories (T, n, D); that must equal the step-by-step rollout."""
    from tensordict import TensorDict

    from crowdzoo.policies.crowdattn import CrowdAttnModel

    rng = np.random.default_rng(5)
    T, n = 5, 3
    seq = torch.as_tensor(np.stack([random_obs(rng, n) for _ in range(T)]))
    td0 = TensorDict({"policy": seq[0]}, batch_size=[n])
    torch.manual_seed(0)
    model = CrowdAttnModel(td0, {"actor": ["policy"]}, "actor", 2,
                           distribution_cfg={"class_name": "GaussianDistribution", "init_std": 0.5})
    steps = [model(TensorDict({"policy": seq[t]}, batch_size=[n])) for t in range(T)]
    rollout = torch.stack(steps)
    h0 = torch.zeros(1, n, model.rnn.rnn.hidden_size)
    full = model(TensorDict({"policy": seq}, batch_size=[T, n]), masks=torch.ones(T, n, dtype=torch.bool),
                 hidden_state=h0)
    torch.testing.assert_close(full.reshape(T, n, 2), rollout, atol=1e-5, rtol=1e-5)
    # the inference net loads the actor's weights and gives the same mean actions
    net = CrowdAttnNet()
    net.load_state_dict({k: v for k, v in model.state_dict().items() if not k.startswith("distribution.")})
    pol = CrowdAttnPolicy(net=net)
    for t in range(T):
        np.testing.assert_allclose(pol.velocity(seq[t].numpy()), rollout[t].detach().numpy(), atol=1e-5)


def test_checkpoint_errors(tmp_path, net):
    with pytest.raises(FileNotFoundError, match="crowdzoo train crowdattn --dataset eth_ucy --setting online"):
        CrowdAttnPolicy(checkpoint=tmp_path / "missing.pt", dataset="eth_ucy")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00garbage")
    with pytest.raises(ValueError, match="corrupt"):
        CrowdAttnPolicy(checkpoint=bad)
    wrong = save_checkpoint(tmp_path / "sarl.pt", "sarl", net.state_dict(), {})
    with pytest.raises(ValueError, match="'sarl'"):
        CrowdAttnPolicy(checkpoint=wrong)
    state = {k: v for k, v in net.state_dict().items() if not k.startswith("encoder.qkv")}
    mism = save_checkpoint(tmp_path / "mism.pt", "crowdattn", state, {})
    with pytest.raises(ValueError, match="does not match"):
        CrowdAttnPolicy(checkpoint=mism)


def test_training_smoke_saves_and_loads(tmp_path):
    import json

    from crowdzoo.train.crowdattn import main

    out = tmp_path / "run"
    args = argparse.Namespace(dataset="synthetic", setting="offline", data_dir=None, backend="kinematic",
                              transitions=120, seed=0, num_envs=2, out=str(out), eval_episodes=2, quiet=True)
    assert main(args) == 0
    for name in ("policy.pt", "policy_last.pt", "policy.md", "curve.json", "curve.png", "train.json"):
        assert (out / name).is_file(), name
    path = out / "policy.pt"
    assert path.stat().st_size < 5e6
    blob = torch.load(path, weights_only=True)
    assert blob["kind"] == "crowdattn" and blob["meta"]["predictor"] == "constant velocity"
    assert blob["meta"]["transitions"] == 120  # exactly the budget: 2 PPO updates of 2 envs × 30 steps
    points = json.loads((out / "curve.json").read_text())["points"]
    assert points[0]["gradient_steps"] == 0 and blob["meta"]["selected"]["gradient_steps"] > 0
    summary = json.loads((out / "train.json").read_text())
    assert summary["train_episodes"] >= 0 and summary["command"].startswith("crowdzoo train crowdattn ")
    assert summary["val"] == {"episodes": 2, "of": 500} and summary["train_split_episodes"] == 3000
    pol = CrowdAttnPolicy(checkpoint=path)
    obs = random_obs(np.random.default_rng(6), 2)
    u = pol.act(obs)
    assert u.shape == (2, 2) and np.all(np.isfinite(u))
    assert np.all(u[:, 0] <= DEFAULT.robot.v_max) and np.all(np.abs(u[:, 1]) <= DEFAULT.robot.omega_max)
    with pytest.raises(ValueError, match=r"not a multiple of 60 \(2 envs × 30 steps per PPO update\)"):
        main(argparse.Namespace(**{**vars(args), "transitions": 100, "out": str(tmp_path / "odd")}))

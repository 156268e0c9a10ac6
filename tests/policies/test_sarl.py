"""SARL (Chen et al., ICRA 2019): value network with masks, one-step lookahead, action set, training, checkpoints."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from crowdzoo.config import DEFAULT  # noqa: E402
from crowdzoo.core.observation import observation_dim, split_observation  # noqa: E402
from crowdzoo.policies.sarl import (  # noqa: E402
    SARLConfig,
    SARLPolicy,
    SARLValueNetwork,
    crowdnav_reward,
    lookahead,
    save_checkpoint,
    unicycle_action_set,
)

from obs_helpers import K, garble_padding, random_obs  # noqa: E402


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return SARLValueNetwork().eval()


def test_value_shapes_with_variable_crowds(net):
    rng = np.random.default_rng(0)
    obs = random_obs(rng, 7, observed=[0, 1, 2, 5, K, K, 3])
    v, w = net(torch.as_tensor(obs), return_attention=True)
    assert v.shape == (7,) and w.shape == (7, K)
    assert torch.isfinite(v).all()
    mask = torch.as_tensor(split_observation(obs).mask)
    # attention is a distribution over the observed pedestrians only, and all-zero with nobody observed
    assert torch.all(w[mask == 0] == 0)
    sums = w.sum(-1)
    assert sums[0] == 0
    assert torch.allclose(sums[1:], torch.ones(6), atol=1e-5)
    # any leading batch shape, and any K (the network is size-agnostic)
    assert net(torch.as_tensor(obs).view(7, 1, -1)).shape == (7, 1)
    obs20 = random_obs(rng, 3, K=20)
    assert net(torch.as_tensor(obs20)).shape == (3,)


def test_padding_rows_change_nothing(net):
    rng = np.random.default_rng(1)
    obs = random_obs(rng, 16)
    g = garble_padding(rng, obs)
    assert not np.array_equal(obs, g)
    with torch.no_grad():
        assert torch.equal(net(torch.as_tensor(obs)), net(torch.as_tensor(g)))
    pol = SARLPolicy(model=net)
    np.testing.assert_array_equal(pol.act(obs), pol.act(g))


def test_empty_crowd_value_is_the_robot_only_value(net):
    rng = np.random.default_rng(2)
    obs = random_obs(rng, 5, observed=[0] * 5)
    robot_only = obs[:, :6]  # K = 0: the robot state alone
    with torch.no_grad():
        torch.testing.assert_close(net(torch.as_tensor(obs)), net(torch.as_tensor(robot_only)))
    # and a pedestrian that is observed does change the value
    one = random_obs(rng, 5, observed=[1] * 5)
    one[:, :6] = obs[:, :6]
    with torch.no_grad():
        assert not torch.allclose(net(torch.as_tensor(one)), net(torch.as_tensor(obs)))


def test_action_set_is_crowdnav_unicycle_within_limits():
    cfg = SARLConfig()
    a = unicycle_action_set(cfg)
    assert a.shape == (1 + cfg.speed_samples * cfg.rotation_samples, 2)
    np.testing.assert_array_equal(a[0], [0.0, 0.0])
    speeds = np.unique(a[1:, 0])
    assert len(speeds) == cfg.speed_samples
    assert speeds.max() == pytest.approx(DEFAULT.robot.v_max)
    # exponential spacing: (e^{(i+1)/n} − 1)/(e − 1), so consecutive gaps grow by e^{1/n}
    gaps = np.diff(np.concatenate([[0.0], speeds]))
    np.testing.assert_allclose(gaps[1:] / gaps[:-1], math.exp(1 / cfg.speed_samples), rtol=1e-9)
    rot = np.unique(a[1:, 1])
    assert len(rot) == cfg.rotation_samples
    assert rot.min() == pytest.approx(-DEFAULT.robot.omega_max) and rot.max() == pytest.approx(DEFAULT.robot.omega_max)
    assert np.all(a[:, 0] >= DEFAULT.robot.v_min) and np.all(a[:, 0] <= DEFAULT.robot.v_max)


def test_lookahead_matches_the_world_for_the_robot_and_constant_velocity_humans():
    from crowdzoo.core.world import World
    from crowdzoo.humans import make_behaviour
    from crowdzoo.scenarios import get_episodes

    ep = get_episodes("synthetic", "test")[3]
    world = World(1, make_behaviour("replay", DEFAULT))
    world.reset([ep])
    for _ in range(5):
        world.step(np.array([[0.6, 0.3]]))
    obs, _ = world.observe()
    cfg = SARLConfig()
    actions = unicycle_action_set(cfg)
    nxt, reward, terminal = lookahead(torch.as_tensor(obs), torch.as_tensor(actions, dtype=torch.float32), cfg)
    assert nxt.shape == (1, len(actions), obs.shape[1]) and reward.shape == terminal.shape == (1, len(actions))
    j = 37
    world.step(actions[j][None])
    real, _ = world.observe()
    # robot motion (exact arc) and goal in the new frame agree with the world
    np.testing.assert_allclose(nxt[0, j, :6].numpy(), real[0, :6], atol=1e-4)
    # observed pedestrians move at constant velocity: p' = R(−Δθ)(p + v dt − Δx)
    p = split_observation(obs).humans[0]
    m = split_observation(obs).mask[0] > 0.5
    q = split_observation(nxt[0, j].numpy()).humans
    dx, dy = real[0, 4] - nxt[0, j, 4].item(), 0.0  # (identical goal: no offset)
    assert abs(dx) < 1e-4 and dy == 0.0
    v, w = actions[j]
    dt = DEFAULT.world.dt
    th = w * dt
    chord = v * dt * math.sin(th / 2) / (th / 2)
    rx, ry = chord * math.cos(th / 2), chord * math.sin(th / 2)
    px, py = p[m, 0] + p[m, 2] * dt - rx, p[m, 1] + p[m, 3] * dt - ry
    np.testing.assert_allclose(q[m, 0], math.cos(th) * px + math.sin(th) * py, atol=1e-4)
    np.testing.assert_allclose(q[m, 1], -math.sin(th) * px + math.cos(th) * py, atol=1e-4)


def test_lookahead_reward_is_crowdnav():
    cfg = SARLConfig()
    dc = DEFAULT.world.collision_distance
    obs = np.zeros((3, observation_dim(2)), np.float32)
    obs[:, 4] = 5.0
    obs[0, 6:8] = (dc * 0.5, 0.0)  # a pedestrian inside d_c: every action collides
    obs[0, 6 + 8] = 1.0
    obs[1, 4] = 0.05  # goal within reach: stopping reaches it
    obs[2, 6:8] = (0.0, dc + 0.1)  # pedestrian 0.1 m of gap away, to the left: discomfort when not moving away
    obs[2, 6 + 8] = 1.0
    acts = torch.tensor([[0.0, 0.0]])
    _, r, term = lookahead(torch.as_tensor(obs), acts, cfg)
    assert r[0, 0] == pytest.approx(cfg.collision_penalty) and term[0, 0]
    assert r[1, 0] == pytest.approx(cfg.success_reward) and term[1, 0]
    expect = (0.1 - cfg.discomfort_dist) * cfg.discomfort_penalty_factor * DEFAULT.world.dt
    assert r[2, 0].item() == pytest.approx(expect, abs=1e-5) and not term[2, 0]
    np.testing.assert_allclose(
        crowdnav_reward(np.array([-0.1, 0.5, 0.1, np.inf]), np.array([False, True, False, False]),
                        np.array([True, False, False, False]), cfg, 0.1),
        [cfg.collision_penalty, cfg.success_reward, expect, 0.0])


def test_batched_decisions_equal_single_decisions(net):
    rng = np.random.default_rng(3)
    obs = random_obs(rng, 6)
    pol = SARLPolicy(model=net)
    batch = pol.act(obs)
    single = np.concatenate([pol.act(obs[i : i + 1]) for i in range(6)])
    np.testing.assert_array_equal(batch, single)
    vals = pol.action_values(obs)
    np.testing.assert_array_equal(batch, pol.actions_np[vals.argmax(-1)])


def test_checkpoint_errors(tmp_path, net):
    with pytest.raises(FileNotFoundError, match="crowdzoo train sarl --dataset synthetic --setting offline"):
        SARLPolicy(checkpoint=tmp_path / "nope.pt", setting="offline")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="corrupt"):
        SARLPolicy(checkpoint=bad)
    other = save_checkpoint(tmp_path / "other.pt", "crowdattn", net.state_dict(), {})
    with pytest.raises(ValueError, match="'crowdattn'"):
        SARLPolicy(checkpoint=other)
    small = SARLValueNetwork(SARLConfig(mlp3_dims=(20, 1)))
    mism = save_checkpoint(tmp_path / "mism.pt", "sarl", small.state_dict(), {"sarl": SARLConfig().to_dict()})
    with pytest.raises(ValueError, match="does not match"):
        SARLPolicy(checkpoint=mism)
    with pytest.raises(ValueError, match="dataset"):
        SARLPolicy(dataset="mars")


def test_training_smoke_saves_and_loads(tmp_path):
    import json

    from crowdzoo.train.sarl import main

    out = tmp_path / "run"
    args = argparse.Namespace(dataset="synthetic", setting="online", data_dir=None, backend="kinematic",
                              transitions=40, seed=0, num_envs=4, out=str(out), eval_episodes=1, quiet=True)
    assert main(args) == 0
    for name in ("policy.pt", "policy_last.pt", "policy.md", "curve.json", "curve.png", "train.json"):
        assert (out / name).is_file(), name
    path = out / "policy.pt"
    assert path.stat().st_size < 5e6
    blob = torch.load(path, weights_only=True)
    assert blob["kind"] == "sarl" and blob["meta"]["rl_transitions"] == 40  # exactly the budget
    assert blob["meta"]["command"] == ("crowdzoo train sarl --dataset synthetic --setting online --transitions 40 "
                                       "--seed 0 --num-envs 4 --eval-episodes 1")
    points = json.loads((out / "curve.json").read_text())["points"]
    assert points[0]["transitions"] == 0 and points[0]["gradient_steps"] > 0  # the start: after imitation learning
    assert json.loads((out / "train.json").read_text())["val"] == {"episodes": 1, "of": 500}  # the curve's episodes
    assert points[-1]["transitions"] == 40 and blob["meta"]["selected"]["gradient_steps"] > 0
    pol = SARLPolicy(checkpoint=path)
    obs = random_obs(np.random.default_rng(4), 3)
    a = pol.act(obs)
    assert a.shape == (3, 2)
    assert set(map(tuple, a)) <= set(map(tuple, pol.actions_np))
    for k, v in pol.model.state_dict().items():  # what was saved is what is loaded
        assert torch.equal(v, blob["state"][k])
    with pytest.raises(ValueError, match="not a multiple of 4"):
        main(argparse.Namespace(**{**vars(args), "transitions": 42, "out": str(tmp_path / "odd")}))
    assert not (tmp_path / "odd").exists()

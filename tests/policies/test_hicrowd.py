"""HiCrowd's decision env (follow point -> 10 MPC steps) and the deployable HiCrowdPolicy."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from crowdzoo.config import DEFAULT  # noqa: E402
from crowdzoo.control.mpc import SamplingMPC  # noqa: E402
from crowdzoo.core.observation import observation_dim, split_observation  # noqa: E402
from crowdzoo.control.follow import follow_term, held_follow_point, hold_follow_point, mpc_control  # noqa: E402
from crowdzoo.envs.hicrowd import REWARD_TERMS, make_hicrowd_env  # noqa: E402
from crowdzoo.envs.options import EnvOptions  # noqa: E402
from crowdzoo.policies.hicrowd import HiCrowdPolicy, actor_follow_points, actor_state, build_actor  # noqa: E402
from crowdzoo.scenarios import get_episodes  # noqa: E402
from crowdzoo.core.episode import Episode  # noqa: E402
from crowdzoo.checkpoint import save_checkpoint  # noqa: E402

STEPS = DEFAULT.mpc.steps_per_decision
R_OBS = DEFAULT.world.observation_radius


def track_episode(pos, vel, start=(0.0, 0.0), goal=(6.0, 0.0), heading=0.0, limit=None, name="track"):
    """An episode whose pedestrians move at constant velocity `vel` (N, 2) from `pos` (N, 2)."""
    pos = np.asarray(pos, float).reshape(-1, 2)
    vel = np.asarray(vel, float).reshape(-1, 2)
    limit = limit or 3.0 * np.hypot(goal[0] - start[0], goal[1] - start[1])
    T = int(round(limit / 0.1)) + 1
    t = np.arange(T)[:, None, None] * 0.1
    N = len(pos)
    return Episode(
        name=name, dataset="test", scene="test", seed=0, dt=0.1,
        robot_start=np.array(start, float), robot_goal=np.array(goal, float), robot_heading=float(heading),
        time_limit=float(limit), human_positions=pos[None] + vel[None] * t,
        human_velocities=np.broadcast_to(vel, (T, N, 2)).copy(), human_active=np.ones((T, N), bool),
        human_goals=pos + vel * T * 0.1, human_pref_speed=np.linalg.norm(vel, axis=-1),
    )


def rotated(ep: Episode, angle: float, shift=(0.0, 0.0)) -> Episode:
    """`ep` rotated by `angle` about the origin and shifted: the same episode seen in another world frame."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s], [s, c]])
    sh = np.asarray(shift, float)
    return Episode(
        name=ep.name + "/rot", dataset=ep.dataset, scene=ep.scene, seed=ep.seed, dt=ep.dt,
        robot_start=R @ ep.robot_start + sh, robot_goal=R @ ep.robot_goal + sh,
        robot_heading=ep.robot_heading + angle, time_limit=ep.time_limit,
        human_positions=np.where(ep.human_active[..., None], ep.human_positions @ R.T + sh, 0.0),
        human_velocities=ep.human_velocities @ R.T, human_active=ep.human_active,
        human_goals=ep.human_goals @ R.T + sh, human_pref_speed=ep.human_pref_speed,
    )


def crowd_episode() -> Episode:
    """A small crowd: a flow walking with the robot and one pedestrian crossing."""
    pos = [[2.0, 0.8], [2.8, 1.1], [3.5, 0.7], [4.0, -2.5]]
    vel = [[0.8, 0.0], [0.8, 0.05], [0.75, 0.0], [0.0, 0.6]]
    return track_episode(pos, vel, goal=(8.0, 0.5))


@pytest.fixture(scope="module")
def synthetic():
    return get_episodes("synthetic", "train")


# ------------------------------------------------------------------------------------------------ follow point
def test_held_follow_point_is_fixed_in_the_world():
    rng = np.random.default_rng(0)
    K = DEFAULT.world.max_humans_observed

    def obs_of(pose, goal):
        o = np.zeros((len(pose), observation_dim(K)), np.float32)
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        d = goal - pose[:, :2]
        o[:, 2], o[:, 3] = c, s
        o[:, 4], o[:, 5] = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
        return o

    goal = rng.uniform(-10, 10, (6, 2))
    pose0 = np.concatenate([rng.uniform(-10, 10, (6, 2)), rng.uniform(-np.pi, np.pi, (6, 1))], axis=1)
    f0 = rng.uniform(-R_OBS, R_OBS, (6, 2))
    c, s = np.cos(pose0[:, 2]), np.sin(pose0[:, 2])
    f_world = pose0[:, :2] + np.stack([c * f0[:, 0] - s * f0[:, 1], s * f0[:, 0] + c * f0[:, 1]], -1)
    anchor = hold_follow_point(obs_of(pose0, goal), f0)
    np.testing.assert_allclose(held_follow_point(obs_of(pose0, goal), anchor), f0, atol=1e-5)
    pose1 = np.concatenate([rng.uniform(-10, 10, (6, 2)), rng.uniform(-np.pi, np.pi, (6, 1))], axis=1)
    c1, s1 = np.cos(pose1[:, 2]), np.sin(pose1[:, 2])
    d = f_world - pose1[:, :2]
    expected = np.stack([c1 * d[:, 0] + s1 * d[:, 1], -s1 * d[:, 0] + c1 * d[:, 1]], -1)
    np.testing.assert_allclose(held_follow_point(obs_of(pose1, goal), anchor), expected, atol=1e-4)


# ------------------------------------------------------------------------------------------------ env
def test_spaces_and_action_bounds():
    ep = crowd_episode()
    env = make_hicrowd_env(2, setting="offline", episodes=[ep])
    assert env.single_action_space.shape == (2,)
    np.testing.assert_array_equal(env.single_action_space.low, [-R_OBS, -R_OBS])
    np.testing.assert_array_equal(env.single_action_space.high, [R_OBS, R_OBS])
    assert env.observation_space.shape == (2, observation_dim(DEFAULT.world.max_humans_observed))
    env.reset(options={"episodes": [0, 0]})
    # beyond the square is clipped: both envs then do exactly the same
    obs, r, *_ = env.step(np.array([[100.0, -40.0], [R_OBS, -R_OBS]]))
    np.testing.assert_array_equal(obs[0], obs[1])
    assert r[0] == r[1]
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([[np.nan, 0.0], [1.0, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 2)))


def test_reward_is_the_sum_over_the_decisions_control_steps():
    ep = crowd_episode()
    lf = 2.0
    env = make_hicrowd_env(1, setting="offline", episodes=[ep], lambda_follow=lf)
    obs0, _ = env.reset(options={"episodes": [0]})
    action = np.array([[3.0, 1.0]])
    _, reward, term, trunc, info = env.step(action)
    assert not term[0] and not trunc[0] and info["control_steps"][0] == STEPS

    # manual rollout of the same decision, one control step at a time
    cfg = env.config
    world = EnvOptions(human_policy="replay", episodes=[ep]).make_world(1)
    world.reset([ep])
    mpc = SamplingMPC(cfg.mpc, cfg.robot, cfg.world.dt)
    obs, _ = world.observe()
    np.testing.assert_array_equal(obs, obs0)
    anchor = hold_follow_point(obs, action)
    d0 = np.linalg.norm(world.robot_goal - world.robot_pose[:, :2], axis=1)[0]
    per_step = []
    for _ in range(STEPS):
        ev = world.step(mpc_control(mpc, obs, held_follow_point(obs, anchor)))
        obs, _ = world.observe()
        per_step.append((ev.progress[0], follow_term(obs, cfg)[0]))
    per_step = np.array(per_step)
    d1 = np.linalg.norm(world.robot_goal - world.robot_pose[:, :2], axis=1)[0]
    manual = per_step[:, 0].sum() + lf * per_step[:, 1].sum()
    assert reward[0] == pytest.approx(manual, abs=1e-12)
    assert info["reward_dist"][0] == pytest.approx(d0 - d1, abs=1e-9)  # progress telescopes over the 10 steps
    assert info["reward_follow"][0] == pytest.approx(per_step[:, 1].sum(), abs=1e-12)
    assert info["reward_goal"][0] == 0.0
    # not just the last step's (the public HiCrowd code's bug)
    assert abs(info["reward_dist"][0] - per_step[-1, 0]) > 0.05
    assert abs(info["reward_follow"][0] - per_step[-1, 1]) > 0.05
    assert info["reward_follow"][0] > 0  # it walks with the flow
    assert set(REWARD_TERMS) <= set(info)
    np.testing.assert_allclose(
        reward, info["reward_goal"] + cfg.reward.lambda_dist * info["reward_dist"] + lf * info["reward_follow"])


def test_collision_ends_the_episode_with_the_penalty():
    # a pedestrian overtakes the robot from behind at 5 m/s on its line: unavoidable
    ep = track_episode([[-1.0, 0.0]], [[5.0, 0.0]], goal=(8.0, 0.0))
    env = make_hicrowd_env(1, setting="offline", episodes=[ep])
    env.reset(options={"episodes": [0]})
    obs, reward, term, trunc, info = env.step(np.array([[4.0, 0.0]]))
    assert term[0] and not trunc[0]
    assert info["collision"][0] and not info["goal"][0]
    assert info["reward_goal"][0] == DEFAULT.reward.collision_penalty
    assert info["control_steps"][0] < STEPS  # the decision stopped at the collision
    assert reward[0] < DEFAULT.reward.collision_penalty + 1.0
    assert "final_obs" in info and info["_final_obs"][0]
    # same-step autoreset: back at the start of the (only) episode
    np.testing.assert_allclose(env.world.robot_pose[0], [0.0, 0.0, 0.0])
    assert env.world.t[0] == 0


def test_goal_terminates_with_the_goal_reward():
    ep = track_episode(np.zeros((0, 2)), np.zeros((0, 2)), goal=(1.5, 0.0))
    env = make_hicrowd_env(1, setting="offline", episodes=[ep])
    env.reset(options={"episodes": [0]})
    total, term = 0.0, False
    for _ in range(3):
        _, r, te, tr, info = env.step(np.array([[1.5, 0.0]]))
        total += r[0]
        if te[0]:
            term = True
            break
        assert not tr[0]
    assert term and info["goal"][0] and info["reward_goal"][0] == DEFAULT.reward.goal_reward


def test_time_limit_truncates_in_control_steps():
    # 1.5 s = 15 control steps: the second decision crosses the limit after 5 of its steps
    ep = track_episode(np.zeros((0, 2)), np.zeros((0, 2)), goal=(20.0, 0.0), limit=1.5)
    assert ep.max_steps == 15
    env = make_hicrowd_env(1, setting="offline", episodes=[ep])
    env.reset(options={"episodes": [0]})
    _, _, te, tr, info = env.step(np.array([[0.0, 3.0]]))  # sideways: no goal
    assert not te[0] and not tr[0] and info["control_steps"][0] == STEPS
    obs, _, te, tr, info = env.step(np.array([[0.0, 3.0]]))
    assert tr[0] and not te[0] and info["timeout"][0] and not info["collision"][0]
    assert info["control_steps"][0] == 15 - STEPS
    assert info["final_info"]["timeout"][0]


def test_observation_is_in_the_robot_frame():
    base = crowd_episode()
    env0 = make_hicrowd_env(1, setting="offline", episodes=[base])
    env1 = make_hicrowd_env(1, setting="offline", episodes=[rotated(base, 2.1, shift=(30.0, -7.0))])
    o0, _ = env0.reset(options={"episodes": [0]})
    o1, _ = env1.reset(options={"episodes": [0]})
    np.testing.assert_allclose(o0[:, 4:], o1[:, 4:], atol=1e-5)  # goal and humans do not see the world frame
    parts = split_observation(o0)
    # the nearest pedestrian is 2 m ahead and 0.8 m to the left, walking forward
    np.testing.assert_allclose(parts.humans[0, 0], [2.0, 0.8, 0.8, 0.0], atol=1e-6)
    assert parts.mask[0].sum() == 4
    np.testing.assert_array_equal(parts.humans[0, 4:], 0.0)  # padding: zeros with mask 0
    for _ in range(3):
        a = np.array([[2.5, 0.5]])
        o0, r0, *_ = env0.step(a)
        o1, r1, *_ = env1.step(a)
        np.testing.assert_allclose(o0[:, 4:], o1[:, 4:], atol=1e-4)
        assert r0[0] == pytest.approx(r1[0], abs=1e-6)


def test_determinism_and_batch(synthetic):
    def rollout(seed, B=3, n=4):
        env = make_hicrowd_env(B, setting="online", episodes=synthetic)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(1)
        out = [obs]
        for _ in range(n):
            obs, r, te, tr, _ = env.step(rng.uniform(-R_OBS, R_OBS, (B, 2)))
            out += [obs, r[:, None], te[:, None], tr[:, None]]
        return out

    a, b = rollout(7), rollout(7)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    c = rollout(8)
    assert not np.array_equal(a[0], c[0])


# ------------------------------------------------------------------------------------------------ policy
def _random_actor(seed=0, hidden=(16, 16)):
    torch.manual_seed(seed)
    spec = {"obs_dim": observation_dim(DEFAULT.world.max_humans_observed), "hidden": list(hidden),
            "activation": "relu", "output": "tanh", "bound": R_OBS}
    return build_actor(spec), spec


def test_policy_batch_equals_single_and_is_deterministic(synthetic):
    net, spec = _random_actor()
    eps = [synthetic[i] for i in range(3)]
    opts = EnvOptions(human_policy="orca")

    def run(B_eps):
        world = opts.make_world(len(B_eps))
        world.reset(B_eps)
        pol = HiCrowdPolicy(actor=net, actor_spec=spec)
        pol.reset(np.arange(len(B_eps)))
        acts = []
        for _ in range(2 * STEPS + 3):
            obs, _ = world.observe()
            a = pol.act(obs)
            acts.append(a)
            world.step(a)
        return np.stack(acts, 1)  # (B, T, 2)

    batched = run(eps)
    for i, ep in enumerate(eps):
        np.testing.assert_array_equal(batched[i], run([ep])[0])
    np.testing.assert_array_equal(batched, run(eps))


def test_policy_reproduces_the_decision_env(synthetic):
    """Deployed (policy in the world) == trained (actor in the decision env): same MPC inputs, same path."""
    net, spec = _random_actor(3)
    ep = synthetic[5]
    env = make_hicrowd_env(1, setting="online", episodes=[ep])
    obs, _ = env.reset(options={"episodes": [0]})
    for _ in range(2):
        obs, *_ = env.step(actor_follow_points(net, spec, obs))
    world = EnvOptions(human_policy="orca").make_world(1)
    world.reset([ep])
    pol = HiCrowdPolicy(actor=net, actor_spec=spec)
    pol.reset()
    for _ in range(2 * STEPS):
        world.step(pol.act(world.observe()[0]))
    np.testing.assert_array_equal(world.robot_pose, env.world.robot_pose)


def test_policy_reset_restarts_the_decision_cycle(synthetic):
    net, spec = _random_actor(1)
    pol = HiCrowdPolicy(actor=net, actor_spec=spec)
    calls = []
    orig = pol.follow_points
    pol.follow_points = lambda o: (calls.append(len(o)), orig(o))[1]
    world = EnvOptions(human_policy="orca").make_world(2)
    world.reset([synthetic[0], synthetic[1]])
    for _ in range(4):
        world.step(pol.act(world.observe()[0]))
    assert calls == [2]
    pol.reset([1])
    pol.act(world.observe()[0])
    assert calls == [2, 1]


def test_policy_checkpoints(tmp_path, monkeypatch):
    net, spec = _random_actor(2)
    path = save_checkpoint(tmp_path / "p.pt", actor_state(net), {"actor_spec": spec}, kind="hicrowd")
    pol = HiCrowdPolicy(checkpoint=path)
    obs = np.random.default_rng(0).normal(size=(4, spec["obs_dim"])).astype(np.float32)
    np.testing.assert_array_equal(pol.follow_points(obs), actor_follow_points(net, spec, obs))
    assert np.all(np.abs(pol.follow_points(obs)) <= R_OBS)
    # registered, and its default file is named with the command that makes it
    import crowdzoo.paths
    from crowdzoo.policies.base import make_policy

    monkeypatch.setattr(crowdzoo.paths, "policies_dir", lambda: tmp_path / "none")
    with pytest.raises(FileNotFoundError, match=r"eth_ucy_offline\.pt.*crowdzoo train hicrowd"):
        make_policy("hicrowd", dataset="eth_ucy", setting="offline")
    # wrong K for this checkpoint
    with pytest.raises(ValueError, match="observations of length"):
        HiCrowdPolicy(checkpoint=path, config=DEFAULT.replace(world=DEFAULT.world.replace(max_humans_observed=3)))
    # weights that do not fit the recorded architecture
    bad = save_checkpoint(tmp_path / "bad.pt", actor_state(net), {"actor_spec": {**spec, "hidden": [8, 8]}},
                          kind="hicrowd")
    with pytest.raises(ValueError, match=r"bad\.pt"):
        HiCrowdPolicy(checkpoint=bad)


def test_follow_term_pays_seconds_of_following_a_compatible_flow():
    from crowdzoo.core.observation import HUMAN_DIM, ROBOT_DIM

    K = DEFAULT.world.max_humans_observed
    obs = np.zeros((2, ROBOT_DIM + (HUMAN_DIM + 1) * K))
    obs[:, 0] = 1.0  # the robot drives at 1 m/s along +x
    obs[:, 2] = 1.0
    obs[0, 4:6] = (6.0, 0.0)  # env 0: the goal lies along the flow; env 1: across it
    obs[1, 4:6] = (0.0, 6.0)
    humans = obs[:, ROBOT_DIM : ROBOT_DIM + HUMAN_DIM * K].reshape(2, K, HUMAN_DIM)
    humans[:, 0, :4] = (1.0, 0.5, 1.0, 0.0)
    humans[:, 1, :4] = (1.8, 0.4, 1.0, 0.0)
    obs[:, ROBOT_DIM + HUMAN_DIM * K : ROBOT_DIM + HUMAN_DIM * K + 2] = 1.0
    paper = DEFAULT.replace(reward=DEFAULT.reward.replace(follow_time_weighted=False, follow_goal_compatible=False))
    raw = follow_term(obs, paper)
    assert raw[0] == pytest.approx(raw[1]) and raw[0] > 0.8  # the paper's score ignores the goal
    ours = follow_term(obs, DEFAULT)
    assert ours[0] == pytest.approx(raw[0] * DEFAULT.world.dt)  # one control step of following: dt seconds
    assert ours[1] == pytest.approx(0.0, abs=1e-12)  # a flow across the goal direction is not compatible


# ------------------------------------------------------------------------------------------------ the plan prior
def _plan_actor(seed=0, zero=False):
    from crowdzoo.control.planner import PlannerConfig
    from crowdzoo.control.follow import PLAN_FEATURES

    torch.manual_seed(seed)
    spec = {"obs_dim": observation_dim(DEFAULT.world.max_humans_observed) + PLAN_FEATURES, "hidden": [16],
            "activation": "relu", "output": "tanh", "bound": R_OBS, "prior": "plan",
            "planner": PlannerConfig().to_dict()}
    net = build_actor(spec)
    if zero:
        with torch.no_grad():
            net[-1].weight.zero_()
            net[-1].bias.zero_()
    return net, spec


def test_plan_prior_observations_carry_the_planners_point():
    """With a planner the decision env appends the plan prior's point to every observation it returns (reset, step,
    final_obs); the point is the planner's where it planned one, the carrot elsewhere, and the env's own MPC inputs
    are unchanged."""
    from crowdzoo.control.planner import PLANNED, PlannerConfig, SpaceTimePlanner
    from crowdzoo.control.follow import CARROT_DISTANCE, goal_prior_point, plan_prior_point

    eps = [crowd_episode(), track_episode([[3.0, 0.0]], [[-0.5, 0.0]], limit=1.5)]  # the second ends at 1.5 s
    plain = make_hicrowd_env(2, setting="offline", episodes=eps)
    env = make_hicrowd_env(2, setting="offline", episodes=eps, planner=PlannerConfig())
    D = observation_dim(DEFAULT.world.max_humans_observed)
    assert env.single_observation_space.shape == (D + 2,) and env.observation_space.shape == (2, D + 2)
    planner = SpaceTimePlanner()
    o_plain, _ = plain.reset(seed=0, options={"episodes": [0, 1]})
    o, _ = env.reset(seed=0, options={"episodes": [0, 1]})
    ended = 0
    for _ in range(6):
        np.testing.assert_array_equal(o[:, :D], o_plain)
        np.testing.assert_array_equal(o[:, D:], plan_prior_point(o_plain, planner, R_OBS).astype(np.float32))
        a = np.tile([[2.0, 0.0]], (2, 1))
        o_plain, *_, info_plain = plain.step(a)
        o, r, term, trunc, info = env.step(a)
        if "final_obs" in info:
            np.testing.assert_array_equal(info["final_obs"][:, :D], info_plain["final_obs"])
            assert info["final_obs"].shape == (2, D + 2)
            ended += 1
    assert ended
    points, status = planner.plan(np.array([[6.0, 0.0]]), np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), np.zeros((1, 1)))
    assert status[0] == PLANNED
    goal_only = np.zeros((1, D))
    goal_only[0, 4] = 0.5  # the goal 0.5 m ahead: arriving, so the carrot
    np.testing.assert_allclose(plan_prior_point(goal_only, planner, R_OBS), goal_prior_point(goal_only, R_OBS,
                                                                                              CARROT_DISTANCE))
    with pytest.raises(TypeError, match="PlannerConfig"):
        make_hicrowd_env(1, setting="offline", episodes=eps[:1], planner={"horizon": 3.0})


def test_untrained_plan_prior_actor_aims_at_the_plan_and_deploys_as_trained(tmp_path):
    """A zero residual aims exactly (to float32) at the prior's point; the deployable policy appends that point
    itself, so it drives the world as the decision env does, and it checkpoints with its planner."""
    from crowdzoo.control.planner import SpaceTimePlanner
    from crowdzoo.control.follow import plan_prior_point

    net, spec = _plan_actor(zero=True)
    pol = HiCrowdPolicy(actor=net, actor_spec=spec)
    ep = crowd_episode()
    world = EnvOptions(human_policy="replay").make_world(1)
    world.reset([ep])
    obs = world.observe()[0]
    np.testing.assert_allclose(pol.follow_points(obs), plan_prior_point(obs, SpaceTimePlanner(), R_OBS), atol=1e-5)

    net, spec = _plan_actor(seed=4)
    from crowdzoo.control.planner import PlannerConfig

    env = make_hicrowd_env(1, setting="offline", episodes=[ep], planner=PlannerConfig())
    o, _ = env.reset(options={"episodes": [0]})
    for _ in range(2):
        o, *_ = env.step(actor_follow_points(net, spec, o))
    path = save_checkpoint(tmp_path / "plan.pt", actor_state(net), {"actor_spec": spec}, kind="hicrowd")
    pol = HiCrowdPolicy(checkpoint=path)
    world.reset([ep])
    pol.reset()
    for _ in range(2 * STEPS):
        world.step(pol.act(world.observe()[0]))
    np.testing.assert_array_equal(world.robot_pose, env.world.robot_pose)
    bad = save_checkpoint(tmp_path / "noplanner.pt", actor_state(net),
                          {"actor_spec": {k: v for k, v in spec.items() if k != "planner"}}, kind="hicrowd")
    with pytest.raises(ValueError, match=r"noplanner\.pt.*planner"):
        HiCrowdPolicy(checkpoint=bad)


def test_residual_hold_replans_the_prior_every_control_step():
    """hold="residual": a decision holds the actor's offset from the plan prior, and the prior is planned again
    before each control step. A zero offset therefore drives as the MPC aimed at a plan recomputed every step
    (`MPCPolicy(follow="plan")` with the same planner), where a held point (the default) drives elsewhere; the
    deployable policy reproduces the decision env."""
    from crowdzoo.control.planner import PlannerConfig
    from crowdzoo.policies.mpc_policy import MPCPolicy

    ep = crowd_episode()
    opts = EnvOptions(human_policy="replay")

    def decisions(hold):
        env = make_hicrowd_env(1, setting="offline", episodes=[ep], planner=PlannerConfig(), hold=hold,
                               cost="lookahead")
        o, _ = env.reset(options={"episodes": [0]})
        poses = []
        for _ in range(3):
            o, *_ = env.step(o[:, -2:])  # the prior's own point: a zero residual (to float32)
            poses.append(env.world.robot_pose.copy())
        return np.concatenate(poses)

    world = opts.make_world(1)
    world.reset([ep])
    mpc = MPCPolicy(follow="plan", cost="lookahead", planner=PlannerConfig())
    poses = []
    for k in range(3 * STEPS):
        world.step(mpc.act(world.observe()[0]))
        if k % STEPS == STEPS - 1:
            poses.append(world.robot_pose.copy())
    replanned = np.concatenate(poses)
    np.testing.assert_allclose(decisions("residual"), replanned, atol=1e-5)
    assert np.abs(decisions("point") - replanned).max() > 1e-3

    net, spec = _plan_actor(seed=4)
    spec = {**spec, "hold": "residual"}
    env = make_hicrowd_env(1, setting="offline", episodes=[ep], planner=PlannerConfig(), hold="residual")
    o, _ = env.reset(options={"episodes": [0]})
    for _ in range(2):
        o, *_ = env.step(actor_follow_points(net, spec, o))
    pol = HiCrowdPolicy(actor=net, actor_spec=spec)
    assert pol.hold == "residual"
    world.reset([ep])
    pol.reset()
    for _ in range(2 * STEPS):
        world.step(pol.act(world.observe()[0]))
    np.testing.assert_array_equal(world.robot_pose, env.world.robot_pose)


def test_residual_hold_needs_the_plan_prior():
    from crowdzoo.control.planner import PlannerConfig

    ep = crowd_episode()
    with pytest.raises(ValueError, match="planner="):
        make_hicrowd_env(1, setting="offline", episodes=[ep], hold="residual")
    with pytest.raises(ValueError, match=r"valid holds are \['point', 'residual'\]"):
        make_hicrowd_env(1, setting="offline", episodes=[ep], planner=PlannerConfig(), hold="prior")
    net, spec = _random_actor(1)
    with pytest.raises(ValueError, match="plan prior"):
        HiCrowdPolicy(actor=net, actor_spec={**spec, "hold": "residual"})
    with pytest.raises(ValueError, match="needs an actor with the plan prior"):
        HiCrowdPolicy(actor=net, actor_spec=spec, hold="residual")

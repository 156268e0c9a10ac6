"""The batched sampling MPC of HiCrowd (crowdzoo.control.mpc) and the unicycle arc it shares with the world."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowdzoo.config import DEFAULT, MPC_COSTS, MPCCost, RobotConfig
from crowdzoo.control.mpc import SamplingMPC, hicrowd_arc_grid, unicycle_rollout, unicycle_step

MPC = DEFAULT.mpc
ROBOT = DEFAULT.robot
DT = DEFAULT.world.dt
H = MPC.horizon


@pytest.fixture(scope="module")
def mpc() -> SamplingMPC:
    return SamplingMPC()


# ---------------------------------------------------------------------------------------------- references


def ref_rollout(seq: np.ndarray, dt: float) -> np.ndarray:
    """Textbook arc formula x' = x + v/ω (sin(θ+ωdt) − sin θ), ...; seq (H, 2) -> positions (H, 2) after each step."""
    x = y = th = 0.0
    out = []
    for v, w in seq:
        if w == 0.0:
            x, y = x + v * dt * math.cos(th), y + v * dt * math.sin(th)
        else:
            x, y = x + v / w * (math.sin(th + w * dt) - math.sin(th)), y - v / w * (math.cos(th + w * dt) - math.cos(th))
        th += w * dt
        out.append((x, y))
    return np.array(out)


def ref_cost(seq, follow, hp, hv, mask, beta=MPC.beta, d_c=MPC.collision_distance, dt=DT):
    """Brute-force J = min_τ ‖p_τ − f‖ + Σ_τ β^τ Σ_i exp(d_c − d_τ^i), pedestrians at q + v (τ+1) dt."""
    p = ref_rollout(seq, dt)
    j_follow = np.min(np.linalg.norm(p - follow, axis=1))
    keep = np.asarray(mask, bool)
    j_safe = 0.0
    for tau in range(len(seq)):
        q = hp[keep] + hv[keep] * (tau + 1) * dt
        j_safe += beta**tau * np.sum(np.exp(d_c - np.linalg.norm(q - p[tau], axis=1)))
    return j_follow + j_safe


def baseline_82(follow, hp, hv, mask, robot=ROBOT):
    """The public HiCrowd solver: best of 82 constant (v, ω) arcs (speeds 1/9 … 1, ω ∈ ±{0, …, ω_max}, stop)."""
    v = np.linspace(0.0, robot.v_max, 10)[1:]
    w = np.linspace(0.0, robot.omega_max, 5)
    w = np.concatenate([w, -w[1:]])
    arcs = [(a, b) for a in v for b in w] + [(0.0, 0.0)]
    costs = [ref_cost(np.tile(arc, (H, 1)), follow, hp, hv, mask) for arc in arcs]
    return float(np.min(costs))


def random_scene(rng, B, K, observed=None):
    follow = rng.uniform(-3.0, 3.0, (B, 2))
    hp = rng.uniform(-4.0, 4.0, (B, K, 2))
    hv = rng.uniform(-1.0, 1.0, (B, K, 2))
    if observed is None:
        mask = rng.random((B, K)) < 0.8
    else:
        mask = np.zeros((B, K), bool)
        mask[:, :observed] = True
    return follow, hp, hv, mask


def no_humans(B=1):
    return np.zeros((B, 0, 2)), np.zeros((B, 0, 2)), np.zeros((B, 0), bool)


# ---------------------------------------------------------------------------------------------- the unicycle


def fine_integration(pose, v, w, dt, n=20000):
    x, y, th = pose
    h = dt / n
    for _ in range(n):  # midpoint rule on the exact ODE
        tm = th + 0.5 * h * w
        x += h * v * math.cos(tm)
        y += h * v * math.sin(tm)
        th += h * w
    return np.array([x, y, th])


@pytest.mark.parametrize("w", [0.0, 1e-12, 1e-7, -1e-5, 0.7, -3.14, 3.14])
def test_unicycle_step_matches_fine_integration(w):
    pose = np.array([[0.3, -1.2, 2.5]])
    got = unicycle_step(pose, np.array([[0.8, w]]), DT, wrap=False)[0]
    np.testing.assert_allclose(got, fine_integration(pose[0], 0.8, w, DT, n=2000), atol=1e-9)


def test_unicycle_step_straight_is_exact_and_tiny_turn_is_continuous():
    pose = np.array([[1.0, 2.0, 0.4]])
    got = unicycle_step(pose, np.array([[0.9, 0.0]]), DT)[0]
    assert got[0] == 1.0 + 0.9 * DT * math.cos(0.4)
    assert got[1] == 2.0 + 0.9 * DT * math.sin(0.4)
    assert got[2] == 0.4
    tiny = unicycle_step(pose, np.array([[0.9, 1e-9]]), DT)[0]
    assert np.all(np.isfinite(tiny))
    np.testing.assert_allclose(tiny, got, atol=1e-10)
    # Both sides of the series threshold agree with the textbook formula.
    for w in (1e-4, 2.1e-5, 1.9e-5):
        th = 0.4
        want_x = 1.0 + 0.9 / w * (math.sin(th + w * DT) - math.sin(th))
        s = unicycle_step(pose, np.array([[0.9, w]]), DT)[0]
        assert s[0] == pytest.approx(want_x, abs=1e-9)


def test_unicycle_step_textbook_arc_and_no_limits():
    pose = np.array([[0.0, 0.0, 0.0], [1.0, -1.0, -2.0]])
    ctrl = np.array([[2.0, 5.0], [-0.5, -1.0]])  # outside the robot's limits on purpose
    got = unicycle_step(pose, ctrl, DT, wrap=False)
    for b in range(2):
        x, y, th = pose[b]
        v, w = ctrl[b]
        want = [
            x + v / w * (math.sin(th + w * DT) - math.sin(th)),
            y - v / w * (math.cos(th + w * DT) - math.cos(th)),
            th + w * DT,
        ]
        np.testing.assert_allclose(got[b], want, atol=1e-12)


def test_unicycle_step_wraps_heading():
    got = unicycle_step(np.array([[0.0, 0.0, 3.1]]), np.array([[0.0, 3.0]]), DT)[0]
    assert -math.pi < got[2] <= math.pi
    assert got[2] == pytest.approx(3.1 + 0.3 - 2 * math.pi)


def test_unicycle_rollout_equals_repeated_steps():
    rng = np.random.default_rng(3)
    ctrl = np.stack([rng.uniform(0, 1, (4, H)), rng.uniform(-3, 3, (4, H))], axis=-1)
    pose0 = rng.normal(size=(4, 3))
    path = unicycle_rollout(ctrl, DT, pose0)
    assert path.shape == (4, H + 1, 3)
    pose = pose0
    assert np.array_equal(path[:, 0], pose0)
    for t in range(H):
        pose = unicycle_step(pose, ctrl[:, t], DT)
        assert np.array_equal(path[:, t + 1], pose)


def test_unicycle_agrees_with_core_robot():
    core = pytest.importorskip("crowdzoo.core.robot")
    rng = np.random.default_rng(4)
    pose = rng.normal(size=(50, 3))
    ctrl = np.stack([rng.uniform(0, 1, 50), rng.uniform(-3.14, 3.14, 50)], axis=-1)
    ctrl[:5, 1] = 0.0
    np.testing.assert_allclose(unicycle_step(pose, ctrl, DT), core.unicycle_step(pose, ctrl, DT), atol=1e-12)


def test_unicycle_validation():
    with pytest.raises(ValueError, match="pose"):
        unicycle_step(np.zeros((2, 2)), np.zeros((2, 2)), DT)
    with pytest.raises(ValueError, match="batch"):
        unicycle_step(np.zeros((2, 3)), np.zeros((3, 2)), DT)
    with pytest.raises(ValueError, match="NaN"):
        unicycle_step(np.zeros((1, 3)), np.array([[np.nan, 0.0]]), DT)
    with pytest.raises(ValueError, match="dt"):
        unicycle_rollout(np.zeros((1, H, 2)), 0.0)


# ---------------------------------------------------------------------------------------------- the cost


def test_cost_matches_brute_force(mpc):
    rng = np.random.default_rng(0)
    follow, hp, hv, mask = random_scene(rng, 3, 7)
    seqs = np.stack([rng.uniform(0, 1, (3, 5, H)), rng.uniform(-3.14, 3.14, (3, 5, H))], axis=-1)
    seqs[:, 0, :, 1] = 0.0  # straight
    got = mpc.evaluate(seqs, follow, hp, hv, mask)
    want = np.array([[ref_cost(seqs[b, c], follow[b], hp[b], hv[b], mask[b]) for c in range(5)] for b in range(3)])
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)


def test_smoothness_term_is_off_by_default_and_documented_when_on():
    rng = np.random.default_rng(1)
    follow, hp, hv, mask = random_scene(rng, 1, 4)
    seq = np.stack([rng.uniform(0, 1, H), rng.uniform(-3, 3, H)], axis=-1)[None, None]
    prev = np.array([[0.5, 0.0]])
    plain = SamplingMPC().evaluate(seq, follow, hp, hv, mask, prev)[0, 0]
    assert plain == pytest.approx(ref_cost(seq[0, 0], follow[0], hp[0], hv[0], mask[0]), rel=1e-10)
    smooth = SamplingMPC(smooth_weight=0.1).evaluate(seq, follow, hp, hv, mask, prev)[0, 0]
    u = np.concatenate([prev, seq[0, 0]])
    assert smooth == pytest.approx(plain + 0.1 * np.sum(np.diff(u, axis=0) ** 2), rel=1e-10)


def test_reported_cost_is_the_cost_of_the_plan(mpc):
    rng = np.random.default_rng(2)
    follow, hp, hv, mask = random_scene(rng, 4, 10)
    ctrl, path, cost = mpc.plan(follow, hp, hv, mask)
    for b in range(4):
        assert cost[b] == pytest.approx(ref_cost(ctrl[b], follow[b], hp[b], hv[b], mask[b]), rel=1e-10)
    assert np.array_equal(path, unicycle_rollout(ctrl, DT))
    assert np.array_equal(cost, mpc.evaluate(ctrl[:, None], follow, hp, hv, mask)[:, 0])


def test_pruning_and_shared_prefixes_are_exact():
    # Without refinement the solver must return exactly the best of its fixed set, scored one by one.
    m = SamplingMPC(refine_iters=0)
    rng = np.random.default_rng(11)
    follow, hp, hv, mask = random_scene(rng, 5, 12)
    ctrl, _, cost = m.plan(follow, hp, hv, mask)
    all_costs = m.evaluate(np.broadcast_to(m.candidates, (5,) + m.candidates.shape), follow, hp, hv, mask)
    assert np.array_equal(cost, all_costs.min(axis=1))
    assert np.array_equal(ctrl, m.candidates[np.argmin(all_costs, axis=1)])


# ---------------------------------------------------------------------------------------------- behaviour


def test_drives_toward_follow_point_ahead(mpc):
    ctrl, path, _ = mpc.plan(np.array([[3.0, 0.0]]), *no_humans())
    assert ctrl[0, 0, 0] == pytest.approx(ROBOT.v_max)
    assert abs(ctrl[0, 0, 1]) < 0.1
    assert path[0, -1, 0] > 0.95 * ROBOT.v_max * H * DT


def test_reaches_close_follow_point(mpc):
    f = np.array([[0.4, 0.2]])
    _, path, cost = mpc.plan(f, *no_humans())
    assert cost[0] < 0.02
    assert np.min(np.linalg.norm(path[0, 1:, :2] - f, axis=1)) < 0.02


def test_turns_toward_follow_point_left(mpc):
    f = np.array([[0.0, 2.0]])
    ctrl, path, _ = mpc.plan(f, *no_humans())
    assert ctrl[0, 0, 1] > 1.0
    assert path[0, -1, 1] > 0.3
    assert np.min(np.linalg.norm(path[0, 1:, :2] - f, axis=1)) < 2.0 - 0.3


def test_turns_around_for_follow_point_behind(mpc):
    f = np.array([[-2.0, 0.0]])
    ctrl, path, _ = mpc.plan(f, *no_humans())
    assert abs(ctrl[0, 0, 1]) > 2.0
    assert np.min(np.linalg.norm(path[0, 1:, :2] - f, axis=1)) < 2.0 - 0.1
    # By symmetry the mirrored problem gives the mirrored plan's cost.
    _, _, c1 = mpc.plan(np.array([[-2.0, 0.1]]), *no_humans())
    _, _, c2 = mpc.plan(np.array([[-2.0, -0.1]]), *no_humans())
    assert c1[0] == pytest.approx(c2[0], rel=1e-9)


@pytest.mark.parametrize("human", [(1.0, 0.0, 0.0, 0.0), (1.3, 0.05, -0.3, 0.0), (1.2, -1.0, 0.0, 0.9)])
def test_avoids_human_on_the_straight_line(mpc, human):
    f = np.array([[3.0, 0.0]])
    hp = np.array([[human[:2]]])
    hv = np.array([[human[2:]]])
    mask = np.ones((1, 1), bool)
    ctrl, path, _ = mpc.plan(f, hp, hv, mask)
    t = np.arange(1, H + 1)[:, None] * DT
    q = hp[0, 0] + hv[0, 0] * t
    dist = np.linalg.norm(path[0, 1:, :2] - q, axis=1)
    assert np.min(dist) > MPC.collision_distance
    # ... while the straight line would have come closer than d_c; the plan beats driving on and stopping.
    straight = np.tile([ROBOT.v_max, 0.0], (H, 1))
    assert np.min(np.linalg.norm(ref_rollout(straight, DT) - q, axis=1)) < MPC.collision_distance
    cost = ref_cost(ctrl[0], f[0], hp[0], hv[0], mask[0])
    assert cost < ref_cost(straight, f[0], hp[0], hv[0], mask[0])
    assert cost < ref_cost(np.zeros((H, 2)), f[0], hp[0], hv[0], mask[0])


def test_padding_rows_never_matter(mpc):
    rng = np.random.default_rng(5)
    follow, hp, hv, _ = random_scene(rng, 1, 6, observed=6)
    mask = np.ones((1, 6), bool)
    ref = mpc.plan(follow, hp, hv, mask)
    # Interleave padding rows holding anything (zeros at the robot, garbage, NaN).
    K2 = 10
    hp2 = rng.uniform(-0.1, 0.1, (1, K2, 2))
    hv2 = rng.uniform(-5, 5, (1, K2, 2))
    hp2[0, 1] = 0.0
    hp2[0, 4] = np.nan
    hv2[0, 7] = np.inf
    mask2 = np.zeros((1, K2), np.float32)
    slots = [0, 2, 3, 5, 8, 9]
    hp2[0, slots] = hp[0]
    hv2[0, slots] = hv[0]
    mask2[0, slots] = 1.0
    got = mpc.plan(follow, hp2, hv2, mask2)
    for a, b in zip(ref, got):
        assert np.array_equal(a, b)
    # Everyone masked is the same as an empty crowd.
    empty = mpc.plan(follow, hp2, hv2, np.zeros((1, K2)))
    alone = mpc.plan(follow, *no_humans())
    for a, b in zip(empty, alone):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("with_prev", [False, True])
def test_batch_equals_single_bit_for_bit(mpc, with_prev):
    rng = np.random.default_rng(6)
    B = 6
    follow, hp, hv, mask = random_scene(rng, B, 12)
    prev = np.stack([rng.uniform(0, 1, B), rng.uniform(-3, 3, B)], axis=-1) if with_prev else None
    batch = mpc.plan(follow, hp, hv, mask, prev)
    for b in range(B):
        single = mpc.plan(follow[b : b + 1], hp[b : b + 1], hv[b : b + 1], mask[b : b + 1],
                          None if prev is None else prev[b : b + 1])
        for x, y in zip(batch, single):
            assert np.array_equal(x[b : b + 1], y)
    assert np.array_equal(mpc.solve(follow, hp, hv, mask, prev), batch[0][:, 0])


def test_deterministic_across_calls_and_instances(mpc):
    rng = np.random.default_rng(7)
    scene = random_scene(rng, 3, 9)
    a = mpc.plan(*scene)
    b = mpc.plan(*scene)
    c = SamplingMPC().plan(*scene)
    for x, y, z in zip(a, b, c):
        assert np.array_equal(x, y) and np.array_equal(x, z)


@pytest.mark.parametrize("robot", [ROBOT, RobotConfig(v_min=0.2, v_max=0.6, omega_max=1.0)])
def test_limits_respected(robot):
    m = SamplingMPC(robot=robot)
    rng = np.random.default_rng(8)
    follow, hp, hv, mask = random_scene(rng, 16, 8)
    follow[0] = (-3.0, 0.01)  # behind: wants to turn as hard as possible
    prev = np.tile([5.0, -9.0], (16, 1))  # a warm start outside the limits is clipped
    ctrl, _, _ = m.plan(follow, hp, hv, mask, prev)
    assert np.all(ctrl[..., 0] >= robot.v_min) and np.all(ctrl[..., 0] <= robot.v_max)
    assert np.all(np.abs(ctrl[..., 1]) <= robot.omega_max)


def test_warm_start_is_kept_when_it_is_best(mpc):
    # A constant control that no lattice arc contains, and which reaches the follow point exactly.
    v, w = 0.737, 0.613
    f = ref_rollout(np.tile([v, w], (H, 1)), DT)[-1][None]
    _, _, cold = mpc.plan(f, *no_humans())
    ctrl, _, warm = mpc.plan(f, *no_humans(), prev_control=np.array([[v, w]]))
    assert warm[0] <= cold[0]
    assert warm[0] < 1e-9
    np.testing.assert_allclose(ctrl[0], np.tile([v, w], (H, 1)))


def test_not_worse_than_the_82_arc_public_solver(mpc):
    assert hicrowd_arc_grid(ROBOT).shape == (82, 2)
    rng = np.random.default_rng(9)
    B = 12
    follow, hp, hv, mask = random_scene(rng, B, 15)
    hp *= 0.6  # a dense crowd around the robot
    _, _, cost = mpc.plan(follow, hp, hv, mask)
    base = np.array([baseline_82(follow[b], hp[b], hv[b], mask[b]) for b in range(B)])
    assert np.all(cost <= base * (1 + 1e-9))
    assert np.mean(base - cost) > 0.01  # and better on average: the richer set and refinement pay off
    # The arc set alone is the public solver.
    arcs_only = SamplingMPC(two_segment_speeds=0, refine_iters=0)
    np.testing.assert_allclose(arcs_only.plan(follow, hp, hv, mask)[2], base, rtol=1e-9)


def test_refinement_improves_on_the_candidate_set():
    rng = np.random.default_rng(10)
    follow, hp, hv, mask = random_scene(rng, 10, 10)
    coarse = SamplingMPC(refine_iters=0).plan(follow, hp, hv, mask)[2]
    fine = SamplingMPC().plan(follow, hp, hv, mask)[2]
    assert np.all(fine <= coarse)
    assert np.any(fine < coarse - 1e-3)


def test_input_validation(mpc):
    f = np.zeros((2, 2))
    hp = np.zeros((2, 3, 2))
    m = np.ones((2, 3), bool)
    with pytest.raises(ValueError, match="follow_point"):
        mpc.solve(np.zeros(2), hp, hp, m)
    with pytest.raises(ValueError, match="human_pos"):
        mpc.solve(f, np.zeros((3, 3, 2)), np.zeros((3, 3, 2)), m)
    with pytest.raises(ValueError, match="human_vel"):
        mpc.solve(f, hp, np.zeros((2, 4, 2)), m)
    with pytest.raises(ValueError, match="human_mask"):
        mpc.solve(f, hp, hp, np.ones((2, 4)))
    with pytest.raises(ValueError, match="human_mask"):
        mpc.solve(f, hp, hp, np.full((2, 3), 0.5))
    bad = hp.copy()
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="human_pos"):
        mpc.solve(f, bad, hp, m)
    with pytest.raises(ValueError, match="follow_point"):
        mpc.solve(np.array([[np.nan, 0.0], [0.0, 0.0]]), hp, hp, m)
    with pytest.raises(ValueError, match="prev_control"):
        mpc.solve(f, hp, hp, m, prev_control=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="controls"):
        mpc.evaluate(np.zeros((2, 1, H + 1, 2)), f, hp, hp, m)
    with pytest.raises(TypeError, match="mpc"):
        SamplingMPC(mpc=DEFAULT.robot)


def test_nearest_safety_counts_only_the_closest_pedestrian():
    near = SamplingMPC(cost=MPCCost(safety="nearest"))
    full = SamplingMPC()
    ctrl = np.zeros((1, 1, DEFAULT.mpc.horizon, 2))  # stand still
    follow = np.array([[3.0, 0.0]])
    hp = np.array([[[1.0, 0.0], [0.0, 2.0], [-3.0, 0.0]]])
    hv = np.zeros_like(hp)
    mask = np.ones((1, 3), bool)
    beta = DEFAULT.mpc.beta ** np.arange(DEFAULT.mpc.horizon)
    d_c = DEFAULT.mpc.collision_distance
    j_follow = 3.0
    want_near = j_follow + beta.sum() * math.exp(d_c - 1.0)
    want_full = j_follow + beta.sum() * sum(math.exp(d_c - d) for d in (1.0, 2.0, 3.0))
    assert near.evaluate(ctrl, follow, hp, hv, mask)[0, 0] == pytest.approx(want_near, rel=1e-12)
    assert full.evaluate(ctrl, follow, hp, hv, mask)[0, 0] == pytest.approx(want_full, rel=1e-12)
    # the solver minimises the cost it is given: its plan never scores worse than the other solver's plan
    for a, b in ((near, full), (full, near)):
        ca, _, ja = a.plan(follow, hp, hv, mask)
        cb, _, _ = b.plan(follow, hp, hv, mask)
        assert ja[0] <= a.evaluate(cb[:, None], follow, hp, hv, mask)[0, 0] + 1e-12
    with pytest.raises(ValueError, match="valid values"):
        SamplingMPC(cost=MPCCost(safety="closest"))



def test_margin_cost_is_the_documented_term_and_off_by_default():
    """Each pedestrian's J_safe term is w_s·exp(d_c − d) + w_m·max(0, m − d); w_s = 1 and w_m = 0 is the
    paper's cost bit for bit (plans included), and w_s = 0 leaves only the margin penalty."""
    rng = np.random.default_rng(5)
    follow, hp, hv, mask = random_scene(rng, 4, 8)
    paper = SamplingMPC()
    same = SamplingMPC(cost=MPCCost(safety_weight=1.0, margin=0.0, margin_weight=0.0))
    for a, b in zip(paper.plan(follow, hp, hv, mask), same.plan(follow, hp, hv, mask)):
        assert np.array_equal(a, b)
    ctrl = np.zeros((1, 1, H, 2))  # stand still: every distance is known
    f = np.array([[3.0, 0.0]])
    dist = np.array([0.55, 0.9, 2.0])
    p = np.stack([dist, np.zeros(3)], axis=-1)[None]
    v0, m3 = np.zeros_like(p), np.ones((1, 3), bool)
    beta = MPC.beta ** np.arange(H)
    d_c = MPC.collision_distance
    for w_s, m, w_m in ((0.1, 0.6, 20.0), (0.5, 1.0, 3.0), (0.0, 0.6, 20.0), (1.0, 0.7, 0.0)):
        term = w_s * np.exp(d_c - dist) + w_m * np.maximum(0.0, m - dist)
        got = SamplingMPC(cost=MPCCost(safety_weight=w_s, margin=m, margin_weight=w_m)).evaluate(ctrl, f, p, v0, m3)[0, 0]
        assert got == pytest.approx(3.0 + beta.sum() * term.sum(), rel=1e-12)
        near = SamplingMPC(cost=MPCCost(safety="nearest", safety_weight=w_s, margin=m, margin_weight=w_m))
        assert near.evaluate(ctrl, f, p, v0, m3)[0, 0] == pytest.approx(3.0 + beta.sum() * term.max(), rel=1e-12)
    for bad in ({"safety_weight": -0.1}, {"margin": -1.0}, {"margin_weight": math.nan}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            MPCCost(**bad)


def test_margin_cost_passes_a_bystander_the_paper_cost_keeps_away_from():
    """A pedestrian standing 0.9 m beside the robot's straight line: the paper's J_safe (nearest pedestrian)
    swerves half a metre away; with the margin cost (preset "margin") the robot keeps close to its line."""
    MARGIN_MPC = MPC_COSTS["margin"]

    f = np.array([[4.0, 0.0]])
    hp, hv, mask = np.array([[[0.8, 0.9]]]), np.zeros((1, 1, 2)), np.ones((1, 1), bool)
    paper = SamplingMPC(cost=MPCCost(safety="nearest")).plan(f, hp, hv, mask)[1][0]
    margin = SamplingMPC(cost=MARGIN_MPC).plan(f, hp, hv, mask)[1][0]
    assert margin[-1, 0] > 0.95 and abs(margin[-1, 1]) < 0.15  # ~1 m ahead in the horizon, 0.1 m off the line
    assert abs(paper[-1, 1]) > 0.3
    # and inside the margin it still refuses contact: a pedestrian right on the line is passed, not touched
    hp = np.array([[[0.7, 0.0]]])
    path = SamplingMPC(cost=MARGIN_MPC).plan(f, hp, hv, mask)[1][0]
    assert np.min(np.linalg.norm(path[1:, :2] - hp[0, 0], axis=1)) > MPC.collision_distance

def ref_lookahead(seq, hp, hv, mask, T, term, dt=DT, n=20001):
    """Brute force: each pedestrian's term at its closest approach over s ∈ [0, T] after the horizon (dense grid),
    the robot going on straight from p_H at its last speed."""
    path = unicycle_rollout(seq[None], dt)[0]
    s = np.linspace(0.0, T, n)[:, None]
    robot = path[-1, :2] + seq[-1, 0] * np.array([math.cos(path[-1, 2]), math.sin(path[-1, 2])]) * s
    keep = np.asarray(mask, bool)
    d = [np.min(np.linalg.norm(q + v * (len(seq) * dt + s) - robot, axis=1)) for q, v in zip(hp[keep], hv[keep])]
    return np.array([term(x) for x in d])


def test_lookahead_term_is_the_documented_closest_approach_and_off_by_default():
    """J gains w_T·β^H·Σ_i g(closest approach over the T s after the horizon); T = 0 is the cost without it, bit
    for bit, plans included."""
    rng = np.random.default_rng(8)
    follow, hp, hv, mask = random_scene(rng, 3, 6)
    base = dict(safety_weight=0.1, margin=0.65, margin_weight=20.0)
    off = SamplingMPC(cost=MPCCost(**base, lookahead=0.0))
    for a, b in zip(SamplingMPC(cost=MPCCost(**base)).plan(follow, hp, hv, mask), off.plan(follow, hp, hv, mask)):
        assert np.array_equal(a, b)
    seqs = np.stack([rng.uniform(0, 1, (3, 4, H)), rng.uniform(-3.14, 3.14, (3, 4, H))], axis=-1)
    d_c = MPC.collision_distance

    def g(d):
        return 0.1 * math.exp(d_c - d) + 20.0 * max(0.0, 0.65 - d)

    for T, w_T, nearest in ((2.0, 1.0, False), (1.0, 3.0, True)):
        opts = {**base, "safety": "nearest" if nearest else "all"}
        plain = SamplingMPC(cost=MPCCost(**opts)).evaluate(seqs, follow, hp, hv, mask)
        got = SamplingMPC(cost=MPCCost(**opts, lookahead=T, lookahead_weight=w_T)).evaluate(seqs, follow, hp, hv, mask)
        for b in range(3):
            for c in range(4):
                terms = ref_lookahead(seqs[b, c], hp[b], hv[b], mask[b], T, g)
                extra = w_T * MPC.beta**H * (terms.max() if nearest else terms.sum())
                assert got[b, c] - plain[b, c] == pytest.approx(extra, rel=1e-6, abs=1e-9)
        ctrl, _, cost = SamplingMPC(cost=MPCCost(**opts, lookahead=T, lookahead_weight=w_T)).plan(follow, hp, hv, mask)
        again = SamplingMPC(cost=MPCCost(**opts, lookahead=T, lookahead_weight=w_T)).evaluate(ctrl[:, None], follow, hp, hv, mask)
        assert np.array_equal(cost, again[:, 0])  # the reported cost is the plan's, lookahead included
    for bad in ({"lookahead": -1.0}, {"lookahead_weight": math.inf}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            MPCCost(**bad)


def test_lookahead_steps_aside_from_a_faster_pedestrian_behind():
    """A pedestrian 1.1 m behind the robot walks its way at 1.4 m/s. Without the lookahead the best plan runs
    straight ahead (still 0.75 m apart after the 1 s horizon) and is caught 0.8 s later; with the "lookahead" cost it
    veers out of the pedestrian's path."""
    LOOKAHEAD_MPC = MPC_COSTS["lookahead"]

    f, prev = np.array([[1.0, 0.0]]), np.array([[1.0, 0.0]])
    hp, hv, mask = np.array([[[-1.1, 0.0]]]), np.array([[[1.4, 0.0]]]), np.ones((1, 1), bool)
    no_look = LOOKAHEAD_MPC.replace(lookahead=0.0)
    runs = [SamplingMPC(cost=o).plan(f, hp, hv, mask, prev) for o in (no_look, LOOKAHEAD_MPC)]

    def closest_after(ctrl):
        return ref_lookahead(ctrl, hp[0], hv[0], mask[0], LOOKAHEAD_MPC.lookahead, lambda d: d)[0]

    (c0, p0, _), (c1, p1, _) = runs
    assert abs(p0[0, -1, 1]) < 0.05 and closest_after(c0[0]) < 0.1  # straight on, then caught
    assert abs(p1[0, -1, 1]) > 0.2 and closest_after(c1[0]) > LOOKAHEAD_MPC.margin


# --------------------------------------------------------------------------------------------- acceleration limits
LIMITED = RobotConfig(max_accel=0.5, max_yaw_accel=3.0)


def test_acceleration_limited_plans_ramp_from_the_current_control():
    """Every planned step changes (v, ω) by at most (max_accel, max_yaw_accel) · dt, starting from prev_control,
    and the plan's path and cost are those of its own controls."""
    m = SamplingMPC(robot=LIMITED)
    rng = np.random.default_rng(21)
    B = 24
    follow, hp, hv, mask = random_scene(rng, B, 10)
    follow[:4] = [(-3.0, 0.01), (-3.0, -0.01), (0.0, 4.0), (6.0, 0.0)]  # behind, hard left, far ahead
    prev = np.stack([rng.uniform(0, 1, B), rng.uniform(-3.14, 3.14, B)], axis=-1)
    ctrl, path, cost = m.plan(follow, hp, hv, mask, prev)
    steps = np.diff(np.concatenate([prev[:, None], ctrl], axis=1), axis=1)  # (B, H, 2)
    tol = 1e-12
    assert np.all(np.abs(steps[..., 0]) <= 0.5 * DT + tol)
    assert np.all(np.abs(steps[..., 1]) <= 3.0 * DT + tol)
    np.testing.assert_array_equal(path, unicycle_rollout(ctrl, DT))
    np.testing.assert_allclose(cost, m.evaluate(ctrl[:, None], follow, hp, hv, mask, prev)[:, 0], rtol=1e-12)
    # the limits bind: from a standstill, for a point hard left, it speeds up and turns as fast as allowed
    still = np.zeros((1, 2))
    first = m.plan(np.array([[0.0, 3.0]]), *no_humans(), still)[0][0]
    np.testing.assert_allclose(first[:, 0], 0.5 * DT * np.arange(1, m.horizon + 1), rtol=1e-12)
    np.testing.assert_allclose(first[:, 1], 3.0 * DT * np.arange(1, m.horizon + 1), rtol=1e-12)
    free = SamplingMPC().plan(np.array([[0.0, 3.0]]), *no_humans(), still)[0][0]
    assert free[0, 1] > 3.0 * DT  # the paper's unicycle turns at once


def test_acceleration_limited_is_not_worse_than_its_82_ramps():
    """The limited solver's cost is at most that of the best of the 82 public arcs, each ramped into from prev."""
    m = SamplingMPC(robot=LIMITED)
    rng = np.random.default_rng(22)
    follow, hp, hv, mask = random_scene(rng, 8, 10)
    prev = np.stack([rng.uniform(0, 1, 8), rng.uniform(-2, 2, 8)], axis=-1)
    arcs = hicrowd_arc_grid(ROBOT)
    ramps = np.empty((8, len(arcs), m.horizon, 2))
    step = np.array([0.5 * DT, 3.0 * DT])
    for b in range(8):
        u = np.broadcast_to(prev[b], arcs.shape)  # (82, 2): every arc's ramp starts at the current control
        for t in range(m.horizon):
            u = np.clip(arcs, u - step, u + step)
            ramps[b, :, t] = u
    best_ramp = m.evaluate(ramps, follow, hp, hv, mask, prev).min(axis=1)
    cost = m.plan(follow, hp, hv, mask, prev)[2]
    assert np.all(cost <= best_ramp + 1e-9)


def test_acceleration_limited_needs_the_current_control_and_batches_exactly():
    m = SamplingMPC(robot=LIMITED)
    rng = np.random.default_rng(23)
    follow, hp, hv, mask = random_scene(rng, 5, 8)
    with pytest.raises(ValueError, match="prev_control"):
        m.plan(follow, hp, hv, mask)
    prev = np.stack([rng.uniform(0, 1, 5), rng.uniform(-3, 3, 5)], axis=-1)
    batch = m.plan(follow, hp, hv, mask, prev)
    for b in range(5):
        single = m.plan(follow[b : b + 1], hp[b : b + 1], hv[b : b + 1], mask[b : b + 1], prev[b : b + 1])
        for x, y in zip(batch, single):
            assert np.array_equal(x[b : b + 1], y)

"""Conformance of crowdzoo's ORCA (crowdzoo.humans.orca) with the RVO2 library, and its API contract.

The reference trajectories were recorded from RVO2 (Python-RVO2) and live outside the repository; their README
(``shared/reference/orca/README.md``) defines the fields and the comparisons used here. Set
``CROWDZOO_ORCA_REFERENCE`` to the folder, or keep it at ``<repo>/../shared/reference/orca``. Fresh random crowds go
through ``pyrvo`` (RVO2 2.0.3, float32), when it is installed.
"""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from crowdzoo.humans.orca import orca_neighbors, orca_step, pref_velocity_towards

SCENARIOS = ["circle_crossing", "opposing_flows", "head_on_pair", "dense_random", "head_on_pair_offset"]

_REF = Path(os.environ.get("CROWDZOO_ORCA_REFERENCE") or Path(__file__).resolve().parents[2] / ".." / "shared"
            / "reference" / "orca")
needs_reference = pytest.mark.skipif(
    not (_REF / "README.md").is_file(),
    reason=f"RVO2 reference trajectories not found at {_REF} (set CROWDZOO_ORCA_REFERENCE to the folder)",
)

try:
    import pyrvo
except ImportError:  # pragma: no cover - depends on the environment
    pyrvo = None
needs_pyrvo = pytest.mark.skipif(pyrvo is None, reason='pyrvo (RVO2 2.0.3 float32 binding) not installed: '
                                                       'pip install "pyrvo==0.4.3"')


@functools.lru_cache(maxsize=None)
def _load(folder: str, name: str) -> dict:
    with open(_REF / folder / f"{name}.json") as f:
        d = json.load(f)
    for key in ("positions", "velocities", "pref_velocities", "initial_positions", "goals"):
        d[key] = np.asarray(d[key], dtype=np.float64)
    return d


def _params(d: dict) -> dict:
    p = d["params"]
    return dict(dt=p["timeStep"], neighbor_dist=p["neighborDist"], max_neighbors=p["maxNeighbors"],
                time_horizon=p["timeHorizon"])


def _step(d, positions, velocities, pref, **kw):
    p = d["params"]
    return orca_step(positions, velocities, pref, p["radius"], p["maxSpeed"], **_params(d), **kw)


def _closed_loop(d: dict, steps: int) -> np.ndarray:
    """Runs the README's loop (pref rule, then step, then p += v*dt) from the initial positions."""
    p = d["params"]
    pos = d["initial_positions"].copy()
    vel = np.zeros_like(pos)
    out = [pos]
    for _ in range(steps):
        pref = pref_velocity_towards(pos, d["goals"], p["maxSpeed"], p["timeStep"])
        vel = _step(d, pos, vel, pref)
        pos = pos + vel * p["timeStep"]
        out.append(pos)
    return np.stack(out)


# ------------------------------------------------------------------------------------------------ conformance


@needs_reference
@pytest.mark.parametrize("name", SCENARIOS)
def test_one_step_replay_exact(name):
    """From every recorded float32 state, one step lands within the README's tolerances of RVO2's next state.
    All K states go through one batched call (each env is computed independently)."""
    d = _load("exact", name)
    dt = d["params"]["timeStep"]
    P, V, PV = d["positions"], d["velocities"], d["pref_velocities"]
    v = _step(d, P[:-1], V[:-1], PV)
    np.testing.assert_allclose(v, V[1:], rtol=0, atol=2e-4)
    np.testing.assert_allclose(P[:-1] + v * dt, P[1:], rtol=0, atol=5e-5)


@needs_reference
@pytest.mark.parametrize("name", SCENARIOS)
def test_one_step_replay_f64(name):
    """Against the double-precision RVO2 build, a float64 port should agree to about 1e-8 (README)."""
    d = _load("f64", name)
    dt = d["params"]["timeStep"]
    P, V, PV = d["positions"], d["velocities"], d["pref_velocities"]
    v = _step(d, P[:-1], V[:-1], PV)
    np.testing.assert_allclose(v, V[1:], rtol=0, atol=1e-8)
    np.testing.assert_allclose(P[:-1] + v * dt, P[1:], rtol=0, atol=1e-8)


# precision="float32" against the same files (measured): every agent-step bit for bit but 30 of circle_crossing's
# 2000 (|dv| <= 6e-8 m/s, steps 0-9, 77 and 89), where two neighbours sit at exactly equal float32 squared distance
# and RVO2's kd-tree visits them in another order than crowdzoo's lower index first (the symmetric circle is full
# of such ties); given RVO2's recorded order, those are bit for bit too.
EXACT_F32_DIFFERING = {"circle_crossing": 30}
EXACT_F32_MAX = 1e-7  # m/s, the tie-order differences above
GOAL_P999 = 2e-5  # m/s, the 99.9th percentile of |dv| over all agent-steps that the issue asks for


@needs_reference
@pytest.mark.parametrize("name", SCENARIOS)
def test_one_step_replay_exact_float32(name):
    """Stock (float32) RVO2's own arithmetic: one step from every recorded state is its next velocity, bit for
    bit, except at neighbour ties, which RVO2's recorded neighbour order resolves."""
    d = _load("exact", name)
    P, V, PV = d["positions"], d["velocities"], d["pref_velocities"]
    v = _step(d, P[:-1], V[:-1], PV, precision="float32")
    assert v.dtype == np.float64 and np.array_equal(v, v.astype(np.float32))
    e = np.abs(v - V[1:]).max(axis=-1)
    assert np.quantile(e, 0.999) <= GOAL_P999
    differ = list(zip(*np.nonzero(e)))
    assert len(differ) == EXACT_F32_DIFFERING.get(name, 0)
    assert e.max() <= EXACT_F32_MAX
    n = P.shape[1]
    for k, i in differ:
        # Relabel the agents so that the lower-index-first tie rule gives RVO2's neighbour order for agent i.
        ref = d["neighbors"][k][i]
        perm = np.array([i] + ref + [j for j in range(n) if j != i and j not in ref])
        v_i = _step(d, P[k][perm], V[k][perm], PV[k][perm], precision="float32")[0]
        assert np.array_equal(v_i, V[k + 1][i]), (k, i)


def _closed_loop_float32(d: dict, steps: int, **kw) -> tuple[np.ndarray, np.ndarray]:
    """The README's loop with precision="float32" and RVO2's float32 update ``p += v * dt``; returns the
    positions and velocities of steps 0..steps."""
    p = d["params"]
    dt32 = np.float32(p["timeStep"])
    pos = _f32(d["initial_positions"])
    vel = np.zeros_like(pos)
    out_p, out_v = [pos], [vel]
    for _ in range(steps):
        pref = pref_velocity_towards(pos, d["goals"], p["maxSpeed"], p["timeStep"])
        vel = _step(d, pos, vel, pref, precision="float32", **kw)
        pos = (pos.astype(np.float32) + vel.astype(np.float32) * dt32).astype(np.float64)
        out_p.append(pos)
        out_v.append(vel)
    return np.stack(out_p), np.stack(out_v)


@needs_reference
@pytest.mark.parametrize("name", [s for s in SCENARIOS if s != "circle_crossing"])
def test_closed_loop_float32_equals_float32_rvo2(name):
    """precision="float32" reruns each whole recorded run of stock RVO2 bit for bit, positions and velocities.
    (circle_crossing parts at its first step, at the neighbour ties above, and ORCA amplifies that.)"""
    d = _load("exact", name)
    pos, vel = _closed_loop_float32(d, d["pref_velocities"].shape[0])
    assert np.array_equal(pos, d["positions"])
    assert np.array_equal(vel, d["velocities"])


def _f32(x):
    """x rounded to float32, as float64."""
    return np.asarray(x, np.float64).astype(np.float32).astype(np.float64)


def _pyrvo_step(pos, vel, pref, radius, speed, dt, nd, mn, th):
    """One RVO2 step (a fresh pyrvo simulator) from the given float32 state; returns the new velocities."""
    sim = pyrvo.RVOSimulator(dt, nd, mn, th, th, 0.3, 1.0)
    for i in range(len(pos)):
        sim.add_agent([float(pos[i, 0]), float(pos[i, 1])])
        sim.set_agent_velocity(i, [float(vel[i, 0]), float(vel[i, 1])])
        sim.set_agent_pref_velocity(i, [float(pref[i, 0]), float(pref[i, 1])])
        sim.set_agent_radius(i, float(radius[i]))
        sim.set_agent_max_speed(i, float(speed[i]))
    sim.do_step()
    return np.array([[sim.get_agent_velocity(i).x, sim.get_agent_velocity(i).y] for i in range(len(pos))])


@needs_pyrvo
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_crowds_against_pyrvo_float32(seed):
    """Fresh random states, dense and overlapping, with per-agent radius and max speed, up to 160 agents (the
    neighbour grid) and far from the origin: one pyrvo step equals precision="float32" bit for bit (measured over
    these and 3000 more: no difference away from exact neighbour ties, which random positions do not have)."""
    rng = np.random.default_rng(seed)
    for trial in range(30):
        n = int(rng.choice([3, 12, 40, 100, 160]))
        offset = float(rng.choice([0.0, 1000.0, -3e4]))
        pos = _f32(rng.uniform(0, np.sqrt(n) * rng.uniform(0.6, 2.0), (n, 2)) + offset)
        vel = _f32(rng.uniform(-1.5, 1.5, (n, 2)))
        pref = _f32(rng.uniform(-2, 2, (n, 2)))
        radius = _f32(rng.uniform(0.1, 0.5, n))
        speed = _f32(rng.uniform(0.2, 2.0, n))
        dt, nd, mn = float(rng.choice([0.1, 0.25])), float(rng.choice([2.0, 10.0])), int(rng.choice([1, 4, 10]))
        th = 2.0
        ref = _pyrvo_step(pos, vel, pref, radius, speed, dt, nd, mn, th)
        v = orca_step(pos, vel, pref, radius, speed, dt=dt, neighbor_dist=nd, max_neighbors=mn, time_horizon=th,
                      precision="float32")
        assert np.array_equal(v, ref), (trial, np.abs(v - ref).max())


# The README's suggested closed-loop horizons against the 6-decimal float32 files: (last k, atol in m).
CLOSED_LOOP = {
    "circle_crossing": (6, 1e-4),
    "opposing_flows": (45, 1e-4),
    "head_on_pair": (60, 1e-5),
    "dense_random": (20, 1e-4),
    "head_on_pair_offset": (60, 1e-5),
}


@needs_reference
@pytest.mark.parametrize("name", SCENARIOS)
def test_closed_loop_vs_float32_rvo2(name):
    d = _load("", name)
    horizon, atol = CLOSED_LOOP[name]
    traj = _closed_loop(d, horizon)
    np.testing.assert_allclose(traj, d["positions"][: horizon + 1], rtol=0, atol=atol)


@needs_reference
@pytest.mark.parametrize("name", [s for s in SCENARIOS if s != "head_on_pair"])
def test_full_run_vs_float64_rvo2(name):
    """The README deems a whole-run check at 1e-4 against f64/ reasonable except for head_on_pair (which hinges
    on an exact det == 0 tie). circle_crossing deadlocks in float64, as in the float64 RVO2 build."""
    d = _load("f64", name)
    steps = d["pref_velocities"].shape[0]
    traj = _closed_loop(d, steps)
    np.testing.assert_allclose(traj, d["positions"], rtol=0, atol=1e-4)


@needs_reference
def test_pref_velocity_rule_matches_reference():
    """pref_velocity_towards reproduces the pref velocities the f64 run set before every step."""
    for name in SCENARIOS:
        d = _load("f64", name)
        pv = pref_velocity_towards(d["positions"][:-1], d["goals"], d["params"]["maxSpeed"], d["params"]["timeStep"])
        np.testing.assert_allclose(pv, d["pref_velocities"], rtol=0, atol=1e-12)


def _separated(dsq_sorted: np.ndarray, k: int, range_sq: float, rel: float = 1e-6) -> bool:
    """True if no candidate sits near the range limit and the nearest k+1 candidates inside it are pairwise
    well apart, so that float32 RVO2, float64 crowdzoo and any tie rule must pick and order them alike."""
    if np.any(np.abs(dsq_sorted - range_sq) <= rel * range_sq):
        return False
    inside = dsq_sorted[dsq_sorted < range_sq][: k + 1]
    return bool(np.all(np.diff(inside) > rel * inside[1:]))


# Fraction of agent-steps free of near-ties: the lattice-like and symmetric scenes have many exact ties.
# The head-on pairs sit at exactly neighbor_dist apart whenever they stand at their starts or goals.
TIE_FREE = {"circle_crossing": 0.5, "opposing_flows": 0.4, "head_on_pair": 0.6, "head_on_pair_offset": 0.6}


@needs_reference
@pytest.mark.parametrize("name", SCENARIOS)
def test_neighbors_match_reference(name):
    d = _load("exact", name)
    prm = _params(d)
    k, range_sq = prm["max_neighbors"], prm["neighbor_dist"] ** 2
    P = d["positions"][:-1]
    ours = orca_neighbors(P, neighbor_dist=prm["neighbor_dist"], max_neighbors=k)
    checked = total = 0
    for step, refs in enumerate(d["neighbors"]):
        diff = P[step][None, :, :] - P[step][:, None, :]
        dsq = np.einsum("ijk,ijk->ij", diff, diff)
        for i, ref in enumerate(refs):
            total += 1
            others = np.delete(dsq[i], i)
            if not _separated(np.sort(others), k, range_sq):
                continue
            checked += 1
            mine = [j for j in ours[step, i] if j >= 0]
            assert mine == ref, f"{name} step {step} agent {i}: {mine} != RVO2 {ref}"
    assert checked > TIE_FREE.get(name, 0.95) * total


# ------------------------------------------------------------------------------------------------ neighbours


def _brute_neighbors(pos, neighbor_dist, k, mask=None):
    n = pos.shape[0]
    present = np.ones(n, bool) if mask is None else mask
    kk = min(k, max(n - 1, 0))
    out = np.full((n, kk), -1, dtype=np.int64)
    for i in range(n):
        if not present[i]:
            continue
        e = pos[i] - pos
        dsq = e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1]
        cand = [j for j in range(n) if j != i and present[j] and dsq[j] < neighbor_dist**2]
        cand.sort(key=lambda j: (dsq[j], j))
        out[i, : min(kk, len(cand))] = cand[:kk]
    return out


@pytest.mark.parametrize("layout", ["uniform", "clustered", "line", "duplicates", "sparse"])
@pytest.mark.parametrize("n", [5, 40, 300])
def test_grid_search_equals_brute_force(layout, n):
    rng = np.random.default_rng(n + len(layout))
    side = np.sqrt(2 * n)
    if layout == "uniform":
        pos = rng.uniform(0, side, (n, 2))
    elif layout == "clustered":
        pos = rng.normal(0, 0.5, (n, 2)) + rng.choice([-20.0, 0.0, 35.0], size=(n, 1))
    elif layout == "line":
        pos = np.stack([rng.uniform(-50, 50, n), np.full(n, 3.0)], axis=1)
    elif layout == "duplicates":
        pos = np.round(rng.uniform(0, side, (n, 2)) * 2) / 2  # many exact ties and coincident agents
    else:
        pos = rng.uniform(-1000, 1000, (n, 2))
    mask = rng.random(n) > 0.2
    for nd, k in [(10.0, 10), (2.0, 3), (1e6, 7), (0.0, 5)]:
        np.testing.assert_array_equal(orca_neighbors(pos, neighbor_dist=nd, max_neighbors=k),
                                      _brute_neighbors(pos, nd, k))
        np.testing.assert_array_equal(orca_neighbors(pos, neighbor_dist=nd, max_neighbors=k, mask=mask),
                                      _brute_neighbors(pos, nd, k, mask))


def test_neighbor_distance_is_strict():
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 9.5]])
    nb = orca_neighbors(pos, neighbor_dist=10.0, max_neighbors=10)
    assert list(nb[0]) == [2, -1]  # agent 1 is at exactly 10 m: not a neighbour
    assert list(nb[1]) == [-1, -1]


# ------------------------------------------------------------------------------------------------ batching, mask

KW = dict(dt=0.25, neighbor_dist=10.0, max_neighbors=10, time_horizon=5.0)


def _random_state(rng, n, side):
    pos = rng.uniform(0, side, (n, 2))
    vel = rng.uniform(-1, 1, (n, 2))
    pref = rng.uniform(-1.5, 1.5, (n, 2))
    return pos, vel, pref


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_batch_equals_separate_calls_bit_for_bit(precision):
    rng = np.random.default_rng(3)
    n, b = 90, 6  # above the brute-force size, so each env builds its own grid
    states = [_random_state(rng, n, side) for side in rng.uniform(3, 12, b)]
    pos, vel, pref = (np.stack(x) for x in zip(*states))
    radius = rng.uniform(0.1, 0.4, (b, n))
    speed = rng.uniform(0.5, 1.5, (b, n))
    mask = rng.random((b, n)) > 0.1
    kw = dict(KW, precision=precision)
    batched = orca_step(pos, vel, pref, radius, speed, mask=mask, **kw)
    for e in range(b):
        single = orca_step(pos[e], vel[e], pref[e], radius[e], speed[e], mask=mask[e], **kw)
        assert np.array_equal(batched[e], single)
    # Any leading shape is flattened the same way.
    nested = orca_step(pos.reshape(2, 3, n, 2), vel.reshape(2, 3, n, 2), pref.reshape(2, 3, n, 2),
                       radius.reshape(2, 3, n), speed.reshape(2, 3, n), mask=mask.reshape(2, 3, n), **kw)
    assert nested.shape == (2, 3, n, 2)
    assert np.array_equal(nested.reshape(b, n, 2), batched)
    # Non-contiguous input gives the same answer.
    pos_f = np.asfortranarray(pos)
    assert np.array_equal(orca_step(pos_f, vel, pref, radius, speed, mask=mask, **kw), batched)
    if precision == "float32":
        # Inputs are rounded to float32 once: pre-rounded (or float32) inputs give the same answer, and the result
        # holds float32 values.
        r32 = [x.astype(np.float32) for x in (pos, vel, pref, radius, speed)]
        assert np.array_equal(orca_step(*r32, mask=mask, **kw), batched)
        assert batched.dtype == np.float64 and np.array_equal(batched, batched.astype(np.float32))
        assert not np.array_equal(batched, orca_step(pos, vel, pref, radius, speed, mask=mask, **KW))


def test_masked_agents_affect_nobody():
    rng = np.random.default_rng(4)
    n = 60
    pos, vel, pref = _random_state(rng, n, 7.0)
    radius = rng.uniform(0.2, 0.4, n)
    mask = rng.random(n) > 0.3
    # Absent agents' inputs are ignored entirely, even NaN.
    pos_nan, vel_nan, pref_nan, rad_nan = pos.copy(), vel.copy(), pref.copy(), radius.copy()
    pos_nan[~mask] = np.nan
    vel_nan[~mask] = np.inf
    pref_nan[~mask] = np.nan
    rad_nan[~mask] = -1.0
    v = orca_step(pos_nan, vel_nan, pref_nan, rad_nan, 1.0, mask=mask, **KW)
    assert np.all(v[~mask] == 0.0)
    # Present agents get exactly what they get in a crowd without the absent ones.
    v_sub = orca_step(pos[mask], vel[mask], pref[mask], radius[mask], 1.0, **KW)
    assert np.array_equal(v[mask], v_sub)
    # And the absent ones do matter when present (the test is not vacuous).
    v_all = orca_step(pos, vel, pref, radius, 1.0, **KW)
    assert not np.array_equal(v_all[mask], v_sub)


def test_ignored_robot_is_avoided_with_half_responsibility():
    """The module's recipe for a non-ORCA robot: pass it as an agent and discard its answer. A human heading
    straight at a robot that keeps driving at it sidesteps."""
    pos = np.array([[0.0, 0.0], [3.0, 0.0]])  # human, robot
    vel = np.array([[1.0, 0.0], [-1.0, 0.0]])
    pref = np.array([[1.0, 0.0], [0.0, 0.0]])
    v = orca_step(pos, vel, pref, np.array([0.3, 0.3]), 1.0, **KW)
    assert abs(v[0, 1]) > 1e-3 or v[0, 0] < 1.0 - 1e-3


def test_coincident_agents_separate_without_nan():
    pos = np.zeros((2, 2))
    vel = np.zeros((2, 2))
    v = orca_step(pos, vel, np.zeros((2, 2)), 0.3, 1.0, **KW)
    assert np.all(np.isfinite(v))
    assert v[0, 0] < 0.0 < v[1, 0]


def test_empty_crowds():
    assert orca_step(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)), 0.3, 1.0, **KW).shape == (0, 2)
    assert orca_step(np.zeros((3, 0, 2)), np.zeros((3, 0, 2)), np.zeros((3, 0, 2)), 0.3, 1.0, **KW).shape == (3, 0, 2)
    one = orca_step(np.zeros((1, 2)), np.zeros((1, 2)), np.array([[3.0, 4.0]]), 0.3, 1.0, **KW)
    np.testing.assert_allclose(one, [[0.6, 0.8]], rtol=0, atol=1e-15)


# ------------------------------------------------------------------------------------------------ bad input


def _good():
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    return dict(positions=pos, velocities=np.zeros_like(pos), pref_velocities=np.ones_like(pos), radius=0.3,
                max_speed=1.0, mask=None, **KW)


def _call(args):
    a = dict(args)
    return orca_step(a.pop("positions"), a.pop("velocities"), a.pop("pref_velocities"), a.pop("radius"),
                     a.pop("max_speed"), **a)


BAD = [
    ("positions", np.zeros((3, 3))),
    ("positions", np.zeros(3)),
    ("positions", np.array([[0.0, np.nan], [1.0, 0.0], [0.0, 1.0]])),
    ("positions", "abc"),
    ("velocities", np.zeros((2, 2))),
    ("velocities", np.array([[np.inf, 0.0], [0.0, 0.0], [0.0, 0.0]])),
    ("pref_velocities", np.zeros((3, 2, 1))),
    ("pref_velocities", np.full((3, 2), np.nan)),
    ("radius", -0.1),
    ("radius", np.array([0.3, -0.3, 0.3])),
    ("radius", np.array([0.3, 0.3])),
    ("radius", np.nan),
    ("max_speed", -1.0),
    ("max_speed", np.array([1.0, np.inf, 1.0])),
    ("max_speed", np.ones((2, 3))),
    ("dt", -0.25),
    ("dt", 0.0),
    ("dt", np.nan),
    ("time_horizon", -5.0),
    ("time_horizon", 0.0),
    ("neighbor_dist", -1.0),
    ("neighbor_dist", np.inf),
    ("max_neighbors", -1),
    ("max_neighbors", 2.5),
    ("mask", np.ones(2, bool)),
    ("mask", np.ones(3)),
]


@pytest.mark.parametrize("arg,value", BAD, ids=[f"{a}-{i}" for i, (a, _) in enumerate(BAD)])
def test_bad_input_names_the_argument(arg, value):
    args = _good()
    _call(args)  # the good call works
    args[arg] = value
    with pytest.raises(ValueError, match=arg):
        _call(args)


@pytest.mark.parametrize("precision", ["float16", "Float32", "", None, np.float32, 32])
def test_bad_precision(precision):
    with pytest.raises(ValueError, match="precision must be one of 'float64', 'float32', got ") as info:
        _call({**_good(), "precision": precision})
    assert "\n" not in str(info.value)


FLOAT32_BAD = [
    ("positions", np.array([[0.0, 1e39], [1.0, 0.0], [0.0, 1.0]])),  # finite in float64, inf in float32
    ("dt", 1e-50),  # > 0 in float64, 0 in float32
    ("time_horizon", 1e-46),
    ("radius", 1e39),
    ("max_speed", np.array([1.0, 1e39, 1.0])),
    ("neighbor_dist", 1e39),
    ("velocities", np.zeros((3, 3))),
]


@pytest.mark.parametrize("arg,value", FLOAT32_BAD, ids=[f"{a}-{i}" for i, (a, _) in enumerate(FLOAT32_BAD)])
def test_bad_input_float32(arg, value):
    """In float32 the inputs are checked after rounding: what float32 cannot hold is refused, naming it."""
    args = {**_good(), "precision": "float32"}
    _call(args)  # the good call works
    args[arg] = value
    with pytest.raises(ValueError, match=arg) as info:
        _call(args)
    assert "\n" not in str(info.value)


def test_bad_input_other_functions():
    with pytest.raises(ValueError, match="max_neighbors"):
        orca_neighbors(np.zeros((3, 2)), neighbor_dist=1.0, max_neighbors=-2)
    with pytest.raises(ValueError, match="positions"):
        orca_neighbors(np.full((3, 2), np.nan), neighbor_dist=1.0, max_neighbors=2)
    with pytest.raises(ValueError, match="dt"):
        pref_velocity_towards(np.zeros((3, 2)), np.ones((3, 2)), 1.0, 0.0)
    with pytest.raises(ValueError, match="max_speed"):
        pref_velocity_towards(np.zeros((3, 2)), np.ones((3, 2)), -1.0, 0.25)
    with pytest.raises(ValueError, match="goals"):
        pref_velocity_towards(np.zeros((3, 2)), np.ones((4, 2)), 1.0, 0.25)


def test_pref_velocity_towards():
    pos = np.array([[[0.0, 0.0], [1.0, 1.0], [5.0, 5.0]]])
    goal = np.array([[[10.0, 0.0], [1.0, 1.0], [5.0, 5.1]]])
    v = pref_velocity_towards(pos, goal, np.array([[1.0, 1.0, 1.0]]), 0.25)
    np.testing.assert_allclose(v, [[[1.0, 0.0], [0.0, 0.0], [0.0, 0.4]]], rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------------------------ properties

coords = st.floats(-8.0, 8.0, allow_nan=False, width=64)


@settings(max_examples=60, deadline=None)
@given(
    state=hnp.arrays(np.float64, st.tuples(st.integers(1, 40), st.just(6)), elements=coords),
    radius=st.floats(0.0, 0.6),
    speed=st.floats(0.0, 2.0),
    k=st.integers(0, 12),
)
def test_speed_never_exceeds_max_speed(state, radius, speed, k):
    pos, vel, pref = state[:, 0:2], state[:, 2:4] / 4, state[:, 4:6] / 4
    v = orca_step(pos, vel, pref, radius, speed, dt=0.25, neighbor_dist=5.0, max_neighbors=k, time_horizon=5.0)
    assert np.all(np.isfinite(v))
    assert np.all(np.hypot(v[:, 0], v[:, 1]) <= speed + 1e-9)


@settings(max_examples=60, deadline=None)
@given(
    pref=hnp.arrays(np.float64, (5, 2), elements=st.floats(-3.0, 3.0, width=64)),
    speed=st.floats(0.0, 2.0),
    gap=st.floats(10.0, 50.0),
)
def test_agent_without_neighbors_takes_clipped_pref_velocity(pref, speed, gap):
    pos = np.stack([np.arange(5) * gap, np.zeros(5)], axis=1)  # pairwise distances >= neighbor_dist
    v = orca_step(pos, np.zeros((5, 2)), pref, 0.3, speed, **KW)
    norm = np.hypot(pref[:, 0], pref[:, 1])
    expected = np.where((norm > speed)[:, None], pref / np.where(norm > 0, norm, 1)[:, None] * speed, pref)
    np.testing.assert_allclose(v, expected, rtol=0, atol=1e-12)

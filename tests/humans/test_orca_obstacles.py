"""ORCA with static obstacles (crowdzoo.humans.orca + crowdzoo.humans.obstacles) against RVO2 2.0.

References: the RVO2 runs in ``shared/reference/orca_obstacles`` (README there), found beside the obstacle-free
ones: ``$CROWDZOO_ORCA_OBSTACLES_REFERENCE``, else the sibling ``orca_obstacles`` of ``$CROWDZOO_ORCA_REFERENCE``
(or of ``<repo>/../shared/reference/orca``); and fresh maps and crowds run through ``pyrvo`` (RVO2 2.0.3, float32),
when it is installed.
"""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path

import numpy as np
import pytest

from crowdzoo.core.geometry import as_polygons
from crowdzoo.humans.obstacles import ObstacleArrays, build_obstacles, pack_obstacles
from crowdzoo.humans.orca import orca_step, pref_velocity_towards

SCENARIOS = ["bottleneck", "blocks", "wall_segment"]

_ORCA_REF = Path(os.environ.get("CROWDZOO_ORCA_REFERENCE") or Path(__file__).resolve().parents[2] / ".."
                 / "shared" / "reference" / "orca")
_REF = Path(os.environ.get("CROWDZOO_ORCA_OBSTACLES_REFERENCE") or _ORCA_REF.parent / "orca_obstacles")
needs_reference = pytest.mark.skipif(
    not (_REF / "README.md").is_file(),
    reason=f"RVO2 obstacle references not found at {_REF} (set CROWDZOO_ORCA_REFERENCE to the obstacle-free "
           f"folder with orca_obstacles beside it, or CROWDZOO_ORCA_OBSTACLES_REFERENCE to the folder)",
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


def _kw(p: dict) -> dict:
    return dict(dt=p["timeStep"], neighbor_dist=p["neighborDist"], max_neighbors=p["maxNeighbors"],
                time_horizon=p["timeHorizon"], time_horizon_obst=p["timeHorizonObst"])


def _replay(d: dict, with_obstacles: bool = True, precision: str = "float64") -> np.ndarray:
    """Every recorded state stepped once, all K states in one batched call. Returns the new velocities."""
    p = d["params"]
    kw = _kw(p)
    if not with_obstacles:
        kw.pop("time_horizon_obst")
    return orca_step(d["positions"][:-1], d["velocities"][:-1], d["pref_velocities"], p["radius"], p["maxSpeed"],
                     obstacles=d["obstacles"] if with_obstacles else None, precision=precision, **kw)


# ------------------------------------------------------------------------------------------------ RVO2 references


@needs_reference
@pytest.mark.parametrize("name", SCENARIOS)
def test_one_step_replay_f64(name):
    """From the float64 RVO2 build's states, the next velocities agree to 1e-9 m/s (measured: bit for bit)."""
    d = _load("f64", name)
    v = _replay(d)
    np.testing.assert_allclose(v, d["velocities"][1:], rtol=0, atol=1e-9)


# Measured |dv| against the float32 runs (m/s): all agent-steps p99.9 / max, and those where the obstacles change
# the answer p99.9 / max:  bottleneck 3.7e-5 / 7.3e-4, 3.3e-6 / 6.3e-5;  blocks 5.3e-6 / 3.4e-5, 5.3e-6 / 6.7e-6;
# wall_segment 3.4e-5 / 5.9e-5, 1.6e-5 / 1.7e-5. The agent-steps above 2e-5 (6 of 4800 in bottleneck, 10 of 4800
# in wall_segment) are jammed agent-agent configurations the obstacles do not touch: rounding the state to float32
# alone moves the float64 answer there by p99.9 3e-4 (bottleneck), 6e-5 (wall_segment). precision="float32" meets
# the goal everywhere (test_one_step_replay_exact_float32).
EXACT_ALL_P999 = 5e-5
EXACT_MAX = 2e-3
EXACT_OBSTACLE_P999 = 2e-5


def _exact_errors(d: dict, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e = np.abs(v - d["velocities"][1:]).max(axis=-1)
    touched = np.abs(_replay(d, with_obstacles=False) - v).max(axis=-1) > 1e-6
    return e, touched


@needs_reference
@pytest.mark.parametrize("name", SCENARIOS)
def test_one_step_replay_exact(name):
    """Against stock (float32) RVO2: the obstacle part within 2e-5 m/s at the 99.9th percentile; all agent-steps
    within float32's conditioning (see the measured figures above)."""
    d = _load("exact", name)
    e, touched = _exact_errors(d, _replay(d))
    assert touched.mean() > 0.1  # the obstacles matter in this scene
    assert np.quantile(e[touched], 0.999) <= EXACT_OBSTACLE_P999
    assert np.quantile(e, 0.999) <= EXACT_ALL_P999
    assert e.max() <= EXACT_MAX


# precision="float32" (stock RVO2's arithmetic, obstacle tree included) against the same files (measured): every
# agent-step bit for bit, 0 of 4800 / 20000 / 4800 differ, but one in bottleneck (step 90, agent 11, |dv| = 7.5e-9
# m/s), whose neighbours 6 and 16 sit at exactly equal float32 squared distance: RVO2's kd-tree takes them in the
# other order than crowdzoo's lower index first. Swapping the two agents' labels makes it bit for bit too.
EXACT_F32_DIFFERING = {"bottleneck": [(90, 11)]}
EXACT_F32_MAX = 1e-7  # m/s, the tie-order difference above
GOAL_P999 = 2e-5  # m/s, the 99.9th percentile of |dv| over all agent-steps that the issue asks for


def _tied_neighbours(pos: np.ndarray, i: int, range_sq: float) -> list[tuple[int, int]]:
    """Pairs of agent i's candidate neighbours at exactly equal float32 squared distance (in float32, as RVO2)."""
    p = pos.astype(np.float32)
    dsq = ((p[i] - p) ** 2).sum(axis=-1)
    near = [j for j in range(len(p)) if j != i and dsq[j] < np.float32(range_sq)]
    return [(a, b) for a in near for b in near if a < b and dsq[a] == dsq[b]]


@needs_reference
@pytest.mark.parametrize("name", SCENARIOS)
def test_one_step_replay_exact_float32(name):
    """Against stock (float32) RVO2 with precision="float32": bit for bit, but at neighbour ties (see above)."""
    d = _load("exact", name)
    v = _replay(d, precision="float32")
    assert v.dtype == np.float64 and np.array_equal(v, v.astype(np.float32))
    e = np.abs(v - d["velocities"][1:]).max(axis=-1)
    assert np.quantile(e, 0.999) <= GOAL_P999
    differ = [(int(k), int(i)) for k, i in zip(*np.nonzero(e))]
    assert differ == EXACT_F32_DIFFERING.get(name, [])
    assert e.max() <= EXACT_F32_MAX
    p = d["params"]
    for k, i in differ:
        [(a, b)] = _tied_neighbours(d["positions"][k], i, p["neighborDist"] ** 2)
        perm = np.arange(d["positions"].shape[1])
        perm[[a, b]] = b, a
        kw = _kw(p)
        v_i = orca_step(d["positions"][k][perm], d["velocities"][k][perm], d["pref_velocities"][k][perm], p["radius"],
                        p["maxSpeed"], obstacles=d["obstacles"], precision="float32", **kw)[i]
        assert np.array_equal(v_i, d["velocities"][k + 1][i])


@needs_reference
@pytest.mark.parametrize("name", SCENARIOS)
def test_closed_loop_float32_equals_float32_rvo2(name):
    """precision="float32" with RVO2's float32 update ``p += v * dt`` reruns the recorded runs of stock RVO2 bit for
    bit, positions and velocities: blocks and wall_segment whole, bottleneck up to its neighbour tie (step 90)."""
    d = _load("exact", name)
    p = d["params"]
    kw = _kw(p)
    steps = 90 if name == "bottleneck" else d["pref_velocities"].shape[0]
    dt32 = np.float32(p["timeStep"])
    m = build_obstacles(d["obstacles"], precision="float32")
    pos = _f32(d["initial_positions"])
    vel = np.zeros_like(pos)
    for k in range(steps):
        pref = pref_velocity_towards(pos, d["goals"], p["maxSpeed"], p["timeStep"])
        vel = orca_step(pos, vel, pref, p["radius"], p["maxSpeed"], obstacles=m, precision="float32", **kw)
        pos = (pos.astype(np.float32) + vel.astype(np.float32) * dt32).astype(np.float64)
        assert np.array_equal(pos, d["positions"][k + 1]) and np.array_equal(vel, d["velocities"][k + 1]), k


@needs_reference
@pytest.mark.parametrize("name", SCENARIOS)
def test_obstacle_free_references_unchanged_by_empty_map(name):
    """An empty map is the obstacle-free kernel, bit for bit (the obstacle-free references are in test_orca.py)."""
    d = _load("f64", name)
    p = d["params"]
    kw = _kw(p)
    tho = kw.pop("time_horizon_obst")
    args = (d["positions"][:-1], d["velocities"][:-1], d["pref_velocities"], p["radius"], p["maxSpeed"])
    free = orca_step(*args, **kw)
    assert np.array_equal(orca_step(*args, obstacles=[], **kw), free)
    assert np.array_equal(orca_step(*args, obstacles=pack_obstacles([None]), time_horizon_obst=tho, **kw), free)


# ------------------------------------------------------------------------------------------------ pyrvo, fresh maps


def _f32(x):
    return np.asarray(x, np.float64).astype(np.float32).astype(np.float64)


def _random_map(rng, side: float) -> list[np.ndarray]:
    """Convex and star-shaped (non-convex) counterclockwise polygons and wall segments, float32-exact vertices,
    scattered (and sometimes overlapping) so that the k-d tree splits edges."""
    polys = []
    for _ in range(rng.integers(3, 6)):
        c = rng.uniform(0.15 * side, 0.85 * side, 2)
        m = int(rng.integers(3, 8))
        ang = np.sort(rng.uniform(0, 2 * np.pi, m))
        if np.min(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) < 0.2:
            ang = np.linspace(0, 2 * np.pi, m, endpoint=False) + rng.uniform(0, 1)
        rad = rng.uniform(0.6, 2.0) * (1.0 if rng.random() < 0.5 else rng.choice([1.0, 0.45], m))
        polys.append(_f32(c + np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)))
    for _ in range(rng.integers(1, 4)):
        a = rng.uniform(0.1 * side, 0.9 * side, 2)
        polys.append(_f32(np.stack([a, a + rng.uniform(-3, 3, 2)])))
    return list(as_polygons(polys))


def _clear_of(points, polys, margin):
    """Whether each point is outside every polygon and farther than margin from every edge."""
    ok = np.ones(len(points), bool)
    for v in polys:
        a, b = v, np.roll(v, -1, axis=0)
        if len(v) == 2:
            a, b = v[:1], v[1:]
        ab = b - a
        ap = points[:, None, :] - a[None]
        t = np.clip((ap * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
        dist = np.linalg.norm(ap - t[..., None] * ab, axis=-1).min(axis=1)
        ok &= dist > margin
        if len(v) >= 3:
            cross = ab[None, :, 0] * ap[..., 1] - ab[None, :, 1] * ap[..., 0]
            ok &= ~(cross > 0).all(axis=1)  # inside a counterclockwise polygon: left of every edge
    return ok


def _random_points(rng, n, side, polys, radius):
    pts = []
    while len(pts) < n:
        q = rng.uniform(0, side, 2)
        if _clear_of(q[None], polys, radius * 1.5)[0] and all(np.hypot(*(q - r)) > 2.5 * radius for r in pts):
            pts.append(q)
    return _f32(np.array(pts))


def _pyrvo_run(polys, pos0, goals, params, steps):
    """Runs pyrvo and records each step's (float32) state, preferred velocity and next velocity."""
    dt, nd, mn, th, tho, r, vmax = params
    sim = pyrvo.RVOSimulator(dt, nd, mn, th, tho, r, vmax)
    for v in polys:
        sim.add_obstacle([[float(x), float(y)] for x, y in v])
    sim.process_obstacles()
    for q in pos0:
        sim.add_agent([float(q[0]), float(q[1])])
    n = len(pos0)
    P, V, PV, VN = [], [], [], []
    for _ in range(steps):
        pos = np.array([[sim.get_agent_position(i).x, sim.get_agent_position(i).y] for i in range(n)])
        vel = np.array([[sim.get_agent_velocity(i).x, sim.get_agent_velocity(i).y] for i in range(n)])
        pref = _f32(pref_velocity_towards(pos, goals, vmax, dt))
        for i in range(n):
            sim.set_agent_pref_velocity(i, [float(pref[i, 0]), float(pref[i, 1])])
        sim.do_step()
        P.append(pos)
        V.append(vel)
        PV.append(pref)
        VN.append([[sim.get_agent_velocity(i).x, sim.get_agent_velocity(i).y] for i in range(n)])
    return sim, np.array(P), np.array(V), np.array(PV), np.array(VN)


_RANDOM_MAP_PARAMS = (0.25, 5.0, 10, 3.0, 2.0, 0.3, 1.2)
"""dt, neighbor_dist, max_neighbors, time_horizon, time_horizon_obst, radius, max_speed of the random-map runs."""


def _random_map_run(seed: int):
    """(polygons, params, `_pyrvo_run` of 40 agents for 40 steps) on a fresh 16 m random map of `seed`."""
    rng = np.random.default_rng(seed)
    side, n, params = 16.0, 40, _RANDOM_MAP_PARAMS
    polys = _random_map(rng, side)
    pos0 = _random_points(rng, n, side, polys, params[5])
    goals = _random_points(rng, n, side, polys, params[5])
    return polys, params, _pyrvo_run(polys, pos0, goals, params, 40)


@needs_pyrvo
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_maps_against_pyrvo(seed):
    """Fresh maps and crowds: the processed obstacles (edge splitting included) are RVO2's vertex for vertex, and
    one-step replays of a 40-step pyrvo run agree within 2e-5 m/s at the 99.9th percentile."""
    polys, params, (sim, P, V, PV, VN) = _random_map_run(seed)
    # The obstacle list after processObstacles, in RVO2's numbering.
    m = build_obstacles(polys)
    count = int(m.count[0])
    assert sim.get_num_obstacle_vertices() == count
    assert count > sum(len(v) for v in polys)  # some edges were split
    ref_pt = np.array([[sim.get_obstacle_vertex(i).x, sim.get_obstacle_vertex(i).y] for i in range(count)])
    np.testing.assert_allclose(m.point[0], ref_pt, rtol=0, atol=1e-5)
    assert [sim.get_next_obstacle_vertex(i) for i in range(count)] == list(m.next[0])
    assert [sim.get_prev_obstacle_vertex(i) for i in range(count)] == list(m.prev[0])
    # One-step replays.
    dt, nd, mn, th, tho, r, vmax = params
    v = orca_step(P, V, PV, r, vmax, dt=dt, neighbor_dist=nd, max_neighbors=mn, time_horizon=th, obstacles=polys,
                  time_horizon_obst=tho)
    free = orca_step(P, V, PV, r, vmax, dt=dt, neighbor_dist=nd, max_neighbors=mn, time_horizon=th)
    e = np.abs(v - VN).max(axis=-1)
    touched = np.abs(free - v).max(axis=-1) > 1e-6
    assert touched.mean() > 0.05
    # Measured over seeds 0-3: p99.9 1.5e-6 - 5.3e-6 m/s, max 4.5e-5 m/s.
    assert np.quantile(e, 0.999) <= 2e-5
    assert e.max() <= EXACT_MAX


@needs_pyrvo
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_maps_against_pyrvo_float32(seed):
    """As above with precision="float32": the processed obstacles are RVO2's bit for bit (split points included),
    and so is every one-step replay (measured over seeds 0-7: no agent-step differs)."""
    polys, params, (sim, P, V, PV, VN) = _random_map_run(seed)
    m = build_obstacles(polys, precision="float32")
    assert m.point.dtype == m.direction.dtype == m.node_edge.dtype == np.float32
    count = int(m.count[0])
    assert sim.get_num_obstacle_vertices() == count
    assert count > sum(len(v) for v in polys)  # some edges were split
    ref_pt = np.array([[sim.get_obstacle_vertex(i).x, sim.get_obstacle_vertex(i).y] for i in range(count)])
    assert np.array_equal(m.point[0], ref_pt)
    assert [sim.get_next_obstacle_vertex(i) for i in range(count)] == list(m.next[0])
    assert [sim.get_prev_obstacle_vertex(i) for i in range(count)] == list(m.prev[0])
    dt, nd, mn, th, tho, r, vmax = params
    kw = dict(dt=dt, neighbor_dist=nd, max_neighbors=mn, time_horizon=th, precision="float32")
    v = orca_step(P, V, PV, r, vmax, obstacles=polys, time_horizon_obst=tho, **kw)
    touched = np.abs(orca_step(P, V, PV, r, vmax, **kw) - v).max(axis=-1) > 1e-6
    assert touched.mean() > 0.05
    assert np.array_equal(v, VN)
    # The prebuilt map gives the same; the float64 build is refused (its split points are not RVO2's float32 ones).
    assert np.array_equal(orca_step(P, V, PV, r, vmax, obstacles=m, time_horizon_obst=tho, **kw), v)
    with pytest.raises(ValueError, match="obstacles were built in float64, not for precision='float32'"):
        orca_step(P, V, PV, r, vmax, obstacles=build_obstacles(polys), time_horizon_obst=tho, **kw)


# ------------------------------------------------------------------------------------------------ batching


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_batch_of_maps_equals_separate_calls_bit_for_bit(precision):
    rng = np.random.default_rng(7)
    maps = [_random_map(rng, 12.0) for _ in range(3)] + [None]
    n = 30
    pos = rng.uniform(0, 12, (4, n, 2))
    vel = rng.uniform(-1, 1, (4, n, 2))
    pref = rng.uniform(-1.5, 1.5, (4, n, 2))
    kw = dict(dt=0.25, neighbor_dist=6.0, max_neighbors=8, time_horizon=4.0, time_horizon_obst=2.0,
              precision=precision)
    packed = pack_obstacles(maps, precision=precision)
    assert packed.point.dtype == np.dtype(precision)
    assert isinstance(packed, ObstacleArrays) and list(packed.count > 0) == [True, True, True, False]
    batched = orca_step(pos, vel, pref, 0.3, 1.0, obstacles=packed, **kw)
    for b, mp in enumerate(maps):
        single = orca_step(pos[b], vel[b], pref[b], 0.3, 1.0, obstacles=mp, **kw)
        assert np.array_equal(batched[b], single)
    kw.pop("time_horizon_obst")
    assert np.array_equal(batched[3], orca_step(pos[3], vel[3], pref[3], 0.3, 1.0, **kw))
    # A shared map broadcasts over the batch, prebuilt or as polygons.
    shared = orca_step(pos, vel, pref, 0.3, 1.0, obstacles=maps[0], time_horizon_obst=2.0, **kw)
    assert np.array_equal(shared, orca_step(pos, vel, pref, 0.3, 1.0,
                                            obstacles=build_obstacles(maps[0], precision=precision),
                                            time_horizon_obst=2.0, **kw))
    assert np.array_equal(shared[0], batched[0])
    # Prebuilt maps of one precision are packed with it only.
    other = "float32" if precision == "float64" else "float64"
    with pytest.raises(ValueError, match=rf"maps\[0\] was built in {other}, not for precision='{precision}'"):
        pack_obstacles([build_obstacles(maps[0], precision=other)], precision=precision)


# ------------------------------------------------------------------------------------------------ long run


def _penetration(pos, polys, radius):
    """How deep each agent's disc reaches past the nearest obstacle boundary (m, <= 0: clear)."""
    depth = np.full(len(pos), -np.inf)
    for v in polys:
        a, b = (v[:1], v[1:]) if len(v) == 2 else (v, np.roll(v, -1, axis=0))
        ab = b - a
        ap = pos[:, None, :] - a[None]
        t = np.clip((ap * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
        dist = np.linalg.norm(ap - t[..., None] * ab, axis=-1).min(axis=1)
        inside = np.zeros(len(pos), bool)
        if len(v) >= 3:
            inside = ((ab[None, :, 0] * ap[..., 1] - ab[None, :, 1] * ap[..., 0]) > 0).all(axis=1)
        depth = np.maximum(depth, np.where(inside, radius + dist, radius - dist))
    return depth


PENETRATION_BOUND = 1e-6  # m; measured -5e-16 (discs touch the walls, none crosses) over the 1200 steps below


@needs_reference
def test_bottleneck_long_run_no_penetration():
    """The bottleneck scene for 1200 steps (30 agents pass the 1 m gap, turn round on arrival and pass it
    again): no agent's disc crosses into a wall by more than PENETRATION_BOUND."""
    d = _load("f64", "bottleneck")
    p = d["params"]
    kw = _kw(p)
    polys = d["obstacles"]
    m = build_obstacles(polys)
    pos = d["initial_positions"].copy()
    starts, goals = pos.copy(), d["goals"].copy()
    vel = np.zeros_like(pos)
    worst = -np.inf
    swaps = 0
    for _ in range(1200):
        arrived = np.hypot(*(goals - pos).T) < 0.1
        if arrived.any():
            starts[arrived], goals[arrived] = goals[arrived], starts[arrived].copy()
            swaps += int(arrived.sum())
        pref = pref_velocity_towards(pos, goals, p["maxSpeed"], p["timeStep"])
        vel = orca_step(pos, vel, pref, p["radius"], p["maxSpeed"], obstacles=m, **kw)
        pos = pos + vel * p["timeStep"]
        worst = max(worst, float(_penetration(pos, [np.asarray(v) for v in polys], p["radius"]).max()))
    assert swaps >= 30  # the crowd went through the gap
    assert worst <= PENETRATION_BOUND, worst


# ------------------------------------------------------------------------------------------------ bad input

_KW = dict(dt=0.25, neighbor_dist=5.0, max_neighbors=5, time_horizon=2.0)
_SQUARE = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
_WALL = [[3.0, 0.0], [3.0, 2.0]]


def _step(obstacles, **kw):
    pos = np.array([[2.0, 0.5], [-1.0, 0.5]])
    return orca_step(pos, np.zeros_like(pos), np.ones_like(pos), 0.3, 1.0, obstacles=obstacles, **{**_KW, **kw})


BAD = [
    ([_SQUARE, [[0.0, 0.0], [np.nan, 1.0], [1.0, 1.0]]], "obstacle 1: vertex 1 is not finite"),
    ([_WALL, [[np.inf, 0.0], [1.0, 1.0]]], "obstacle 1: vertex 0 is not finite"),
    ([_SQUARE, [[5.0, 5.0]]], "obstacle 1: has 1 vertices"),
    ([[]], "obstacle 0"),
    ([_SQUARE[::-1]], "obstacle 0: the polygon is clockwise"),
    ([_WALL, [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]], "obstacle 1: the polygon is self-intersecting"),
    ([[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]], "obstacle 0"),  # collinear: folds back on itself / zero area
    ([[[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]], "obstacle 0: vertices 1 and 2 repeat"),
    ([[[1.0, 1.0], [1.0, 1.0]]], "obstacle 0: vertices 0 and 1 repeat"),
    ([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]], "obstacle 0: vertices must have shape"),
    (np.array(_SQUARE), "sequence of"),
    (5, "sequence of"),
]


@pytest.mark.parametrize("obstacles,message", BAD, ids=[str(i) for i in range(len(BAD))])
def test_bad_obstacles_name_the_polygon(obstacles, message):
    _step([_SQUARE, _WALL], time_horizon_obst=2.0)  # the good call works
    with pytest.raises(ValueError, match=message.replace("(", r"\(")) as info:
        _step(obstacles, time_horizon_obst=2.0)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("tho", [None, 0.0, -1.0, np.nan, np.inf, "x"])
def test_bad_time_horizon_obst(tho):
    with pytest.raises(ValueError, match="time_horizon_obst"):
        _step([_SQUARE], time_horizon_obst=tho)


def test_bad_precision_of_maps():
    for call in (lambda: build_obstacles([_SQUARE], precision="float16"),
                 lambda: pack_obstacles([[_SQUARE]], precision=np.float32),
                 lambda: _step([_SQUARE], time_horizon_obst=2.0, precision="double")):
        with pytest.raises(ValueError, match="precision must be one of 'float64', 'float32', got ") as info:
            call()
        assert "\n" not in str(info.value)
    # Two vertices that float32 cannot tell apart.
    with pytest.raises(ValueError, match="obstacle 1: vertices 0 and 1 repeat in float32"):
        build_obstacles([_SQUARE, [[3.0, 0.0], [3.0 + 1e-9, 0.0]]], precision="float32")
    assert build_obstacles([_SQUARE, [[3.0, 0.0], [3.0 + 1e-9, 0.0]]]).count[0] == 6  # fine in float64
    with pytest.raises(ValueError, match="time_horizon_obst must be finite and > 0 in float32"):
        _step([_SQUARE], time_horizon_obst=1e-50, precision="float32")


def test_bad_packed_maps():
    with pytest.raises(ValueError, match=r"maps\[1\]: obstacle 0: the polygon is clockwise"):
        pack_obstacles([[_SQUARE], [_SQUARE[::-1]]])
    two = pack_obstacles([[_SQUARE], [_WALL]])
    with pytest.raises(ValueError, match="one map or one per environment"):
        orca_step(np.zeros((3, 2, 2)), np.zeros((3, 2, 2)), np.zeros((3, 2, 2)), 0.3, 1.0, obstacles=two,
                  time_horizon_obst=2.0, **_KW)


def test_wall_segment_blocks_both_sides():
    """An agent walking straight at a two-vertex wall, from either side, is stopped short of it."""
    for x0, vx in ((-2.0, 1.0), (2.0, -1.0)):
        pos = np.array([[x0, 0.0]])
        vel = np.zeros((1, 2))
        for _ in range(40):
            vel = orca_step(pos, vel, np.array([[vx, 0.0]]), 0.3, 1.0, obstacles=[[[0.0, -1.0], [0.0, 1.0]]],
                            time_horizon_obst=2.0, **_KW)
            pos = pos + vel * 0.25
        assert abs(pos[0, 0]) >= 0.3 - 1e-6
        assert np.sign(pos[0, 0]) == np.sign(x0)

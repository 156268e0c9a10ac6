"""The MuJoCo backend in the envs: install hint, PettingZoo conformance, contact collisions, determinism,
batch == single, sim-to-sim tracking, and ``crowdzoo eval --backend mujoco --video`` (and its alias `rollout`)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test

import crowdzoo
from crowdzoo.config import DEFAULT
from crowdzoo.core.episode import Episode, finite_difference_velocities

try:
    from crowdzoo.mujoco.scene import import_mujoco

    import_mujoco()  # headless: selects MUJOCO_GL=egl unless set, before mujoco's first import
    HAVE_MUJOCO = True
except ImportError:  # pragma: no cover - only without the extra
    HAVE_MUJOCO = False

needs_mujoco = pytest.mark.skipif(not HAVE_MUJOCO, reason="mujoco is not installed")
REPO = Path(__file__).resolve().parents[2]
WORLD = DEFAULT.world


def test_missing_mujoco_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` now fails as if it were not installed
    for make in (lambda: crowdzoo.parallel_env(backend="mujoco"), lambda: crowdzoo.vector_env(2, backend="mujoco")):
        with pytest.raises(ImportError, match=r'pip install "crowdzoo\[mujoco\]"'):
            make()


# ------------------------------------------------------------------------------------------ episodes
def _episode(track: np.ndarray, name: str = "test/crossing", active: np.ndarray | None = None) -> Episode:
    """A robot at the origin facing its goal 8 m ahead (+x), among pedestrians on the given tracks (T, N, 2)."""
    T, N, _ = track.shape
    active = np.ones((T, N), bool) if active is None else active
    return Episode(
        name=name, dataset="synthetic", scene="test", seed=0, dt=WORLD.dt,
        robot_start=np.zeros(2), robot_goal=np.array([8.0, 0.0]), robot_heading=0.0,
        time_limit=(T - 1) * WORLD.dt, human_positions=np.where(active[..., None], track, 0.0),
        human_velocities=finite_difference_velocities(track, active, WORLD.dt), human_active=active,
        human_goals=track[-1], human_pref_speed=np.full(N, 1.0),
    )


def _fast_crossing(steps: int = 60) -> Episode:
    """One pedestrian crossing just in front of the robot so fast (11 m/s) that its positions at the control
    steps are all ≥ d_c + 5 cm from the resting robot, while its path runs through it between steps 3 and 4."""
    k = np.arange(steps + 1)
    y = -0.55 + 1.1 * (k - 3)
    track = np.stack([np.full_like(y, 0.1), y], axis=-1)[:, None, :]
    return _episode(track, "test/fast_crossing")


def _run_still(env) -> tuple[int, dict, dict, dict, dict]:
    """Step the robot standing still until the episode ends: (steps, last rewards, terms, truncs, infos)."""
    env.reset(options={"episode": 0})
    steps = 0
    while env.agents:
        _, rew, term, trunc, info = env.step({"robot_0": [0.0, 0.0]})
        steps += 1
    return steps, rew, term, trunc, info


@needs_mujoco
def test_contact_collision_terminates_and_reports_force():
    """The physics contact, not the end-of-step centre distance, is the collision: a pedestrian that passes
    through the robot between two control steps ends the episode in MuJoCo; the kinematic world misses it."""
    ep = _fast_crossing()
    kin = crowdzoo.parallel_env(backend="kinematic", human_policy="replay", episodes=[ep])
    steps, _, term, trunc, info = _run_still(kin)
    assert not info["robot_0"]["collision"] and trunc["robot_0"]  # it times out: no centre distance < d_c

    env = crowdzoo.parallel_env(backend="mujoco", human_policy="replay", episodes=[ep])
    steps, rew, term, trunc, info = _run_still(env)
    robot = info["robot_0"]
    assert steps == 4  # the crossing happens in the 4th step
    assert robot["collision"] and term["robot_0"] and not trunc["robot_0"]
    assert rew["robot_0"] <= env.config.reward.collision_penalty + 1.0  # the penalty (plus being shoved back)
    assert robot["min_distance"] >= WORLD.collision_distance  # no centre distance shows it: the contact did
    assert term["human_0"] and not trunc["human_0"] and not env.agents  # pedestrians end as the robot does
    contact = env.world.contact_info(0)
    assert contact["contact_humans"] == [0]
    assert contact["contact_force"] > 0.0
    env.reset(options={"episode": 0})  # a new episode starts with no contact
    assert env.world.contact_info(0) == {"contact_force": 0.0, "contact_humans": []}


@needs_mujoco
def test_robot_info_carries_contact():
    env = crowdzoo.parallel_env(backend="mujoco", human_policy="replay", episodes=[_fast_crossing()])
    _, _, _, _, info = _run_still(env)
    assert info["robot_0"]["contact_force"] > 0.0
    assert info["robot_0"]["contact_humans"] == [0]


@needs_mujoco
def test_vector_env_collision_autoreset_and_contact_infos():
    ep, calm = _fast_crossing(), _episode(np.tile([[[5.0, 5.0]]], (61, 1, 1)), "test/calm")
    env = crowdzoo.vector_env(2, backend="mujoco", human_policy="replay", episodes=[ep, calm])
    obs0, _ = env.reset(options={"episodes": [0, 1]})
    for k in range(4):
        obs, rew, term, trunc, info = env.step(np.zeros((2, 2)))
        contact = env.world.contact_infos() if k < 3 else None
        if contact is not None:
            assert contact["contact_force"].shape == (2,) and contact["contact_humans"].shape == (2,)
            assert not contact["contact_force"].any()
    assert term.tolist() == [True, False] and info["collision"].tolist() == [True, False]
    assert "final_obs" in info and info["_final_obs"].tolist() == [True, False]
    assert info["contact_force"][0] > 0.0 and info["contact_force"][1] == 0.0
    assert tuple(info["contact_humans"][0]) == (0,)


# ------------------------------------------------------------------------------------------ PettingZoo API
@needs_mujoco
@pytest.mark.parametrize("human_policy", ["orca", "replay"])
def test_parallel_api(human_policy):
    env = crowdzoo.parallel_env(backend="mujoco", human_policy=human_policy, split="test")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parallel_api_test(env, num_cycles=60)


@needs_mujoco
def test_aec_api():
    api_test(crowdzoo.env(backend="mujoco", human_policy="orca", split="test"), num_cycles=10)


# ------------------------------------------------------------------------------------------ determinism
def _rollout(seed: int, steps: int = 150):
    env = crowdzoo.parallel_env(backend="mujoco", human_policy="orca", split="train")
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=seed)
    out, resets = [obs["robot_0"]], 0
    for _ in range(steps):
        if not env.agents:
            obs, _ = env.reset()
            resets += 1
            out.append(obs["robot_0"])
            continue
        actions = {"robot_0": rng.uniform([0, -3], [1, 3])}
        for a in env.agents[1:3]:
            actions[a] = rng.uniform(-0.5, 0.5, 2)
        obs, rew, term, trunc, info = env.step(actions)
        out += [obs["robot_0"], env.world.robot_pose[0].copy(), env.world.measured_control[0].copy(),
                np.array([rew["robot_0"], term["robot_0"], trunc["robot_0"], env.world.last_contact_force[0]])]
    return out, resets


@needs_mujoco
def test_same_seed_same_rollout():
    (a, resets), (b, _) = _rollout(7), _rollout(7)
    assert resets > 0  # the run crosses episode boundaries (sims are reset and reused)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    c, _ = _rollout(8)
    assert len(a) != len(c) or not all(np.array_equal(x, y) for x, y in zip(a, c))


@needs_mujoco
def test_batch_equals_single_and_sim_size_does_not_matter():
    """A batch of 3 envs gives each env's single-env answer bit for bit, whatever the sims' spare slots."""
    from crowdzoo.humans import make_behaviour
    from crowdzoo.mujoco.world import MujocoWorld
    from crowdzoo.scenarios import get_episodes

    test = get_episodes("synthetic", "test")
    eps = [test[i] for i in (0, 4, 9)]  # different crowd sizes
    rng = np.random.default_rng(1)
    actions = rng.uniform([0.3, -2.0], [1.0, 2.0], (60, 3, 2))

    def run(world, ids):
        world.reset([eps[i] for i in ids])
        poses = []
        for k in range(len(actions)):
            world.step(actions[k][ids])
            poses.append(world.robot_pose.copy())
        return np.array(poses)

    batch = run(MujocoWorld(3, make_behaviour("orca")), [0, 1, 2])
    for b in range(3):
        single = run(MujocoWorld(1, make_behaviour("orca"), capacity_step=1 + 30 * b), [b])
        np.testing.assert_array_equal(batch[:, b], single[:, 0])
    assert np.abs(np.diff(batch, axis=0)[..., :2]).sum() > 1.0  # the robots did move


@needs_mujoco
def test_world_reads_pose_from_the_simulation():
    """The robot accelerates within the wheel torque limits; the command stays in robot_control."""
    env = crowdzoo.parallel_env(backend="mujoco", human_policy="replay", episodes=[_fast_crossing(80)])
    env.reset(options={"episode": 0})
    env.world.step(np.array([[1.0, 0.0]]))
    w = env.world
    assert w.robot_control[0].tolist() == [1.0, 0.0]
    assert 0.0 < w.measured_control[0, 0] < 0.5  # still speeding up after 0.1 s
    assert 0.0 < w.robot_pose[0, 0] < 0.5 * WORLD.dt  # behind the ideal unicycle's 0.1 m
    assert np.array_equal(w.robot_pose[0], w.sims[0].pose)


# ------------------------------------------------------------------------------------------ sim to sim
def _load_sim2sim():
    spec = importlib.util.spec_from_file_location("crowdzoo_bench_sim2sim", REPO / "benchmarks" / "sim2sim.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@needs_mujoco
def test_open_loop_tracks_kinematic_path_with_acceleration_limits():
    """The issue's sim-to-sim check: the MPC baseline's commands for the acceleration-limited robot
    (`ACCEL_LIMITED_ROBOT`, obeyed by the MPC and both worlds), replayed in MuJoCo among the same pedestrians,
    stay within 5 cm RMS of the kinematic path over whole (> 15 s) episodes. The paper's ideal unicycle's
    commands (turning at 3.14 rad/s from rest) cannot be followed by wheels with a torque limit."""
    s2s = _load_sim2sim()
    from crowdzoo.config import ACCEL_LIMITED_ROBOT
    from crowdzoo.policies.base import make_policy
    from crowdzoo.scenarios import get_episodes

    cfg = DEFAULT.replace(robot=ACCEL_LIMITED_ROBOT)
    test = get_episodes("synthetic", "test")
    eps = [test[i] for i in (0, 1)]
    feasible = s2s.closed_loop(make_policy("mpc", config=cfg), eps, backend="kinematic", human_policy="replay",
                               config=cfg)
    raw = s2s.closed_loop(make_policy("mpc"), eps, backend="kinematic", human_policy="replay")
    for f, r in zip(feasible, raw):
        assert len(f["poses"]) > 150
        steps = np.abs(np.diff(np.concatenate([np.zeros((1, 2)), f["controls"]]), axis=0))
        assert steps[:, 0].max() <= 0.5 * WORLD.dt + 1e-9 and steps[:, 1].max() <= 3.0 * WORLD.dt + 1e-9
        good = s2s.compare(s2s.open_loop(f, cfg)["poses"], f["poses"])
        bad = s2s.compare(s2s.open_loop(r)["poses"], r["poses"])
        assert good["rms"] <= s2s.GOAL_RMS_M and good["path_rms"] <= s2s.GOAL_RMS_M
        assert bad["rms"] > 4 * good["rms"]


@needs_mujoco
def test_acceleration_limits_apply_in_both_backends():
    """With `RobotConfig.max_accel` / `max_yaw_accel` both worlds execute the same limited command."""
    from crowdzoo.config import ACCEL_LIMITED_ROBOT

    cfg = DEFAULT.replace(robot=ACCEL_LIMITED_ROBOT)
    controls = {}
    for backend in ("kinematic", "mujoco"):
        env = crowdzoo.parallel_env(backend=backend, human_policy="replay", episodes=[_fast_crossing(80)], config=cfg)
        env.reset(options={"episode": 0})
        seen = []
        for _ in range(4):
            env.world.step(np.array([[1.0, -3.14]]))
            seen.append(env.world.robot_control[0].copy())
        controls[backend] = np.array(seen)
    np.testing.assert_array_equal(controls["kinematic"], controls["mujoco"])
    np.testing.assert_allclose(controls["mujoco"], [[0.05 * k, -0.3 * k] for k in range(1, 5)], rtol=1e-12)


# ------------------------------------------------------------------------------------------ eval --video, rollout
@needs_mujoco
def test_eval_video_and_rollout_alias_on_mujoco(tmp_path, capsys):
    from crowdzoo.cli import main

    common = ["--policy", "straight", "--dataset", "synthetic", "--setting", "offline", "--episodes", "2",
              "--num-envs", "2", "--quiet"]
    assert main(["eval", *common, "--backend", "mujoco", "--json", str(tmp_path / "eval.json")]) == 0
    table_eval = capsys.readouterr().out.split("wrote")[0]
    video = tmp_path / "ep.gif"
    assert main(["eval", *common, "--backend", "mujoco", "--json", str(tmp_path / "video.json"), "--video", str(video),
                 "--size", "96", "72", "--camera", "top"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(table_eval)  # the same metrics table
    assert json.loads((tmp_path / "video.json").read_text()) == json.loads((tmp_path / "eval.json").read_text())
    import imageio.v3 as iio

    frames = iio.imread(video, index=None)
    record = json.loads((tmp_path / "eval.json").read_text())["records"][0]
    assert frames.shape == (record["steps"] + 1, 72, 96, 3)  # one frame per step of the first episode, + start
    assert frames.std() > 5.0
    assert f"{record['steps'] + 1} frames, {record['outcome']} (mujoco)" in out
    # `rollout` is `eval --backend mujoco`
    assert main(["rollout", *common, "--json", str(tmp_path / "roll.json")]) == 0
    assert capsys.readouterr().out.startswith(table_eval)
    assert json.loads((tmp_path / "roll.json").read_text()) == json.loads((tmp_path / "eval.json").read_text())
    assert main(["rollout", *common, "--video", str(tmp_path / "ep.avi")]) == 2  # unknown extension


@needs_mujoco
def test_mujoco_frames_are_the_loops_episode():
    """`MujocoFrames` renders the MuJoCo world of the loop: one frame at the reset and one per step, the goal drawn
    where the robot heads."""
    from crowdzoo.eval.recorders import MujocoFrames
    from crowdzoo.eval.runner import evaluate
    from crowdzoo.policies.base import make_policy

    video = MujocoFrames(size=(64, 48))
    res = evaluate(make_policy("straight"), [_fast_crossing()], human_policy="replay", backend="mujoco",
                   num_envs=1, recorders=[video])
    assert len(video.frames) == res.records[0].steps + 1 and video.outcome == res.records[0].outcome
    assert video.frames[0].shape == (48, 64, 3) and video.frames[0].dtype == np.uint8
    assert not np.array_equal(video.frames[0], video.frames[-1])  # the robot moved (track camera)


@needs_mujoco
def test_missing_gl_library_is_one_line_naming_the_package(monkeypatch, tmp_path, capsys):
    import mujoco

    from crowdzoo.cli import main
    from crowdzoo.mujoco.scene import HeadlessGLError
    from crowdzoo.mujoco.sim import MujocoCrowdSim

    def no_gl(*args, **kwargs):
        raise ImportError("Failed to import OpenGL backend: libEGL.so.1: cannot open shared object file")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    sim = MujocoCrowdSim(1)
    sim.reset(np.zeros(3), np.full((1, 2), 5.0), np.ones(1, bool))
    for gl, package in (("egl", "libegl1"), ("osmesa", "libosmesa6")):
        monkeypatch.setenv("MUJOCO_GL", gl)
        with pytest.raises(HeadlessGLError, match=package) as err:
            sim.render("top", 32, 32)
        assert "\n" not in str(err.value)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    assert main(["eval", "--policy", "straight", "--setting", "offline", "--episodes", "1", "--quiet",
                 "--backend", "mujoco", "--video", str(tmp_path / "v.gif")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("crowdzoo: error: MuJoCo could not open an OpenGL context") and "libegl1" in err
    assert len(err.splitlines()) == 1


@needs_mujoco
def test_unknown_mujoco_gl_names_the_packages():
    code = "from crowdzoo.mujoco.scene import import_mujoco; import_mujoco()"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**os.environ, "MUJOCO_GL": "bogus"})
    assert r.returncode != 0
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("crowdzoo.mujoco.scene.HeadlessGLError: MUJOCO_GL='bogus'")
    assert "libegl1" in last and "libosmesa6" in last


@needs_mujoco
def test_bad_input():
    from crowdzoo.humans import make_behaviour
    from crowdzoo.mujoco.scene import build_scene
    from crowdzoo.mujoco.sim import MujocoCrowdSim
    from crowdzoo.mujoco.world import MujocoWorld

    with pytest.raises(ValueError, match="capacity_step"):
        MujocoWorld(1, make_behaviour("orca"), capacity_step=0)
    with pytest.raises(ValueError, match="physics_dt"):
        MujocoWorld(1, make_behaviour("orca"), physics_dt=0.03)
    with pytest.raises(ValueError, match="num_humans = 3"):
        MujocoCrowdSim(3, model=build_scene(2))  # a shared model must have the sim's pedestrian slots
    with pytest.raises(TypeError, match="model"):
        MujocoCrowdSim(2, model="scene.xml")
    world = MujocoWorld(2, make_behaviour("orca"))
    with pytest.raises(RuntimeError, match="reset"):
        world.render(1)

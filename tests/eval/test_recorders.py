"""The episode loop's recorders (`crowdzoo.eval.recorders`): they see what the records count, change nothing, and
draw the frames the PettingZoo env's render() draws."""

from __future__ import annotations

import numpy as np
import pytest

import crowdzoo
from crowdzoo.eval.recorders import EpisodeRuns, Frames, MujocoFrames, Recorder, RobotPaths, video_recorder
from crowdzoo.eval.runner import evaluate
from crowdzoo.policies.base import make_policy
from crowdzoo.scenarios import get_episodes


def _episodes(k: int):
    eps = get_episodes("synthetic", "test")
    return [eps[i] for i in range(k)]


@pytest.mark.parametrize("policy", ["orca", "straight"])
def test_runs_and_paths_match_the_records_and_change_nothing(policy):
    eps = _episodes(5)
    plain = evaluate(make_policy(policy), eps, human_policy="orca", num_envs=3)
    runs, paths = EpisodeRuns(), RobotPaths()
    seen = evaluate(make_policy(policy), eps, human_policy="orca", num_envs=3, recorders=[runs, paths],
                    keep_trajectories=True)
    assert [r.to_json() for r in seen.records] == [r.to_json() for r in plain.records]
    assert seen.metrics == plain.metrics
    assert sorted(runs.runs) == list(range(5))
    for k, rec in enumerate(seen.records):
        run = runs.runs[k]
        n = eps[k].num_humans
        assert run.outcome == rec.outcome
        assert run.robot_path.shape == (rec.steps + 1, 3)
        assert run.human_path.shape == run.human_vel.shape == (rec.steps + 1, n, 2)
        assert run.human_active.shape == (rec.steps + 1, n)
        np.testing.assert_array_equal(run.robot_path, seen.trajectories[k])
        np.testing.assert_array_equal(paths.trajectories()[k], seen.trajectories[k])
        np.testing.assert_allclose(run.robot_path[0], [*eps[k].robot_start, eps[k].robot_heading])


def test_a_batched_run_of_an_episode_is_its_single_env_run():
    eps = _episodes(4)
    one, many = EpisodeRuns(), EpisodeRuns(indices=[2])
    evaluate(make_policy("orca"), [eps[2]], human_policy="orca", num_envs=1, recorders=[one])
    evaluate(make_policy("orca"), eps, human_policy="orca", num_envs=3, recorders=[many])
    assert sorted(many.runs) == [2]
    a, b = one.runs[0], many.runs[2]
    assert a.outcome == b.outcome
    for field in ("robot_path", "human_path", "human_vel", "human_active"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_frames_are_the_pettingzoo_envs_render():
    """`Frames` draws what `parallel_env(render_mode="rgb_array").render()` draws, frame for frame."""
    ep = _episodes(1)[0]
    env = crowdzoo.parallel_env(episodes=[ep], human_policy="replay", render_mode="rgb_array")
    policy = make_policy("straight")
    obs, _ = env.reset(options={"episode": 0})
    policy.reset(np.arange(1))
    want = [env.render()]
    while env.agents:
        obs, *_ = env.step({"robot_0": policy.act(obs["robot_0"][None])[0]})
        want.append(env.render())
    frames = Frames()
    res = evaluate(make_policy("straight"), [ep], human_policy="replay", num_envs=1, recorders=[frames])
    assert len(frames.frames) == len(want) == res.records[0].steps + 1
    assert frames.outcome == res.records[0].outcome
    for got, exp in zip(frames.frames, want):
        np.testing.assert_array_equal(got, exp)


def test_video_recorders_pick_by_backend_and_record_one_episode():
    assert isinstance(video_recorder("mujoco"), MujocoFrames) and video_recorder("mujoco").size == (640, 480)
    assert isinstance(video_recorder("kinematic", camera="top"), Frames)
    eps = _episodes(3)
    small = Frames(index=1, size=(40, 30))
    res = evaluate(make_policy("straight"), eps, human_policy="replay", num_envs=2, recorders=[small])
    assert len(small.frames) == res.records[1].steps + 1 and small.outcome == res.records[1].outcome
    assert small.frames[0].shape == (30, 40, 3) and small.frames[0].dtype == np.uint8
    with pytest.raises(ValueError, match="backend='mujoco'"):
        evaluate(make_policy("straight"), eps[:1], human_policy="replay", recorders=[MujocoFrames()])


def test_recorders_are_called_in_order():
    calls = []

    class Log(Recorder):
        def begin(self, world, b, k, episode):
            calls.append(("begin", k))

        def step(self, world, b, k, events):
            calls.append(("step", k))

        def end(self, world, b, k, record):
            calls.append(("end", k, record.steps))

    res = evaluate(make_policy("straight"), _episodes(2), human_policy="replay", num_envs=1, recorders=[Log()])
    s0, s1 = res.records[0].steps, res.records[1].steps
    assert calls == ([("begin", 0)] + [("step", 0)] * s0 + [("end", 0, s0), ("begin", 1)] + [("step", 1)] * s1
                     + [("end", 1, s1)])

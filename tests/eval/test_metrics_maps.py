"""Collisions by cause: EpisodeRecord.collision_with, CR_human / CR_obstacle, old records, the CLI table."""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from crowdzoo.cli import main
from crowdzoo.core.geometry import rectangle
from crowdzoo.eval.metrics import METRICS, UNRECORDED, EpisodeRecord, aggregate, format_table
from crowdzoo.eval.runner import evaluate
from crowdzoo.policies.base import make_policy
from crowdzoo.scenarios import get_episodes
from crowdzoo.scenarios.synthetic import generate_episode


def _rec(outcome, collision_with, on_map=True):
    return EpisodeRecord(episode="e", outcome=outcome, time=1.0, path_length=1.0, min_distance=1.0, steps=10,
                         stopped_steps=0, collision_with=collision_with, on_map=on_map)


def test_aggregate_splits_collisions_by_cause():
    recs = [_rec("collision", "human"), _rec("collision", "obstacle"), _rec("collision", "obstacle"),
            _rec("success", None)]
    m = aggregate(recs)
    assert (m["CR"], m["CR_human"], m["CR_obstacle"]) == (0.75, 0.25, 0.5)
    assert "CR_human" in format_table({"x": m}) and "CR_obstacle" in format_table({"x": m})


def test_obstacle_free_and_old_records_keep_the_seven_metrics():
    free = [_rec("collision", "human", on_map=False), _rec("success", None, on_map=False)]
    assert set(aggregate(free)) == set(METRICS)
    assert "collision_with" not in free[0].to_json() and "on_map" not in free[0].to_json()
    old = {k: v for k, v in _rec("collision", "obstacle").to_json().items() if k not in ("collision_with", "on_map")}
    back = EpisodeRecord(**old)  # a result file from before maps
    assert back.collision_with == UNRECORDED and set(aggregate([back])) == set(METRICS)
    assert "CR_human" not in format_table({"x": aggregate([back])})
    j = _rec("collision", "obstacle").to_json()
    assert j["collision_with"] == "obstacle" and EpisodeRecord(**json.loads(json.dumps(j))) == _rec("collision",
                                                                                                  "obstacle")


def _wall_episode(name, wall):
    T = 100
    return dataclasses.replace(
        generate_episode("test", 0), name=name, robot_start=np.zeros(2), robot_goal=np.array([4.0, 0.0]),
        robot_heading=0.0, time_limit=(T - 1) * 0.1, human_positions=np.zeros((T, 0, 2)),
        human_velocities=np.zeros((T, 0, 2)), human_active=np.zeros((T, 0), bool), human_goals=np.zeros((0, 2)),
        human_pref_speed=np.zeros(0), obstacles=(wall,))


def test_eval_records_an_obstacle_collision():
    eps = [_wall_episode("wall", rectangle(2.0, -1.0, 2.2, 1.0)),
           _wall_episode("aside", rectangle(2.0, 1.0, 2.2, 2.0))]  # off the path: the robot arrives
    res = evaluate(make_policy("straight"), eps, num_envs=2)
    assert [r.outcome for r in res.records] == ["collision", "success"]
    assert [r.collision_with for r in res.records] == ["obstacle", None]
    assert res.metrics["CR_obstacle"] == 0.5 and res.metrics["CR_human"] == 0.0


def test_eval_on_a_map_dataset_batch_equals_single():
    eps = [get_episodes("doorway", "test")[i] for i in range(3)]
    many = evaluate(make_policy("orca"), eps, num_envs=3)
    one = [evaluate(make_policy("orca"), [ep], num_envs=1).records[0] for ep in eps]
    assert [r.to_json() for r in many.records] == [r.to_json() for r in one]
    assert all(r.on_map for r in many.records)


def test_cli_eval_prints_collisions_by_cause(capsys):
    assert main(["eval", "--policy", "straight", "--dataset", "doorway", "--setting", "online", "--episodes", "5",
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    header = next(line for line in out.splitlines() if line.startswith("| Method"))
    assert "| CR | CR_human | CR_obstacle |" in header


def test_cli_data_stats_on_a_map(capsys, monkeypatch):
    from crowdzoo.scenarios import maps

    full = maps.stats
    monkeypatch.setattr(maps, "stats", lambda name, split: full(name, split, limit=8))  # all 500 take ~30 s
    assert main(["data", "stats", "--dataset", "room", "--split", "val"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("room val: 8 episodes") and "obstacles / map" in out

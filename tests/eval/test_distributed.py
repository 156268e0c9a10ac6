"""Evaluation sharded over Ray tasks equals one process, record for record (a 2-CPU local cluster)."""

from __future__ import annotations

import json

import pytest

from crowdzoo.eval.distributed import evaluate_sharded, shard_bounds
from crowdzoo.eval.runner import evaluate
from crowdzoo.policies.base import make_policy
from crowdzoo.scenarios import get_episodes

ray = pytest.importorskip("ray")


def test_shards_are_whole_batches_in_order():
    assert shard_bounds(40, 2, 16) == [(0, 32), (32, 40)]
    assert shard_bounds(48, 3, 16) == [(0, 16), (16, 32), (32, 48)]
    assert shard_bounds(5, 4, 16) == [(0, 5)]
    b = shard_bounds(500, 7, 16)
    assert b[0][0] == 0 and b[-1][1] == 500 and all(x[1] == y[0] for x, y in zip(b, b[1:]))
    assert all((hi - lo) % 16 == 0 for lo, hi in b[:-1])
    with pytest.raises(ValueError):
        shard_bounds(10, 0, 16)


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.mark.parametrize("name,setting", [("mpc-plan", "online"), ("hicrowd", "offline")])
def test_two_workers_give_the_records_of_one_process(cluster, name, setting):
    human = {"online": "orca", "offline": "replay"}[setting]
    eps = get_episodes("synthetic", "test")[:40]
    kw = {"dataset": "synthetic", "setting": setting} if name == "hicrowd" else {}
    one = evaluate(make_policy(name, **kw), eps, human_policy=human, num_envs=8, social=True)
    two = evaluate_sharded(name, kw, eps, workers=2, human_policy=human, num_envs=8, social=True)
    assert [r.to_json() for r in two.records] == [r.to_json() for r in one.records]
    assert json.dumps(two.metrics, sort_keys=True) == json.dumps(one.metrics, sort_keys=True)


def test_cli_workers(tmp_path, cluster):
    from crowdzoo.cli import main

    a, b = tmp_path / "a.json", tmp_path / "b.json"
    base = ["eval", "--policy", "mpc", "--episodes", "20", "--num-envs", "8", "--quiet"]
    assert main(base + ["--json", str(a)]) == 0
    assert main(base + ["--workers", "2", "--json", str(b)]) == 0
    assert json.loads(a.read_text())["records"] == json.loads(b.read_text())["records"]
    assert main(base + ["--workers", "0"]) == 2

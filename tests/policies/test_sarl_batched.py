"""SARL acting: the lookahead's one forward pass skips padding rows and terminal states, and picks the actions it
always picked (values bit for bit; the committed docs/results/sarl_*.json records on their first episodes)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from crowdzoo.policies.sarl import SARLPolicy, SARLValueNetwork, greedy_action_values, lookahead  # noqa: E402

from obs_helpers import random_obs  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
FIELDS = ("episode", "outcome", "time", "path_length", "min_distance", "steps", "stopped_steps")


def test_compact_acting_pass_equals_the_full_one_bit_for_bit():
    torch.manual_seed(0)
    net = SARLValueNetwork().eval()
    pol = SARLPolicy(model=net)
    rng = np.random.default_rng(5)
    # all crowd sizes, and robots next to their goal or a pedestrian, so that some next states are terminal
    obs = random_obs(rng, 64)
    obs[:8, 4:6] *= 0.05
    obs[8:16, 6:8] = rng.uniform(-0.5, 0.5, (8, 2))
    obs[8:16, -10] = 1.0
    o = torch.as_tensor(obs)
    with torch.no_grad():
        fast = greedy_action_values(net, o, pol.actions, pol.sarl, pol.config)
        value = net(o)
    with torch.enable_grad():  # the full layout: every row, every state (as training computes it)
        full = greedy_action_values(net, o, pol.actions, pol.sarl, pol.config).detach()
        full_value = net(o).detach()
    assert torch.equal(value, full_value)
    assert torch.equal(fast, full)
    _, _, terminal = lookahead(o, pol.actions, pol.sarl, pol.config)
    assert terminal.any() and not terminal.all()
    np.testing.assert_array_equal(pol.act(obs), pol.actions_np[full.numpy().argmax(-1)])


@pytest.mark.parametrize("dataset,setting", [("synthetic", "online"), ("synthetic", "offline"),
                                             ("eth_ucy", "online"), ("eth_ucy", "offline")])
def test_records_equal_the_committed_results(request, dataset, setting):
    from crowdzoo.eval.runner import evaluate
    from crowdzoo.humans import SETTINGS
    from crowdzoo.scenarios import get_episodes

    path = REPO / "docs" / "results" / f"sarl_{dataset}_{setting}.json"
    if not path.is_file():
        pytest.skip(f"{path.name} not committed")
    data_dir = request.getfixturevalue("eth_ucy_dir") if dataset == "eth_ucy" else None
    committed = json.loads(path.read_text())["records"]
    n = 3
    episodes = get_episodes(dataset, "test", data_dir=data_dir)
    episodes = [episodes[i] for i in range(n)]
    result = evaluate(SARLPolicy(dataset=dataset, setting=setting), episodes, human_policy=SETTINGS[setting],
                      num_envs=n)
    new = [{k: r.to_json()[k] for k in FIELDS} for r in result.records]
    old = [{k: r[k] for k in FIELDS} for r in committed[:n]]
    # outcomes and step counts exactly; lengths and distances to 1e-4: the files were written on another CPU, and
    # torch's CPU kernels may differ there in the last bits, enough to flip a near-tied action (docs/speed.md)
    exact = ("episode", "outcome", "steps", "stopped_steps")
    assert [{k: r[k] for k in exact} for r in new] == [{k: r[k] for k in exact} for r in old]
    for a, b in zip(new, old):
        assert {k: a[k] for k in FIELDS if k not in exact} == pytest.approx(
            {k: b[k] for k in FIELDS if k not in exact}, rel=1e-4), a["episode"]

"""The checkpoints shipped in policies/: each has its model card, loads as its kind, and HiCrowd's act."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crowdzoo.train import common

POLICIES = Path(__file__).resolve().parent.parent / "policies"
SHIPPED = sorted(POLICIES.glob("*/*.pt")) + sorted(POLICIES.glob("*/ablations/*.pt"))


def _method(path: Path) -> str:
    return path.parent.parent.name if path.parent.name == "ablations" else path.parent.name


def test_every_method_ships_one_recommended_checkpoint_per_setting():
    """policies/<method>/<dataset>_<setting>.pt for every obstacle-free (dataset, setting), HiCrowd also for the map
    scenarios it was trained on, and nothing else at the top; the rest under ablations/."""
    from crowdzoo.scenarios.maps import MAP_SCENARIOS

    assert {_method(p) for p in SHIPPED} == {"hicrowd", "sarl", "crowdattn"}
    open_space = [f"{d}_{s}.pt" for d in ("eth_ucy", "synthetic") for s in ("offline", "online")]
    maps = {f"{d}_{s}.pt" for d in MAP_SCENARIOS for s in ("offline", "online")}
    for method in ("hicrowd", "sarl", "crowdattn"):
        top = sorted(p.name for p in POLICIES.glob(f"{method}/*.pt"))
        assert [n for n in top if n not in maps] == open_space, (method, top)
        assert method == "hicrowd" or set(top).isdisjoint(maps), (method, top)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(POLICIES)))
def test_shipped_checkpoint_has_a_card_and_loads(path):
    card = path.with_suffix(".md")
    assert card.is_file(), f"{path} has no model card"
    assert "crowdzoo train" in card.read_text(), f"{card} does not give the command that made {path.name}"
    state, meta = common.load_checkpoint(path, kind=_method(path))
    assert state and all(np.all(np.isfinite(t.numpy())) for t in state.values())


@pytest.mark.parametrize("path", sorted(POLICIES.glob("hicrowd/**/*.pt")), ids=lambda p: p.name)
def test_shipped_hicrowd_acts_within_the_unicycle_limits(path):
    """Each HiCrowd checkpoint rebuilds its actor and MPC (as recorded) and drives two test episodes: synthetic, or
    of its own map scenario for an actor that reads the range scan."""
    from crowdzoo.config import DEFAULT
    from crowdzoo.envs.vector import CrowdVectorEnv
    from crowdzoo.policies.hicrowd import HiCrowdPolicy
    from crowdzoo.scenarios import get_episodes

    policy = HiCrowdPolicy(checkpoint=path)
    for key, value in (policy.meta.get("mpc_options") or {}).items():  # the MPC it was trained over (old key)
        assert getattr(policy.mpc, key) == value, key
    if "mpc_cost" in policy.meta:
        assert policy.cost.to_record() == policy.meta["mpc_cost"]
    dataset = policy.meta["dataset"] if policy.scan_beams else "synthetic"
    venv = CrowdVectorEnv(2, dataset=dataset, episodes=get_episodes(dataset, "test")[:2])
    obs, _ = venv.reset(seed=0)
    for _ in range(12):
        a = policy.act(obs)
        assert a.shape == (2, 2) and np.all(np.isfinite(a))
        assert np.all(a[:, 0] <= DEFAULT.robot.v_max + 1e-9) and np.all(a[:, 0] >= DEFAULT.robot.v_min - 1e-9)
        assert np.all(np.abs(a[:, 1]) <= DEFAULT.robot.omega_max + 1e-9)
        obs, *_ = venv.step(a)

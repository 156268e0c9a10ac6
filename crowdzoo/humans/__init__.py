"""Pedestrian behaviours: replay (offline), ORCA (online), and the ORCA kernel itself."""

from __future__ import annotations

HUMAN_POLICIES = ("orca", "replay")
"""Valid values of the env option `human_policy`."""

SETTINGS = {"online": "orca", "offline": "replay"}
"""HiCrowd's evaluation settings -> the pedestrians' `human_policy`: online pedestrians react (ORCA), offline
ones replay their tracks."""


def make_behaviour(name: str, config=None):
    """The human behaviour called `name` ("orca" for the online setting, "replay" for the offline one)."""
    from crowdzoo.config import DEFAULT

    config = config or DEFAULT
    if name == "orca":
        from crowdzoo.humans.reactive import OrcaHumans

        return OrcaHumans(config.orca)
    if name == "replay":
        from crowdzoo.humans.replay import ReplayHumans

        return ReplayHumans()
    raise ValueError(f"unknown human_policy {name!r}; valid values are {list(HUMAN_POLICIES)}")

"""Datasets of navigation episodes: the synthetic two-flow dataset, ETH-UCY and the four map scenarios."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the CLI imports this module for DATASETS: no numba at import
    from crowdzoo.core.episode import Episode

MAP_DATASETS = ("corridor", "doorway", "junction", "room")
"""The map scenarios (`crowdzoo.scenarios.maps`): episodes with static obstacles, where the robot observes a
range scan after its usual observation (`crowdzoo.core.observation`)."""
DATASETS = ("synthetic", "eth_ucy") + MAP_DATASETS
"""Valid values of the option `dataset`."""
SPLITS = ("train", "val", "test")


def has_map(dataset: str) -> bool:
    """Whether `dataset`'s episodes carry a map (and its robot observation a range scan)."""
    return dataset in MAP_DATASETS


def get_episodes(dataset: str, split: str = "test", *, data_dir=None, config=None) -> Sequence[Episode]:
    """The episode set of `dataset` and `split` (a lazy sequence of `Episode`).

    For the map scenarios the pedestrian tracks are those recorded from the robot-free ORCA-with-obstacles crowd
    (`crowdzoo.scenarios.maps.RecordedMapEpisodes`): the offline setting replays them; the online setting reads
    only where and when each starts.
    """
    from crowdzoo.config import DEFAULT

    config = config or DEFAULT
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid splits are {list(SPLITS)}")
    if dataset == "synthetic":
        from crowdzoo.scenarios.synthetic import SyntheticEpisodes

        return SyntheticEpisodes(split, config=config)
    if dataset == "eth_ucy":
        from crowdzoo.scenarios import eth_ucy

        return eth_ucy.episodes(split, data_dir=data_dir)
    if dataset in MAP_DATASETS:
        from crowdzoo.scenarios.maps import RecordedMapEpisodes

        return RecordedMapEpisodes(dataset, split, config=config)
    raise ValueError(f"unknown dataset {dataset!r}; valid datasets are {list(DATASETS)}")

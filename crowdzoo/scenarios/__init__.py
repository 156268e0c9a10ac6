"""Datasets of navigation episodes: the synthetic two-flow dataset and ETH-UCY."""

from __future__ import annotations

from collections.abc import Sequence

from crowdzoo.core.episode import Episode

DATASETS = ("synthetic", "eth_ucy")
"""Valid values of the option `dataset`."""
SPLITS = ("train", "val", "test")


def get_episodes(dataset: str, split: str = "test", *, data_dir=None, config=None) -> Sequence[Episode]:
    """The episode set of `dataset` and `split` (a lazy sequence of `Episode`)."""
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
    raise ValueError(f"unknown dataset {dataset!r}; valid datasets are {list(DATASETS)}")

"""Where crowdzoo finds the ETH-UCY data, which cannot ship with the package.

The lookup order is: the explicit argument (the CLI's ``--data-dir``), then the environment variable
``CROWDZOO_DATA``, then the default folder ``~/.crowdzoo/data/eth_ucy``. The folder must have the layout of
the Social-GAN ``datasets.zip`` (Gupta et al., "Social GAN", CVPR 2018)::

    <folder>/raw/all_data/biwi_eth.txt, biwi_hotel.txt, students001.txt, students003.txt,
                          crowds_zara01.txt, crowds_zara02.txt, ...
    <folder>/ewap_original/seq_eth/obsmat.txt      (optional: the original ETH annotation, real time base)

A folder that holds ``raw/`` one level down (``<folder>/datasets/raw/all_data``, as the unpacked zip is
named) is accepted too.
"""

from __future__ import annotations

import os
import pathlib

ENV_VAR = "CROWDZOO_DATA"
"""Environment variable naming the ETH-UCY folder."""

DEFAULT_DIR = pathlib.Path("~/.crowdzoo/data/eth_ucy")
"""Default ETH-UCY folder (``~`` is expanded when it is searched)."""

RAW_SUBDIR = pathlib.Path("raw") / "all_data"
"""Where the full recordings lie inside the folder."""

_MARKER_FILES = ("biwi_hotel.txt", "crowds_zara01.txt", "students001.txt")


class DatasetNotFoundError(FileNotFoundError):
    """The ETH-UCY folder was not found; the message says where crowdzoo looked and how to get the data."""


def _has_layout(folder: pathlib.Path) -> bool:
    raw = folder / RAW_SUBDIR
    return raw.is_dir() and any((raw / name).is_file() for name in _MARKER_FILES)


def _not_found_message(searched: list[tuple[str, pathlib.Path]]) -> str:
    lines = ["ETH-UCY data not found. Searched:"]
    for how, path in searched:
        lines.append(f"  - {path}  ({how}){'' if path.exists() else ': does not exist'}")
    lines += [
        "Expected layout (the Social-GAN datasets.zip):",
        "  <folder>/raw/all_data/biwi_eth.txt, biwi_hotel.txt, students001.txt, students003.txt,",
        "                        crowds_zara01.txt, crowds_zara02.txt",
        "  <folder>/ewap_original/seq_eth/obsmat.txt   (optional; the original ETH annotation)",
        "Where to get it: the Social-GAN datasets.zip, fetched by scripts/download_data.sh in github",
        "agrimgupta92/sgan; the same files are in github StanfordASL/Trajectron-plus-plus under",
        "experiments/pedestrians/raw/ (copy that folder's contents to <folder>/). The original ETH",
        "annotations (seq_eth/obsmat.txt) are in github crowdbotp/OpenTraj under datasets/ETH/.",
        "Then point crowdzoo at the folder with one of:",
        "  crowdzoo ... --data-dir /path/to/eth_ucy",
        f"  export {ENV_VAR}=/path/to/eth_ucy",
        f"  or put it at {DEFAULT_DIR}",
    ]
    return "\n".join(lines)


def find_eth_ucy_dir(data_dir: str | os.PathLike | None = None) -> pathlib.Path:
    """Return the ETH-UCY folder (the one that holds ``raw/all_data/``).

    Args:
        data_dir: Explicit folder (the CLI's ``--data-dir``). When given, it is the only place searched.
            Otherwise ``$CROWDZOO_DATA`` is searched, then ``~/.crowdzoo/data/eth_ucy``.

    Raises:
        DatasetNotFoundError: No searched folder has the expected layout; the message lists what was
            searched, where to download the data and how to point crowdzoo at it.
        TypeError: `data_dir` is not a path.
    """
    if data_dir is not None and not isinstance(data_dir, (str, os.PathLike)):
        raise TypeError(f"data_dir must be a str or os.PathLike, got {type(data_dir).__name__}")
    if data_dir is not None:
        candidates = [("data_dir argument / --data-dir", pathlib.Path(data_dir).expanduser())]
    elif os.environ.get(ENV_VAR):
        candidates = [(f"${ENV_VAR}", pathlib.Path(os.environ[ENV_VAR]).expanduser())]
    else:
        candidates = [("default folder", DEFAULT_DIR.expanduser())]
    searched: list[tuple[str, pathlib.Path]] = []
    for how, folder in candidates:
        for cand in (folder, folder / "datasets"):
            searched.append((how, cand))
            if _has_layout(cand):
                return cand.resolve()
    raise DatasetNotFoundError(_not_found_message(searched))

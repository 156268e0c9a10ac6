"""Reading the raw ETH-UCY annotation files strictly, and which files make up each scene."""

from __future__ import annotations

import dataclasses
import math
import os
import pathlib
from fractions import Fraction

import numpy as np

SCENES: tuple[str, ...] = ("eth", "hotel", "univ", "zara1", "zara2")
"""The five ETH-UCY scenes, in the benchmarks' order."""

_UCY_SECONDS_PER_FRAME = Fraction(1, 25)  # 25 fps video: 10 frames = 0.4 s
_ETH_SECONDS_PER_FRAME = Fraction(1, 15)  # EWAP seq_eth: 6 frames = 0.4 s (info.txt), also biwi_eth's frame ids
_ANNOTATION_STEP_S = Fraction(2, 5)  # 0.4 s, the annotation step of all recordings


@dataclasses.dataclass(frozen=True)
class TrackTable:
    """The rows of one annotation file, in file order.

    Attributes:
        path: The file read.
        frame: Frame ids. Shape: (R,), int64.
        ped: Pedestrian ids. Shape: (R,), int64.
        xy: Ground-plane positions. Shape: (R, 2), m.
        line: 1-based line number of each row. Shape: (R,), int64.
    """

    path: pathlib.Path
    frame: np.ndarray
    ped: np.ndarray
    xy: np.ndarray
    line: np.ndarray


_FORMATS = {
    # name: (separator (None = any whitespace), number of columns, 0-based columns of frame, ped, x, y)
    "tab": ("\t", 4, (0, 1, 2, 3)),
    "obsmat": (None, 8, (0, 1, 2, 4)),
}


def _integral(value: float, what: str, path: pathlib.Path, lineno: int, text: str) -> int:
    if not math.isfinite(value) or value != int(value):
        raise ValueError(f"{path}, line {lineno}: {what} must be a whole number, got {text!r}")
    return int(value)


def read_tracks(path: str | os.PathLike, fmt: str = "auto") -> TrackTable:
    """Read an ETH-UCY annotation file strictly.

    Args:
        path: The file.
        fmt: ``"tab"`` for the Social-GAN layout ``frame_id<TAB>ped_id<TAB>x<TAB>y`` (ids may be written as
            floats, e.g. ``1.0``), ``"obsmat"`` for the original EWAP ``obsmat.txt`` (8 whitespace-separated
            columns; frame, id, pos_x and pos_y are columns 1, 2, 3 and 5), or ``"auto"`` (obsmat when the file
            is named ``obsmat.txt``, else tab).

    Raises:
        ValueError: naming the file and line: a non-numeric or non-finite field, a non-integral frame or
            pedestrian id, a wrong number of columns (a blank line included), a duplicated (frame, ped) row, or
            an empty file. Also for an unknown `fmt`.
    """
    path = pathlib.Path(path)
    if fmt == "auto":
        fmt = "obsmat" if path.name == "obsmat.txt" else "tab"
    if fmt not in _FORMATS:
        raise ValueError(f"fmt must be one of {['auto', *_FORMATS]}, got {fmt!r}")
    sep, ncols, cols = _FORMATS[fmt]
    with open(path, encoding="utf-8", newline=None) as f:
        text = f.read()
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()  # the final newline
    if not lines:
        raise ValueError(f"{path}, line 1: empty file, expected rows 'frame_id ped_id x y'")
    n = len(lines)
    frame = np.empty(n, np.int64)
    ped = np.empty(n, np.int64)
    xy = np.empty((n, 2), np.float64)
    c_f, c_p, c_x, c_y = cols
    for i, raw in enumerate(lines):
        lineno = i + 1
        fields = raw.rstrip("\r").split(sep) if sep else raw.split()
        if sep and fields and fields[-1] == "" and len(fields) == ncols + 1:
            fields.pop()  # a trailing separator
        if len(fields) != ncols:
            layout = "frame_id<TAB>ped_id<TAB>x<TAB>y" if fmt == "tab" else "8 whitespace-separated columns"
            raise ValueError(f"{path}, line {lineno}: expected {ncols} columns ({layout}), got {len(fields)}: {raw!r}")
        vals = []
        for c in (c_f, c_p, c_x, c_y):
            try:
                v = float(fields[c])
            except ValueError:
                raise ValueError(f"{path}, line {lineno}: column {c + 1} is not a number: {fields[c]!r}") from None
            if not math.isfinite(v):
                raise ValueError(f"{path}, line {lineno}: column {c + 1} is not finite: {fields[c]!r}")
            vals.append(v)
        frame[i] = _integral(vals[0], "frame_id", path, lineno, fields[c_f])
        ped[i] = _integral(vals[1], "ped_id", path, lineno, fields[c_p])
        xy[i] = vals[2], vals[3]
    order = np.lexsort((np.arange(n), frame, ped))
    same = (np.diff(ped[order]) == 0) & (np.diff(frame[order]) == 0)
    if same.any():
        k = int(np.flatnonzero(same)[0])
        first, second = sorted((int(order[k]) + 1, int(order[k + 1]) + 1))
        raise ValueError(
            f"{path}, line {second}: duplicated row for frame {frame[second - 1]}, pedestrian {ped[second - 1]} "
            f"(first seen on line {first})"
        )
    return TrackTable(path=path, frame=frame, ped=ped, xy=xy, line=np.arange(1, n + 1, dtype=np.int64))


@dataclasses.dataclass(frozen=True)
class _Source:
    recording: str
    scene: str
    relpath: str
    fmt: str
    seconds_per_frame: Fraction


def _sources(scene: str, root: pathlib.Path) -> list[_Source]:
    if scene not in SCENES:
        raise ValueError(f"unknown ETH-UCY scene {scene!r}; valid scenes are {list(SCENES)}")
    raw = "raw/all_data/"
    if scene == "eth":
        if (root / "ewap_original/seq_eth/obsmat.txt").is_file():
            return [_Source("seq_eth", scene, "ewap_original/seq_eth/obsmat.txt", "obsmat", _ETH_SECONDS_PER_FRAME)]
        return [_Source("biwi_eth", scene, raw + "biwi_eth.txt", "tab", _ETH_SECONDS_PER_FRAME)]
    names = {"hotel": ["biwi_hotel"], "univ": ["students001", "students003"],
             "zara1": ["crowds_zara01"], "zara2": ["crowds_zara02"]}[scene]
    return [_Source(n, scene, raw + n + ".txt", "tab", _UCY_SECONDS_PER_FRAME) for n in names]

"""The records of labelled photos every reader shares: points on photos, the patches cut
from them, and the error a malformed input raises (file and place named). A module of its
own, so that the readers (`points.py`, `patch_labels.py`) and `dataset.py` all import it and
none of them the others."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path


class DataError(ValueError):
    """Missing or malformed data, with the file and place named."""


@dataclass(frozen=True)
class Point:
    row: int
    col: int
    label: str  # project class


@dataclass
class MooreaImage:
    name: str
    path: Path
    points: list[Point] = field(default_factory=list)
    dropped: Counter = field(default_factory=Counter)  # source codes dropped


@dataclass(frozen=True)
class Sample:
    """One patch: where it comes from, the pixel box to crop (None = whole file), its class."""

    # "moorea-cell" | "moorea-point" | "coralnet": the first two name the grid cells and point crops of
    # any labelled photo set (`sources.py`), Moorea or `--images` (keys of the committed results)
    source: str
    path: Path
    box: tuple[int, int, int, int] | None  # left, top, right, bottom
    label: str
    image: str  # photo name (grouping key)
    row: int = -1  # grid row (cells) or pixel row (points)
    col: int = -1

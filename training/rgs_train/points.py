"""CoralNet point annotations of any labelled photos: reading a points CSV (`Name, Row,
Column, Label`; the columns `rgs eval patches --points` reads), mapping every code to a class
(`--map` first, then the Moorea rule and a CoralNet labelset's hard corals, then a code spelt
like a class; anything else dropped and counted) and the report of what became of each
code. `sources.py` builds a run's labelled set on it; `dataset.py` reads the Moorea set
through it."""

from __future__ import annotations

import csv
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from . import CLASSES
from .labels import MOOREA_CORAL, MOOREA_DEPLOY, MOOREA_DROP, MOOREA_NO_DEPLOY
from .records import DataError, MooreaImage, Point

DROP_WORDS = ("ignore", "drop", "-")
POINT_COLUMNS = (("Name", "image"), ("Row",), ("Column", "col"), ("Label",))
LABELSET_COLUMNS = (("Short_Code",), ("Functional_Group",))


# ---------------------------------------------------------------- the mapping of point codes


def class_like(value: str) -> str | None:
    """The class a name spells (case-insensitive, `-` and spaces read as `_`), else None."""
    v = value.strip().lower().replace("-", "_").replace(" ", "_")
    return v if v in CLASSES else None


def parse_maps(values) -> dict[str, str | None]:
    """`--map CODE=CLASS` values -> {code: class, or None for a dropped code}."""
    out: dict[str, str | None] = {}
    for v in values or []:
        if "=" not in v:
            raise DataError(f"--map {v}: write CODE=CLASS (CLASS one of {', '.join(CLASSES)}, or ignore)")
        code, cls = (s.strip() for s in v.split("=", 1))
        if not code:
            raise DataError(f"--map {v}: the code before `=` is empty")
        if cls.lower() in DROP_WORDS:
            target = None
        else:
            target = class_like(cls)
            if target is None:
                raise DataError(f"--map {v}: `{cls}` is not a class of the labeling scheme "
                                f"({', '.join(CLASSES)}; or ignore to drop the code)")
        if code in out and out[code] != target:
            raise DataError(f"--map {v}: `{code}` is already mapped to {out[code] or 'ignore'}")
        out[code] = target
    return out


def point_class(code: str, maps: dict, hard: frozenset) -> tuple[str | None, str]:
    """(class or None when dropped, the rule that decided) of a point code."""
    if code in maps:
        return maps[code], "--map" if maps[code] else "--map (ignore)"
    if code in MOOREA_DROP:
        return None, "Moorea rule (quadrat frame, tape)"
    if code in MOOREA_CORAL:
        return "coral", "Moorea rule"
    if code in hard:
        return "coral", "labelset: Hard coral"
    if code in MOOREA_DEPLOY:
        return "deploy", "Moorea rule"
    if code in MOOREA_NO_DEPLOY:
        return "no_deploy", "Moorea rule"
    if class_like(code):
        return class_like(code), "class name"
    if not code:
        return None, "empty label"
    return None, f"unknown code: map it with --map {code}=CLASS"


@dataclass
class CodeRow:
    code: str
    cls: str | None
    count: int
    rule: str


@dataclass
class MappingReport:
    """What became of every point code of a points CSV."""

    source: str
    rows: list[CodeRow] = field(default_factory=list)

    @property
    def total(self) -> int:
        return sum(r.count for r in self.rows)

    def per_class(self) -> dict[str, int]:
        out = {c: 0 for c in CLASSES}
        for r in self.rows:
            if r.cls:
                out[r.cls] += r.count
        return out

    def dropped(self) -> int:
        return sum(r.count for r in self.rows if r.cls is None)

    def format(self) -> str:
        w = max([len("code")] + [len(r.code or "(empty)") for r in self.rows])
        lines = [f"label mapping of {self.source}:", f"{'code':<{w}}  {'class':<9}  {'points':>6}  rule"]
        for r in self.rows:
            lines.append(f"{r.code or '(empty)':<{w}}  {r.cls or 'dropped':<9}  {r.count:>6}  {r.rule}")
        pc = self.per_class()
        lines.append(f"{self.total} points: {self.total - self.dropped()} mapped ("
                     + ", ".join(f"{c} {pc[c]}" for c in CLASSES) + f"), {self.dropped()} dropped")
        return "\n".join(lines)

    def as_json(self) -> list[dict]:
        return [{"code": r.code, "class": r.cls, "count": r.count, "rule": r.rule} for r in self.rows]


def mapping_report(source: str, counts: Counter, maps: dict, hard: frozenset) -> MappingReport:
    rows = []
    for code, n in counts.items():
        cls, rule = point_class(code, maps, hard)
        rows.append(CodeRow(code, cls, n, rule))
    for code, cls in maps.items():
        if code not in counts:
            rows.append(CodeRow(code, cls, 0, ("--map" if cls else "--map (ignore)") + ": not in the data"))
    rows.sort(key=lambda r: (-r.count, r.code))
    return MappingReport(source, rows)


# ---------------------------------------------------------------- reading the files


def need_file(path: Path, option: str) -> Path:
    if not path.is_file():
        raise DataError(f"{path}: no such file ({option})")
    return path


def need_dir(path: Path, option: str) -> Path:
    if not path.is_dir():
        raise DataError(f"{path}: no such folder ({option})")
    return path


def read_rows(path: Path, wanted, expected: str):
    """(column index of each wanted column, [(line, row)]) of a CSV; `wanted` lists, per
    column, the names it may have (case-insensitive)."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rd = csv.reader(f)
            header = next(rd, None)
            if header is None:
                raise DataError(f"{path}:1: empty file (expected the columns {expected})")
            names = [h.strip().lower() for h in header]
            idx = []
            for alts in wanted:
                k = next((names.index(a.lower()) for a in alts if a.lower() in names), None)
                if k is None:
                    raise DataError(f"{path}:1: no column `{'` or `'.join(alts)}` (columns: "
                                    f"{', '.join(h.strip() for h in header)}; expected {expected})")
                idx.append(k)
            rows = []
            for rec in rd:
                if not any(v.strip() for v in rec):
                    continue
                if len(rec) <= max(idx):
                    raise DataError(f"{path}:{rd.line_num}: {len(rec)} fields, the header has {len(header)}")
                rows.append((rd.line_num, rec))
    except UnicodeDecodeError as e:
        raise DataError(f"{path}: not a UTF-8 text file ({e.reason})") from e
    except csv.Error as e:
        raise DataError(f"{path}: not a CSV file ({e})") from e
    return idx, rows


def read_labelset(path: Path) -> frozenset[str]:
    """Short codes of functional group `Hard coral` in a CoralNet labelset."""
    (ci, gi), rows = read_rows(path, LABELSET_COLUMNS, "Short_Code,Functional_Group")
    return frozenset(r[ci].strip() for _, r in rows if r[gi].strip() == "Hard coral")


def missing_photos(named: dict[str, int], images: Path, csv_path: Path) -> None:
    """`named`: photo -> first line naming it. Raises when any is not in `images`."""
    gone = [(line, n) for n, line in named.items() if not (images / n).is_file()]
    if gone:
        gone.sort()
        line, first = gone[0]
        more = f"; also {', '.join(n for _, n in gone[1:4])}{' ...' if len(gone) > 4 else ''}" if len(gone) > 1 else ""
        raise DataError(f"{csv_path}:{line}: photo `{first}` is not in {images} ({len(gone)} of the {len(named)} "
                        f"photos the CSV names are missing{more})")


def load_points(images: Path, points: Path, labelset: Path | None = None, maps=None,
                source: str | None = None) -> tuple[list[MooreaImage], MappingReport]:
    """Photos with their mapped points (photos without one left out), and the mapping report."""
    maps = maps or {}
    need_dir(images, "--images")
    need_file(points, "--points")
    hard = read_labelset(need_file(labelset, "--labelset")) if labelset is not None else frozenset()
    (ni, ri, ci, li), rows = read_rows(points, POINT_COLUMNS, "Name,Row,Column,Label")
    if not rows:
        raise DataError(f"{points}: no points (only a header)")
    named: dict[str, int] = {}
    codes: Counter = Counter()
    images_by: dict[str, MooreaImage] = {}
    for line, rec in rows:
        name = rec[ni].strip()
        if not name:
            raise DataError(f"{points}:{line}: empty photo name")
        try:
            r, c = int(rec[ri]), int(rec[ci])
        except ValueError:
            raise DataError(f"{points}:{line}: Row `{rec[ri].strip()}` / Column `{rec[ci].strip()}` are not "
                            "whole pixel numbers") from None
        if r < 0 or c < 0:
            raise DataError(f"{points}:{line}: negative pixel position ({r}, {c})")
        named.setdefault(name, line)
        code = rec[li].strip()
        codes[code] += 1
        cls, _ = point_class(code, maps, hard)
        im = images_by.setdefault(name, MooreaImage(name, images / name))
        if cls is None:
            im.dropped[code] += 1
        else:
            im.points.append(Point(r, c, cls))
    missing_photos(named, images, points)
    report = mapping_report(source or str(points), codes, maps, hard)
    return [images_by[k] for k in sorted(images_by)], report

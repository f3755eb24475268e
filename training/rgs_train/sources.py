"""Where a run's labelled photos come from, and what of their labels it used.

Four sources, one per set of options (`add_source_args`):

* `--data DIR` alone (the default): the Moorea MCR LTER set of `shared/data`
  (`DIR/moorea-mcr-lter/`: `images/`, `all_annotations.csv`, `labelset.csv`);
* `--images DIR --points CSV [--labelset CSV] [--map CODE=CLASS ...]`: any photos with
  CoralNet-style point annotations (columns `Name` (or `image`), `Row`, `Column` (or `col`),
  `Label`, case-insensitive; `Row`/`Column` in pixels of the photo), read as
  `rgs eval patches --points` reads them;
* `--images DIR --labels CSV`: grid-cell labels `image,row,col,label` (`patch_labels.py`, what
  `rgs-train label clip|vlm` write and `<name>.test-split.csv` holds);
* `--images DIR --image-labels CSV`: one label per photo, `image,label` (`patch_labels.py`):
  every grid cell of the photo takes the photo's label (weak labels).

Point codes map to the classes as `rgs eval patches --points` maps them: `--map CODE=CLASS`
first (`CODE=ignore` drops the code), then the Moorea rule of `labels.py` (Off dropped; Porit,
Monti, Fung, Pocill and every code of functional group `Hard coral` in `--labelset` coral; CCA
deploy; Sand, Macro, Turf no_deploy), then a code spelt like a class (`No-Deploy` ->
no_deploy). Any other code is dropped and counted: `MappingReport` lists every code with its
class or "dropped", its count and the rule, and every `--map` whose code the data lacks.

Every problem with the input is a `DataError` whose message names the file and line, or the
option; `rgs-train` prints it on one line and exits with 2.
"""

from __future__ import annotations

import argparse
import csv
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from . import CLASSES, GRID_COLS, GRID_ROWS
from .dataset import MOOREA_DIR, DataError, MooreaImage, Point, Sample, cell_box, image_size, moorea_samples
from .labels import MOOREA_CORAL, MOOREA_DEPLOY, MOOREA_DROP, MOOREA_NO_DEPLOY

DROP_WORDS = ("ignore", "drop", "-")
POINT_COLUMNS = (("Name", "image"), ("Row",), ("Column", "col"), ("Label",))
LABELSET_COLUMNS = (("Short_Code",), ("Functional_Group",))


def add_source_args(p) -> None:
    """The options that name a run's labelled photos instead of the Moorea set of `--data`."""
    g = p.add_argument_group(
        "labelled photos other than the Moorea set of --data (training/README.md, \"Your own photos\")")
    g.add_argument("--images", metavar="DIR",
                   help="folder of the photos the labels name (with --points, --labels or --image-labels; "
                        "default for --labels / --image-labels: DATA/moorea-mcr-lter/images)")
    g.add_argument("--points", metavar="CSV",
                   help="CoralNet point annotations: Name,Row,Column,Label (Row/Column in pixels); needs --images")
    g.add_argument("--labelset", metavar="CSV",
                   help="with --points: CoralNet labelset (Short_Code,Functional_Group); codes of functional group "
                        "`Hard coral` are coral")
    g.add_argument("--map", action="append", default=[], metavar="CODE=CLASS",
                   help="with --points: point code -> class (no_deploy | coral | deploy, or ignore to drop it); "
                        "repeatable; before the Moorea rule")
    g.add_argument("--labels", metavar="CSV",
                   help="grid-cell labels image,row,col,label (from `rgs-train label clip|vlm`, or a test-split CSV)")
    g.add_argument("--image-labels", metavar="CSV",
                   help="photo labels image,label: every grid cell of a photo takes its photo's label")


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


# ---------------------------------------------------------------- the labelled set of a run


@dataclass
class LabelledSet:
    """The photos of a run and their labels: points (`photos[i].points`) or grid cells
    (`cells[name]`), and the record the model card is written from."""

    kind: str  # moorea | points | patch-labels | image-labels
    photos: list[MooreaImage]
    record: dict
    report: MappingReport | None = None
    cells: dict[str, list[tuple[int, int, str]]] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return [im.name for im in self.photos]

    def samples(self, names, point_scales=(1.0,), kinds=("cell", "point")) -> list[Sample]:
        if self.kind in ("moorea", "points"):
            return moorea_samples(self.photos, names, kinds=kinds, point_scales=point_scales)
        by = {im.name: im for im in self.photos}
        out = []
        for name in names:
            h, w = image_size(by[name].path)
            for r, c, lab in sorted(self.cells[name]):
                out.append(Sample("moorea-cell", by[name].path, cell_box(r, c, h, w), lab, name, r, c))
        return out

    def summary(self) -> str:
        d = self.record

        def per(k):
            return ", ".join(f"{c} {d[k].get(c, 0)}" for c in CLASSES)

        if "points_per_class" in d:
            return (f"{d['name']}: {d['photos']} photos, {d['point_labels']} point labels, {d['points_used']} mapped "
                    f"({per('points_per_class')}), {d['points_dropped']} dropped")
        photo = f" ({per('image_labels_per_class')})" if "image_labels_per_class" in d else ""
        return f"{d['name']}: {d['photos']} photos{photo}, {d['cell_labels']} grid-cell labels ({per('cells_per_class')})"


def _points_record(kind, name, images, points, labelset, maps, photos, report) -> dict:
    return {"kind": kind, "name": name, "images": str(images), "points": str(points),
            "labelset": str(labelset) if labelset else None, "maps": {k: v for k, v in maps.items()},
            "photos": len([im for im in photos if im.points]), "photos_named": len(photos),
            "point_labels": report.total, "points_used": report.total - report.dropped(),
            "points_dropped": report.dropped(), "points_per_class": report.per_class(),
            "mapping": report.as_json()}


def _cells_record(kind, name, images, labels, photos, cells, image_labels=None) -> dict:
    per = Counter(lab for v in cells.values() for _, _, lab in v)
    rec = {"kind": kind, "name": name, "images": str(images), "labels": str(labels), "photos": len(photos),
           "cell_labels": sum(per.values()), "cells_per_class": {c: per.get(c, 0) for c in CLASSES}}
    if image_labels is not None:
        pi = Counter(image_labels.values())
        rec["image_labels_per_class"] = {c: pi.get(c, 0) for c in CLASSES}
    return rec


def load_source(a) -> LabelledSet:
    """The labelled set the options of `add_source_args` (and `--data`) name."""
    from .patch_labels import LabelFileError, read_image_labels, read_patch_labels

    data = Path(a.data)
    points, labels, image_labels = getattr(a, "points", None), getattr(a, "labels", None), \
        getattr(a, "image_labels", None)
    given = [o for o, v in (("--points", points), ("--labels", labels), ("--image-labels", image_labels)) if v]
    if len(given) > 1:
        raise DataError(f"{' and '.join(given)}: give one source of labels")
    maps = parse_maps(getattr(a, "map", None))
    if not points:
        for opt, v in (("--map", maps), ("--labelset", getattr(a, "labelset", None))):
            if v:
                raise DataError(f"{opt}: only with --points (it maps point codes)")
    images = getattr(a, "images", None)
    if points:
        if not images:
            raise DataError("--points: --images DIR is needed too (the folder of the annotated photos)")
        images, points = Path(images), Path(points)
        labelset = Path(a.labelset) if getattr(a, "labelset", None) else None
        photos, report = load_points(images, points, labelset, maps)
        if not report.total - report.dropped():
            top = ", ".join(f"{r.code} {r.count}" for r in report.rows if r.count)
            raise DataError(f"{points}: no point maps to a class (codes: {top}; map them with --map CODE=CLASS)")
        rec = _points_record("points", str(points), images, points, labelset, maps, photos, report)
        return LabelledSet("points", [im for im in photos if im.points], rec, report)
    if labels or image_labels:
        images = Path(images) if images else data / MOOREA_DIR / "images"
        need_dir(images, "--images")
        csv_path = Path(labels or image_labels)
        need_file(csv_path, "--labels" if labels else "--image-labels")
        try:
            if labels:
                rows = read_patch_labels(csv_path, GRID_ROWS, GRID_COLS)
                il = None
            else:
                il = read_image_labels(csv_path)
        except LabelFileError as e:
            raise DataError(str(e)) from e
        except UnicodeDecodeError as e:
            raise DataError(f"{csv_path}: not a UTF-8 text file ({e.reason})") from e
        cells: dict[str, list] = {}
        named: dict[str, int] = {}
        if labels:
            for line, (name, r, c, lab) in enumerate(rows, start=2):
                named.setdefault(name, line)
                cells.setdefault(name, []).append((r, c, lab))
        else:
            for line, (name, lab) in enumerate(il.items(), start=2):
                named[name] = line
                cells[name] = [(r, c, lab) for r in range(GRID_ROWS) for c in range(GRID_COLS)]
        if not named:
            raise DataError(f"{csv_path}: no labels (only a header)")
        missing_photos(named, images, csv_path)
        photos = [MooreaImage(n, images / n) for n in sorted(cells)]
        kind = "patch-labels" if labels else "image-labels"
        return LabelledSet(kind, photos, _cells_record(kind, str(csv_path), images, csv_path, photos, cells, il),
                           cells=cells)
    if images:
        raise DataError("--images: name the labels too (--points, --labels or --image-labels)")
    base = data / MOOREA_DIR
    for p in (base / "all_annotations.csv", base / "labelset.csv", base / "images"):
        if not p.exists():
            raise DataError(f"{p} does not exist (expected the Moorea MCR LTER set of shared/data; "
                            "or name your own photos with --images and --points, --labels or --image-labels)")
    photos, report = load_points(base / "images", base / "all_annotations.csv", base / "labelset.csv", {},
                                 source=str(base / "all_annotations.csv"))
    rec = _points_record("moorea", f"{MOOREA_DIR} (Moorea MCR LTER)", base / "images", base / "all_annotations.csv",
                         base / "labelset.csv", {}, photos, report)
    return LabelledSet("moorea", photos, rec, report)


def build_run_splits(a, train_point_scales=(1.0,), log=print):
    """The labelled set of the options, its mapping report printed, and its photo-grouped
    splits: `(labelled set, splits, whether CoralNet D3 patches are mixed in)`. CoralNet D3
    patches (from `--data`) join only the Moorea set, never a set of `--images`."""
    from .dataset import build_splits

    ls = load_source(a)
    if ls.report is not None:
        log(ls.report.format())
    log(ls.summary())
    coralnet = ls.kind == "moorea" and not a.no_coralnet
    splits = build_splits(Path(a.data), seed=a.seed, n_val=a.val_images, n_test=a.test_images, coralnet=coralnet,
                          coralnet_max_per_class=a.coralnet_max_per_class, train_point_scales=train_point_scales,
                          labelled=ls)
    return ls, splits, coralnet


def moorea_record(a, splits) -> dict:
    """The data record of a frame-level run (`image`, `spatial`) on the Moorea set of `--data`."""
    rec = dict(load_source(argparse.Namespace(data=a.data)).record)
    rec["split_photos"] = {k: len(v) for k, v in splits.images.items()}
    return rec


def names_own_set(a) -> bool:
    """True when a run's options name labelled photos other than the Moorea set of `--data`."""
    return any(getattr(a, k, None) for k in ("points", "labels", "image_labels"))

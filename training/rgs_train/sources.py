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
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from . import CLASSES, GRID_COLS, GRID_ROWS
from .dataset import MOOREA_DIR, DataError, MooreaImage, Sample, cell_box, image_size, moorea_samples
from .points import MappingReport, load_points, missing_photos, need_dir, need_file, parse_maps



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

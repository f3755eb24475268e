"""Patch data sets from the real reef imagery of `shared/data` (see its README).

Moorea MCR LTER quadrats carry point labels. Two kinds of patch come from them:

* grid cells: the paper's 4 x 7 grid as the research code cuts it (`grid.py`: cell (r, c)
  is the floor(H/4) x floor(W/7) block starting at the `np.array_split` offsets, exactly what
  the runtime feeds the model), labelled by the majority of the labelled points inside that
  block; ties go to the first of coral, no_deploy, deploy (never call a cell a drop site when
  as many points say coral); cells without points are dropped;
* point-centred crops: a window of the grid cell's size (floor(H/4) x floor(W/7)) centred on
  each labelled point, shifted to stay inside the photo, labelled by that point. Same scale and
  aspect as the grid cells, so training and inference see the same geometry. Training may
  add crops of the same aspect at other scales around each point (`point_scales`, e.g. 0.5x
  and 2x of a cell's size: source `moorea-point-0.5x` / `moorea-point-2x`); evaluation keeps the
  cell-sized ones.

Splits are grouped by photo: no photo gives patches to two splits.
CoralNet D3 patches come with their own train/val/test folders.
"""

from __future__ import annotations

import csv
import random
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import CLASSES, GRID_COLS, GRID_ROWS, INPUT_SIZE, MEAN, STD
from .grid import GridError, cell_box, cell_of, cell_size
from .labels import LabelError, coralnet_class
from .points import load_points
from .records import DataError, MooreaImage, Point, Sample

MOOREA_DIR = "moorea-mcr-lter"
CORALNET_DIR = "coralnet-d3-patches"
TIE_PRIORITY = ("coral", "no_deploy", "deploy")


def data_root_default() -> Path:
    """`$RGS_DATA` when set, else `<workspace>/../shared/data` (the project's checkout layout)."""
    import os

    env = os.environ.get("RGS_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2].parent / "shared" / "data"


def load_moorea(data_root: Path) -> list[MooreaImage]:
    """Reads `all_annotations.csv` and maps every point to a project class (the Moorea rule of
    `labels.py`, through the one point reader of `points.py`)."""
    base = data_root / MOOREA_DIR
    ann = base / "all_annotations.csv"
    labelset = base / "labelset.csv"
    for p in (ann, labelset, base / "images"):
        if not p.exists():
            raise DataError(f"{p} does not exist (expected the Moorea MCR LTER set of shared/data)")
    return load_points(base / "images", ann, labelset)[0]


def majority(labels: list[str]) -> str:
    """Majority class; ties go to the first class of TIE_PRIORITY."""
    counts = Counter(labels)
    best = max(counts.values())
    for cls in TIE_PRIORITY:
        if counts.get(cls, 0) == best:
            return cls
    raise LabelError(f"labels outside the project classes: {sorted(counts)}")


def grid_cells(
    points: list[Point], height: int, width: int, rows: int = GRID_ROWS, cols: int = GRID_COLS
) -> list[tuple[int, int, str, Counter]]:
    """(row, col, majority label, point counts) of every cell that holds labelled points.

    A point belongs to cell (r, c) when it lies in the pixels the cell crops (`grid.cell_of`);
    points on the one-pixel seams between cells, or outside the photo, belong to no cell.
    """
    try:
        cell_size(height, width, rows, cols)
    except GridError as e:
        raise DataError(str(e)) from e
    inside: dict[tuple[int, int], list[str]] = {}
    for p in points:
        rc = cell_of(p.row, p.col, height, width, rows, cols)
        if rc is not None:
            inside.setdefault(rc, []).append(p.label)
    out = []
    for (r, c) in sorted(inside):
        labels = inside[(r, c)]
        out.append((r, c, majority(labels), Counter(labels)))
    return out


def point_box(p: Point, height: int, width: int, rows: int = GRID_ROWS, cols: int = GRID_COLS,
              scale: float = 1.0):
    """A cell-sized window (times `scale`) centred on the point, shifted to stay inside the photo."""
    ch, cw = cell_size(height, width, rows, cols)
    if scale != 1.0:
        ch, cw = min(height, max(8, round(ch * scale))), min(width, max(8, round(cw * scale)))
    top = min(max(p.row - ch // 2, 0), height - ch)
    left = min(max(p.col - cw // 2, 0), width - cw)
    return (left, top, left + cw, top + ch)


def image_size(path: Path) -> tuple[int, int]:
    """(height, width) of an image file."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            w, h = im.size
    except OSError as e:
        raise DataError(f"{path}: cannot read image: {e}") from e
    return h, w


def split_images(names: list[str], n_val: int, n_test: int, seed: int) -> dict[str, list[str]]:
    """Seeded, photo-grouped split into train/val/test name lists."""
    if n_val + n_test >= len(names):
        raise DataError(f"cannot hold out {n_val}+{n_test} of {len(names)} photos and keep some for training "
                        "(--val-images, --test-images)")
    order = sorted(names)
    random.Random(seed).shuffle(order)
    return {
        "test": sorted(order[:n_test]),
        "val": sorted(order[n_test : n_test + n_val]),
        "train": sorted(order[n_test + n_val :]),
    }


def point_source(scale: float) -> str:
    return "moorea-point" if scale == 1.0 else f"moorea-point-{scale:g}x"


def moorea_samples(images: list[MooreaImage], names: list[str], kinds=("cell", "point"),
                   point_scales=(1.0,)) -> list[Sample]:
    by_name = {im.name: im for im in images}
    out: list[Sample] = []
    for name in names:
        im = by_name[name]
        h, w = image_size(im.path)
        if "cell" in kinds:
            for r, c, lab, _ in grid_cells(im.points, h, w):
                out.append(Sample("moorea-cell", im.path, cell_box(r, c, h, w), lab, name, r, c))
        if "point" in kinds:
            for scale in point_scales:
                for p in im.points:
                    out.append(Sample(point_source(scale), im.path, point_box(p, h, w, scale=scale), p.label,
                                      name, p.row, p.col))
    return out


def coralnet_samples(data_root: Path, split: str) -> list[Sample]:
    base = data_root / CORALNET_DIR / split
    if not base.is_dir():
        raise DataError(f"{base} does not exist (expected the CoralNet D3 set of shared/data)")
    out = []
    for folder in sorted(p.name for p in base.iterdir() if p.is_dir()):
        cls = coralnet_class(folder)
        if cls is None:
            continue
        for f in sorted((base / folder).glob("*.jpg")):
            out.append(Sample("coralnet", f, None, cls, f"coralnet/{split}/{folder}/{f.name}"))
    return out


@dataclass
class Splits:
    images: dict[str, list[str]]
    samples: dict[str, list[Sample]]  # split -> samples (all sources)


def subsample_per_class(samples: list[Sample], max_per_class: int, seed: int) -> list[Sample]:
    """At most max_per_class samples of each class (seeded choice, original order kept)."""
    rng = random.Random(seed)
    keep: set[int] = set()
    for cls in CLASSES:
        idx = [i for i, s in enumerate(samples) if s.label == cls]
        if len(idx) > max_per_class:
            idx = rng.sample(idx, max_per_class)
        keep.update(idx)
    return [s for i, s in enumerate(samples) if i in keep]


def build_splits(
    data_root: Path,
    seed: int = 0,
    n_val: int = 2,
    n_test: int = 4,
    coralnet: bool = True,
    coralnet_max_per_class: int | None = None,
    train_point_scales=(1.0,),
    labelled=None,
) -> Splits:
    """Moorea cells + point crops per photo-grouped split, plus CoralNet D3 patches (their
    own splits; train and val capped at coralnet_max_per_class per class, test kept whole).
    `train_point_scales`: point-centred crop sizes (times a cell's) of the training split;
    validation and test keep the cell-sized crops. `labelled`: another set of labelled photos
    (`sources.LabelledSet`) instead of the Moorea set of `data_root`."""
    if labelled is None:
        images = load_moorea(data_root)
        names = split_images([im.name for im in images], n_val, n_test, seed)
    else:
        names = split_images(labelled.names, n_val, n_test, seed)
    samples = {}
    for split in ("train", "val", "test"):
        scales = tuple(train_point_scales) if split == "train" else (1.0,)
        if labelled is None:
            s = moorea_samples(images, names[split], point_scales=scales)
        else:
            s = labelled.samples(names[split], point_scales=scales)
        if coralnet:
            cn = coralnet_samples(data_root, split)
            if coralnet_max_per_class is not None and split != "test":
                cn = subsample_per_class(cn, coralnet_max_per_class, seed)
            s += cn
        samples[split] = s
    return Splits(names, samples)


def class_counts(samples: list[Sample]) -> dict[str, dict[str, int]]:
    """source -> class -> count (classes in model order)."""
    out: dict[str, dict[str, int]] = {}
    for s in samples:
        out.setdefault(s.source, {c: 0 for c in CLASSES})[s.label] += 1
    return out


def format_counts(splits: Splits) -> str:
    lines = [f"{'split':<6} {'source':<13} " + " ".join(f"{c:>9}" for c in CLASSES) + f" {'total':>7}"]
    for split in ("train", "val", "test"):
        for source, counts in sorted(class_counts(splits.samples[split]).items()):
            lines.append(
                f"{split:<6} {source:<13} "
                + " ".join(f"{counts[c]:>9}" for c in CLASSES)
                + f" {sum(counts.values()):>7}"
            )
    return "\n".join(lines)


def load_patch(sample: Sample, cache: dict | None = None, size: int = INPUT_SIZE) -> np.ndarray:
    """The sample as the runtime sees it: crop, bicubic (PIL BICUBIC) resize to size x size,
    RGB uint8 HWC."""
    from PIL import Image

    try:
        if cache is not None and sample.path in cache:
            im = cache[sample.path]
        else:
            im = Image.open(sample.path)
            im.load()
            im = im.convert("RGB")
            if cache is not None:
                cache.clear()
                cache[sample.path] = im
    except OSError as e:
        raise DataError(f"{sample.path}: cannot read image: {e}") from e
    patch = im.crop(sample.box) if sample.box is not None else im
    return np.asarray(patch.resize((size, size), Image.BICUBIC), dtype=np.uint8)


def load_patches(samples: list[Sample], size: int = INPUT_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """uint8 [N, size, size, 3] patches and int64 [N] class indices, in sample order
    (photos decoded once each when samples of a photo are adjacent)."""
    x = np.empty((len(samples), size, size, 3), dtype=np.uint8)
    y = np.empty(len(samples), dtype=np.int64)
    cache: dict = {}
    for i, s in enumerate(samples):
        x[i] = load_patch(s, cache, size)
        y[i] = CLASSES.index(s.label)
    return x, y


def normalize(batch_hwc_uint8: np.ndarray) -> np.ndarray:
    """uint8 [N, H, W, 3] -> float32 NCHW, [0,1] then ImageNet mean/std (the model input)."""
    x = batch_hwc_uint8.astype(np.float32) / 255.0
    x = (x - np.asarray(MEAN, np.float32)) / np.asarray(STD, np.float32)
    return np.ascontiguousarray(x.transpose(0, 3, 1, 2))


def write_test_split_csv(path: Path, samples: list[Sample]) -> int:
    """Ground truth of the held-out grid cells as `image,row,col,label` (image = file name in
    `moorea-mcr-lter/images/`, row/col = grid cell of the 4 x 7 grid, label = class name)."""
    cells = [s for s in samples if s.source == "moorea-cell"]
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["image", "row", "col", "label"])
        for s in cells:
            w.writerow([s.image, s.row, s.col, s.label])
    return len(cells)

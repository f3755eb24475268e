"""Grid-cell label files shared by the labelers (`label clip`, `label vlm`) and the torch-free
`rgs-train patch --labels`.

* Patch labels: `image,row,col,label`, the shape of the grid-cell ground truth that
  `dataset.write_test_split_csv` writes (`image` = file name under the images folder,
  `row` 0..3 and `col` 0..6 = cell of the 4 x 7 grid as `grid.py` cuts it, `label` =
  no_deploy | coral | deploy). A cell without a row has no label.
* Image labels: `image,label`, one expert call per photo: `label` is coral | no_deploy |
  deploy, or the paper's names `Coral`, `No Deploy` (`No-Deploy`, `NoDeploy`), `Deploy`.
  For the Moorea set (point labels only) `moorea_image_labels` derives them from the points,
  as `rgs-train image` does: `deploy` iff deploy / all labelled points > 0.4, else the
  larger of coral and no_deploy (ties to coral).
"""

from __future__ import annotations

import csv
from pathlib import Path

from . import CLASSES, GRID_COLS, GRID_ROWS

PATCH_COLUMNS = ["image", "row", "col", "label"]
_ALIASES = {"coral": "coral", "deploy": "deploy", "no_deploy": "no_deploy", "no deploy": "no_deploy",
            "no-deploy": "no_deploy", "nodeploy": "no_deploy"}


class LabelFileError(ValueError):
    """A malformed labels file, with the file and line named."""


def class_name(value: str, where: str = "") -> str:
    v = _ALIASES.get(value.strip().lower())
    if v is None:
        raise LabelFileError(f"{where}: label `{value}` is not one of coral, no_deploy (No Deploy), deploy")
    return v


def read_image_labels(path: Path) -> dict[str, str]:
    """image -> project class, from an `image,label` CSV."""
    out: dict[str, str] = {}
    with open(path, newline="") as f:
        rd = csv.DictReader(f)
        for col in ("image", "label"):
            if rd.fieldnames is None or col not in rd.fieldnames:
                raise LabelFileError(f"{path}:1: missing column `{col}` (expected image,label)")
        for line, rec in enumerate(rd, start=2):
            name = rec["image"].strip()
            if not name:
                raise LabelFileError(f"{path}:{line}: empty image name")
            if name in out:
                raise LabelFileError(f"{path}:{line}: image `{name}` listed twice")
            out[name] = class_name(rec["label"], f"{path}:{line}")
    return out


def moorea_image_labels(data_root: Path, frame_alpha: float = 0.4) -> dict[str, str]:
    """Image labels of the Moorea photos derived from their expert points (see module doc)."""
    from .dataset import load_moorea
    from .labels import image_label

    out = {}
    for im in load_moorea(data_root):
        counts = {c: 0 for c in CLASSES}
        for p in im.points:
            counts[p.label] += 1
        if sum(counts.values()):
            out[im.name] = image_label(counts, frame_alpha)
    return out


def write_image_labels(path: Path, labels: dict[str, str]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["image", "label"])
        for name in sorted(labels):
            w.writerow([name, labels[name]])


def write_patch_labels(path: Path, rows) -> int:
    """rows: (image, row, col, label); written sorted by image, row, col."""
    rows = sorted(rows)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(PATCH_COLUMNS)
        for r in rows:
            w.writerow(r)
    return len(rows)


def read_patch_labels(path: Path, rows: int = GRID_ROWS, cols: int = GRID_COLS) -> list[tuple[str, int, int, str]]:
    out, seen = [], set()
    with open(path, newline="") as f:
        rd = csv.DictReader(f)
        for col in PATCH_COLUMNS:
            if rd.fieldnames is None or col not in rd.fieldnames:
                raise LabelFileError(f"{path}:1: missing column `{col}` (expected {','.join(PATCH_COLUMNS)})")
        for line, rec in enumerate(rd, start=2):
            where = f"{path}:{line}"
            try:
                r, c = int(rec["row"]), int(rec["col"])
            except ValueError as e:
                raise LabelFileError(f"{where}: row/col not integers") from e
            if not (0 <= r < rows and 0 <= c < cols):
                raise LabelFileError(f"{where}: cell ({r}, {c}) outside the {rows} x {cols} grid")
            key = (rec["image"].strip(), r, c)
            if key in seen:
                raise LabelFileError(f"{where}: cell {key} listed twice")
            seen.add(key)
            out.append((key[0], r, c, class_name(rec["label"], where)))
    return out

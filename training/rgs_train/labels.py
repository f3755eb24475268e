"""Label mapping from the source label sets to the project's three classes.

Moorea MCR LTER point labels (CoralNet short codes, see `labelset.csv`):
  coral     = Porit, Monti, Fung, Pocill and any label whose functional group is "Hard coral";
  deploy    = CCA (crustose coralline algae on consolidated hard substrate);
  no_deploy = Sand, Macro, Turf;
  dropped   = Off (quadrat frame, tape) and any other label (e.g. Soft, Mille), reported.

CoralNet D3 patch folders:
  Coral -> coral; DVR (open water) -> no_deploy (water is never a drop site);
  NotCoral -> excluded (it mixes sand, a no_deploy substrate, with rubble and bare hard
  substrate, which are deploy sites; any fixed mapping would put wrong labels on a large part
  of it); SclBar (colour chart) -> ignored.

A frame's (or window's) class from the points inside it (`image_label`): deploy iff deploy /
all points > `frame_alpha`, else the larger of coral and no_deploy.
"""

from __future__ import annotations

import csv
from pathlib import Path

from . import CLASSES

CLASS_INDEX = {name: i for i, name in enumerate(CLASSES)}

MOOREA_CORAL = frozenset({"Porit", "Monti", "Fung", "Pocill"})
MOOREA_DEPLOY = frozenset({"CCA"})
MOOREA_NO_DEPLOY = frozenset({"Sand", "Macro", "Turf"})
MOOREA_DROP = frozenset({"Off"})

CORALNET_FOLDERS = {"Coral": "coral", "DVR": "no_deploy", "NotCoral": None, "SclBar": None}


class LabelError(ValueError):
    """A label that the mapping does not know, or a malformed label set."""


def hard_coral_codes(labelset_csv: Path) -> frozenset[str]:
    """Short codes whose functional group is `Hard coral` in a CoralNet `labelset.csv`."""
    codes = set()
    with open(labelset_csv, newline="") as f:
        reader = csv.DictReader(f)
        for field in ("Short_Code", "Functional_Group"):
            if reader.fieldnames is None or field not in reader.fieldnames:
                raise LabelError(f"{labelset_csv}: missing column `{field}`")
        for row in reader:
            if row["Functional_Group"].strip() == "Hard coral":
                codes.add(row["Short_Code"].strip())
    return frozenset(codes)


def moorea_class(code: str, hard_coral: frozenset[str] = frozenset()) -> str | None:
    """Project class of a Moorea point label code, or None when the point is dropped."""
    code = code.strip()
    if code in MOOREA_CORAL or code in hard_coral:
        return "coral"
    if code in MOOREA_DEPLOY:
        return "deploy"
    if code in MOOREA_NO_DEPLOY:
        return "no_deploy"
    return None


def coralnet_class(folder: str) -> str | None:
    """Project class of a CoralNet D3 folder name, or None when the folder is not used."""
    if folder not in CORALNET_FOLDERS:
        raise LabelError(f"unknown CoralNet D3 folder `{folder}` (known: {sorted(CORALNET_FOLDERS)})")
    return CORALNET_FOLDERS[folder]


def image_label(counts: dict, frame_alpha: float) -> str:
    """The frame's class from its point counts: deploy iff deploy / all > frame_alpha, else
    the larger of coral and no_deploy (ties to coral). A frame without points has no label."""
    total = sum(counts[c] for c in CLASSES)
    if total == 0:
        raise ValueError("a frame without labelled points has no class")
    if counts["deploy"] / total > frame_alpha:
        return "deploy"
    return "coral" if counts["coral"] >= counts["no_deploy"] else "no_deploy"

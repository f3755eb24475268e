"""Issue 23 §3: `rgs-train` on any labelled photos (`rgs_train/sources.py`): CoralNet-style
points with `--map`, grid-cell and photo labels, the mapping report, the model card written
from the data used, and bad input as a one-line message with exit code 2.

The labelled set is built from three real Moorea photos copied under another folder name
(`my-reef/photos/`), their points renamed so that `--map` is needed; `--data` points at an
empty folder, so nothing of `moorea-mcr-lter/` is read."""

import csv
import json
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from conftest import MODELS, TRAINING
from onnx_standins import tiny_backbone

from rgs_train import CLASSES
from rgs_train.cli import main
from rgs_train.dataset import DataError
from rgs_train.onnx_meta import check_model
from rgs_train.points import parse_maps, point_class

RENAME = {"Porit": "Porites massive", "CCA": "crustose", "Sand": "sand-flat", "Off": "tape", "Macro": "MysteryAlga"}
MAPS = ["--map", "Porites massive=coral", "--map", "crustose=deploy", "--map", "sand-flat=No Deploy",
        "--map", "tape=ignore", "--map", "Acrop=coral"]
# what each code of the set becomes: (class or None, the original Moorea code); Acrop is absent
EXPECT = {"Porites massive": ("coral", "Porit"), "crustose": ("deploy", "CCA"), "sand-flat": ("no_deploy", "Sand"),
          "tape": (None, "Off"), "MysteryAlga": (None, "Macro"), "Turf": ("no_deploy", "Turf")}


@pytest.fixture(scope="module")
def reef(data_root, tmp_path_factory):
    src = data_root / "moorea-mcr-lter"
    with open(src / "all_annotations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    names = sorted({r["Name"] for r in rows})[:3]
    mine = [r for r in rows if r["Name"] in names]
    orig = Counter(r["Label"] for r in mine)
    # the set must exercise every rule: a --map to each class, a --map ignore, an unknown code, the Moorea rule
    assert set(orig) == {"Porit", "CCA", "Sand", "Off", "Macro", "Turf"}, orig
    assert all(orig[c] > 0 for c in orig)
    base = tmp_path_factory.mktemp("reef")
    photos = base / "my-reef" / "photos"
    photos.mkdir(parents=True)
    for n in names:
        shutil.copy(src / "images" / n, photos / n)
    points = base / "my-reef" / "points.csv"
    with open(points, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["Name", "Row", "Column", "Label"])
        for r in mine:
            w.writerow([r["Name"], r["Row"], r["Column"], RENAME.get(r["Label"], r["Label"])])
    empty = base / "no-shared-data"
    empty.mkdir()
    return {"base": base, "photos": photos, "points": points, "names": names, "orig": orig, "n": len(mine),
            "data": empty, "backbone": tiny_backbone(base / "tiny.onnx")}


def expected_per_class(reef) -> dict:
    per = {c: 0 for c in CLASSES}
    for code, (cls, orig) in EXPECT.items():
        if cls:
            per[cls] += reef["orig"][orig]
    return per


def train(reef, out, *source, name="my-reef-tiny"):
    return main(["patch", "--backbone-onnx", str(reef["backbone"]), "--backbone-name", "tiny-test-conv",
                 "--data", str(reef["data"]), *source, "--val-images", "1", "--test-images", "1",
                 "--name", name, "--out", str(out), "--epochs", "2", "--epoch-size", "128", "--batch-size", "32"])


def points_args(reef, points=None):
    return ["--images", str(reef["photos"]), "--points", str(points or reef["points"]), *MAPS]


# ---------------------------------------------------------------- mapping rules (no data)


def test_parse_maps():
    assert parse_maps(["A=coral", "B = no-deploy", "C=No Deploy", "D=ignore", "E=-"]) == {
        "A": "coral", "B": "no_deploy", "C": "no_deploy", "D": None, "E": None}
    for bad, words in (("A", "write CODE=CLASS"), ("=coral", "empty"), ("A=rubble", "not a class")):
        with pytest.raises(DataError, match=words):
            parse_maps([bad])
    with pytest.raises(DataError, match="already mapped"):
        parse_maps(["A=coral", "A=deploy"])


def test_point_class_order():
    hard = frozenset({"Acrop"})
    assert point_class("Porit", {}, hard) == ("coral", "Moorea rule")
    assert point_class("Porit", {"Porit": "deploy"}, hard) == ("deploy", "--map")  # --map first
    assert point_class("Acrop", {}, hard) == ("coral", "labelset: Hard coral")
    assert point_class("Acrop", {}, frozenset())[0] is None  # no labelset: unknown
    assert point_class("Off", {}, hard)[0] is None
    assert point_class("No-Deploy", {}, hard) == ("no_deploy", "class name")
    cls, rule = point_class("Rubble", {}, hard)
    assert cls is None and "--map Rubble=CLASS" in rule


# ---------------------------------------------------------------- training on my-reef


def test_points_with_map_train_and_card(reef, tmp_path, capsys):
    out = tmp_path / "models"
    assert train(reef, out, *points_args(reef)) == 0
    printed = capsys.readouterr().out
    # the report: one row per code with its class (or dropped) and count, the absent --map too
    table = {}
    for line in printed.splitlines():
        for code in [*EXPECT, "Acrop"]:
            if line.startswith(code + "  "):
                parts = line[len(code):].split()
                table[code] = (parts[0], int(parts[1]))
    want = {code: (cls or "dropped", reef["orig"][orig]) for code, (cls, orig) in EXPECT.items()}
    want["Acrop"] = ("coral", 0)
    assert table == want
    assert "unknown code: map it with --map MysteryAlga=CLASS" in printed
    assert "not in the data" in printed

    model = out / "my-reef-tiny.onnx"
    md = check_model(model)
    assert md["rgs.level"] == "patch" and md["rgs.backbone"] == "tiny-test-conv"
    run = json.loads((out / "my-reef-tiny.json").read_text())
    d = run["data"]
    per = expected_per_class(reef)
    dropped = reef["orig"]["Off"] + reef["orig"]["Macro"]
    assert (d["kind"], d["photos"], d["point_labels"], d["points_dropped"]) == ("points", 3, reef["n"], dropped)
    assert d["points_per_class"] == per and d["images"] == str(reef["photos"])
    assert d["split_photos"] == {"train": 1, "val": 1, "test": 1}
    assert sorted(sum(run["splits"].values(), [])) == reef["names"]

    card = (out / "my-reef-tiny.md").read_text()
    assert f"**3 photos, {reef['n']:,} point labels**" in card
    assert f"{reef['n'] - dropped:,} mapped (" + ", ".join(f"{c} {per[c]:,}" for c in CLASSES) + f"), {dropped:,} dropped" in card
    for code, (cls, orig) in EXPECT.items():
        assert f"| `{code}` | {cls or 'dropped'} | {reef['orig'][orig]:,} |" in card, code
    assert "| `Acrop` | coral | 0 | --map: not in the data |" in card
    assert str(reef["points"]) in card and str(reef["photos"]) in card
    assert "17 photos" not in card and "3,400" not in card and "moorea-mcr-lter" not in card
    cells = sum(sum(v.values()) for v in d["split_counts"]["test"].values())
    assert cells > 0 and f"the grid-cell test set is {cells} cells" in card


def test_patch_and_image_label_files_train(reef, tmp_path, capsys):
    a, b, c = reef["names"]
    cells = tmp_path / "cells.csv"
    rows = [(n, r, col, CLASSES[(r + col + k) % 3]) for k, n in enumerate(reef["names"]) for r in range(4)
            for col in range(7) if (r + col) % 2 == 0]
    with open(cells, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["image", "row", "col", "label"])
        w.writerows(rows)
    out = tmp_path / "models"
    assert train(reef, out, "--images", str(reef["photos"]), "--labels", str(cells), name="cells") == 0
    per = Counter(r[3] for r in rows)
    card = (out / "cells.md").read_text()
    assert f"**3 photos, {len(rows)} grid-cell labels** (" + ", ".join(f"{k} {per[k]}" for k in CLASSES) in card
    assert json.loads((out / "cells.json").read_text())["data"]["cells_per_class"] == dict(per)

    il = tmp_path / "photos.csv"
    il.write_text(f"image,label\n{a},Coral\n{b},No Deploy\n{c},deploy\n")
    capsys.readouterr()
    assert main(["dataset", "--data", str(reef["data"]), "--images", str(reef["photos"]), "--image-labels", str(il),
                 "--val-images", "1", "--test-images", "1"]) == 0
    printed = capsys.readouterr().out
    assert "3 photos (no_deploy 1, coral 1, deploy 1), 84 grid-cell labels (no_deploy 28, coral 28, deploy 28)" in printed
    assert sum(int(line.split()[-1]) for line in printed.splitlines() if " moorea-cell " in line) == 84


def test_the_patch_card_is_written_from_the_data(reef):
    """The torch path's card (`card.write_patch_card` through `finetune.write_card`), fed a
    committed run's results with this set's data record: its data figures are the set's."""
    import argparse

    from rgs_train.finetune import write_card
    from rgs_train.pipeline import data_record
    from rgs_train.sources import build_run_splits

    a = argparse.Namespace(data=str(reef["data"]), images=str(reef["photos"]), points=str(reef["points"]),
                           labelset=None, map=[m for m in MAPS if m != "--map"], labels=None, image_labels=None,
                           seed=0, val_images=1, test_images=1, no_coralnet=False, coralnet_max_per_class=10)
    ls, splits, coralnet = build_run_splits(a, log=lambda m: None)
    assert not coralnet
    run = json.loads((MODELS / "mnv3s-human-patch.json").read_text())
    run.update(splits=splits.images, data=data_record(ls, splits, coralnet))
    card_path = reef["base"] / "card.md"
    write_card(card_path, run)
    card = card_path.read_text()
    assert f"**3 photos, {reef['n']:,} point labels**" in card
    assert "| `crustose` | deploy |" in card and "| `MysteryAlga` | dropped |" in card
    assert "Grid cells of the 1 held-out photos" in card and "Moorea grid cells of the 4" not in card
    assert "17 photos" not in card and "3,400" not in card
    assert f"`image` = file name in `{reef['photos']}`" in card
    assert "No CoralNet D3 patches" in card


def test_moorea_default_reports_its_mapping(data_root, capsys):
    assert main(["dataset", "--data", str(data_root), "--no-coralnet"]) == 0
    printed = capsys.readouterr().out
    off = [line.split() for line in printed.splitlines() if line.startswith("Off ")]
    assert off and off[0][1:3] == ["dropped", "31"]
    assert "17 photos, 3400 point labels, 3369 mapped (no_deploy 625, coral 1639, deploy 1105), 31 dropped" in printed


# ---------------------------------------------------------------- bad input: one line, exit 2


def _error(capsys, argv) -> str:
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_bad_input_is_a_message_with_exit_2(reef, tmp_path, capsys):
    base = ["dataset", "--data", str(reef["data"]), "--val-images", "1", "--test-images", "1"]
    photos = str(reef["photos"])
    # missing files and folders, each named with its option
    err = _error(capsys, base + ["--images", photos, "--points", str(tmp_path / "nope.csv")])
    assert "nope.csv: no such file (--points)" in err
    err = _error(capsys, base + ["--images", str(tmp_path / "no-photos"), "--points", str(reef["points"])])
    assert "no-photos: no such folder (--images)" in err
    err = _error(capsys, base + [*points_args(reef), "--labelset", str(tmp_path / "labelset.csv")])
    assert "labelset.csv: no such file (--labelset)" in err
    # a CSV without the needed columns: the file and line 1, the column
    bad = tmp_path / "no-column.csv"
    bad.write_text("Name,Row,Label\nx.jpg,1,Sand\n")
    err = _error(capsys, base + points_args(reef, bad))
    assert f"{bad}:1: no column `Column` or `col`" in err
    cells = tmp_path / "no-col.csv"
    cells.write_text("image,row,label\nx.jpg,1,coral\n")
    err = _error(capsys, base + ["--images", photos, "--labels", str(cells)])
    assert f"{cells}:1: missing column `col`" in err
    # a line that is not a point
    bad = tmp_path / "bad-row.csv"
    bad.write_text(f"Name,Row,Column,Label\n{reef['names'][0]},5,6,Turf\n{reef['names'][0]},abc,6,Turf\n")
    err = _error(capsys, base + points_args(reef, bad))
    assert f"{bad}:3: Row `abc`" in err
    # --map without `=`, or to a class the labeling scheme does not have
    err = _error(capsys, base + points_args(reef) + ["--map", "crustose"])
    assert "--map crustose: write CODE=CLASS" in err
    err = _error(capsys, base + points_args(reef) + ["--map", "Turf=rubble"])
    assert "--map Turf=rubble: `rubble` is not a class of the labeling scheme" in err
    # a label file's class that is not one of the scheme's
    il = tmp_path / "photos.csv"
    il.write_text(f"image,label\n{reef['names'][0]},coral\n{reef['names'][1]},Rubble\n")
    err = _error(capsys, base + ["--images", photos, "--image-labels", str(il)])
    assert f"{il}:3: label `Rubble` is not one of" in err
    # photos the CSV names that --images lacks: the file, the first line naming one, how many
    ghost = tmp_path / "ghost.csv"
    text = reef["points"].read_text()
    ghost.write_text(text + "ghost-a.jpg,1,2,Turf\nghost-b.jpg,1,2,Turf\n")
    n_lines = len(text.splitlines())
    err = _error(capsys, base + points_args(reef, ghost))
    assert f"{ghost}:{n_lines + 1}: photo `ghost-a.jpg` is not in {photos} (2 of the 5 photos" in err
    # no point maps to a class
    none = tmp_path / "unmapped.csv"
    none.write_text(f"Name,Row,Column,Label\n{reef['names'][0]},5,6,Rubble\n{reef['names'][0]},9,9,Rubble\n")
    err = _error(capsys, base + ["--images", photos, "--points", str(none)])
    assert f"{none}: no point maps to a class (codes: Rubble 2; map them with --map CODE=CLASS)" in err
    # options that belong together
    err = _error(capsys, base + ["--points", str(reef["points"])])
    assert "--points: --images DIR is needed too" in err
    err = _error(capsys, base + ["--images", photos, "--labels", str(cells), "--map", "A=coral"])
    assert "--map: only with --points" in err


def test_the_command_exits_2_without_a_traceback(reef, tmp_path):
    """The installed entry point's process, not only `main`: exit status 2, one line on stderr."""
    env_path = str(TRAINING)
    r = subprocess.run([sys.executable, "-m", "rgs_train.cli", "dataset", "--data", str(reef["data"]),
                        *points_args(reef), "--map", "Turf"], capture_output=True, text=True, timeout=120,
                       env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"})
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip() == "rgs-train dataset: error: --map Turf: write CODE=CLASS (CLASS one of no_deploy, " \
                               "coral, deploy, or ignore)"


def test_cards_of_a_trimmed_moorea_copy(data_root, tmp_path):
    """A copy of the Moorea set with 12 of its photos under `--data`: every card (patch, image,
    spatial) says 12 photos and the copy's point count, not the full set's 17 and 3,400."""
    import argparse

    from rgs_train.card import write_image_card, write_spatial_card
    from rgs_train.dataset import build_splits
    from rgs_train.finetune import write_card
    from rgs_train.pipeline import data_record
    from rgs_train.sources import load_source, moorea_record

    src = data_root / "moorea-mcr-lter"
    dst = tmp_path / "data" / "moorea-mcr-lter"
    (dst / "images").mkdir(parents=True)
    with open(src / "all_annotations.csv", newline="") as f:
        rd = csv.DictReader(f)
        rows, fields = list(rd), rd.fieldnames
    names = sorted({r["Name"] for r in rows})[:12]
    kept = [r for r in rows if r["Name"] in names]
    with open(dst / "all_annotations.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fields)
        w.writeheader()
        w.writerows(kept)
    shutil.copy(src / "labelset.csv", dst / "labelset.csv")
    for n in names:
        (dst / "images" / n).symlink_to(src / "images" / n)
    a = argparse.Namespace(data=str(tmp_path / "data"))
    splits = build_splits(tmp_path / "data", seed=0, n_val=2, n_test=3, coralnet=False)
    n_off = sum(r["Label"] == "Off" for r in kept)
    assert len(kept) < 3400 and n_off > 0

    patch = json.loads((MODELS / "mnv3s-human-patch.json").read_text())
    patch.update(splits=splits.images, data=data_record(load_source(a), splits, False))
    write_card(tmp_path / "patch.md", patch)
    card = (tmp_path / "patch.md").read_text()
    assert f"**12 photos, {len(kept):,} point labels**" in card and f"| `Off` | dropped | {n_off} |" in card
    assert "held-out split is 3 photos" in card and "17 photos" not in card and "3,400" not in card

    image = json.loads((MODELS / "effnet-lite0-human-image.json").read_text())
    image.update(splits=splits.images, data=moorea_record(a, splits))
    write_image_card(tmp_path / "image.md", image)
    card = (tmp_path / "image.md").read_text()
    assert f"12 photos, {len(kept):,} point labels, {n_off} of them dropped" in card
    assert "17 photos" not in card and "3,400" not in card

    spatial = json.loads((MODELS / "spatial-aggregation.json").read_text())
    spatial.update(splits=splits.images, data=moorea_record(a, splits))
    write_spatial_card(tmp_path / "spatial.md", spatial)
    card = (tmp_path / "spatial.md").read_text()
    assert "the frame-level labels of the 12 whole photos" in card and "- 12 photos are too few frames" in card
    assert "17 photos" not in card and "17 whole" not in card

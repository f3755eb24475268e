"""Frame labels and frame sets of the image-level classifier (numpy only)."""

import csv

import numpy as np
import pytest

from rgs_train import CLASSES
from rgs_train.dataset import Point, build_splits, load_moorea
from rgs_train.image import CSV_COLUMNS, image_label, point_counts, sample_frames, write_frames_csv


def counts(nd, co, de):
    return {"no_deploy": nd, "coral": co, "deploy": de}


def test_image_label_by_hand():
    # deploy / all > 0.4 decides deploy, whatever the rest
    assert image_label(counts(1, 2, 3), 0.4) == "deploy"  # 3/6 = 0.5
    assert image_label(counts(3, 3, 4), 0.4) == "coral"  # 4/10 = 0.4 is not > 0.4; tie -> coral
    assert image_label(counts(5, 1, 4), 0.4) == "no_deploy"  # 0.4 again; no_deploy > coral
    assert image_label(counts(2, 2, 0), 0.4) == "coral"  # tie -> coral
    assert image_label(counts(0, 0, 1), 0.99) == "deploy"
    with pytest.raises(ValueError, match="without labelled points"):
        image_label(counts(0, 0, 0), 0.4)


def test_point_counts_are_inside_the_window():
    pts = [Point(0, 0, "coral"), Point(9, 9, "deploy"), Point(10, 5, "deploy"), Point(5, 10, "no_deploy")]
    assert point_counts(pts, 0, 0, 10, 10) == counts(0, 1, 1)
    assert point_counts(pts, 5, 5, 10, 10) == counts(1, 0, 2)


class Im:
    def __init__(self, points):
        self.name = "x.jpg"
        self.points = points


def test_sample_frames_is_seeded_and_keeps_the_whole_photo_first():
    rng_pts = np.random.default_rng(1)
    pts = [Point(int(r), int(c), CLASSES[int(k)]) for r, c, k in zip(rng_pts.integers(0, 400, 200),
                                                                     rng_pts.integers(0, 600, 200),
                                                                     rng_pts.integers(0, 3, 200))]
    a = sample_frames(Im(pts), 400, 600, 12, np.random.default_rng(7), 0.4)
    b = sample_frames(Im(pts), 400, 600, 12, np.random.default_rng(7), 0.4)
    assert a == b and len(a) == 13
    assert a[0]["full"] and (a[0]["top"], a[0]["left"], a[0]["height"], a[0]["width"]) == (0, 0, 400, 600)
    for f in a[1:]:
        assert not f["full"] and 200 <= f["height"] <= 400 and 300 <= f["width"] <= 600
        assert f["top"] + f["height"] <= 400 and f["left"] + f["width"] <= 600
        assert sum(f["counts"].values()) >= 20
        assert f["class"] == image_label(f["counts"], 0.4)


def test_frames_csv_round_trip(tmp_path):
    fr = {"image": "a.jpg", "top": 1, "left": 2, "height": 3, "width": 4, "full": False,
          "counts": counts(1, 2, 7), "class": "deploy"}
    fr2 = dict(fr, **{"class": "coral", "full": True})
    n = write_frames_csv(tmp_path / "f.csv", {"train": [fr], "test": [fr2]})
    assert n == 2
    rows = list(csv.DictReader(open(tmp_path / "f.csv")))
    assert list(rows[0]) == CSV_COLUMNS
    assert [(r["split"], r["label"], r["class"], r["full"]) for r in rows] == [
        ("train", "deploy", "deploy", "0"), ("test", "no_deploy", "coral", "1")]


def test_real_photos_give_frames_of_every_class(data_root):
    from PIL import Image

    splits = build_splits(data_root, 0, coralnet=False)
    images = {im.name: im for im in load_moorea(data_root)}
    rng = np.random.default_rng(0)
    seen = {}
    for split in ("train", "val", "test"):
        cls = []
        for name in splits.images[split]:
            with Image.open(images[name].path) as ph:
                h, w = ph.height, ph.width
            cls += [f["class"] for f in sample_frames(images[name], h, w, 8, rng, 0.4)]
        seen[split] = {c: cls.count(c) for c in CLASSES}
        print(split, seen[split])
    assert all(seen["train"][c] > 0 for c in CLASSES), seen

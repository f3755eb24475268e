import csv
from collections import Counter

import numpy as np
import pytest

from rgs_train import CLASSES, MEAN, STD
from rgs_train.dataset import (
    DataError, Point, Sample, build_splits, cell_box, class_counts, format_counts, grid_cells, load_moorea,
    load_patch, majority, normalize, point_box, split_images, write_test_split_csv,
)


def test_grid_cells_by_hand():
    # 403 x 702 photo at 4 x 7: cells are 100 x 100 (floor(403/4), floor(702/7)) starting at the
    # np.array_split offsets: rows 0, 101, 202, 303 (403 = 3 * 101 + 100), columns 0, 101, 202,
    # 302, 402, 502, 602 (702 = 2 * 101 + 5 * 100). The last pixel of each longer chunk (rows
    # 100, 201, 302; columns 100, 201) belongs to no cell; the last cell ends on the last pixel.
    pts = [
        Point(10, 10, "coral"), Point(50, 99, "coral"), Point(99, 50, "deploy"),  # cell (0, 0)
        Point(150, 250, "deploy"), Point(160, 260, "no_deploy"),  # cell (1, 2): tie
        Point(350, 650, "no_deploy"),  # cell (3, 6)
        Point(402, 10, "coral"), Point(10, 701, "coral"),  # last pixel row / column: cells (3, 0), (0, 6)
        Point(100, 0, "deploy"), Point(10, 201, "deploy"),  # seams: no cell
        Point(101, 0, "deploy"),  # first pixel row of cell (1, 0)
        Point(10, 302, "no_deploy"),  # first pixel column of cell (0, 3)
    ]
    cells = grid_cells(pts, 403, 702)
    got = {(r, c): lab for r, c, lab, _ in cells}
    assert got == {(0, 0): "coral", (1, 2): "no_deploy", (3, 6): "no_deploy", (3, 0): "coral", (0, 6): "coral",
                   (1, 0): "deploy", (0, 3): "no_deploy"}
    counts = {(r, c): n for r, c, _, n in cells}
    assert counts[(0, 0)] == Counter({"coral": 2, "deploy": 1})
    assert sum(sum(n.values()) for n in counts.values()) == len(pts) - 2
    assert cell_box(1, 2, 403, 702) == (202, 101, 302, 201)
    assert cell_box(3, 6, 403, 702) == (602, 303, 702, 403)


def test_majority_ties():
    assert majority(["deploy", "coral"]) == "coral"
    assert majority(["deploy", "no_deploy"]) == "no_deploy"
    assert majority(["deploy", "deploy", "coral"]) == "deploy"


def test_point_box_stays_inside():
    assert point_box(Point(200, 350, "coral"), 400, 700) == (300, 150, 400, 250)
    assert point_box(Point(5, 5, "coral"), 400, 700) == (0, 0, 100, 100)
    assert point_box(Point(399, 699, "coral"), 400, 700) == (600, 300, 700, 400)


def test_too_small_image():
    with pytest.raises(DataError, match="too small"):
        grid_cells([], 3, 6)


def test_split_is_grouped_deterministic_and_disjoint():
    names = [f"p{i}.jpg" for i in range(17)]
    a = split_images(names, 2, 4, seed=0)
    assert a == split_images(names, 2, 4, seed=0)
    assert a != split_images(names, 2, 4, seed=1)
    assert [len(a[k]) for k in ("train", "val", "test")] == [11, 2, 4]
    assert sorted(a["train"] + a["val"] + a["test"]) == sorted(names)
    with pytest.raises(DataError):
        split_images(names[:5], 2, 3, seed=0)


def test_normalize():
    x = np.zeros((2, 4, 5, 3), np.uint8)
    x[1, ..., 0] = 255
    y = normalize(x)
    assert y.shape == (2, 3, 4, 5) and y.dtype == np.float32
    assert np.allclose(y[0, 1], -MEAN[1] / STD[1])
    assert np.allclose(y[1, 0], (1 - MEAN[0]) / STD[0])


def test_test_split_csv(tmp_path):
    s = [Sample("moorea-cell", tmp_path / "a.jpg", (0, 0, 1, 1), "deploy", "a.jpg", 2, 5),
         Sample("moorea-point", tmp_path / "a.jpg", (0, 0, 1, 1), "coral", "a.jpg", 400, 30),
         Sample("coralnet", tmp_path / "b.jpg", None, "coral", "coralnet/test/Coral/b.jpg")]
    out = tmp_path / "t.csv"
    assert write_test_split_csv(out, s) == 1
    assert out.read_text() == "image,row,col,label\na.jpg,2,5,deploy\n"


def test_real_moorea(data_root):
    ims = load_moorea(data_root)
    assert len(ims) == 17
    n_points = sum(len(im.points) for im in ims)
    dropped = sum((im.dropped for im in ims), Counter())
    assert n_points + sum(dropped.values()) == 3400
    assert dropped == Counter({"Off": 31})
    total = Counter(p.label for im in ims for p in im.points)
    assert total == Counter({"coral": 1639, "deploy": 1105, "no_deploy": 625})


def test_real_splits_are_photo_grouped_and_counted(data_root, capsys):
    s = build_splits(data_root, seed=0, coralnet=True, coralnet_max_per_class=50)
    photos = {k: {x.image for x in v if x.source.startswith("moorea")} for k, v in s.samples.items()}
    assert not (photos["train"] & photos["test"]) and not (photos["train"] & photos["val"])
    assert not (photos["val"] & photos["test"])
    assert photos["test"] == set(s.images["test"])
    cn = class_counts(s.samples["train"])["coralnet"]
    assert cn == {"no_deploy": 50, "coral": 50, "deploy": 0}
    assert class_counts(s.samples["test"])["coralnet"]["coral"] == 701  # test folders whole
    table = format_counts(s)
    print(table)
    assert "moorea-cell" in table and "moorea-point" in table
    for split in ("train", "val", "test"):
        cells = [x for x in s.samples[split] if x.source == "moorea-cell"]
        assert 0 < len(cells) <= 28 * len(s.images[split])
        assert all(0 <= x.row < 4 and 0 <= x.col < 7 for x in cells)


def test_real_patch_is_the_runtime_cell(data_root):
    from PIL import Image

    s = build_splits(data_root, seed=0, coralnet=False)
    cell = next(x for x in s.samples["test"] if x.source == "moorea-cell")
    with Image.open(cell.path) as im:
        h, w = im.height, im.width
        want = np.asarray(im.convert("RGB").crop(cell_box(cell.row, cell.col, h, w)).resize((256, 256), Image.BICUBIC))
    got = load_patch(cell)
    assert got.shape == (256, 256, 3) and got.dtype == np.uint8
    assert np.array_equal(got, want)
    left = [int(c[0]) for c in np.array_split(np.arange(w), 7)][cell.col]
    top = [int(c[0]) for c in np.array_split(np.arange(h), 4)][cell.row]
    assert cell.box == (left, top, left + w // 7, top + h // 4)
    assert cell.label in CLASSES


def test_missing_data_is_a_clear_error(tmp_path):
    with pytest.raises(DataError, match="moorea-mcr-lter"):
        load_moorea(tmp_path)

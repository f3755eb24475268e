"""The toolkit's grid is the research code's `img_to_grid`: chunk starts of np.array_split,
floor(H/rows) x floor(W/cols) crops (crates/infer/tests/tiling.rs checks rgs-infer against it)."""

import numpy as np
import pytest

from rgs_train.grid import GridError, axis_starts, cell_box, cell_boxes, cell_of, cell_size

SIZES = [(1956, 1880), (1880, 1880), (3040, 5306), (3043, 5303), (4, 7), (5, 8), (999, 1000), (1000, 999), (9, 13)]
GRIDS = [(4, 7), (1, 1), (3, 5), (7, 4), (2, 9)]


def research_boxes(h, w, rows, cols):
    """img_to_grid of the research code, written from it: chunk starts, floor crops."""
    ww = [[i.min(), i.max()] for i in np.array_split(range(h), rows)]
    hh = [[i.min(), i.max()] for i in np.array_split(range(w), cols)]
    return [(int(i), int(j), int(i) + w // cols, int(j) + h // rows) for j, _ in ww for i, _ in hh]


@pytest.mark.parametrize("rows,cols", GRIDS)
def test_cells_are_the_research_code_s(rows, cols):
    n = 0
    for h, w in SIZES:
        if h < rows or w < cols:
            continue
        assert [b for _, _, b in cell_boxes(h, w, rows, cols)] == research_boxes(h, w, rows, cols), (h, w)
        assert [(r, c) for r, c, _ in cell_boxes(h, w, rows, cols)] == [(r, c) for r in range(rows) for c in range(cols)]
        assert all(cell_box(r, c, h, w, rows, cols) == b for r, c, b in cell_boxes(h, w, rows, cols))
        n += 1
    assert n >= 7


def test_moorea_1880_offsets():
    # the photo width: starts move by up to 4 px against k * floor(W / 7)
    starts = axis_starts(1880, 7)
    assert starts == [0, 269, 538, 807, 1076, 1344, 1612]
    assert [s - k * (1880 // 7) for k, s in enumerate(starts)] == [0, 1, 2, 3, 4, 4, 4]
    assert axis_starts(1960, 7) == [k * 280 for k in range(7)]  # divides evenly: the old grid


@pytest.mark.parametrize("h,w,rows,cols", [(9, 13, 4, 7), (5, 8, 4, 7), (11, 10, 3, 3), (12, 14, 4, 7)])
def test_cell_of_is_the_cell_whose_pixels_hold_the_point(h, w, rows, cols):
    owner = {}
    for r, c, (left, top, right, bottom) in cell_boxes(h, w, rows, cols):
        for y in range(top, bottom):
            for x in range(left, right):
                assert (y, x) not in owner, "cells overlap"
                owner[(y, x)] = (r, c)
    for y in range(-1, h + 1):
        for x in range(-1, w + 1):
            assert cell_of(y, x, h, w, rows, cols) == owner.get((y, x)), (y, x)
    seams = (h % rows) * w + (w % cols) * h - (h % rows) * (w % cols)
    assert len(owner) == h * w - seams


def test_too_small():
    with pytest.raises(GridError, match="too small"):
        cell_size(3, 6, 4, 7)
    with pytest.raises(GridError):
        axis_starts(3, 4)

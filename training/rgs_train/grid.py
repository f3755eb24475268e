"""The rows x cols grid of a frame, as the research code cuts it (`img_to_grid` of
`eval/pytorch_patch_deployment_eval.py`): the one definition of the training toolkit, used by
the data sets, the cell labels, the spatial CNN's windows and the evaluation.

Along an axis of `length` pixels split into `n` cells, cell k starts where chunk k of
`np.array_split(range(length), n)` starts: the first `length % n` chunks are one pixel longer,
so the starts are the cumulative sums of `[length // n + 1] * (length % n) + [length // n] * ...`.
Every cell is `length // n` pixels long from its start (the research code crops
floor(W / cols) x floor(H / rows) from each chunk). The cells therefore cover the whole frame
except the last pixel column (row) of each of the first `length % n` chunks, the ones that were
one pixel longer; when `n` divides `length` they tile it exactly.

`rgs-infer`'s `preprocess::grid_cells` is the runtime's copy; `crates/infer/tests/tiling.rs`
checks that the two agree. Needs nothing but the standard library.
"""

from __future__ import annotations

from bisect import bisect_right

from . import GRID_COLS, GRID_ROWS


TILING = "array-split"
"""`tiling` of a results JSON whose grid figures come from this module. A JSON without the key
was made with the old tiling, cell k at k * floor(W / cols) (`k-floor`)."""


class GridError(ValueError):
    """A frame too small for its grid."""


def axis_starts(length: int, n: int) -> list[int]:
    """Start of each of the n cells along an axis of `length` pixels (the `np.array_split`
    chunk starts)."""
    if n < 1 or length < n:
        raise GridError(f"cannot split {length} pixels into {n} cells")
    q, r = divmod(length, n)
    return [k * q + min(k, r) for k in range(n)]


def cell_size(height: int, width: int, rows: int = GRID_ROWS, cols: int = GRID_COLS) -> tuple[int, int]:
    """Height and width of every grid cell: floor(H / rows), floor(W / cols)."""
    if rows < 1 or cols < 1 or height < rows or width < cols:
        raise GridError(f"image of {width}x{height} is too small for a {rows}x{cols} grid")
    return height // rows, width // cols


def cell_box(r: int, c: int, height: int, width: int, rows: int = GRID_ROWS, cols: int = GRID_COLS):
    """(left, top, right, bottom) of cell (r, c) in pixels (PIL crop box, right/bottom exclusive)."""
    ch, cw = cell_size(height, width, rows, cols)
    top = axis_starts(height, rows)[r]
    left = axis_starts(width, cols)[c]
    return (left, top, left + cw, top + ch)


def cell_boxes(height: int, width: int, rows: int = GRID_ROWS, cols: int = GRID_COLS):
    """Every cell as (row, col, (left, top, right, bottom)), row-major (the model's batch order)."""
    ch, cw = cell_size(height, width, rows, cols)
    tops, lefts = axis_starts(height, rows), axis_starts(width, cols)
    return [(r, c, (lefts[c], tops[r], lefts[c] + cw, tops[r] + ch)) for r in range(rows) for c in range(cols)]


def cell_of(y: int, x: int, height: int, width: int, rows: int = GRID_ROWS, cols: int = GRID_COLS):
    """(row, col) of the cell whose pixels contain (y, x), or None for a pixel no cell crops
    (the one-pixel seams after the longer chunks, or outside the frame)."""
    ch, cw = cell_size(height, width, rows, cols)
    if not (0 <= y < height and 0 <= x < width):
        return None
    tops, lefts = axis_starts(height, rows), axis_starts(width, cols)
    r = bisect_right(tops, y) - 1
    c = bisect_right(lefts, x) - 1
    if y - tops[r] >= ch or x - lefts[c] >= cw:
        return None
    return r, c

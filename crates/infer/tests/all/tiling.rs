//! One tiling on both sides: the runtime's `preprocess::grid_cells`, the training toolkit's
//! `rgs_train.grid` (which cut the cells the committed models were trained and evaluated on)
//! and the research code's `img_to_grid` as `scripts/research_infer.py` writes it from the
//! research code (`np.array_split` chunk starts, floor(W / cols) x floor(H / rows) crops) give
//! the same crop boxes, cell for cell, on odd and even frame sizes and grids.

use crate::common;

use common::run_python;
use rgs_infer::preprocess::grid_cells;
use std::collections::BTreeMap;

/// (left, top, right, bottom), row-major.
type Boxes = Vec<[u32; 4]>;

/// Frame sizes: the Moorea photos' (1880 wide is the one of the issue), the paper's frame,
/// an odd near-paper size, tiny frames at and just above the grid, and odd sides.
const SIZES: &[(u32, u32)] = &[
    (1880, 1956),
    (1880, 1880),
    (1896, 1936),
    (1956, 1952),
    (1960, 1960),
    (5306, 3040),
    (5303, 3043),
    (7, 4),
    (8, 5),
    (13, 9),
    (1000, 999),
    (999, 1000),
    (641, 479),
];

/// Grids (rows, cols): the paper's 4 x 7, image level 1 x 1, odd and transposed ones.
const GRIDS: &[(u32, u32)] = &[(4, 7), (1, 1), (3, 5), (7, 4), (2, 9), (5, 3)];

fn rust_boxes(w: u32, h: u32, rows: u32, cols: u32) -> Boxes {
    grid_cells(w, h, rows, cols)
        .into_iter()
        .map(|(_, _, l, t, cw, ch)| [l, t, l + cw, t + ch])
        .collect()
}

fn parse(json: &str) -> BTreeMap<String, Boxes> {
    serde_json::from_str(json).unwrap_or_else(|e| panic!("boxes JSON: {e}: {json}"))
}

fn sizes_arg(grid: (u32, u32)) -> String {
    SIZES
        .iter()
        .filter(|&&(w, h)| w >= grid.1 && h >= grid.0)
        .map(|(w, h)| format!("{w}x{h}"))
        .collect::<Vec<_>>()
        .join(",")
}

#[test]
fn runtime_training_and_research_tilings_agree() {
    let training = rgs_infer::python::workspace_root().join("training");
    let script = rgs_infer::python::script("research_infer.py");
    let mut compared = 0;
    let mut uneven = 0;
    for &(rows, cols) in GRIDS {
        let sizes = sizes_arg((rows, cols));
        let research = parse(&run_python(&[
            script.to_str().unwrap(),
            "--cells",
            &sizes,
            "--rows",
            &rows.to_string(),
            "--cols",
            &cols.to_string(),
        ]));
        let code = format!(
            "import json, sys\nsys.path.insert(0, sys.argv[1])\nfrom rgs_train.grid import cell_boxes\n\
             out = {{}}\nfor s in sys.argv[2].split(','):\n    w, h = map(int, s.split('x'))\n    \
             out[s] = [list(b) for _, _, b in cell_boxes(h, w, {rows}, {cols})]\njson.dump(out, sys.stdout)\n"
        );
        let toolkit = parse(&run_python(&[
            "-c",
            &code,
            training.to_str().unwrap(),
            &sizes,
        ]));
        for size in sizes.split(',') {
            let (w, h) = size.split_once('x').unwrap();
            let (w, h): (u32, u32) = (w.parse().unwrap(), h.parse().unwrap());
            let ours = rust_boxes(w, h, rows, cols);
            assert_eq!(ours.len(), (rows * cols) as usize);
            assert_eq!(
                research[size], ours,
                "{size} at {rows} x {cols}: research img_to_grid vs rgs-infer"
            );
            assert_eq!(
                toolkit[size], ours,
                "{size} at {rows} x {cols}: rgs_train.grid vs rgs-infer"
            );
            compared += 1;
            if w % cols != 0 || h % rows != 0 {
                uneven += 1;
            }
        }
    }
    println!("{compared} frame size x grid pairs agree ({uneven} that do not divide evenly)");
    assert!(compared >= 60 && uneven >= 40, "{compared} / {uneven}");
}

/// The Moorea photo of the issue, 1880 px wide at 4 x 7: the offsets the research code uses
/// differ from the old k * floor(W / cols) by up to 4 px.
#[test]
fn array_split_offsets_differ_from_k_times_floor_by_up_to_4_px_at_1880() {
    let cells = grid_cells(1880, 1956, 4, 7);
    let shift: Vec<u32> = cells[..7]
        .iter()
        .enumerate()
        .map(|(k, c)| c.2 - k as u32 * (1880 / 7))
        .collect();
    assert_eq!(shift, [0, 1, 2, 3, 4, 4, 4]);
    assert!(cells.iter().all(|c| c.4 == 268 && c.5 == 489));
}

"""`rgs-train retile models/<name>.json`: re-derives the figures of a committed model that
depend on where the grid cells are, with the toolkit's tiling (`grid.py`, the research code's
`np.array_split` offsets), without retraining: same weights, same photo-grouped splits, same
random windows.

- patch model: the held-out grid cells (their labels, `<name>.test-split.csv`, and the fp32 and
  int8 metrics on them) and the class counts of every split. The point-centred crops, the
  timings and the training history do not depend on the cell offsets and are kept.
- spatial-aggregation model: the patch model's probability grids over every window, the window
  labels (points inside the cells), the network's decisions on them with its saved weights
  (numpy forward pass), `<name>.frames.csv`.

The first retile keeps the figures it replaces under `retile.before` in the JSON, and the
card says what moved. Needs the data, numpy and ONNX Runtime, not PyTorch.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np

from .dataset import build_splits, format_counts, load_moorea, load_patches, write_test_split_csv
from .grid import TILING
from .metrics import report
from .options import original_args

WORKSPACE = Path(__file__).resolve().parents[2]


def _cell_summary(rep: dict) -> dict:
    return {"macro_f1": rep["macro_f1"], "accuracy": rep["accuracy"], "confusion": rep["confusion"],
            "support": [rep["per_class"][c]["support"] for c in rep["classes"]]}


def _read_cells(path: Path) -> dict:
    with open(path, newline="") as f:
        return {(r["image"], int(r["row"]), int(r["col"])): r["label"] for r in csv.DictReader(f)}


def retile_patch(run: dict, json_path: Path, data: Path, threads: int, log=print) -> tuple[dict, dict]:
    from .export import session
    from .pipeline import onnx_logits

    args = original_args(run)
    from .sources import build_run_splits, names_own_set

    if names_own_set(args):  # a run on labelled photos of --images
        args.data = str(data)
        splits = build_run_splits(args, log=log)[1]
    else:
        splits = build_splits(data, seed=args.seed, n_val=args.val_images, n_test=args.test_images,
                              coralnet=not args.no_coralnet, coralnet_max_per_class=args.coralnet_max_per_class)
    if splits.images != run["splits"]:
        raise RuntimeError(f"{json_path}: the splits rebuilt from {data} differ from the run's")
    out = json_path.parent
    csv_path = out / f"{run['name']}.test-split.csv"
    old_cells = _read_cells(csv_path)
    before = {"counts": run["counts"], "test_csv_rows": run["test_csv_rows"],
              "moorea-cell": {t: _cell_summary(run["results"][t]["test"]["moorea-cell"]) for t in ("fp32", "int8")}}
    cells = [s for s in splits.samples["test"] if s.source == "moorea-cell"]
    x, y = load_patches(cells)
    for tag, path in (("fp32", out / f"{run['name']}.onnx"), ("int8", out / f"{run['name']}.int8.onnx")):
        pred = onnx_logits(session(path, threads), x).argmax(1)
        run["results"][tag]["test"]["moorea-cell"] = report(y, pred)
        log(f"{tag}: held-out grid-cell macro F1 {before['moorea-cell'][tag]['macro_f1']:.4f} -> "
            f"{run['results'][tag]['test']['moorea-cell']['macro_f1']:.4f}")
    run["test_csv_rows"] = write_test_split_csv(csv_path, splits.samples["test"])
    run["counts"] = format_counts(splits)
    if run.get("data"):  # the card's data section counts the cells too
        from .dataset import class_counts

        run["data"]["split_counts"] = {k: class_counts(v) for k, v in splits.samples.items()}
    new_cells = _read_cells(csv_path)
    changes = {
        "relabelled": sum(1 for k in old_cells.keys() & new_cells.keys() if old_cells[k] != new_cells[k]),
        "gained": len(new_cells.keys() - old_cells.keys()),  # cells that now hold a labelled point
        "lost": len(old_cells.keys() - new_cells.keys()),
    }
    return before, changes


def _decisions_summary(results: dict) -> dict:
    keys = ("spatial_alpha_0.3", "spatial_alpha_0.5", "threshold_alpha_0.4", "threshold_all_alpha_0.4")
    out = {split: {k: results[split][k] for k in keys} | {"windows": results[split]["windows"],
                                                          "deploy_windows": results[split]["deploy_windows"]}
           for split in results}
    out["test_full_frames"] = [{k: f[k] for k in ("image", "label", "spatial_prob", "threshold")}
                               for f in results["test"]["full_frames"]["per_frame"]]
    return out


def retile_spatial(run: dict, json_path: Path, data: Path, threads: int, log=print) -> tuple[dict, dict]:
    from .export import session
    from .spatial import decision_results, deploy_photos_by_rule, forward_numpy, window_data, write_frames_csv

    args = original_args(run)
    splits = build_splits(data, args.seed, args.val_images, args.test_images, coralnet=False)
    if splits.images != run["splits"]:
        raise RuntimeError(f"{json_path}: the splits rebuilt from {data} differ from the run's")
    images = {im.name: im for im in load_moorea(data)}
    patch_model = Path(run["patch_model"])
    if not patch_model.is_absolute():
        patch_model = WORKSPACE / patch_model
    out = json_path.parent
    z = np.load(out / f"{run['name']}.npz")
    state = {k: z[k] for k in z.files}
    before = {"results": _decisions_summary(run["results"]), "deploy_photos_by_rule": run["deploy_photos_by_rule"]}
    # the same windows: the generator is drawn from exactly as by `rgs-train spatial`
    rng = np.random.default_rng(args.seed)
    windows = window_data(args, splits, images, session(patch_model, threads), rng, log)
    probs = {split: np.array([forward_numpy(state, g) for g in windows[split][0]]) for split in windows}
    run["results"] = decision_results(windows, probs)
    run["deploy_photos_by_rule"] = deploy_photos_by_rule(splits, images, args.frame_alpha)
    write_frames_csv(out / f"{run['name']}.frames.csv", windows)
    for split in ("test", "val", "train"):
        a, b = before["results"][split]["spatial_alpha_0.3"], run["results"][split]["spatial_alpha_0.3"]
        log(f"{split}: spatial alpha 0.3 deploy F1 {a['f1']:.4f} -> {b['f1']:.4f}, accuracy "
            f"{a['accuracy']:.4f} -> {b['accuracy']:.4f}")
    changes = {split: {"windows": [before["results"][split]["windows"], run["results"][split]["windows"]],
                       "deploy_windows": [before["results"][split]["deploy_windows"],
                                          run["results"][split]["deploy_windows"]]}
               for split in ("train", "val", "test")}
    if "machine" not in run:  # written by `rgs-train spatial` into the card only, before issue 10
        card = (out / f"{run['name']}.md").read_text()
        m = re.search(r"training [0-9.]+ s on (.+)\.\n", card)
        run["machine"] = m.group(1) if m else "an unrecorded machine"
    return before, changes


def retile(json_path: Path, data_root: Path | None = None, threads: int = 2, log=print) -> dict:
    from .card import write_patch_card, write_spatial_card

    json_path = Path(json_path)
    run = json.loads(json_path.read_text())
    if run.get("kind") == "image":
        raise ValueError(f"{json_path}: an image-level model has no grid to retile")
    data = Path(data_root) if data_root else Path(original_args(run).data)
    spatial = "patch_model" in run
    before, changes = (retile_spatial if spatial else retile_patch)(run, json_path, data, threads, log)
    if run.get("tiling") != TILING:  # a second retile re-derives the same figures and keeps this record
        run["retile"] = {"from": "k-floor", "to": TILING, "before": before, "changes": changes,
                         "command": f"rgs-train retile {json_path}"}
    run["tiling"] = TILING
    json_path.write_text(json.dumps(run, indent=1) + "\n")
    card = json_path.with_name(f"{run['name']}.md")
    (write_spatial_card if spatial else write_patch_card)(card, run)
    log(f"rewrote {json_path} and {card}")
    return run

"""The torch-free runs of `rgs-train patch`: `--backbone-onnx FEATURES.onnx` (a fresh head on a
frozen ONNX backbone) and `--finetune PARENT.onnx` (the parent model's own head trained further
on its own frozen trunk, `onnx_parent.py`), both through `onnx_head.py`'s numpy head.

Labels: the labelled photos of `sources.py` (`--labels image,row,col,label` from `rgs review` or
`rgs-train label clip|vlm`, `--image-labels`, `--points` with `--map`, or by default the Moorea
grid cells labelled by the expert points), photos split photo-grouped and seeded like
`dataset.split_images`. With `--finetune-replay N`, N Moorea expert grid cells of the photos the
parent trained on (its `<stem>.json`) join the training split, so that the head does not forget
what it learnt there. Held-out photos are scored against the labels trained from and, for
`--labels` / `--image-labels` where the Moorea points cover them, against the expert grid
cells; the held-out test cells are written as `<name>.test-split.csv` (the same labels), for
`rgs eval patches`. The model card `<name>.md` (`card_data.write_onnx_head_card`) is written
from the run.
"""

from __future__ import annotations

import csv
import hashlib
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from . import CLASSES
from .dataset import Sample, load_patches, normalize, split_images
from .metrics import report
from .onnx_head import (OnnxHeadError, features, feature_scale, fit_head, head_logits, prepare_backbone,
                        session, splice_head)


def expert_cells(data_root: Path, names: list[str]) -> list[Sample]:
    """The Moorea grid cells of these photos labelled by the expert points ([] without the data)."""
    from .dataset import DataError, load_moorea, moorea_samples

    try:
        images = load_moorea(data_root)
    except DataError:
        return []
    known = {im.name for im in images}
    return moorea_samples(images, [n for n in names if n in known], kinds=("cell",))


def _replay_cells(a, parent, data_root: Path, exclude: set[str], log) -> list[Sample]:
    """`--finetune-replay N`: N expert cells of the parent's training photos not in `exclude`."""
    from .onnx_parent import parent_train_photos, replay_sample

    names = [n for n in parent_train_photos(parent) if n not in exclude]
    cells = expert_cells(data_root, names)
    if not cells:
        raise OnnxHeadError(f"--finetune-replay: no Moorea expert cells of the parent's training photos under "
                            f"{data_root} (the parent trained on {len(names)} photos not among the new labels)")
    picked = replay_sample(cells, a.finetune_replay, a.seed)
    picked = [Sample("replay", s.path, s.box, s.label, s.image, s.row, s.col) for s in picked]
    log(f"replay: {len(picked)} of {len(cells)} expert cells of the parent's {len(names)} training photos")
    return picked


def write_split_csv(path: Path, samples: list[Sample]) -> int:
    """The held-out cells as `image,row,col,label` (what `rgs eval patches` reads)."""
    rows = sorted({(s.image, s.row, s.col, s.label) for s in samples})
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["image", "row", "col", "label"])
        w.writerows(rows)
    return len(rows)


def run_patch_onnx(a, log=print) -> dict:
    import onnx

    from .dataset import class_counts
    from .onnx_meta import check_model, rgs_metadata
    from .sources import load_source

    t0 = time.time()
    data_root = Path(a.data)
    finetune = getattr(a, "finetune", None)
    if finetune and a.backbone_onnx:
        raise OnnxHeadError("--finetune and --backbone-onnx: give one (a parent to continue, or a backbone for a "
                            "fresh head)")
    if getattr(a, "finetune_replay", 0) and not finetune:
        raise OnnxHeadError("--finetune-replay: only with --finetune")
    parent = None
    if finetune:
        from .onnx_parent import load_parent

        parent = load_parent(Path(finetune))
        log(f"parent {parent.path} (sha256 {parent.sha256}): head {' - '.join(parent.nodes)} on "
            f"`{parent.feature}` ({parent.features} features), trunk frozen")
    labelled = load_source(a)
    if labelled.report is not None:
        log(labelled.report.format())
    log(labelled.summary())
    scheme = a.labeling_scheme or (parent.metadata.get("rgs.labeling_scheme") if parent else None) or "human-patch"
    samples = labelled.samples(labelled.names, kinds=("cell",))
    if labelled.kind in ("patch-labels", "image-labels"):
        samples = [Sample("labels", s.path, s.box, s.label, s.image, s.row, s.col) for s in samples]
    names = sorted({s.image for s in samples})
    split = split_images(names, a.val_images, a.test_images, a.seed)
    by = {k: [s for s in samples if s.image in set(v)] for k, v in split.items()}
    if parent is not None and a.finetune_replay:
        by["train"] = by["train"] + _replay_cells(a, parent, data_root, set(names), log)
    ytr_names = [s.label for s in by["train"]]
    if len(set(ytr_names)) < 2:
        raise OnnxHeadError(f"the training photos give {len(ytr_names)} labels of {len(set(ytr_names))} class(es): "
                            "a classifier needs at least two")
    if parent is not None:
        backbone, feat = prepare_backbone(parent.path, model=parent.trunk)
    else:
        backbone, feat = prepare_backbone(Path(a.backbone_onnx))
    sess = session(backbone, a.threads)
    feats, ys = {}, {}
    for k in ("train", "val", "test"):
        if by[k]:
            x, y = load_patches(by[k])
            feats[k], ys[k] = features(sess, x), y
        else:
            feats[k], ys[k] = np.zeros((0, 1), np.float32), np.zeros(0, np.int64)
        log(f"{k}: {len(split[k])} photos, {len(ys[k])} cells "
            + str({c: int((ys[k] == i).sum()) for i, c in enumerate(CLASSES)}))
    nf = feats["train"].shape[1]
    mean, std = feature_scale(feats["train"])
    st = {k: (f - mean) / std if len(f) else np.zeros((0, nf)) for k, f in feats.items()}
    lr = a.finetune_lr if parent is not None else a.lr
    init = parent.standardised_head(mean, std) if parent is not None else None
    head, hist = fit_head(st["train"], ys["train"], st["val"], ys["val"], epochs=a.epochs, epoch_size=a.epoch_size,
                          batch_size=a.batch_size, lr=lr, weight_decay=a.weight_decay, seed=a.seed, log=log,
                          init=init)
    if head is None:
        raise OnnxHeadError("--epochs 0 trains nothing: a fresh head needs at least one epoch")
    best_epoch = _best_epoch(hist)
    if parent is not None:
        src, src_sha = parent.path, parent.sha256
        bb_name = a.backbone_name or parent.metadata.get("rgs.backbone") or parent.name
        extra = {k: v for k, v in parent.metadata.items() if k.startswith("rgs.") and k not in
                 ("rgs.backbone", "rgs.labeling_scheme", "rgs.classes", "rgs.level", "rgs.input", "rgs.mean",
                  "rgs.std", "rgs.output")}
        extra.update({"rgs.trained_by": "rgs-train patch --finetune (the parent's head trained further in numpy)",
                      "rgs.parent_model": parent.name, "rgs.parent_sha256": parent.sha256})
    else:
        src = Path(a.backbone_onnx)
        src_sha = hashlib.sha256(src.read_bytes()).hexdigest()
        bb_name = a.backbone_name or src.stem
        extra = {"rgs.trained_by": "rgs-train (numpy head on a frozen ONNX backbone)",
                 "rgs.backbone_onnx_sha256": src_sha}
    md = rgs_metadata(bb_name, level="patch", labeling_scheme=scheme, extra=extra)
    model = splice_head(backbone, feat, head, mean, std, md)
    check_model(model)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{a.name}.onnx"
    if parent is not None and path.resolve() == parent.path.resolve():
        raise OnnxHeadError(f"--name {a.name} --out {a.out} would overwrite the parent {parent.path}")
    onnx.save(model, str(path))
    # the spliced graph computes what the numpy head computed
    full = session(path.read_bytes(), a.threads)
    probe = by["test"] or by["val"] or by["train"]
    xp, _ = load_patches(probe[:16])
    got = full.run(None, {full.get_inputs()[0].name: normalize(xp)})[0]
    want = head_logits(head, (features(sess, xp) - mean) / std)
    diff = float(np.abs(got - want).max())
    if diff > 1e-3:
        raise OnnxHeadError(f"{path}: the spliced graph differs from the numpy head by {diff:.2e}")
    results = {}
    for k in ("val", "test"):
        if len(ys[k]):
            results[k] = {"labels": report(ys[k], head_logits(head, st[k]).argmax(1))}
    expert = expert_cells(data_root, split["test"]) if labelled.kind in ("patch-labels", "image-labels") else []
    if expert:
        xe, ye = load_patches(expert)
        pe = head_logits(head, (features(sess, xe) - mean) / std).argmax(1)
        results.setdefault("test", {})["expert_cells"] = report(ye, pe)
    for k, r in results.items():
        log(f"{k}: " + ", ".join(f"{src_} macro F1 {v['macro_f1']:.4f} (n={v['n']})" for src_, v in r.items()))
    test_csv = None
    if by["test"]:
        test_csv = out / f"{a.name}.test-split.csv"
        write_split_csv(test_csv, by["test"])
    run = {"name": a.name, "kind": "patch-onnx-finetune" if parent is not None else "patch-onnx-head",
           "backbone_onnx": str(src), "backbone_onnx_sha256": src_sha, "backbone": bb_name, "features": nf,
           "labeling_scheme": scheme,
           "labels": str(a.labels) if a.labels else ("Moorea expert grid cells" if labelled.kind == "moorea" else
                                                     labelled.record["name"]), "splits": split,
           "data": dict(labelled.record, coralnet=False, split_photos={k: len(v) for k, v in split.items()},
                        split_counts={k: class_counts(v) for k, v in by.items()}),
           "epochs": a.epochs, "epoch_size": a.epoch_size, "batch_size": a.batch_size, "lr": lr,
           "weight_decay": a.weight_decay, "seed": a.seed, "train": hist, "best_epoch": best_epoch,
           "results": results, "max_abs_diff_graph_vs_numpy": diff, "seconds": time.time() - t0,
           "test_split_csv": str(test_csv) if test_csv else None,
           "command": "rgs-train " + " ".join(shlex.quote(x) for x in sys.argv[1:])}
    if parent is not None:
        run["parent"] = {"name": parent.name, "path": str(parent.path), "sha256": parent.sha256,
                         "head_nodes": parent.nodes, "feature": parent.feature,
                         "replay_cells": sum(1 for s in by["train"] if s.source == "replay")}
    (out / f"{a.name}.json").write_text(json.dumps(run, indent=1) + "\n")
    from .card_data import write_onnx_head_card

    write_onnx_head_card(out / f"{a.name}.md", run)
    log(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB, rgs.labeling_scheme={scheme}); "
        f"max |graph - numpy head| = {diff:.2e}; best epoch {best_epoch}; card {out / (a.name + '.md')}"
        + (f"; held-out cells {test_csv}" if test_csv else ""))
    return run


def _best_epoch(hist: list) -> int:
    """The epoch `fit_head` kept (same key: validation macro F1, then lower loss; else the last)."""
    if not hist:
        return 0
    if "val_macro_f1" not in hist[0]:
        return hist[-1]["epoch"]
    best = max(hist, key=lambda r: (r["val_macro_f1"], -r["val_loss"], -r["epoch"]))
    return best["epoch"]

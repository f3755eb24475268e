"""`rgs-train patch`: data set -> training -> ONNX fp32 + int8 -> evaluation -> model card.

Everything in the model card and the test-split CSV is written by this code from the run."""

from __future__ import annotations

import json
import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from . import CLASSES
from .dataset import Splits, format_counts, load_patches, normalize, write_test_split_csv
from .grid import TILING
from .machine import machine
from .metrics import report


def cache_arrays(splits: Splits, split: str, cache_dir: Path, key: str, log=print):
    """uint8 patches + labels of a split, cached under cache_dir (derived data, never committed)."""
    cache_dir.mkdir(parents=True, exist_ok=True)
    f = cache_dir / f"{key}-{split}.npz"
    samples = splits.samples[split]
    if f.exists():
        z = np.load(f)
        if len(z["y"]) == len(samples):
            return z["x"], z["y"]
    t = time.time()
    x, y = load_patches(samples)
    tmp = f.with_name(f"{f.stem}.{os.getpid()}.tmp.npz")
    np.savez(tmp, x=x, y=y)
    os.replace(tmp, f)  # atomic: a concurrent run never reads a half-written cache
    log(f"cached {len(y)} {split} patches in {time.time() - t:.0f} s -> {f}")
    return x, y


def onnx_logits(sess, x_uint8: np.ndarray, batch: int = 28) -> np.ndarray:
    name = sess.get_inputs()[0].name
    out = [sess.run(None, {name: normalize(x_uint8[i : i + batch])})[0] for i in range(0, len(x_uint8), batch)]
    return np.concatenate(out) if out else np.zeros((0, len(CLASSES)), np.float32)


def evaluate_groups(sess, splits: Splits, split: str, x: np.ndarray, y: np.ndarray) -> dict:
    """Metrics per source group of a split, from ONNX Runtime predictions."""
    pred = onnx_logits(sess, x).argmax(1)
    src = np.array([s.source for s in splits.samples[split]])
    out = {}
    for g in ("moorea-cell", "moorea-point", "coralnet"):
        m = src == g
        if m.any():
            out[g] = report(y[m], pred[m])
    return out


def patch_calibration(xtr: np.ndarray, seed: int) -> np.ndarray:
    """The int8 calibration batch: 128 training patches drawn with the run's seed."""
    rng = np.random.default_rng(seed)
    return normalize(xtr[rng.choice(len(xtr), size=min(128, len(xtr)), replace=False)])


def evaluate_patch_variant(path: Path, splits: Splits, xte: np.ndarray, yte: np.ndarray, threads: int) -> dict:
    """Test metrics per source group, the 28-patch timing and the file size of one ONNX file."""
    from .export import session, time_batch

    sess = session(path, threads)
    cells = [i for i, s in enumerate(splits.samples["test"]) if s.source == "moorea-cell"]
    x28 = normalize(xte[np.resize(np.array(cells), 28)])
    return {"test": evaluate_groups(sess, splits, "test", xte, yte), "timing": time_batch(path, x28, threads=threads),
            "size_mb": path.stat().st_size / 1e6}


def data_record(labelled, splits: Splits, coralnet: bool) -> dict:
    """What the run learnt from (`sources.LabelledSet.record`) with the photos and patches of
    each split: the model card's data section is written from it."""
    from .dataset import class_counts

    rec = dict(labelled.record)
    rec["coralnet"] = coralnet
    rec["split_photos"] = {k: len(v) for k, v in splits.images.items()}
    rec["split_counts"] = {k: class_counts(v) for k, v in splits.samples.items()}
    return rec


def cache_key(args, labelled, scales) -> str:
    """The name of a run's cached patches: the split options and, for a set of --images, a hash
    of the files and options it was read from (the Moorea set keeps its historic names)."""
    key = f"s{args.seed}-v{args.val_images}-t{args.test_images}-cn{0 if args.no_coralnet else args.coralnet_max_per_class}"
    if labelled.kind != "moorea":
        import hashlib

        h = hashlib.sha256(json.dumps(labelled.record, sort_keys=True).encode())
        for f in ("points", "labels", "labelset"):
            if labelled.record.get(f):
                h.update(Path(labelled.record[f]).read_bytes())
        key = f"{labelled.kind}-{h.hexdigest()[:12]}-" + key
    if scales != (1.0,):
        key += "-ps" + "_".join(f"{v:g}" for v in scales)
    return key


def run_patch(args, log=print) -> dict:
    from .finetune import parse_scales
    from .sources import build_run_splits

    scales = parse_scales(getattr(args, "point_scales", "1"))
    # the data first: bad input is a message (exit 2) before torch is even imported
    labelled, splits, coralnet = build_run_splits(args, train_point_scales=scales, log=log)

    import torch

    from . import models
    from .export import export_onnx, max_abs_diff_vs_torch, quantize_int8
    from .finetune import fit_tail
    from .onnx_meta import rgs_metadata
    from .train import fit, fit_frozen

    torch.set_num_threads(args.threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ft_blocks = getattr(args, "finetune_blocks", 0) or 0
    tail_lr = getattr(args, "tail_lr", None) or args.lr / 3
    counts = format_counts(splits)
    log("photo-grouped splits:\n" + json.dumps(splits.images, indent=1))
    log("class counts:\n" + counts)
    key = cache_key(args, labelled, scales)
    cache = Path(args.cache)
    xtr, ytr = cache_arrays(splits, "train", cache, key, log)
    xva, yva = cache_arrays(splits, "val", cache, key, log)
    xte, yte = cache_arrays(splits, "test", cache, key, log)
    # model selection on the Moorea part of validation (the target domain)
    vsrc = np.array([s.source for s in splits.samples["val"]])
    vm = vsrc != "coralnet"

    model = models.build(args.backbone, train_size=args.train_size, pretrained=not args.scratch)
    n_params = sum(p.numel() for p in model.parameters())
    log(f"{args.backbone}: {n_params} parameters, training at {args.train_size}x{args.train_size}")
    t0 = time.time()
    if ft_blocks:
        hist = fit_tail(model, args.backbone, ft_blocks, xtr, ytr, xva[vm], yva[vm], views=args.views,
                        epochs=args.epochs, epoch_size=args.epoch_size, batch_size=args.batch_size, lr=args.lr,
                        tail_lr=tail_lr, weight_decay=args.weight_decay, seed=args.seed,
                        cache_file=cache / f"ft-{key}-{args.backbone}-n{ft_blocks}-v{args.views}-{args.train_size}.npy",
                        log=log)
    elif args.freeze_features:
        hist = fit_frozen(model, xtr, ytr, xva[vm], yva[vm], views=args.views, epochs=args.epochs,
                          epoch_size=args.epoch_size, batch_size=args.batch_size, lr=args.lr,
                          weight_decay=args.weight_decay, seed=args.seed, log=log)
    else:
        hist = fit(model, xtr, ytr, xva[vm], yva[vm], epochs=args.epochs, epoch_size=args.epoch_size,
                   batch_size=args.batch_size, lr=args.lr, weight_decay=args.weight_decay, seed=args.seed, log=log)
    train_s = hist["seconds"] if ft_blocks else time.time() - t0  # fine-tuning: incl. the cached features' time

    name = args.name
    fp32 = out / f"{name}.onnx"
    int8 = out / f"{name}.int8.onnx"
    md = rgs_metadata(models.BACKBONE_NAMES[args.backbone], level="patch", labeling_scheme="human-patch",
                      extra={"rgs.train_size": f"{args.train_size}x{args.train_size}", "rgs.trained_by": "rgs-train"})
    export_onnx(model, fp32, md)
    check_idx = np.linspace(0, len(xte) - 1, 16).astype(int)
    diff = max_abs_diff_vs_torch(model, fp32, normalize(xte[check_idx]))
    if diff > 1e-4:
        raise RuntimeError(f"{fp32}: ONNX Runtime differs from PyTorch by {diff:.2e} > 1e-4")
    log(f"exported {fp32} ({fp32.stat().st_size / 1e6:.2f} MB); max |ORT - torch| = {diff:.2e}")
    quantize_int8(fp32, int8, patch_calibration(xtr, args.seed))
    log(f"quantised {int8} ({int8.stat().st_size / 1e6:.2f} MB)")

    results = {}
    for tag, path in (("fp32", fp32), ("int8", int8)):
        results[tag] = evaluate_patch_variant(path, splits, xte, yte, args.bench_threads)
        log(f"{tag}: test macro F1 (Moorea grid cells) "
            f"{results[tag]['test']['moorea-cell']['macro_f1']:.4f}; 28-patch batch "
            f"{1000 * results[tag]['timing']['median_s']:.1f} ms")
    n_csv = write_test_split_csv(out / f"{name}.test-split.csv", splits.samples["test"])
    run = {
        "name": name, "backbone": args.backbone, "pretrained": args.backbone != "mnv3s" and not args.scratch,
        "train_size": args.train_size, "epochs": args.epochs, "epoch_size": args.epoch_size,
        "batch_size": args.batch_size, "lr": args.lr, "freeze_features": args.freeze_features,
        "coralnet": coralnet, "seed": args.seed, "params": n_params, "data": data_record(labelled, splits, coralnet),
        "splits": splits.images, "counts": counts, "train": hist, "train_seconds": train_s,
        "max_abs_diff": diff, "results": results, "test_csv_rows": n_csv, "machine": machine(),
        "command": "rgs-train " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        "torch": torch.__version__,
        "int8": "qdq-s8-reduced-range",
        "tiling": TILING,
    }
    if ft_blocks or scales != (1.0,):
        run.update({"finetune_blocks": ft_blocks, "tail_lr": tail_lr, "views": args.views,
                    "point_scales": list(scales)})
    if getattr(args, "role", None):
        run["role"] = args.role
    from .finetune import write_card

    (out / f"{name}.json").write_text(json.dumps(run, indent=1) + "\n")
    write_card(out / f"{name}.md", run)
    log(f"wrote {out / (name + '.md')}")
    return run

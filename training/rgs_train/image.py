"""`rgs-train image`: the paper's image-level classifier (one class for the whole frame),
trained on Moorea frames and sub-windows labelled from the expert points.

The paper's image-level labels are an ecologist's Deploy / No-Deploy call per frame; the
Moorea set has only point labels, so a frame's class is derived from the points inside it:
`deploy` iff deploy / all labelled points > `frame_alpha` (the same rule as the spatial CNN's
frame labels), otherwise whichever of `coral` and `no_deploy` has more points (ties to coral,
as the grid cells). 17 photos make too few frames, so each photo also gives random
sub-windows (50-100 % of each side), each cropped and resized to the model input exactly as
the runtime resizes a whole frame at image level (PIL BICUBIC to 256 x 256).

`image_label` and the window CSV need numpy only; training imports PyTorch lazily.
"""

from __future__ import annotations

import csv
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from . import CLASSES, INPUT_SIZE
from .labels import image_label
from .machine import machine
from .metrics import decision_metrics as _decision_metrics

CSV_COLUMNS = ["image", "split", "label", "class", "top", "left", "height", "width", "full",
               "no_deploy_points", "coral_points", "deploy_points"]


def point_counts(points, top: int, left: int, height: int, width: int) -> dict:
    """Labelled points inside the window (every point, not only those of the grid cells:
    an image-level model sees the whole window)."""
    counts = {c: 0 for c in CLASSES}
    for p in points:
        if top <= p.row < top + height and left <= p.col < left + width:
            counts[p.label] += 1
    return counts


def sample_frames(im, h: int, w: int, n: int, rng, frame_alpha: float, min_points: int = 20) -> list[dict]:
    """The whole photo plus up to n random sub-windows (50-100 % of each side) with at least
    min_points labelled points."""
    boxes = [(0, 0, h, w)]
    tries = 0
    while len(boxes) < n + 1 and tries < 20 * n:
        tries += 1
        hh, ww = int(h * rng.uniform(0.5, 1.0)), int(w * rng.uniform(0.5, 1.0))
        top, left = int(rng.integers(0, h - hh + 1)), int(rng.integers(0, w - ww + 1))
        if sum(point_counts(im.points, top, left, hh, ww).values()) >= min_points:
            boxes.append((top, left, hh, ww))
    out = []
    for k, (top, left, hh, ww) in enumerate(boxes):
        counts = point_counts(im.points, top, left, hh, ww)
        cls = image_label(counts, frame_alpha)
        out.append({"image": im.name, "top": top, "left": left, "height": hh, "width": ww, "full": k == 0,
                    "counts": counts, "class": cls})
    return out


def write_frames_csv(path: Path, frames_by_split: dict[str, list[dict]]) -> int:
    """Every frame of every split as `image,split,label,class,top,left,height,width,...`:
    `label` is the deploy / no_deploy decision label `rgs eval decisions` reads, `class` the
    three-class label the model learnt, the box is in pixels of the photo."""
    n = 0
    with open(path, "w", newline="") as f:
        wr = csv.writer(f, lineterminator="\n")
        wr.writerow(CSV_COLUMNS)
        for split in ("train", "val", "test"):
            for fr in frames_by_split.get(split, []):
                c = fr["counts"]
                wr.writerow([fr["image"], split, "deploy" if fr["class"] == "deploy" else "no_deploy", fr["class"],
                             fr["top"], fr["left"], fr["height"], fr["width"], int(fr["full"]),
                             c["no_deploy"], c["coral"], c["deploy"]])
                n += 1
    return n


def crop_resized(photo, fr: dict, size: int = INPUT_SIZE) -> np.ndarray:
    from PIL import Image

    box = (fr["left"], fr["top"], fr["left"] + fr["width"], fr["top"] + fr["height"])
    return np.asarray(photo.crop(box).resize((size, size), Image.BICUBIC), dtype=np.uint8)


def decision_metrics(y_deploy, pred_deploy) -> dict:
    return _decision_metrics(np.asarray(y_deploy, int), np.asarray(pred_deploy, int))


def build_frames(args, splits, images, rng, log=print):
    """The frames of every split (whole photos and sub-windows, drawn from rng in split and
    photo order) and their uint8 pixels and class indices."""
    from PIL import Image

    frames, data = {}, {}
    for split in ("train", "val", "test"):
        xs, fr_all = [], []
        for name in splits.images[split]:
            photo = Image.open(images[name].path).convert("RGB")
            for fr in sample_frames(images[name], photo.height, photo.width, args.windows, rng, args.frame_alpha):
                xs.append(crop_resized(photo, fr))
                fr_all.append(fr)
        frames[split] = fr_all
        y = np.array([CLASSES.index(f["class"]) for f in fr_all], np.int64)
        data[split] = (np.stack(xs), y)
        counts = {c: int((y == k).sum()) for k, c in enumerate(CLASSES)}
        log(f"{split}: {len(y)} frames ({len(splits.images[split])} photos + sub-windows) {counts}")
    return frames, data


def image_calibration(xtr: np.ndarray, rng) -> np.ndarray:
    """The int8 calibration batch: 64 training frames drawn with the run's generator."""
    from .dataset import normalize

    return normalize(xtr[rng.choice(len(xtr), size=min(64, len(xtr)), replace=False)])


def evaluate_image_variant(path: Path, frames: dict, data: dict, threads: int) -> dict:
    """Per split: three-class metrics, deploy decisions (all frames and whole photos), the
    whole photos' predictions; the one-frame timing and the file size."""
    from .dataset import normalize
    from .export import run_onnx, session, time_batch
    from .metrics import report

    sess = session(path, threads)
    r = {}
    for split in ("train", "val", "test"):
        x, y = data[split]
        pred = run_onnx(sess, normalize(x), batch=16).argmax(1)
        full = np.array([f["full"] for f in frames[split]])
        dep, ydep = (pred == 2).astype(int), (y == 2).astype(int)
        r[split] = {"classes": report(y, pred), "decisions": decision_metrics(ydep, dep),
                    "full_frames": decision_metrics(ydep[full], dep[full]), "frames": int(len(y)),
                    "per_photo": [{"image": f["image"], "class": f["class"], "predicted": CLASSES[int(p)]}
                                  for f, p in zip(frames[split], pred) if f["full"]]}
    r["timing"] = time_batch(path, normalize(data["test"][0][:1]), threads=threads)
    r["size_mb"] = path.stat().st_size / 1e6
    return r


def run_image(args, log=print) -> dict:
    import torch

    from . import models
    from .dataset import build_splits, load_moorea, normalize
    from .export import export_onnx, max_abs_diff_vs_torch, quantize_int8
    from .onnx_meta import rgs_metadata
    from .sources import moorea_record
    from .train import fit_frozen

    torch.set_num_threads(args.threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    splits = build_splits(Path(args.data), args.seed, args.val_images, args.test_images, coralnet=False)
    images = {im.name: im for im in load_moorea(Path(args.data))}
    rng = np.random.default_rng(args.seed)
    t0 = time.time()
    frames, data = build_frames(args, splits, images, rng, log)
    window_s = time.time() - t0
    xtr, ytr = data["train"]
    missing = [c for k, c in enumerate(CLASSES) if not (ytr == k).any()]
    if missing:
        raise RuntimeError(f"no training frame of class {missing}: more --windows or another --seed")

    model = models.build(args.backbone, train_size=args.train_size, pretrained=not args.scratch)
    n_params = sum(p.numel() for p in model.parameters())
    t1 = time.time()
    xva, yva = data["val"]
    hist = fit_frozen(model, xtr, ytr, xva, yva, views=args.views, epochs=args.epochs, epoch_size=args.epoch_size,
                      batch_size=args.batch_size, lr=args.lr, weight_decay=args.weight_decay, seed=args.seed, log=log)
    train_s = time.time() - t1

    name = args.name
    fp32, int8 = out / f"{name}.onnx", out / f"{name}.int8.onnx"
    md = rgs_metadata(models.BACKBONE_NAMES[args.backbone], level="image", labeling_scheme="human-image",
                      extra={"rgs.train_size": f"{args.train_size}x{args.train_size}", "rgs.trained_by": "rgs-train"})
    export_onnx(model, fp32, md)
    xte, yte = data["test"]
    diff = max_abs_diff_vs_torch(model, fp32, normalize(xte[np.linspace(0, len(xte) - 1, 8).astype(int)]))
    if diff > 1e-4:
        raise RuntimeError(f"{fp32}: ONNX Runtime differs from PyTorch by {diff:.2e} > 1e-4")
    log(f"exported {fp32} ({fp32.stat().st_size / 1e6:.2f} MB); max |ORT - torch| = {diff:.2e}")
    quantize_int8(fp32, int8, image_calibration(xtr, rng))
    log(f"quantised {int8} ({int8.stat().st_size / 1e6:.2f} MB)")

    results = {}
    for tag, path in (("fp32", fp32), ("int8", int8)):
        results[tag] = r = evaluate_image_variant(path, frames, data, args.bench_threads)
        log(f"{tag}: test deploy F1 {r['test']['decisions']['f1']:.4f}, accuracy "
            f"{r['test']['decisions']['accuracy']:.4f}, macro F1 {r['test']['classes']['macro_f1']:.4f}; "
            f"one frame {1000 * r['timing']['median_s']:.1f} ms")
    n_csv = write_frames_csv(out / f"{name}.frames.csv", frames)
    run = {
        "kind": "image", "name": name, "backbone": args.backbone, "pretrained": args.backbone != "mnv3s" and not args.scratch,
        "train_size": args.train_size, "windows_per_photo": args.windows, "frame_alpha": args.frame_alpha,
        "epochs": args.epochs, "epoch_size": args.epoch_size, "batch_size": args.batch_size, "lr": args.lr,
        "views": args.views, "seed": args.seed, "params": n_params, "splits": splits.images,
        "window_seconds": window_s, "train": hist, "train_seconds": train_s, "max_abs_diff": diff,
        "results": results, "frames_csv_rows": n_csv, "machine": machine(),
        "command": "rgs-train " + " ".join(shlex.quote(a) for a in sys.argv[1:]), "torch": torch.__version__,
        "int8": "qdq-s8-reduced-range", "data": moorea_record(args, splits),
    }
    from .finetune import write_image_card

    (out / f"{name}.json").write_text(json.dumps(run, indent=1) + "\n")
    write_image_card(out / f"{name}.md", run)
    log(f"wrote {out / (name + '.md')}")
    return run

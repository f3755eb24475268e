#!/usr/bin/env python3
"""The research pipeline's inference path, as the paper's Python code does it: PIL decode, the
rows x cols grid of its `img_to_grid` (eval/pytorch_patch_deployment_eval.py: the chunks of
`np.array_split` over the rows and the columns, and from each chunk's start a crop of
floor(W / cols) x floor(H / rows) pixels), PIL BICUBIC resize, ToTensor-style [0,1] scaling,
ImageNet normalization, one onnxruntime run per frame, softmax when the model outputs logits.
rgs-infer's parity test and benchmark run it. It is written from the research code, not from
the runtime or the training toolkit, so that it can catch either drifting from the research.

    research_infer.py --model M --level patch|image --rows R --cols C --width W --height H
                      --mean a,b,c --std a,b,c --output logits|probabilities [--repeat K] IMAGE...
    research_infer.py --cells WxH[,WxH...] --rows R --cols C

Prints one JSON object: {"frames": [{"file", "probabilities": [[...] per patch, row-major]}],
"timing_ms": {"decode": [...], "preprocess": [...], "inference": [...], "total": [...]},
"peak_rss_kib": N} (one timing entry per frame and repeat). With `--cells`, no model or image:
{"WxH": [[left, top, right, bottom] per cell, row-major], ...}, the crop boxes of `img_to_grid`.
"""

import argparse
import json
import sys
import time

import numpy as np
import onnxruntime as ort
from PIL import Image


def floats(s):
    v = [float(x) for x in s.split(",")]
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected 3 comma-separated numbers, got `{s}`")
    return np.array(v, dtype=np.float32)


def to_tensor(img, mean, std):
    a = np.asarray(img, dtype=np.float32) / 255.0
    a = (a - mean) / std
    return a.transpose(2, 0, 1)


def img_to_grid(width, height, rows, cols):
    """The crop boxes (left, top, right, bottom) of the research code's grid, row-major: the
    chunk starts of np.array_split over each axis, a floor(H/rows) x floor(W/cols) crop from each."""
    ww = [[i.min(), i.max()] for i in np.array_split(range(height), rows)]
    hh = [[i.min(), i.max()] for i in np.array_split(range(width), cols)]
    ph, pw = height // rows, width // cols
    return [(int(i), int(j), int(i) + pw, int(j) + ph) for j, _ in ww for i, _ in hh]


def size(s):
    try:
        w, h = (int(v) for v in s.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got `{s}`") from None
    return w, h


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--model")
    p.add_argument("--cells", type=lambda s: [size(x) for x in s.split(",")],
                   help="print the grid's crop boxes for these frame sizes and exit")
    p.add_argument("--level", choices=["patch", "image"], default="patch")
    p.add_argument("--rows", type=int, default=4)
    p.add_argument("--cols", type=int, default=7)
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--height", type=int, default=256)
    p.add_argument("--mean", type=floats, default=floats("0.485,0.456,0.406"))
    p.add_argument("--std", type=floats, default=floats("0.229,0.224,0.225"))
    p.add_argument("--output", choices=["logits", "probabilities"], default="logits")
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--no-probabilities", action="store_true", help="timing only")
    p.add_argument("images", nargs="*")
    a = p.parse_args()
    if a.cells:
        json.dump({f"{w}x{h}": img_to_grid(w, h, a.rows, a.cols) for w, h in a.cells}, sys.stdout)
        return 0
    if not a.model or not a.images:
        p.error("--model and at least one IMAGE are required (or --cells)")

    sess = ort.InferenceSession(a.model, providers=["CPUExecutionProvider"])
    in_name = sess.get_inputs()[0].name
    frames = []
    timing = {"decode": [], "preprocess": [], "inference": [], "total": []}
    for rep in range(a.repeat):
        for path in a.images:
            t0 = time.perf_counter()
            img = Image.open(path)
            img = img.convert("RGB")  # forces the full decode
            t1 = time.perf_counter()
            if a.level == "patch":
                cells = []
                for box in img_to_grid(img.width, img.height, a.rows, a.cols):
                    cell = img.crop(box).resize((a.width, a.height), Image.BICUBIC)
                    cells.append(to_tensor(cell, a.mean, a.std))
                x = np.stack(cells).astype(np.float32)
            else:
                x = to_tensor(img.resize((a.width, a.height), Image.BICUBIC), a.mean, a.std)[None].astype(np.float32)
            t2 = time.perf_counter()
            y = sess.run(None, {in_name: x})[0].astype(np.float64)
            if a.output == "logits":
                y = np.exp(y - y.max(axis=1, keepdims=True))
                y = y / y.sum(axis=1, keepdims=True)
            t3 = time.perf_counter()
            timing["decode"].append((t1 - t0) * 1e3)
            timing["preprocess"].append((t2 - t1) * 1e3)
            timing["inference"].append((t3 - t2) * 1e3)
            timing["total"].append((t3 - t0) * 1e3)
            if rep == 0 and not a.no_probabilities:
                frames.append({"file": path, "probabilities": y.tolist()})
    # VmHWM of this process image (ru_maxrss would carry the parent's peak across fork+exec)
    peak_kib = 0
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmHWM:"):
                peak_kib = int(line.split()[1])
    json.dump({"frames": frames, "timing_ms": timing, "peak_rss_kib": peak_kib}, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`rgs-train requantize models/<name>.json`: rewrites a committed model's int8 variant from
its fp32 ONNX with the current quantisation settings (`export.quantize_int8`), with the same
calibration data as the run that made it, re-measures both variants on this machine and
rewrites the results JSON and the card. Needs the data, numpy and ONNX Runtime, not PyTorch.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .dataset import build_splits, load_moorea
from .options import original_args


def requantize(json_path: Path, data_root: Path | None = None, log=print) -> dict:
    from .export import quantize_int8
    from .machine import machine

    run = json.loads(json_path.read_text())
    args = original_args(run)
    data = Path(data_root) if data_root else Path(args.data)
    out = json_path.parent
    fp32, int8 = out / f"{run['name']}.onnx", out / f"{run['name']}.int8.onnx"
    if run.get("kind") == "image":
        from .image import build_frames, evaluate_image_variant, image_calibration

        splits = build_splits(data, args.seed, args.val_images, args.test_images, coralnet=False)
        if splits.images != run["splits"]:
            raise RuntimeError(f"{json_path}: the splits rebuilt from {data} differ from the run's")
        images = {im.name: im for im in load_moorea(data)}
        rng = np.random.default_rng(args.seed)
        frames, arrays = build_frames(args, splits, images, rng, log)
        quantize_int8(fp32, int8, image_calibration(arrays["train"][0], rng))
        for tag, path in (("fp32", fp32), ("int8", int8)):
            run["results"][tag] = evaluate_image_variant(path, frames, arrays, args.bench_threads)
        from .card import write_image_card as write_card
    else:
        from .pipeline import cache_arrays, evaluate_patch_variant, patch_calibration

        from .sources import build_run_splits, names_own_set

        key = f"s{args.seed}-v{args.val_images}-t{args.test_images}-cn{0 if args.no_coralnet else args.coralnet_max_per_class}"
        if names_own_set(args):  # a run on labelled photos of --images
            from .pipeline import cache_key

            args.data = str(data)
            labelled, splits, _ = build_run_splits(args, log=log)
            key = cache_key(args, labelled, (1.0,))
        else:
            splits = build_splits(data, seed=args.seed, n_val=args.val_images, n_test=args.test_images,
                                  coralnet=not args.no_coralnet, coralnet_max_per_class=args.coralnet_max_per_class)
        if splits.images != run["splits"]:
            raise RuntimeError(f"{json_path}: the splits rebuilt from {data} differ from the run's")
        xtr, _ = cache_arrays(splits, "train", Path(args.cache), key, log)
        xte, yte = cache_arrays(splits, "test", Path(args.cache), key, log)
        quantize_int8(fp32, int8, patch_calibration(xtr, args.seed))
        for tag, path in (("fp32", fp32), ("int8", int8)):
            run["results"][tag] = evaluate_patch_variant(path, splits, xte, yte, args.bench_threads)
        from .card import write_patch_card as write_card
    run["timing_machine"] = machine()
    run["int8"] = "qdq-s8-reduced-range"
    json_path.write_text(json.dumps(run, indent=1) + "\n")
    card = out / f"{run['name']}.md"
    write_card(card, run)
    log(f"rewrote {int8}, {json_path} and {card}")
    return run

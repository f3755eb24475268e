"""`rgs-train`: the command line of the training toolkit."""

from __future__ import annotations

import sys
from pathlib import Path

from .label_cli import run_label, run_patch_onnx
from .options import parser


def input_errors() -> tuple:
    """The exceptions that mean bad input (a file, a line, an option), not a bug: each carries
    a one-line message naming the file and line or the option."""
    from .dataset import DataError
    from .labels import LabelError
    from .onnx_head import OnnxHeadError
    from .patch_labels import LabelFileError

    return (DataError, LabelError, LabelFileError, OnnxHeadError)


def main(argv=None) -> int:
    a = parser().parse_args(argv)
    try:
        return run(a)
    except input_errors() as e:
        print(f"rgs-train {a.cmd}: error: {e}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as e:
        if e.name != "torch":
            raise
        print(f"rgs-train {a.cmd}: error: PyTorch is not installed (.venv/bin/pip install -r "
              "training/requirements-train.txt; or train torch-free: patch --backbone-onnx)", file=sys.stderr)
        return 2


def run(a) -> int:
    if a.cmd == "dataset":
        from .dataset import format_counts, write_test_split_csv
        from .sources import build_run_splits

        _, s, _ = build_run_splits(a)
        for split in ("train", "val", "test"):
            print(f"{split}: {len(s.images[split])} photos: {', '.join(s.images[split])}")
        print(format_counts(s))
        if a.test_csv:
            n = write_test_split_csv(Path(a.test_csv), s.samples["test"])
            print(f"wrote {n} test grid cells to {a.test_csv}")
        return 0
    if a.cmd == "label":
        return run_label(a, log=lambda m: print(m, flush=True))
    if a.cmd == "patch" and (a.backbone_onnx or a.finetune):
        return run_patch_onnx(a, log=lambda m: print(m, flush=True))
    if a.cmd == "patch" and not a.backbone:
        parser().error("patch: one of --backbone, --backbone-onnx or --finetune is required")
    if a.cmd == "patch":
        from .pipeline import run_patch

        run_patch(a, log=lambda m: print(m, flush=True))
        return 0
    if a.cmd == "spatial":
        from .spatial import run_spatial

        run_spatial(a, log=lambda m: print(m, flush=True))
        return 0
    if a.cmd == "image":
        from .image import run_image

        run_image(a, log=lambda m: print(m, flush=True))
        return 0
    if a.cmd == "card":
        import json

        from .finetune import write_card as write_patch_card
        from .finetune import write_image_card

        src = Path(a.json)
        run = json.loads(src.read_text())
        out = src.with_name(f"{run['name']}.md")
        (write_image_card if run.get("kind") == "image" else write_patch_card)(out, run)
        print(f"wrote {out}")
        return 0
    if a.cmd == "requantize":
        from .requant import requantize

        requantize(Path(a.json), Path(a.data) if a.data else None, log=lambda m: print(m, flush=True))
        return 0
    if a.cmd == "retile":
        from .retile import retile

        retile(Path(a.json), Path(a.data) if a.data else None, a.threads, log=lambda m: print(m, flush=True))
        return 0
    if a.cmd == "check":
        from .onnx_meta import ModelCheckError, check_model

        bad = 0
        for m in a.models:
            try:
                md = check_model(m)
                print(f"ok  {m}: " + ", ".join(f"{k}={v}" for k, v in md.items()))
            except (ModelCheckError, OSError) as e:
                print(f"BAD {m}: {e}", file=sys.stderr)
                bad += 1
        return 1 if bad else 0
    return 2


if __name__ == "__main__":
    sys.exit(main())

"""The options of `rgs-train` (`parser()`), and the options a recorded run was made with
(`original_args`): below every command module, so that a command that re-derives a run
(`requantize`, `retile`) reads its options without importing the command line itself."""

from __future__ import annotations

import argparse
import shlex

from .dataset import data_root_default
from .finetune import BACKBONE_CHOICES, add_patch_args
from .label_cli import add_label_parser, add_onnx_patch_args
from .sources import add_source_args

DESCRIPTION = "`rgs-train`: the command line of the training toolkit."


def _common(p):
    p.add_argument("--data", default=str(data_root_default()), help="shared/data folder (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--val-images", type=int, default=2, help="photos held out for validation")
    p.add_argument("--test-images", type=int, default=4, help="photos held out for test")
    p.add_argument("--no-coralnet", action="store_true",
                   help="Moorea patches only (a set of --images never has CoralNet D3 patches mixed in)")
    p.add_argument("--coralnet-max-per-class", type=int, default=1000,
                   help="cap of CoralNet D3 train/val patches per class (test is used whole)")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="rgs-train", description=DESCRIPTION)
    sub = ap.add_subparsers(dest="cmd", required=True)

    p = sub.add_parser("dataset", help="build the photo-grouped splits and print their class counts")
    _common(p)
    add_source_args(p)
    p.add_argument("--test-csv", help="also write the test grid cells as image,row,col,label")

    p = sub.add_parser("patch", help="train, export (fp32 + int8), evaluate and write the model card")
    _common(p)
    p.add_argument("--backbone", choices=list(BACKBONE_CHOICES), required=True)
    p.add_argument("--name", required=True, help="file stem under --out, e.g. mnv3s-human-patch")
    p.add_argument("--out", default="models")
    p.add_argument("--cache", default="out/rgs-train", help="cache of decoded patches (not committed)")
    p.add_argument("--train-size", type=int, default=128, help="resolution the network trains at")
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--epoch-size", type=int, default=3072, help="samples drawn (weighted) per epoch")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--weight-decay", type=float, default=1e-4)
    p.add_argument("--threads", type=int, default=2, help="torch threads for training")
    p.add_argument("--bench-threads", type=int, default=2, help="ONNX Runtime threads for evaluation and timing")
    p.add_argument("--scratch", action="store_true", help="no pretrained weights even where available")
    p.add_argument("--freeze-features", action="store_true",
                   help="keep the (pretrained) backbone frozen and train the head on its features")
    p.add_argument("--views", type=int, default=1,
                   help="augmented copies per patch for --freeze-features / --finetune-blocks")
    add_patch_args(p)
    add_source_args(p)
    add_onnx_patch_args(p)  # --backbone-onnx: the torch-free path (label_cli.py)

    p = sub.add_parser("spatial", help="train the spatial-aggregation CNN on a patch model's outputs")
    _common(p)
    p.add_argument("--patch-model", required=True, help="ONNX patch model whose probabilities it learns from")
    p.add_argument("--out", default="models")
    p.add_argument("--name", default="spatial-aggregation")
    p.add_argument("--windows", type=int, default=48, help="random sub-windows per photo")
    p.add_argument("--frame-alpha", type=float, default=0.4, help="frame label: deploy iff the point ratio > this")
    p.add_argument("--frame-ratio", choices=["all", "paper"], default="all",
                   help="point ratio of the frame label: deploy/all points (all) or deploy/(no_deploy+coral) (paper)")
    p.add_argument("--epochs", type=int, default=60)
    p.add_argument("--threads", type=int, default=2)

    p = sub.add_parser("image", help="train the image-level classifier on whole frames and sub-windows")
    _common(p)
    p.add_argument("--backbone", choices=["mnv3s", "effnet-lite0", "mnv2"], default="effnet-lite0")
    p.add_argument("--name", required=True, help="file stem under --out, e.g. effnet-lite0-human-image")
    p.add_argument("--out", default="models")
    p.add_argument("--windows", type=int, default=48, help="random sub-windows per photo")
    p.add_argument("--frame-alpha", type=float, default=0.4, help="frame class deploy iff deploy / all points > this")
    p.add_argument("--train-size", type=int, default=256, help="resolution the network trains at")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--epoch-size", type=int, default=2048)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--weight-decay", type=float, default=1e-4)
    p.add_argument("--views", type=int, default=3, help="augmented copies per frame (frozen features)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--bench-threads", type=int, default=2)
    p.add_argument("--scratch", action="store_true", help="no pretrained weights even where available")

    p = sub.add_parser("card", help="rewrite a patch or image model's card from its results JSON")
    p.add_argument("json", help="models/<name>.json written by `rgs-train patch`")

    p = sub.add_parser("retile", help="re-derive a committed patch or spatial model's grid figures with the "
                       "current tiling (no retraining)")
    p.add_argument("json", help="models/<name>.json of the run")
    p.add_argument("--data", help="shared/data folder (default: the run's)")
    p.add_argument("--threads", type=int, default=2, help="ONNX Runtime threads")

    p = sub.add_parser("check", help="check ONNX models against the rgs model contract")
    p.add_argument("models", nargs="+")

    p = sub.add_parser("requantize", help="rewrite a committed model's int8 variant and re-measure both variants")
    p.add_argument("json", help="models/<name>.json of the run")
    p.add_argument("--data", help="shared/data folder (default: the run's)")
    add_label_parser(sub)  # `label clip|vlm` (label_cli.py)
    return ap


def original_args(run: dict):
    """The run's own arguments, parsed from the command its JSON records."""
    argv = shlex.split(run["command"])
    if argv[:1] != ["rgs-train"]:
        raise ValueError(f"the run's command `{run['command']}` is not an rgs-train command")
    return parser().parse_args(argv[1:])

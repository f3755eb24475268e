"""Command-line parts of `rgs-train label clip|vlm` and of the torch-free `rgs-train patch
--backbone-onnx` (kept here so that `cli.py` only wires them in)."""

from __future__ import annotations

import argparse

from .dataset import data_root_default

SCHEMES = ("human-patch", "clip-pseudo", "vlm-unsupervised")


def add_onnx_patch_args(p: argparse.ArgumentParser) -> None:
    """Options of the torch-free paths of `rgs-train patch` (`--backbone-onnx`, `--finetune`);
    `--backbone` is then not needed."""
    for act in p._actions:  # argparse has no public way to relax a required option
        if act.dest == "backbone":
            act.required = False
    g = p.add_argument_group("torch-free training (a frozen ONNX backbone, the head trained in numpy)")
    g.add_argument("--backbone-onnx", metavar="FEATURES.onnx",
                   help="frozen backbone: float [N,3,H,W] (dynamic N) -> a feature vector per patch; "
                        "instead of --backbone, no torch needed")
    g.add_argument("--backbone-name", help="rgs.backbone of the written model (default: the ONNX file's stem)")
    g.add_argument("--labeling-scheme", choices=SCHEMES,
                   help="rgs.labeling_scheme of the written model (default: the parent's with --finetune, "
                        "else human-patch)")
    g.add_argument("--finetune", metavar="PARENT.onnx",
                   help="continue a patch model (e.g. models/mnv2-human-patch.onnx) on these labels: its trunk "
                        "frozen, its own head Gemm-Relu-Gemm trained further; instead of --backbone, no torch needed")
    g.add_argument("--finetune-lr", type=float, default=1e-4,
                   help="peak learning rate with --finetune (default: %(default)s; --lr is a fresh head's)")
    g.add_argument("--finetune-replay", type=int, default=0, metavar="N",
                   help="with --finetune: also train on N Moorea expert grid cells of the photos the parent trained "
                        "on (its <stem>.json), so it does not forget them (default: 0)")
    # the labels it trains on: the options of `sources.add_source_args` (default: the Moorea expert grid cells)


def add_label_parser(sub) -> None:
    p = sub.add_parser("label", help="pseudo-label grid cells with CLIP (clip) or a vision-language model (vlm)")
    lsub = p.add_subparsers(dest="labeler", required=True)

    c = lsub.add_parser("clip", help="the paper's CLIP pseudo-labels from image-level labels")
    c.add_argument("--image-encoder", required=True, metavar="ONNX", help="CLIP image encoder [N,3,S,S] -> [N,D]")
    c.add_argument("--text-encoder", required=True, metavar="ONNX", help="CLIP text encoder int [N,77] -> [N,D]")
    c.add_argument("--vocab", help="CLIP's bpe_simple_vocab_16e6.txt.gz (default: the one inside an installed "
                                   "clip-anytorch or open-clip-torch)")
    c.add_argument("--prompts", help="prompts YAML (default: rgs_train/clip_prompts.yaml)")
    c.add_argument("--image-labels", metavar="CSV",
                   help="image,label (coral | no_deploy | deploy, or Coral / No Deploy / Deploy); default: "
                        "derived from the Moorea points (deploy iff deploy / all > --frame-alpha)")
    c.add_argument("--frame-alpha", type=float, default=0.4, help="Moorea-derived image labels: deploy threshold")
    c.add_argument("--unmatched", choices=["drop", "image-label"], default="drop",
                   help="patches of Coral / No Deploy photos that CLIP matches to neither coral nor sand/water")
    c.add_argument("--images", help="folder of the photos (default: DATA/moorea-mcr-lter/images)")
    c.add_argument("--data", default=str(data_root_default()), help="shared/data folder (default: %(default)s)")
    c.add_argument("--out", required=True, help="labels CSV to write (image,row,col,label)")
    c.add_argument("--threads", type=int, default=2)

    v = lsub.add_parser("vlm", help="the paper's unsupervised labels from an OpenAI-compatible chat endpoint")
    v.add_argument("--base-url", help="endpoint base URL, .../v1 (default: $OPENAI_BASE_URL, else OpenAI's)")
    v.add_argument("--model", help="model name (default: $OPENAI_MODEL, else gpt-4o)")
    v.add_argument("--api-key-env", default="OPENAI_API_KEY",
                   help="environment variable holding the API key (default: %(default)s; unset: no key sent)")
    v.add_argument("--api-key", help="the key itself (visible in process lists: prefer --api-key-env)")
    v.add_argument("--images", help="folder of the photos (default: DATA/moorea-mcr-lter/images)")
    v.add_argument("--image-list", metavar="CSV", help="only the photos of this CSV's `image` column")
    v.add_argument("--data", default=str(data_root_default()), help="shared/data folder (default: %(default)s)")
    v.add_argument("--out", required=True, help="labels CSV to write (image,row,col,label)")
    v.add_argument("--cache", help="answer cache, JSON lines (default: beside --out, <stem>.cache.jsonl)")
    v.add_argument("--prompt-file", help="another prompt (default: the paper's)")
    v.add_argument("--max-malformed", type=int, default=3, help="re-asks after a malformed answer, then unlabelled")
    v.add_argument("--min-conf", type=float, default=0.0, help="answers with a lower conf leave the cell unlabelled")
    v.add_argument("--max-retries", type=int, default=6, help="retries of a request on 429 / 5xx / timeouts")
    v.add_argument("--backoff", type=float, default=1.0, help="first retry wait in seconds, doubling")
    v.add_argument("--max-backoff", type=float, default=60.0)
    v.add_argument("--timeout", type=float, default=60.0, help="seconds per request")
    v.add_argument("--temperature", type=float, help="sampling temperature (default: the server's)")


def run_label(a, log=print) -> int:
    if a.labeler == "clip":
        from .label_clip import run_label_clip

        run_label_clip(a, log)
    else:
        from .label_vlm import run_label_vlm

        run_label_vlm(a, log)
    return 0


def run_patch_onnx(a, log=print) -> int:
    from .onnx_train import run_patch_onnx as run

    run(a, log)
    return 0

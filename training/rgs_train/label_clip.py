"""`rgs-train label clip`: the paper's CLIP pseudo-labels (Patch-wise Pseudo-labeling with
CLIP, after Raine et al. 2024): an expert's image-level label per photo, CLIP zero-shot on each
patch of the 4 x 7 grid (`grid.py`, the toolkit's one tiling), patch labels from both.

The rule, as implemented. CLIP gives each patch a best prompt class (prompts file,
`clip_prompts.yaml` by default); the class's role says what the patch *matches*: `coral`,
`no_deploy` (sand, water) or nothing (`other` classes, or a best probability below
`min_prob`). Then, by the photo's image label:

    image label   CLIP matches coral   CLIP matches sand/water   matches neither
    Coral         coral                no_deploy                 --unmatched (default: unlabelled)
    No Deploy     coral                no_deploy                 --unmatched (default: unlabelled)
    Deploy        coral                no_deploy                 deploy

From the paper: "Patches matching the image-level label Coral are retained as Coral, while
patches identified as Sand or Water are labeled as No Deploy [...] For images labeled as
Deploy, any remaining patches that do not match either Coral or No Deploy are assigned to the
Deploy class". The paper leaves open the patches of Coral and No Deploy images that match
neither; they stay unlabelled (`--unmatched drop`, the default: no label that the paper does
not give), or take the image label (`--unmatched image-label`). A coral patch in a No Deploy
photo stays coral (coral is never a drop site, and CLIP's "coral" is what the rule trusts).

CLIP comes as two ONNX files a programme exports (`training/tools/export_clip_onnx.py`):
an image encoder float32 [N, 3, S, S] -> [N, D] (CLIP preprocessing: bicubic resize of the
short side to S, centre crop, CLIP mean/std) and a text encoder int [N, 77] token ids ->
[N, D], plus CLIP's BPE vocabulary (`clip_tokenizer.py`). Output: `image,row,col,label`
(`patch_labels.py`), which `rgs-train patch --labels` trains from, and a details CSV with
every patch's CLIP class and probability.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .grid import cell_boxes

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)
ROLES = ("coral", "no_deploy", "other")
UNMATCHED = ("drop", "image-label")
DEFAULT_PROMPTS = Path(__file__).with_name("clip_prompts.yaml")


class ClipLabelError(ValueError):
    """A malformed prompts file, model or image list, with the place named."""


@dataclass(frozen=True)
class PromptClass:
    name: str
    role: str
    prompts: tuple[str, ...]


@dataclass(frozen=True)
class Prompts:
    classes: tuple[PromptClass, ...]
    logit_scale: float = 100.0
    min_prob: float = 0.0


def load_prompts(path: Path) -> Prompts:
    import yaml

    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as e:
        raise ClipLabelError(f"{path}: cannot read the prompts: {e}") from e
    if not isinstance(doc, dict) or not isinstance(doc.get("classes"), dict) or not doc["classes"]:
        raise ClipLabelError(f"{path}: expected a mapping with a non-empty `classes` mapping")
    unknown = set(doc) - {"classes", "logit_scale", "min_prob"}
    if unknown:
        raise ClipLabelError(f"{path}: unknown keys {sorted(unknown)}")
    classes = []
    for name, spec in doc["classes"].items():
        if not isinstance(spec, dict) or spec.get("role") not in ROLES:
            raise ClipLabelError(f"{path}: class `{name}` needs a role of {ROLES}")
        prompts = spec.get("prompts")
        if not isinstance(prompts, list) or not prompts or not all(isinstance(p, str) and p.strip() for p in prompts):
            raise ClipLabelError(f"{path}: class `{name}` needs a non-empty list of prompts")
        classes.append(PromptClass(str(name), spec["role"], tuple(prompts)))
    for role in ("coral", "no_deploy"):
        if not any(c.role == role for c in classes):
            raise ClipLabelError(f"{path}: no class with role `{role}`: the rule needs one")
    try:
        scale, min_prob = float(doc.get("logit_scale", 100.0)), float(doc.get("min_prob", 0.0))
    except (TypeError, ValueError) as e:
        raise ClipLabelError(f"{path}: logit_scale and min_prob are numbers") from e
    if not 0.0 <= min_prob <= 1.0 or scale <= 0:
        raise ClipLabelError(f"{path}: min_prob in [0, 1] and logit_scale > 0")
    return Prompts(tuple(classes), scale, min_prob)


def patch_label(image_label: str, match: str | None, unmatched: str = "drop") -> str | None:
    """The rule of the module doc: image label (coral | no_deploy | deploy) and what CLIP
    matched (coral | no_deploy | None) -> patch label, or None for an unlabelled patch."""
    if unmatched not in UNMATCHED:
        raise ValueError(f"unmatched must be one of {UNMATCHED}")
    if match == "coral":
        return "coral"
    if match == "no_deploy":
        return "no_deploy"
    if image_label == "deploy":
        return "deploy"
    return image_label if unmatched == "image-label" else None


def clip_preprocess(img, size: int) -> np.ndarray:
    """CLIP's transform: bicubic resize of the short side to size, centre crop, CLIP
    mean/std; float32 [3, size, size]."""
    from PIL import Image

    img = img.convert("RGB")
    w, h = img.size
    s = size / min(w, h)
    nw, nh = max(size, round(w * s)), max(size, round(h * s))
    img = img.resize((nw, nh), Image.BICUBIC)
    left, top = int(round((nw - size) / 2.0)), int(round((nh - size) / 2.0))
    img = img.crop((left, top, left + size, top + size))
    x = np.asarray(img, dtype=np.float32) / 255.0
    x = (x - np.asarray(CLIP_MEAN, np.float32)) / np.asarray(CLIP_STD, np.float32)
    return np.ascontiguousarray(x.transpose(2, 0, 1))


def _fixed(dim, default):
    return dim if isinstance(dim, int) and dim > 0 else default


class ClipOnnx:
    """CLIP's two encoders on ONNX Runtime."""

    def __init__(self, image_onnx: Path, text_onnx: Path, vocab: Path, threads: int = 2):
        import onnxruntime as ort

        from .clip_tokenizer import ClipTokenizer

        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
        try:
            self.image = ort.InferenceSession(str(image_onnx), so, providers=["CPUExecutionProvider"])
            self.text = ort.InferenceSession(str(text_onnx), so, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types
            raise ClipLabelError(f"cannot load the CLIP encoders: {e}") from e
        self.tokenizer = ClipTokenizer(vocab)
        ii, ti = self.image.get_inputs()[0], self.text.get_inputs()[0]
        if len(ii.shape) != 4:
            raise ClipLabelError(f"{image_onnx}: image encoder input must be [N, 3, S, S], got {ii.shape}")
        self.size = _fixed(ii.shape[2], 224)
        self.context = _fixed(ti.shape[1], 77) if len(ti.shape) == 2 else 77
        self.text_dtype = np.int32 if "int32" in ti.type else np.int64

    def encode_text(self, texts) -> np.ndarray:
        ids = self.tokenizer.tokenize(list(texts), self.context).astype(self.text_dtype)
        name = self.text.get_inputs()[0].name
        return np.asarray(self.text.run(None, {name: ids})[0], np.float32)

    def encode_images(self, x: np.ndarray) -> np.ndarray:
        name = self.image.get_inputs()[0].name
        return np.asarray(self.image.run(None, {name: x})[0], np.float32)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def class_embeddings(clip: ClipOnnx, prompts: Prompts) -> np.ndarray:
    """[K, D]: per class the normalised mean of its prompts' normalised text embeddings."""
    rows = []
    for c in prompts.classes:
        e = _unit(clip.encode_text(c.prompts))
        rows.append(_unit(e.mean(axis=0)))
    return np.stack(rows)


def zero_shot(clip: ClipOnnx, text_emb: np.ndarray, x: np.ndarray, scale: float) -> np.ndarray:
    """Class probabilities [N, K] of preprocessed patches x [N, 3, S, S]."""
    logits = scale * _unit(clip.encode_images(x)) @ text_emb.T
    z = logits - logits.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def label_images(clip: ClipOnnx, prompts: Prompts, image_labels: dict[str, str], images_dir: Path,
                 unmatched: str = "drop", log=print) -> list[dict]:
    """Every grid cell of every listed photo: its CLIP class, probability and patch label."""
    from PIL import Image

    text_emb = class_embeddings(clip, prompts)
    out = []
    for name in sorted(image_labels):
        path = Path(images_dir) / name
        try:
            with Image.open(path) as im:
                im.load()
                photo = im.convert("RGB")
        except OSError as e:
            raise ClipLabelError(f"{path}: cannot read image `{name}` of the image labels: {e}") from e
        cells = cell_boxes(photo.height, photo.width)
        x = np.stack([clip_preprocess(photo.crop(box), clip.size) for _, _, box in cells])
        probs = zero_shot(clip, text_emb, x, prompts.logit_scale)
        for (r, c, _), p in zip(cells, probs):
            k = int(p.argmax())
            cls = prompts.classes[k]
            match = cls.role if p[k] >= prompts.min_prob and cls.role != "other" else None
            out.append({"image": name, "row": r, "col": c, "image_label": image_labels[name],
                        "clip_class": cls.name, "clip_prob": float(p[k]), "match": match,
                        "label": patch_label(image_labels[name], match, unmatched)})
        log(f"{name} ({image_labels[name]}): " + " ".join(
            f"{k}={sum(1 for d in out if d['image'] == name and d['label'] == k)}"
            for k in ("no_deploy", "coral", "deploy", None)))
    return out


def write_details(path: Path, cells: list[dict]) -> None:
    cols = ["image", "row", "col", "image_label", "clip_class", "clip_prob", "label"]
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(cols)
        for d in cells:
            w.writerow([d["image"], d["row"], d["col"], d["image_label"], d["clip_class"],
                        f"{d['clip_prob']:.4f}", d["label"] or ""])


def run_label_clip(a, log=print) -> dict:
    from .patch_labels import moorea_image_labels, read_image_labels, write_image_labels, write_patch_labels

    out = Path(a.out)
    if a.image_labels:
        image_labels = read_image_labels(Path(a.image_labels))
        src = a.image_labels
    else:
        image_labels = moorea_image_labels(Path(a.data), a.frame_alpha)
        src = f"derived from the Moorea points (deploy / all > {a.frame_alpha})"
        write_image_labels(out.with_name(out.stem + ".image-labels.csv"), image_labels)
    if a.images:
        images_dir = Path(a.images)
    else:
        images_dir = Path(a.data) / "moorea-mcr-lter" / "images"
    vocab = Path(a.vocab) if a.vocab else None
    if vocab is None:
        from .clip_tokenizer import find_vocab

        vocab = find_vocab()
        if vocab is None:
            raise ClipLabelError("no --vocab given and no clip-anytorch / open-clip-torch package holds "
                                 "bpe_simple_vocab_16e6.txt.gz")
    prompts = load_prompts(Path(a.prompts) if a.prompts else DEFAULT_PROMPTS)
    clip = ClipOnnx(Path(a.image_encoder), Path(a.text_encoder), vocab, a.threads)
    log(f"image labels: {src}: {len(image_labels)} photos")
    cells = label_images(clip, prompts, image_labels, images_dir, a.unmatched, log)
    n = write_patch_labels(out, [(d["image"], d["row"], d["col"], d["label"]) for d in cells if d["label"]])
    write_details(out.with_name(out.stem + ".details.csv"), cells)
    summary = {"scheme": "clip-pseudo", "image_labels": src, "photos": len(image_labels), "cells": len(cells),
               "labelled": n, "unlabelled": len(cells) - n, "unmatched": a.unmatched,
               "counts": {k: sum(1 for d in cells if d["label"] == k) for k in ("no_deploy", "coral", "deploy")},
               "image_encoder": str(a.image_encoder), "text_encoder": str(a.text_encoder), "vocab": str(vocab),
               "prompts": [{"name": c.name, "role": c.role, "prompts": list(c.prompts)} for c in prompts.classes],
               "logit_scale": prompts.logit_scale, "min_prob": prompts.min_prob}
    out.with_name(out.stem + ".summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    log(f"wrote {n} patch labels ({len(cells) - n} cells unlabelled) to {out}")
    return summary

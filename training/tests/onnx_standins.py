"""Stand-ins for the weights a programme brings, built here with the `onnx` helper API: a
tiny random-weight conv backbone (features per patch), a CLIP encoder pair whose outputs the
test controls, a tiny BPE vocabulary, and the `rgs validate` run of a profile copy."""

from __future__ import annotations

import gzip
import hashlib
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

ROOT = Path(__file__).resolve().parents[2]


def _save(model, path: Path) -> Path:
    model.ir_version = 8  # what opset 17 came with; onnx writes a newer one than ONNX Runtime reads
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def tiny_backbone(path: Path, features: int = 16, size=256, opset: int = 17, seed: int = 0) -> Path:
    """float [N,3,size,size] -> Conv 4x4/4 (8) - Relu - Conv 4x4/4 (features) - Relu - GAP ->
    [N, features, 1, 1] (the head flattens it); random weights."""
    rng = np.random.default_rng(seed)
    w1 = rng.normal(0, 0.3, (8, 3, 4, 4)).astype(np.float32)
    w2 = rng.normal(0, 0.2, (features, 8, 4, 4)).astype(np.float32)
    nodes = [
        helper.make_node("Conv", ["input", "w1"], ["c1"], kernel_shape=[4, 4], strides=[4, 4]),
        helper.make_node("Relu", ["c1"], ["r1"]),
        helper.make_node("Conv", ["r1", "w2"], ["c2"], kernel_shape=[4, 4], strides=[4, 4]),
        helper.make_node("Relu", ["c2"], ["r2"]),
        helper.make_node("GlobalAveragePool", ["r2"], ["features"]),
    ]
    g = helper.make_graph(
        nodes, "tiny-backbone",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, ["N", 3, size, size])],
        [helper.make_tensor_value_info("features", TensorProto.FLOAT, ["N", features, 1, 1])],
        [numpy_helper.from_array(w1, "w1"), numpy_helper.from_array(w2, "w2")],
    )
    return _save(helper.make_model(g, opset_imports=[helper.make_opsetid("", opset)]), path)


def clip_image_encoder(path: Path, proj: np.ndarray, bias: np.ndarray, size: int = 224) -> Path:
    """float [N,3,size,size] -> per-channel mean [N,3] @ proj [3,D] + bias [D]: a patch's
    embedding is set by its mean colour (after CLIP normalisation)."""
    nodes = [
        helper.make_node("ReduceMean", ["pixel_values"], ["m"], axes=[2, 3], keepdims=0),
        helper.make_node("MatMul", ["m", "proj"], ["e"]),
        helper.make_node("Add", ["e", "bias"], ["image_embeds"]),
    ]
    d = proj.shape[1]
    g = helper.make_graph(
        nodes, "clip-image-standin",
        [helper.make_tensor_value_info("pixel_values", TensorProto.FLOAT, ["N", 3, size, size])],
        [helper.make_tensor_value_info("image_embeds", TensorProto.FLOAT, ["N", d])],
        [numpy_helper.from_array(proj.astype(np.float32), "proj"), numpy_helper.from_array(bias.astype(np.float32), "bias")],
    )
    return _save(helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)]), path)


def clip_text_encoder(path: Path, table: np.ndarray, context: int = 77) -> Path:
    """int64 [N, context] token ids -> sum of table[id] over the sequence [N, D]: a prompt's
    embedding is set by which tokens it holds."""
    nodes = [
        helper.make_node("Gather", ["table", "input_ids"], ["g"], axis=0),
        helper.make_node("ReduceSum", ["g", "axes"], ["text_embeds"], keepdims=0),
    ]
    g = helper.make_graph(
        nodes, "clip-text-standin",
        [helper.make_tensor_value_info("input_ids", TensorProto.INT64, ["N", context])],
        [helper.make_tensor_value_info("text_embeds", TensorProto.FLOAT, ["N", table.shape[1]])],
        [numpy_helper.from_array(table.astype(np.float32), "table"),
         numpy_helper.from_array(np.array([1], np.int64), "axes")],
    )
    return _save(helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)]), path)


def tiny_vocab(path: Path, words) -> Path:
    """A CLIP-format vocabulary (header line, then merges) whose merges spell each word out
    left to right, so that every word is one token (`word</w>`)."""
    merges, seen = [], set()
    for w in words:
        syms = list(w[:-1]) + [w[-1] + "</w>"]
        cur = syms[0]
        for s in syms[1:]:
            if (cur, s) not in seen:
                seen.add((cur, s))
                merges.append(f"{cur} {s}")
            cur = cur + s
    with gzip.open(path, "wt", encoding="utf-8") as f:
        f.write("#version: 0.2 (tiny test vocabulary)\n" + "\n".join(merges) + "\n")
    return path


def rgs_binary() -> Path | None:
    p = Path(os.environ.get("RGS_BIN", ROOT / "target" / "debug" / "rgs"))
    return p if p.is_file() else None


def ort_dylib() -> Path | None:
    p = Path(os.environ.get("ORT_DYLIB_PATH", ROOT / ".tools" / "onnxruntime" / "lib" / "libonnxruntime.so"))
    return p if p.is_file() else None


def validate_with_profile(profile_name: str, model: Path, tmp: Path, backbone: str, frame: Path):
    """Copies profiles/<profile_name> into tmp with every relative path made absolute, the
    model path and sha256 pointed at `model`, the backbone named as the model names it, the
    camera folder holding one frame; runs the real `rgs validate` on it."""
    src = (ROOT / "profiles" / profile_name).read_text()
    txt = src.replace("../", str(ROOT) + "/")
    sha = hashlib.sha256(model.read_bytes()).hexdigest()
    txt, n1 = re.subn(r"(\n  model:\n    path: )[^\n]+\n    sha256: \"[0-9a-f]{64}\"",
                      lambda m: f"{m.group(1)}{model}\n    sha256: \"{sha}\"", txt)
    txt, n2 = re.subn(r"\n  backbone: [^\n]+", f"\n  backbone: {{other: {backbone}}}", txt)
    frames = tmp / "frames"
    frames.mkdir(exist_ok=True)
    shutil.copy(frame, frames / frame.name)
    txt, n3 = re.subn(r"source: \{ folder: [^}]+\}", f"source: {{ folder: {frames} }}", txt)
    txt = txt.replace(str(ROOT) + "/out/", str(tmp) + "/out/")
    assert (n1, n2, n3) == (1, 1, 1), f"profiles/{profile_name} changed shape: {(n1, n2, n3)}"
    prof = tmp / profile_name
    prof.write_text(txt)
    env = dict(os.environ)
    dylib = ort_dylib()
    if dylib:
        env["ORT_DYLIB_PATH"] = str(dylib)
    return subprocess.run([str(rgs_binary()), "validate", str(prof)], capture_output=True, text=True,
                          env=env, timeout=120), prof

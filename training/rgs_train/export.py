"""ONNX export (opset 17, dynamic batch, `rgs.*` metadata), the PyTorch/ONNX Runtime
equality check, int8 quantisation with ONNX Runtime's tools, and ONNX Runtime inference."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from . import INPUT_SIZE
from .onnx_meta import check_model, get_metadata, set_metadata

OPSET = 17
INPUT_NAME = "input"
OUTPUT_NAME = "logits"


def export_onnx(model, path: Path, metadata: dict[str, str], opset: int = OPSET) -> None:
    """Exports with the TorchScript-based exporter (opset 17, batch axis dynamic), then
    writes the metadata and checks the contract."""
    import onnx
    import torch

    model.eval()
    dummy = torch.zeros(2, 3, INPUT_SIZE, INPUT_SIZE)
    torch.onnx.export(
        model, (dummy,), str(path), opset_version=opset, input_names=[INPUT_NAME],
        output_names=[OUTPUT_NAME], dynamic_axes={INPUT_NAME: {0: "N"}, OUTPUT_NAME: {0: "N"}},
        dynamo=False, do_constant_folding=True,
    )
    m = onnx.load(str(path))
    set_metadata(m, metadata)
    onnx.save(m, str(path))
    check_model(path)


def session(path: Path, threads: int = 2):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def run_onnx(sess, x: np.ndarray, batch: int = 28) -> np.ndarray:
    name = sess.get_inputs()[0].name
    out = [sess.run(None, {name: x[i : i + batch]})[0] for i in range(0, len(x), batch)]
    return np.concatenate(out) if out else np.zeros((0, 3), np.float32)


def max_abs_diff_vs_torch(model, path: Path, x: np.ndarray) -> float:
    import torch

    model.eval()
    with torch.no_grad():
        ref = model(torch.from_numpy(x)).numpy()
    got = run_onnx(session(path), x, batch=len(x))
    return float(np.abs(ref - got).max())


class _Calib:
    def __init__(self, x: np.ndarray, name: str, batch: int = 8):
        self.batches = [x[i : i + batch] for i in range(0, len(x), batch)]
        self.name = name

    def get_next(self):
        return {self.name: self.batches.pop(0)} if self.batches else None


def quantize_int8(fp32: Path, int8: Path, calib_x: np.ndarray) -> None:
    """Static int8 quantisation (QDQ, per-channel weights, calibrated on training patches)
    with `onnxruntime.quantization`; copies the `rgs.*` metadata.

    Weights use the reduced 7-bit range: x86 CPUs without VNNI (AVX2 only) multiply u8 x s8
    with a 16-bit intermediate that saturates on full-range weights, so a full-range model
    gives different outputs on such a CPU than on one with VNNI (seen here: the committed
    MobileNetV3-small lost 11 points of macro F1 in int8 on an AMD EPYC and none on a Xeon
    with VNNI). The reduced range is ONNX Runtime's remedy (`rgs.int8=qdq-s8-reduced-range`
    records it)."""
    import onnx
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    pre = int8.with_suffix(".pre.onnx")
    quant_pre_process(str(fp32), str(pre))
    try:
        quantize_static(
            str(pre), str(int8), _Calib(calib_x, INPUT_NAME), quant_format=QuantFormat.QDQ,
            per_channel=True, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
            calibrate_method=CalibrationMethod.MinMax, reduce_range=True,
        )
    finally:
        pre.unlink(missing_ok=True)
    md = get_metadata(onnx.load(str(fp32)))
    m = onnx.load(str(int8))
    set_metadata(m, {**{k: v for k, v in md.items() if k.startswith("rgs.")}, "rgs.int8": "qdq-s8-reduced-range"})
    onnx.save(m, str(int8))
    check_model(int8)


def time_batch(path: Path, x28: np.ndarray, repeats: int = 30, threads: int = 2) -> dict:
    """Median / p90 seconds per batch of 28 patches through ONNX Runtime (CPU EP)."""
    sess = session(path, threads)
    name = sess.get_inputs()[0].name
    for _ in range(3):
        sess.run(None, {name: x28})
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        sess.run(None, {name: x28})
        ts.append(time.perf_counter() - t)
    return {"median_s": float(np.median(ts)), "p90_s": float(np.percentile(ts, 90)), "repeats": repeats,
            "threads": threads, "batch": int(len(x28))}

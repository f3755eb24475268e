"""`rgs-train patch --backbone-onnx FEATURES.onnx`: the torch-free patch classifier.

A frozen backbone given as ONNX (one float input [N, 3, H, W] with a dynamic N, one output of a
feature vector per patch, [N, F] or [N, F, 1, 1]); features computed with ONNX Runtime on the
patches exactly as the runtime feeds the model (PIL bicubic to 256 x 256, ImageNet mean/std);
the paper's head Linear(F, 512)-ReLU-Dropout(0.15)-Linear(512, 3) trained in numpy with the
multi-class focal loss (w_k = 1 - |C_k|/N, gamma = 2, `focal.py`), weighted oversampling,
AdamW with a cosine schedule, the best validation epoch kept; the head (with the feature
standardisation folded into its first layer) spliced into the backbone's graph as
Flatten-Gemm-Relu-Gemm, so the written model meets the model contract (`onnx_meta.check_model`:
opset >= 17, dynamic batch, 256 x 256 input, `rgs.*` metadata). A backbone with a fixed input
other than 256 x 256 gets a bilinear Resize in front; one below opset 17 is converted.

The run (labels, splits, the card) is `onnx_train.py`; `onnx_parent.py` takes a parent model's
own head and trunk for `rgs-train patch --finetune`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import CLASSES, INPUT_SIZE
from .dataset import normalize
from .focal import class_weights, focal_loss, softmax
from .metrics import report

HIDDEN = 512
DROPOUT = 0.15
GAMMA = 2.0


class OnnxHeadError(ValueError):
    """A backbone that does not fit, or labels that cannot train a model."""


# ---------------------------------------------------------------- backbone and features


def prepare_backbone(path: Path, model=None):
    """The backbone as an onnx ModelProto taking [N, 3, 256, 256], and its feature output name
    (`model`: the backbone already loaded, e.g. a parent's trunk; `path` then only names it)."""
    import onnx
    from onnx import helper

    m = onnx.load(str(path)) if model is None else model
    opset = max((o.version for o in m.opset_import if o.domain in ("", "ai.onnx")), default=0)
    if opset < 17:
        from onnx import version_converter

        m = version_converter.convert_version(m, 17)
    inits = {i.name for i in m.graph.initializer}
    inputs = [i for i in m.graph.input if i.name not in inits]
    if len(inputs) != 1:
        raise OnnxHeadError(f"{path}: a backbone has one input, this one has {len(inputs)}")
    inp = inputs[0]
    dims = inp.type.tensor_type.shape.dim
    if len(dims) != 4 or inp.type.tensor_type.elem_type != onnx.TensorProto.FLOAT:
        raise OnnxHeadError(f"{path}: input `{inp.name}` must be float [N, 3, H, W]")
    if dims[0].dim_value or not dims[0].dim_param:
        raise OnnxHeadError(f"{path}: input `{inp.name}` needs a dynamic batch dimension (a dim_param)")
    if dims[1].dim_value not in (0, 3):
        raise OnnxHeadError(f"{path}: input `{inp.name}` has {dims[1].dim_value} channels, not 3")
    g = m.graph
    if not g.output:
        raise OnnxHeadError(f"{path}: no output")
    feat = g.output[0].name
    dims[1].dim_value = 3
    hw = [d.dim_value for d in dims[2:]]
    if all(v == 0 for v in hw):
        for d in dims[2:]:
            d.ClearField("dim_param")
            d.dim_value = INPUT_SIZE
    elif hw != [INPUT_SIZE, INPUT_SIZE]:
        if 0 in hw:
            raise OnnxHeadError(f"{path}: input `{inp.name}` has one fixed and one dynamic spatial dimension")
        # the contract's 256 x 256 input, resized to what the backbone takes
        inner = inp.name + "_resized"
        for n in g.node:
            for k, v in enumerate(n.input):
                if v == inp.name:
                    n.input[k] = inner
        scales = helper.make_tensor("rgs_resize_scales", onnx.TensorProto.FLOAT, [4],
                                    [1.0, 1.0, hw[0] / INPUT_SIZE, hw[1] / INPUT_SIZE])
        g.initializer.append(scales)
        g.node.insert(0, helper.make_node("Resize", [inp.name, "", "rgs_resize_scales"], [inner],
                                          name="rgs_resize", mode="linear"))
        dims[2].dim_value, dims[3].dim_value = INPUT_SIZE, INPUT_SIZE
    return m, feat


def session(model, threads: int = 2):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    data = model if isinstance(model, (bytes, str)) else model.SerializeToString()
    return ort.InferenceSession(data, so, providers=["CPUExecutionProvider"])


def features(sess, x_uint8: np.ndarray, batch: int = 28) -> np.ndarray:
    name = sess.get_inputs()[0].name
    out = []
    for i in range(0, len(x_uint8), batch):
        f = np.asarray(sess.run([sess.get_outputs()[0].name], {name: normalize(x_uint8[i : i + batch])})[0])
        out.append(f.reshape(len(f), -1).astype(np.float32))
    if not out:
        raise OnnxHeadError("no patches to compute features of")
    return np.concatenate(out)


# ---------------------------------------------------------------- the head in numpy


def init_head(n_in: int, rng) -> dict:
    """PyTorch's nn.Linear initialisation: U(-1/sqrt(fan_in), 1/sqrt(fan_in))."""
    b1, b2 = 1 / np.sqrt(n_in), 1 / np.sqrt(HIDDEN)
    return {"w1": rng.uniform(-b1, b1, (n_in, HIDDEN)), "b1": rng.uniform(-b1, b1, HIDDEN),
            "w2": rng.uniform(-b2, b2, (HIDDEN, len(CLASSES))), "b2": rng.uniform(-b2, b2, len(CLASSES))}


def head_logits(p: dict, x: np.ndarray) -> np.ndarray:
    return np.maximum(x @ p["w1"] + p["b1"], 0.0) @ p["w2"] + p["b2"]


def focal_grad(logits: np.ndarray, y: np.ndarray, w: np.ndarray, gamma: float = GAMMA):
    """Mean focal loss of a batch and its gradient with respect to the logits."""
    s = softmax(logits.astype(np.float64))
    n = len(y)
    p = np.clip(s[np.arange(n), y], 1e-12, 1.0)
    logp = np.log(p)
    wt = w[y]
    loss = float(np.mean(-wt * (1 - p) ** gamma * logp))
    # d/dz_j [-w (1-p)^g log p] = -w [(1-p)^g - g (1-p)^(g-1) p log p] (delta_tj - s_j)
    coef = -wt * ((1 - p) ** gamma - gamma * (1 - p) ** (gamma - 1) * p * logp)
    onehot = np.zeros_like(s)
    onehot[np.arange(n), y] = 1.0
    return loss, (coef[:, None] * (onehot - s)) / n


def head_step(p: dict, x: np.ndarray, y: np.ndarray, w: np.ndarray, rng, dropout: float = DROPOUT):
    """Loss and gradients of one batch, dropout (inverted, as torch) on the hidden layer."""
    pre = x @ p["w1"] + p["b1"]
    h = np.maximum(pre, 0.0)
    keep = (rng.random(h.shape) >= dropout) / (1.0 - dropout) if dropout > 0 else 1.0
    hd = h * keep
    z = hd @ p["w2"] + p["b2"]
    loss, gz = focal_grad(z, y, w)
    g = {"w2": hd.T @ gz, "b2": gz.sum(0)}
    gh = (gz @ p["w2"].T) * keep * (pre > 0)
    g["w1"] = x.T @ gh
    g["b1"] = gh.sum(0)
    return loss, g


def fit_head(xtr, ytr, xva, yva, epochs=30, epoch_size=2048, batch_size=64, lr=1e-3, weight_decay=1e-4,
             seed=0, log=print, init: dict | None = None) -> tuple[dict, list]:
    """AdamW (cosine schedule) on weighted-oversampled batches; the best validation epoch
    (macro F1, then lower loss) kept; with no validation set, the last epoch.

    `init`: the head to start from (a parent's, `onnx_parent.py`) instead of a fresh one; it
    is then epoch 0 of the history, a candidate like any epoch (so fine-tuning that does not
    beat the parent on the validation photos keeps the parent's head), and 0 epochs return it."""
    rng = np.random.default_rng(seed)
    counts = np.bincount(ytr, minlength=len(CLASSES))
    w = class_weights(counts)
    present = counts > 0
    sample_w = np.where(present[ytr], 1.0 / np.maximum(counts[ytr], 1), 0.0)
    sample_w /= sample_w.sum()
    p = init_head(xtr.shape[1], rng) if init is None else {k: np.asarray(v, np.float64).copy() for k, v in init.items()}
    m = {k: np.zeros_like(v) for k, v in p.items()}
    v = {k: np.zeros_like(val) for k, val in p.items()}
    steps = max(1, epoch_size // batch_size)
    total, t = epochs * steps, 0
    best, best_key, hist = None, None, []
    b1, b2, eps = 0.9, 0.999, 1e-8

    def score(ep, rec):
        if not len(yva):
            return (ep,)
        zva = head_logits(p, xva)
        rec["val_loss"] = focal_loss(zva, yva, w, GAMMA, "mean")
        rec["val_macro_f1"] = report(yva, zva.argmax(1))["macro_f1"]
        return (rec["val_macro_f1"], -rec["val_loss"])

    if init is not None:
        rec = {"epoch": 0, "train_loss": float(focal_loss(head_logits(p, xtr), ytr, w, GAMMA, "mean"))}
        best_key, best = score(0, rec), {k: val.copy() for k, val in p.items()}
        hist.append(rec)
        log("epoch 0 (the parent's head): " + ", ".join(f"{k} {val:.4f}" for k, val in rec.items() if k != "epoch"))
    for ep in range(epochs):
        losses = []
        for _ in range(steps):
            idx = rng.choice(len(ytr), size=batch_size, p=sample_w)
            loss, g = head_step(p, xtr[idx], ytr[idx], w, rng)
            losses.append(loss)
            t += 1
            lr_t = lr * 0.5 * (1 + np.cos(np.pi * (t - 1) / total))
            for k in p:
                m[k] = b1 * m[k] + (1 - b1) * g[k]
                v[k] = b2 * v[k] + (1 - b2) * g[k] ** 2
                mh, vh = m[k] / (1 - b1**t), v[k] / (1 - b2**t)
                p[k] -= lr_t * (mh / (np.sqrt(vh) + eps) + weight_decay * p[k])
        rec = {"epoch": ep + 1, "train_loss": float(np.mean(losses))}
        key = score(ep + 1, rec)
        hist.append(rec)
        if best_key is None or key > best_key:
            best_key, best = key, {k: val.copy() for k, val in p.items()}
        log(f"epoch {ep + 1}/{epochs}: " + ", ".join(f"{k} {val:.4f}" for k, val in rec.items() if k != "epoch"))
    return best, hist


def feature_scale(feats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std of the training features, with a std of 1 where a feature is (nearly)
    constant on them.

    A feature constant on the training patches (a ReLU6 channel that never fires on them) has
    std 0; a floor such as 1e-6 multiplies it by a million wherever it does fire on another
    photo, which breaks generalisation and, folded into the float32 Gemm of the spliced graph,
    its equality with the numpy head (hidden values of 1e4 and more, float32 rounding above
    1e-3). Such a feature is left unscaled instead."""
    mean = feats.mean(0).astype(np.float64)
    std = feats.std(0).astype(np.float64)
    return mean, np.where(std < 1e-3, 1.0, std)


# ---------------------------------------------------------------- splicing


def splice_head(backbone, feat_name: str, head: dict, mean: np.ndarray, std: np.ndarray, metadata: dict):
    """backbone + Flatten-Gemm-Relu-Gemm -> `logits` [N, 3]; standardisation folded into Gemm 1."""
    import onnx
    from onnx import helper, numpy_helper

    from .onnx_meta import set_metadata

    m = onnx.ModelProto()
    m.CopyFrom(backbone)
    g = m.graph
    w1 = head["w1"] / std[:, None]
    b1 = head["b1"] - (mean / std) @ head["w1"]
    for name, arr in (("rgs_head_w1", w1), ("rgs_head_b1", b1), ("rgs_head_w2", head["w2"]), ("rgs_head_b2", head["b2"])):
        g.initializer.append(numpy_helper.from_array(np.asarray(arr, np.float32), name))
    g.node.extend([
        helper.make_node("Flatten", [feat_name], ["rgs_head_flat"], name="rgs_head_flatten", axis=1),
        helper.make_node("Gemm", ["rgs_head_flat", "rgs_head_w1", "rgs_head_b1"], ["rgs_head_hidden"], name="rgs_head_fc1"),
        helper.make_node("Relu", ["rgs_head_hidden"], ["rgs_head_relu"], name="rgs_head_relu"),
        helper.make_node("Gemm", ["rgs_head_relu", "rgs_head_w2", "rgs_head_b2"], ["logits"], name="rgs_head_fc2"),
    ])
    inits = {i.name for i in g.initializer}
    batch = next(i for i in g.input if i.name not in inits).type.tensor_type.shape.dim[0].dim_param
    del g.output[:]
    g.output.append(helper.make_tensor_value_info("logits", onnx.TensorProto.FLOAT, [batch, len(CLASSES)]))
    set_metadata(m, metadata)
    return m



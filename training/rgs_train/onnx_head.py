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

Labels: the labelled photos of `sources.py` (`--labels image,row,col,label` from `rgs-train
label clip|vlm`, `--image-labels`, `--points` with `--map`, or by default the Moorea grid cells
labelled by the expert points), photos split photo-grouped and seeded like
`dataset.split_images`. Held-out photos are scored against the labels trained from and, for
`--labels` / `--image-labels` where the Moorea points cover them, against the expert grid
cells. The model card `<name>.md` (`card_data.write_onnx_head_card`) is written from the run.
"""

from __future__ import annotations

import hashlib
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from . import CLASSES, INPUT_SIZE
from .dataset import Sample, load_patches, normalize, split_images
from .focal import class_weights, focal_loss, softmax
from .metrics import report

HIDDEN = 512
DROPOUT = 0.15
GAMMA = 2.0


class OnnxHeadError(ValueError):
    """A backbone that does not fit, or labels that cannot train a model."""


# ---------------------------------------------------------------- backbone and features


def prepare_backbone(path: Path):
    """The backbone as an onnx ModelProto taking [N, 3, 256, 256], and its feature output name."""
    import onnx
    from onnx import helper

    m = onnx.load(str(path))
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
             seed=0, log=print) -> tuple[dict, list]:
    """AdamW (cosine schedule) on weighted-oversampled batches; the best validation epoch
    (macro F1, then lower loss) kept; with no validation set, the last epoch."""
    rng = np.random.default_rng(seed)
    counts = np.bincount(ytr, minlength=len(CLASSES))
    w = class_weights(counts)
    present = counts > 0
    sample_w = np.where(present[ytr], 1.0 / np.maximum(counts[ytr], 1), 0.0)
    sample_w /= sample_w.sum()
    p = init_head(xtr.shape[1], rng)
    m = {k: np.zeros_like(v) for k, v in p.items()}
    v = {k: np.zeros_like(val) for k, val in p.items()}
    steps = max(1, epoch_size // batch_size)
    total, t = epochs * steps, 0
    best, best_key, hist = None, None, []
    b1, b2, eps = 0.9, 0.999, 1e-8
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
        if len(yva):
            zva = head_logits(p, xva)
            rec["val_loss"] = focal_loss(zva, yva, w, GAMMA, "mean")
            rec["val_macro_f1"] = report(yva, zva.argmax(1))["macro_f1"]
            key = (rec["val_macro_f1"], -rec["val_loss"])
        else:
            key = (ep,)
        hist.append(rec)
        if best_key is None or key > best_key:
            best_key, best = key, {k: val.copy() for k, val in p.items()}
        log(f"epoch {ep + 1}/{epochs}: " + ", ".join(f"{k} {val:.4f}" for k, val in rec.items() if k != "epoch"))
    return best, hist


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


# ---------------------------------------------------------------- the run


def expert_cells(data_root: Path, names: list[str]) -> list[Sample]:
    """The Moorea grid cells of these photos labelled by the expert points ([] without the data)."""
    from .dataset import DataError, load_moorea, moorea_samples

    try:
        images = load_moorea(data_root)
    except DataError:
        return []
    known = {im.name for im in images}
    return moorea_samples(images, [n for n in names if n in known], kinds=("cell",))


def run_patch_onnx(a, log=print) -> dict:
    import onnx

    from .onnx_meta import check_model, rgs_metadata

    from .dataset import class_counts
    from .sources import load_source

    t0 = time.time()
    data_root = Path(a.data)
    labelled = load_source(a)
    if labelled.report is not None:
        log(labelled.report.format())
    log(labelled.summary())
    scheme = a.labeling_scheme or "human-patch"
    samples = labelled.samples(labelled.names, kinds=("cell",))
    if labelled.kind in ("patch-labels", "image-labels"):
        samples = [Sample("labels", s.path, s.box, s.label, s.image, s.row, s.col) for s in samples]
    names = sorted({s.image for s in samples})
    split = split_images(names, a.val_images, a.test_images, a.seed)
    by = {k: [s for s in samples if s.image in set(v)] for k, v in split.items()}
    ytr_names = [s.label for s in by["train"]]
    if len(set(ytr_names)) < 2:
        raise OnnxHeadError(f"the training photos give {len(ytr_names)} labels of {len(set(ytr_names))} class(es): "
                            "a classifier needs at least two")
    backbone, feat = prepare_backbone(Path(a.backbone_onnx))
    sess = session(backbone, a.threads)
    feats, ys = {}, {}
    for k in ("train", "val", "test"):
        if by[k]:
            x, y = load_patches(by[k])
            feats[k], ys[k] = features(sess, x), y
        else:
            feats[k], ys[k] = np.zeros((0, 1), np.float32), np.zeros(0, np.int64)
        log(f"{k}: {len(split[k])} photos, {len(ys[k])} cells "
            + str({c: int((ys[k] == i).sum()) for i, c in enumerate(CLASSES)}))
    nf = feats["train"].shape[1]
    mean = feats["train"].mean(0).astype(np.float64)
    std = feats["train"].std(0).astype(np.float64) + 1e-6
    st = {k: (f - mean) / std if len(f) else np.zeros((0, nf)) for k, f in feats.items()}
    head, hist = fit_head(st["train"], ys["train"], st["val"], ys["val"], epochs=a.epochs, epoch_size=a.epoch_size,
                          batch_size=a.batch_size, lr=a.lr, weight_decay=a.weight_decay, seed=a.seed, log=log)
    bb_sha = hashlib.sha256(Path(a.backbone_onnx).read_bytes()).hexdigest()
    bb_name = a.backbone_name or Path(a.backbone_onnx).stem
    md = rgs_metadata(bb_name, level="patch", labeling_scheme=scheme,
                      extra={"rgs.trained_by": "rgs-train (numpy head on a frozen ONNX backbone)",
                             "rgs.backbone_onnx_sha256": bb_sha})
    model = splice_head(backbone, feat, head, mean, std, md)
    check_model(model)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{a.name}.onnx"
    onnx.save(model, str(path))
    # the spliced graph computes what the numpy head computed
    full = session(path.read_bytes(), a.threads)
    probe = by["test"] or by["val"] or by["train"]
    xp, _ = load_patches(probe[:16])
    got = full.run(None, {full.get_inputs()[0].name: normalize(xp)})[0]
    want = head_logits(head, (features(sess, xp) - mean) / std)
    diff = float(np.abs(got - want).max())
    if diff > 1e-3:
        raise OnnxHeadError(f"{path}: the spliced graph differs from the numpy head by {diff:.2e}")
    results = {}
    for k in ("val", "test"):
        if len(ys[k]):
            results[k] = {"labels": report(ys[k], head_logits(head, st[k]).argmax(1))}
    expert = expert_cells(data_root, split["test"]) if labelled.kind in ("patch-labels", "image-labels") else []
    if expert:
        xe, ye = load_patches(expert)
        pe = head_logits(head, (features(sess, xe) - mean) / std).argmax(1)
        results.setdefault("test", {})["expert_cells"] = report(ye, pe)
    for k, r in results.items():
        log(f"{k}: " + ", ".join(f"{src} macro F1 {v['macro_f1']:.4f} (n={v['n']})" for src, v in r.items()))
    run = {"name": a.name, "kind": "patch-onnx-head", "backbone_onnx": str(a.backbone_onnx),
           "backbone_onnx_sha256": bb_sha, "backbone": bb_name, "features": nf, "labeling_scheme": scheme,
           "labels": str(a.labels) if a.labels else ("Moorea expert grid cells" if labelled.kind == "moorea" else
                                                     labelled.record["name"]), "splits": split,
           "data": dict(labelled.record, coralnet=False, split_photos={k: len(v) for k, v in split.items()},
                        split_counts={k: class_counts(v) for k, v in by.items()}),
           "epochs": a.epochs, "epoch_size": a.epoch_size, "batch_size": a.batch_size, "lr": a.lr,
           "weight_decay": a.weight_decay, "seed": a.seed, "train": hist, "results": results,
           "max_abs_diff_graph_vs_numpy": diff, "seconds": time.time() - t0,
           "command": "rgs-train " + " ".join(shlex.quote(x) for x in sys.argv[1:])}
    (out / f"{a.name}.json").write_text(json.dumps(run, indent=1) + "\n")
    from .card_data import write_onnx_head_card

    write_onnx_head_card(out / f"{a.name}.md", run)
    log(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB, rgs.labeling_scheme={scheme}); "
        f"max |graph - numpy head| = {diff:.2e}; card {out / (a.name + '.md')}")
    return run

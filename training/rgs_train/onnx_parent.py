"""`rgs-train patch --finetune PARENT.onnx`: a shipped patch model continued on new labels.

The parent's head is found in its graph: the graph's one output is computed by
Gemm - Relu - Gemm (optionally behind a Flatten, as `rgs-train` exports the paper's head
Linear(F, H) - ReLU - Dropout - Linear(H, C); dropout is not in an exported graph). Its weights
become the numpy head of `onnx_head.py` (in the class order of the project, whatever order the
parent declares in `rgs.classes`); the graph without those three nodes is the frozen trunk,
whose output is the head's input, [N, F]. Trained for 0 epochs the written model computes the
parent's logits (`training/tests/test_onnx_finetune.py` checks it on real patches).

Standardisation: `onnx_head` trains on standardised features (x - mean) / std and folds it
into the first layer when it splices the head back. The parent's first layer (W1, b1), which
acts on raw features, is the same function on standardised ones as W1 * std, b1 + mean @ W1;
the fold undoes exactly that, so nothing but float rounding changes at 0 epochs.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import CLASSES
from .onnx_head import OnnxHeadError


@dataclass
class Parent:
    """A parent model split into its frozen trunk and its head (raw-feature space)."""

    path: Path
    sha256: str
    name: str
    trunk: object  # onnx.ModelProto: [N, 3, 256, 256] -> [N, F]
    feature: str
    head: dict  # w1 [F, H], b1 [H], w2 [H, 3], b2 [3], in CLASSES order
    metadata: dict = field(default_factory=dict)
    nodes: list = field(default_factory=list)  # names of the head's nodes in the parent

    @property
    def features(self) -> int:
        return int(self.head["w1"].shape[0])

    def standardised_head(self, mean: np.ndarray, std: np.ndarray) -> dict:
        """The same head acting on (x - mean) / std."""
        h = {k: np.asarray(v, np.float64).copy() for k, v in self.head.items()}
        h["b1"] = h["b1"] + mean @ h["w1"]
        h["w1"] = h["w1"] * std[:, None]
        return h


def _gemm(node, inits) -> tuple[np.ndarray, np.ndarray]:
    """A Gemm node with initialiser weights as y = x @ W + b (W [in, out])."""
    from onnx import helper, numpy_helper

    att = {a.name: helper.get_attribute_value(a) for a in node.attribute}
    if att.get("transA", 0):
        raise OnnxHeadError(f"Gemm `{node.name}` has transA=1: not a head layer")
    if len(node.input) < 2 or node.input[1] not in inits:
        raise OnnxHeadError(f"Gemm `{node.name}`: its weight is not a constant of the graph")
    w = numpy_helper.to_array(inits[node.input[1]]).astype(np.float64)
    if att.get("transB", 0):
        w = w.T
    w = w * float(att.get("alpha", 1.0))
    if len(node.input) > 2 and node.input[2]:
        if node.input[2] not in inits:
            raise OnnxHeadError(f"Gemm `{node.name}`: its bias is not a constant of the graph")
        b = numpy_helper.to_array(inits[node.input[2]]).astype(np.float64) * float(att.get("beta", 1.0))
        b = np.broadcast_to(b.reshape(-1), (w.shape[1],)).copy()
    else:
        b = np.zeros(w.shape[1])
    return w, b


def load_parent(path: Path) -> Parent:
    """The parent model's trunk and head, or an `OnnxHeadError` saying why it has none."""
    import onnx
    from onnx import helper

    from .onnx_meta import get_metadata

    if not path.is_file():
        raise OnnxHeadError(f"--finetune {path}: no such model file")
    data = path.read_bytes()
    try:
        m = onnx.load_from_string(data)
    except Exception as e:  # noqa: BLE001 - protobuf raises its own DecodeError
        raise OnnxHeadError(f"--finetune {path}: not an ONNX model ({e})") from e
    md = get_metadata(m)
    where = f"--finetune {path}"
    if md.get("rgs.level", "patch") != "patch":
        raise OnnxHeadError(f"{where}: rgs.level is `{md['rgs.level']}`: only a patch model can be fine-tuned here")
    if md.get("rgs.output", "logits") != "logits":
        raise OnnxHeadError(f"{where}: rgs.output is `{md['rgs.output']}`: the head must end in logits")
    g = m.graph
    if len(g.output) != 1:
        raise OnnxHeadError(f"{where}: {len(g.output)} outputs; a patch model has one")
    producer = {o: n for n in g.node for o in n.output}
    inits = {i.name: i for i in g.initializer}

    def node_of(name, op):
        n = producer.get(name)
        if n is None or n.op_type != op:
            got = "a graph input or constant" if n is None else f"{n.op_type} `{n.name}`"
            raise OnnxHeadError(f"{where}: `{name}` is computed by {got}, not the {op} of a head "
                                "Gemm - Relu - Gemm that --finetune continues")
        return n

    fc2 = node_of(g.output[0].name, "Gemm")
    relu = node_of(fc2.input[0], "Relu")
    fc1 = node_of(relu.input[0], "Gemm")
    w1, b1 = _gemm(fc1, inits)
    w2, b2 = _gemm(fc2, inits)
    if w2.shape != (w1.shape[1], len(CLASSES)):
        raise OnnxHeadError(f"{where}: head layers of shapes {w1.shape} and {w2.shape} do not give "
                            f"{len(CLASSES)} classes")
    order = md.get("rgs.classes", ",".join(CLASSES)).split(",")
    if sorted(order) != sorted(CLASSES):
        raise OnnxHeadError(f"{where}: rgs.classes `{md.get('rgs.classes')}` are not {', '.join(CLASSES)}")
    perm = [order.index(c) for c in CLASSES]
    head = {"w1": w1, "b1": b1, "w2": w2[:, perm], "b2": b2[perm]}
    feat = fc1.input[0]
    # everything but the head's three nodes, and the constants only they used
    drop = {id(fc1), id(relu), id(fc2)}
    keep = [n for n in g.node if id(n) not in drop]
    used = {i for n in keep for i in n.input}
    for n in (fc1, relu, fc2):
        for o in n.output:
            if o in used:
                raise OnnxHeadError(f"{where}: `{o}` of the head is used elsewhere in the graph")
    trunk = onnx.ModelProto()
    trunk.CopyFrom(m)
    tg = trunk.graph
    del tg.node[:]
    tg.node.extend(keep)
    kept_inits = [i for i in g.initializer if i.name in used]
    del tg.initializer[:]
    tg.initializer.extend(kept_inits)
    init_names = {i.name for i in kept_inits}
    real_inputs = [i for i in g.input if i.name not in inits]
    inputs = [i for i in g.input if i.name not in inits or i.name in init_names]
    del tg.input[:]
    tg.input.extend(inputs)
    if len(real_inputs) != 1:
        raise OnnxHeadError(f"{where}: {len(real_inputs)} inputs; a patch model has one")
    batch = real_inputs[0].type.tensor_type.shape.dim[0].dim_param or "N"
    del tg.output[:]
    tg.output.append(helper.make_tensor_value_info(feat, onnx.TensorProto.FLOAT, [batch, w1.shape[0]]))
    vi = [v for v in tg.value_info if v.name not in {fc1.output[0], relu.output[0], fc2.output[0]}]
    del tg.value_info[:]
    tg.value_info.extend(vi)
    return Parent(path=path, sha256=hashlib.sha256(data).hexdigest(), name=path.stem, trunk=trunk, feature=feat,
                  head=head, metadata=md, nodes=[fc1.name, relu.name, fc2.name])


def parent_train_photos(parent: Parent) -> list[str]:
    """The photos the parent trained on, from its results JSON beside it (`<stem>.json`)."""
    js = parent.path.with_suffix(".json")
    if not js.is_file():
        raise OnnxHeadError(f"--finetune-replay: {js} not found (the parent's results JSON names the photos it "
                            "trained on)")
    try:
        run = json.loads(js.read_text())
        names = list(run["splits"]["train"])
    except (ValueError, KeyError, TypeError) as e:
        raise OnnxHeadError(f"--finetune-replay: {js} has no `splits.train` list of photos") from e
    return names


def replay_sample(samples: list, n: int, seed: int) -> list:
    """n of the samples (all when fewer), drawn without replacement, seeded, in sample order
    (photos stay adjacent, so each is decoded once)."""
    if n >= len(samples):
        return list(samples)
    idx = np.sort(np.random.default_rng(seed).choice(len(samples), size=n, replace=False))
    return [samples[i] for i in idx]

#!/usr/bin/env python3
"""Generates the ONNX test models of rgs-infer with the `onnx` helper API (no torch, no download).

    gen_models.py OUT_DIR [NAME ...]

Writes `NAME.onnx` into OUT_DIR for each requested model (all when none is named):

- `mobilenetv3_small`: the torchvision MobileNetV3-small architecture with its real layer shapes
  (conv stem 3->16 stride 2 + hardswish, the 11 inverted residual blocks with squeeze-excitation
  and hardswish where torchvision has them, 96->576 last conv, global average pool) and the
  paper's head Linear(576,512)-ReLU-Dropout(0.15)-Linear(512,3); batch norm is folded into the
  convolutions (as an eval-mode export does) and dropout is the identity at inference. Seeded
  random weights (He init), 256x256 input, dynamic batch, logits out.
- `tiny`: a small conv net with the same contract (dynamic batch, 3 logits) at 32x32, for fast tests.
- `tiny_probs`: `tiny` ending in Softmax, `rgs.output=probabilities`.
- `tiny_fixed28`: `tiny` with a fixed batch of 28.
- `tiny_image`: `tiny` at image level.
- `tiny_wrong_meta`: `tiny` whose metadata contradicts its shapes and the usual profile
  (classes in another order, 4 names, level image, input 64x64, other mean/std, probabilities).
- `tiny_nometa`: `tiny` without any `rgs.*` metadata.
- `tiny_nan`: `tiny` whose output is NaN for every input.

Every model: opset 17, input `input` float32 [N,3,H,W], output `logits` (or `probabilities`) [N,3].
"""

import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17
CLASSES = "no_deploy,coral,deploy"
MEAN = "0.485,0.456,0.406"
STD = "0.229,0.224,0.225"


class Graph:
    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)
        self.nodes = []
        self.inits = []
        self.n = 0

    def name(self, prefix):
        self.n += 1
        return f"{prefix}_{self.n}"

    def const(self, arr, prefix="w"):
        nm = self.name(prefix)
        self.inits.append(numpy_helper.from_array(np.asarray(arr, dtype=np.float32), nm))
        return nm

    def node(self, op, inputs, **attrs):
        out = self.name(op.lower())
        self.nodes.append(helper.make_node(op, inputs, [out], name=out, **attrs))
        return out

    def conv(self, x, cin, cout, k, stride=1, groups=1, bias_scale=0.05):
        fan_in = (cin // groups) * k * k
        w = self.rng.normal(0.0, np.sqrt(2.0 / fan_in), size=(cout, cin // groups, k, k))
        b = self.rng.normal(0.0, bias_scale, size=(cout,))
        pad = (k - 1) // 2
        return self.node(
            "Conv",
            [x, self.const(w), self.const(b, "b")],
            kernel_shape=[k, k],
            strides=[stride, stride],
            pads=[pad, pad, pad, pad],
            group=groups,
        )

    def act(self, x, kind):
        if kind == "RE":
            return self.node("Relu", [x])
        if kind == "HS":
            return self.node("HardSwish", [x])
        return x

    def gemm(self, x, fin, fout, scale=None):
        std = np.sqrt(2.0 / fin) if scale is None else scale
        w = self.rng.normal(0.0, std, size=(fout, fin))
        b = np.zeros((fout,))
        wn, bn = self.const(w), self.const(b, "b")
        self.last_gemm = (wn, bn)
        return self.node("Gemm", [x, wn, bn], transB=1)


def make_divisible(v, divisor=8):
    new_v = max(divisor, int(v + divisor / 2) // divisor * divisor)
    if new_v < 0.9 * v:
        new_v += divisor
    return new_v


# torchvision mobilenet_v3_small: (in, kernel, expanded, out, use_se, activation, stride)
MBV3_SMALL = [
    (16, 3, 16, 16, True, "RE", 2),
    (16, 3, 72, 24, False, "RE", 2),
    (24, 3, 88, 24, False, "RE", 1),
    (24, 5, 96, 40, True, "HS", 2),
    (40, 5, 240, 40, True, "HS", 1),
    (40, 5, 240, 40, True, "HS", 1),
    (40, 5, 120, 48, True, "HS", 1),
    (48, 5, 144, 48, True, "HS", 1),
    (48, 5, 288, 96, True, "HS", 2),
    (96, 5, 576, 96, True, "HS", 1),
    (96, 5, 576, 96, True, "HS", 1),
]


def mobilenetv3_small_body(g, x):
    x = g.act(g.conv(x, 3, 16, 3, stride=2), "HS")
    for cin, k, exp, cout, se, act, stride in MBV3_SMALL:
        inp = x
        if exp != cin:
            x = g.act(g.conv(x, cin, exp, 1), act)
        x = g.act(g.conv(x, exp, exp, k, stride=stride, groups=exp), act)
        if se:
            sq = make_divisible(exp // 4, 8)
            s = g.node("GlobalAveragePool", [x])
            s = g.node("Relu", [g.conv(s, exp, sq, 1)])
            s = g.node("HardSigmoid", [g.conv(s, sq, exp, 1)], alpha=1.0 / 6.0, beta=0.5)
            x = g.node("Mul", [x, s])
        x = g.conv(x, exp, cout, 1)
        if stride == 1 and cin == cout:
            x = g.node("Add", [x, inp])
    x = g.act(g.conv(x, 96, 576, 1), "HS")
    x = g.node("Flatten", [g.node("GlobalAveragePool", [x])], axis=1)
    # the paper's head: Linear(576,512)-ReLU-Dropout(0.15)-Linear(512,3); dropout = identity at inference
    x = g.node("Relu", [g.gemm(x, 576, 512)])
    return g.gemm(x, 512, 3, scale=0.15)


def tiny_body(g, x):
    x = g.node("Relu", [g.conv(x, 3, 8, 3, stride=2)])
    x = g.node("Relu", [g.conv(x, 8, 16, 3, stride=2)])
    x = g.node("Flatten", [g.node("GlobalAveragePool", [x])], axis=1)
    return g.gemm(x, 16, 3, scale=1.0)


def build(name, body, size, batch="N", meta=None, probs=False, nan=False, seed=0):
    g = Graph(seed)
    logits = body(g, "input")
    out = logits
    if probs:
        out = g.node("Softmax", [logits], axis=1)
    if nan:
        out = g.node("Mul", [logits, g.const(np.array([np.nan], dtype=np.float32), "nan")])
    out_name = "probabilities" if probs else "logits"
    g.nodes.append(helper.make_node("Identity", [out], [out_name], name="output"))
    graph = helper.make_graph(
        g.nodes,
        name,
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, [batch, 3, size[0], size[1]])],
        [helper.make_tensor_value_info(out_name, TensorProto.FLOAT, [batch, 3])],
        initializer=g.inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="rgs-gen-models")
    model.ir_version = 8
    if meta is not None:
        helper.set_model_props(model, meta)
    calibrate(model, g, size)
    onnx.checker.check_model(model, full_check=True)
    return model


def calibrate(model, g, size):
    """Centres and scales the last layer on seeded synthetic inputs so that the random-weight
    model's classes all occur (a random net otherwise answers one class for every patch, which
    would make argmax agreement meaningless). Data-free: smooth seeded noise, no real images."""
    import onnxruntime as ort

    rng = np.random.default_rng(1234)
    low = rng.uniform(0.0, 1.0, size=(56, 3, 6, 6)).astype(np.float32)
    reps = (int(np.ceil(size[0] / 6)), int(np.ceil(size[1] / 6)))
    x = np.kron(low, np.ones((1, 1, reps[0], reps[1]), dtype=np.float32))[:, :, : size[0], : size[1]]
    x += rng.normal(0.0, 0.05, size=x.shape).astype(np.float32)
    mean = np.array([0.485, 0.456, 0.406], dtype=np.float32).reshape(1, 3, 1, 1)
    std = np.array([0.229, 0.224, 0.225], dtype=np.float32).reshape(1, 3, 1, 1)
    x = ((x - mean) / std).astype(np.float32)
    wname, bname = g.last_gemm
    inits = {t.name: t for t in model.graph.initializer}
    w = numpy_helper.to_array(inits[wname]).astype(np.float64)
    b = numpy_helper.to_array(inits[bname]).astype(np.float64)
    m = onnx.ModelProto()
    m.CopyFrom(model)
    del m.graph.output[:]
    last = [n for n in m.graph.node if n.op_type == "Gemm"][-1]
    m.graph.output.append(helper.make_tensor_value_info(last.output[0], TensorProto.FLOAT, None))
    sess = ort.InferenceSession(m.SerializeToString(), providers=["CPUExecutionProvider"])
    # chunks of 28 so that the fixed-batch variant runs too
    logits = np.concatenate([sess.run(None, {"input": x[i : i + 28]})[0] for i in (0, 28)]).astype(np.float64)
    mu, sd = logits.mean(axis=0), logits.std(axis=0) + 1e-6
    scale = 1.5 / sd
    w = w * scale[:, None]
    b = (b - mu) * scale
    inits[wname].CopyFrom(numpy_helper.from_array(w.astype(np.float32), wname))
    inits[bname].CopyFrom(numpy_helper.from_array(b.astype(np.float32), bname))


def meta(level="patch", size="256x256", output="logits", backbone="mobilenet_v3_small", classes=CLASSES,
         mean=MEAN, std=STD):
    return {
        "rgs.classes": classes,
        "rgs.level": level,
        "rgs.input": size,
        "rgs.mean": mean,
        "rgs.std": std,
        "rgs.output": output,
        "rgs.backbone": backbone,
        "rgs.labeling_scheme": "synthetic_random_weights",
    }


MODELS = {
    "mobilenetv3_small": lambda: build("mobilenetv3_small", mobilenetv3_small_body, (256, 256), meta=meta()),
    "tiny": lambda: build("tiny", tiny_body, (32, 32), meta=meta(size="32x32", backbone="tiny_cnn")),
    "tiny_probs": lambda: build(
        "tiny_probs", tiny_body, (32, 32), probs=True,
        meta=meta(size="32x32", output="probabilities", backbone="tiny_cnn")),
    "tiny_fixed28": lambda: build("tiny_fixed28", tiny_body, (32, 32), batch=28,
                                  meta=meta(size="32x32", backbone="tiny_cnn")),
    "tiny_image": lambda: build("tiny_image", tiny_body, (32, 32),
                                meta=meta(level="image", size="32x32", backbone="tiny_cnn")),
    "tiny_wrong_meta": lambda: build(
        "tiny_wrong_meta", tiny_body, (32, 32),
        meta=meta(level="image", size="64x64", output="probabilities", backbone="tiny_cnn",
                  classes="coral,deploy,no_deploy,sand", mean="0.5,0.5,0.5", std="0.5,0.5,0.5")),
    "tiny_nometa": lambda: build("tiny_nometa", tiny_body, (32, 32), meta=None),
    "tiny_nan": lambda: build("tiny_nan", tiny_body, (32, 32), nan=True,
                              meta=meta(size="32x32", backbone="tiny_cnn")),
}


def main(argv):
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    out_dir = argv[1]
    names = argv[2:] or list(MODELS)
    for name in names:
        if name not in MODELS:
            print(f"unknown model `{name}`; known: {', '.join(MODELS)}", file=sys.stderr)
            return 2
        onnx.save(MODELS[name](), f"{out_dir}/{name}.onnx")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

#!/usr/bin/env python3
"""Converts the spatial-aggregation network's weights to the plugin's RGSW asset.

Input: a PyTorch state dict saved with `torch.save(model.state_dict(), path)` (as
the research code saves it; a checkpoint dict with `state_dict` or
`model_state_dict` works too; torch is needed only for this), or an `.npz` of
the same keys (numpy only).

Keys are accepted either in the plugin's canonical names (`conv1.weight`,
`bn1.running_var`, ..., `fc3.bias`) or in any module layout that holds, in
order, three Conv2d (4-D weights), three BatchNorm2d (with `running_mean`) and
three Linear (2-D weights), such as `features.0.weight`, `features.1.running_mean`,
..., `classifier.4.bias`. `num_batches_tracked` is ignored, a `module.` prefix
(DataParallel) is stripped.

usage: convert_weights.py INPUT(.pt|.pth|.npz) OUTPUT.rgsw
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import rgsw  # noqa: E402


def load(path):
    if path.endswith(".npz"):
        with np.load(path) as z:
            return [(k, np.asarray(z[k])) for k in z.files]
    try:
        import torch
    except ImportError:
        sys.exit(f"{path}: reading a PyTorch file needs torch; without torch, save the state dict as .npz "
                 "(np.savez(path, **{{k: v.numpy() for k, v in sd.items()}}))")
    sd = torch.load(path, map_location="cpu", weights_only=True)
    for key in ("state_dict", "model_state_dict"):
        if isinstance(sd, dict) and key in sd and isinstance(sd[key], dict):
            sd = sd[key]
    return [(k, v.detach().cpu().numpy()) for k, v in sd.items()]


def canonical(items):
    items = [(k[len("module."):] if k.startswith("module.") else k, v) for k, v in items]
    items = [(k, v) for k, v in items if not k.endswith("num_batches_tracked")]
    names = {k for k, _ in items}
    shapes = rgsw.expected_shapes()
    if names == set(shapes):
        return dict(items)
    d = dict(items)
    prefixes = lambda pred: [k[: -len(".weight")] for k, v in items if k.endswith(".weight") and pred(k, v)]
    bn = [k[: -len(".running_mean")] for k, _ in items if k.endswith(".running_mean")]
    conv = prefixes(lambda k, v: v.ndim == 4)
    fc = prefixes(lambda k, v: v.ndim == 2)
    if (len(conv), len(bn), len(fc)) != (3, 3, 3):
        sys.exit(f"expected 3 conv, 3 batch-norm and 3 linear layers, found {len(conv)}, {len(bn)}, {len(fc)} "
                 f"(keys: {sorted(names)})")
    out = {}
    for i, (c, b, f) in enumerate(zip(conv, bn, fc), start=1):
        out[f"conv{i}.weight"] = d[f"{c}.weight"]
        out[f"conv{i}.bias"] = d.get(f"{c}.bias", np.zeros(d[f"{c}.weight"].shape[0], np.float32))
        for k in ("weight", "bias", "running_mean", "running_var"):
            out[f"bn{i}.{k}"] = d[f"{b}.{k}"]
        out[f"fc{i}.weight"] = d[f"{f}.weight"]
        out[f"fc{i}.bias"] = d[f"{f}.bias"]
    return out


def main(argv):
    if len(argv) != 3:
        sys.exit(__doc__)
    tensors = canonical(load(argv[1]))
    try:
        rgsw.write(argv[2], tensors)
    except ValueError as e:
        sys.exit(f"{argv[1]}: {e}")
    print(f"wrote {argv[2]} ({len(tensors)} tensors)")


if __name__ == "__main__":
    main(sys.argv)

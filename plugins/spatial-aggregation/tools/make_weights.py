#!/usr/bin/env python3
"""Writes test weights for the spatial-aggregation network as an .npz in a
PyTorch-like module layout (features.N / classifier.N keys), for
convert_weights.py.

usage: make_weights.py random SEED OUT.npz   random weights (seeded), realistic BN stats
       make_weights.py ramp OUT.npz          a hand-built network: p = sigmoid(20 (m - 0.35)),
                                             m = mean deploy probability of the grid
"""

import sys

import numpy as np

CONV = [(3, 16), (16, 32), (32, 64)]
MLP = [(64, 128), (128, 64), (64, 1)]


def layout(convs, bns, fcs):
    d = {}
    for i, ((w, b), bn) in enumerate(zip(convs, bns)):
        d[f"features.{3 * i}.weight"] = w
        d[f"features.{3 * i}.bias"] = b
        for k, v in bn.items():
            d[f"features.{3 * i + 1}.{k}"] = v
        d[f"features.{3 * i + 1}.num_batches_tracked"] = np.array(100, dtype=np.int64)
    for i, (w, b) in enumerate(fcs):
        d[f"classifier.{2 * i}.weight"] = w
        d[f"classifier.{2 * i}.bias"] = b
    return {k: (v.astype(np.float32) if v.dtype != np.int64 else v) for k, v in d.items()}


def random(seed):
    r = np.random.default_rng(seed)
    convs, bns, fcs = [], [], []
    for cin, cout in CONV:
        convs.append((r.normal(0, (2 / (9 * cin)) ** 0.5, (cout, cin, 3, 3)), r.normal(0, 0.1, cout)))
        bns.append({"weight": r.uniform(0.5, 1.5, cout), "bias": r.normal(0, 0.1, cout),
                    "running_mean": r.normal(0, 0.2, cout), "running_var": r.uniform(0.5, 2.0, cout)})
    for cin, cout in MLP:
        fcs.append((r.normal(0, (2 / cin) ** 0.5, (cout, cin)), r.normal(0, 0.1, cout)))
    return layout(convs, bns, fcs)


def ramp():
    convs, bns, fcs = [], [], []
    for i, (cin, cout) in enumerate(CONV):
        w = np.zeros((cout, cin, 3, 3))
        w[0, 2 if i == 0 else 0, 1, 1] = 1.0  # channel 0 carries the deploy probability
        convs.append((w, np.zeros(cout)))
        bns.append({"weight": np.ones(cout), "bias": np.zeros(cout),
                    "running_mean": np.zeros(cout), "running_var": np.full(cout, 1.0 - 1e-5)})
    for i, (cin, cout) in enumerate(MLP):
        w = np.zeros((cout, cin))
        b = np.zeros(cout)
        if i < 2:
            w[0, 0] = 1.0
        else:
            w[0, 0] = 20.0
            b[0] = -20.0 * 0.35
        fcs.append((w, b))
    return layout(convs, bns, fcs)


def main(argv):
    if len(argv) == 4 and argv[1] == "random":
        d = random(int(argv[2]))
        out = argv[3]
    elif len(argv) == 3 and argv[1] == "ramp":
        d = ramp()
        out = argv[2]
    else:
        sys.exit(__doc__)
    np.savez(out, **d)


if __name__ == "__main__":
    main(sys.argv)

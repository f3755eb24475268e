#!/usr/bin/env python3
"""Reference outputs of the spatial-aggregation network (numpy, float64).

usage: reference.py WEIGHTS.rgsw GRIDS.json   -> prints a JSON list of probabilities
GRIDS.json: a list of {"rows": R, "cols": C, "grid": [3*R*C floats, channel-major]}.
"""

import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import rgsw  # noqa: E402


def main(argv):
    if len(argv) != 3:
        sys.exit(__doc__)
    t = rgsw.read(argv[1])
    grids = json.load(open(argv[2]))
    out = [rgsw.forward(t, np.asarray(g["grid"]).reshape(3, g["rows"], g["cols"])) for g in grids]
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv)

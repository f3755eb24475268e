"""The RGSW v1 weights asset of the spatial-aggregation plugin, and a numpy
reference of its network (see ../README.md). numpy only."""

import struct

import numpy as np

MAGIC = b"RGSW"
VERSION = 1
BN_EPS = 1e-5

CONV = [(3, 16), (16, 32), (32, 64)]
MLP = [(64, 128), (128, 64), (64, 1)]


def expected_shapes():
    """Canonical tensor names -> shapes."""
    s = {}
    for i, (cin, cout) in enumerate(CONV, start=1):
        s[f"conv{i}.weight"] = (cout, cin, 3, 3)
        s[f"conv{i}.bias"] = (cout,)
        for k in ("weight", "bias", "running_mean", "running_var"):
            s[f"bn{i}.{k}"] = (cout,)
    for i, (cin, cout) in enumerate(MLP, start=1):
        s[f"fc{i}.weight"] = (cout, cin)
        s[f"fc{i}.bias"] = (cout,)
    return s


def write(path, tensors):
    """Writes canonical tensors (name -> array) as RGSW v1, names sorted."""
    shapes = expected_shapes()
    missing = sorted(set(shapes) - set(tensors))
    extra = sorted(set(tensors) - set(shapes))
    if missing or extra:
        raise ValueError(f"tensor names differ from the network: missing {missing}, unexpected {extra}")
    out = bytearray(MAGIC)
    out += struct.pack("<II", VERSION, len(tensors))
    for name in sorted(tensors):
        a = np.asarray(tensors[name], dtype="<f4")
        if tuple(a.shape) != shapes[name]:
            raise ValueError(f"tensor {name} has shape {a.shape}, expected {shapes[name]}")
        nb = name.encode("utf-8")
        out += struct.pack("<H", len(nb)) + nb + struct.pack("<B", a.ndim)
        out += struct.pack(f"<{a.ndim}I", *a.shape)
        out += np.ascontiguousarray(a).tobytes()
    with open(path, "wb") as f:
        f.write(bytes(out))


def read(path):
    """Reads an RGSW v1 file into name -> float32 array."""
    b = open(path, "rb").read()
    if b[:4] != MAGIC:
        raise ValueError(f"{path}: not an RGSW file")
    version, count = struct.unpack_from("<II", b, 4)
    if version != VERSION:
        raise ValueError(f"{path}: RGSW version {version}, expected {VERSION}")
    pos = 12
    t = {}
    for _ in range(count):
        (n,) = struct.unpack_from("<H", b, pos)
        pos += 2
        name = b[pos : pos + n].decode("utf-8")
        pos += n
        nd = b[pos]
        pos += 1
        dims = struct.unpack_from(f"<{nd}I", b, pos)
        pos += 4 * nd
        size = int(np.prod(dims)) if nd else 1
        t[name] = np.frombuffer(b, dtype="<f4", count=size, offset=pos).reshape(dims)
        pos += 4 * size
    if pos != len(b):
        raise ValueError(f"{path}: {len(b) - pos} trailing bytes")
    return t


def forward(t, grid):
    """Deploy probability of a [3, rows, cols] grid (float64 reference, BN in eval mode)."""
    x = np.asarray(grid, dtype=np.float64)
    for i in range(1, 4):
        w = t[f"conv{i}.weight"].astype(np.float64)
        b = t[f"conv{i}.bias"].astype(np.float64)
        cout, cin = w.shape[:2]
        h, wd = x.shape[1:]
        xp = np.zeros((cin, h + 2, wd + 2))
        xp[:, 1:-1, 1:-1] = x
        y = np.zeros((cout, h, wd))
        for dr in range(3):
            for dc in range(3):
                patch = xp[:, dr : dr + h, dc : dc + wd]  # [cin, h, w]
                y += np.einsum("oc,chw->ohw", w[:, :, dr, dc], patch)
        y += b[:, None, None]
        g = t[f"bn{i}.weight"].astype(np.float64)
        beta = t[f"bn{i}.bias"].astype(np.float64)
        mean = t[f"bn{i}.running_mean"].astype(np.float64)
        var = t[f"bn{i}.running_var"].astype(np.float64)
        y = (y - mean[:, None, None]) / np.sqrt(var[:, None, None] + BN_EPS) * g[:, None, None] + beta[:, None, None]
        x = np.maximum(y, 0.0)
    v = x.mean(axis=(1, 2))
    for i in range(1, 4):
        v = t[f"fc{i}.weight"].astype(np.float64) @ v + t[f"fc{i}.bias"].astype(np.float64)
        if i < 3:
            v = np.maximum(v, 0.0)
    return float(1.0 / (1.0 + np.exp(-v[0])))

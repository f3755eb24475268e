"""The models committed under models/ keep the contract, and their cards' figures reproduce
from the real data through ONNX Runtime (no torch needed)."""

import csv
import json
import struct

import numpy as np
import onnxruntime as ort
import pytest
from conftest import MODELS, ROOT

from rgs_train import CLASSES
from rgs_train.dataset import build_splits, cell_box, load_patch, normalize
from rgs_train.metrics import report
from rgs_train.onnx_meta import check_model

REQUIRED = ["mnv3s-human-patch"]
ALL = sorted({p.name[: -len(".onnx")] for p in MODELS.glob("*.onnx") if not p.name.endswith(".int8.onnx")})


def _kind(name):
    j = MODELS / f"{name}.json"
    return json.loads(j.read_text()).get("kind", "patch") if j.exists() else "patch"


PATCH = [n for n in ALL if _kind(n) == "patch"]
IMAGE = [n for n in ALL if _kind(n) == "image"]


def test_required_models_present():
    for name in REQUIRED:
        assert (MODELS / f"{name}.onnx").exists(), f"models/{name}.onnx missing"
    assert set(REQUIRED) <= set(PATCH)


@pytest.mark.parametrize("name", PATCH)
def test_patch_model_files(name):
    for variant in (f"{name}.onnx", f"{name}.int8.onnx"):
        path = MODELS / variant
        md = check_model(path)
        assert md["rgs.classes"] == ",".join(CLASSES)
        assert md["rgs.level"] == "patch" and md["rgs.labeling_scheme"] == "human-patch"
        assert md["rgs.output"] == "logits" and md["rgs.input"] == "256x256"
        assert path.stat().st_size < 20e6
    for ext in (".md", ".json", ".test-split.csv"):
        assert (MODELS / f"{name}{ext}").exists()
    with open(MODELS / f"{name}.test-split.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows and list(rows[0]) == ["image", "row", "col", "label"]
    assert all(r["label"] in CLASSES and 0 <= int(r["row"]) < 4 and 0 <= int(r["col"]) < 7 for r in rows)


@pytest.mark.parametrize("name", PATCH)
def test_card_figures_reproduce(name, data_root):
    from PIL import Image

    run = json.loads((MODELS / f"{name}.json").read_text())
    splits = build_splits(data_root, seed=run["seed"], coralnet=False)
    assert splits.images == run["splits"], "split of the card differs from the one rebuilt from the data"
    with open(MODELS / f"{name}.test-split.csv") as f:
        rows = list(csv.DictReader(f))
    want = [(s.image, s.row, s.col, s.label) for s in splits.samples["test"] if s.source == "moorea-cell"]
    assert [(r["image"], int(r["row"]), int(r["col"]), r["label"]) for r in rows] == want
    # cut every cell from the CSV alone, as `rgs eval` will
    patches = []
    for r in rows:
        path = data_root / "moorea-mcr-lter" / "images" / r["image"]
        with Image.open(path) as im:
            box = cell_box(int(r["row"]), int(r["col"]), im.height, im.width)
        from rgs_train.dataset import Sample

        patches.append(load_patch(Sample("moorea-cell", path, box, r["label"], r["image"])))
    x = normalize(np.stack(patches))
    y = np.array([CLASSES.index(r["label"]) for r in rows])
    for variant in ("fp32", "int8"):
        path = MODELS / (f"{name}.onnx" if variant == "fp32" else f"{name}.int8.onnx")
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        pred = np.concatenate([sess.run(None, {"input": x[i : i + 28]})[0] for i in range(0, len(x), 28)]).argmax(1)
        got = report(y, pred)
        card = run["results"][variant]["test"]["moorea-cell"]
        assert got["confusion"] == card["confusion"], variant
        assert got["macro_f1"] == pytest.approx(card["macro_f1"], abs=1e-12)


def read_rgsw(path):
    b = path.read_bytes()
    assert b[:4] == b"RGSW" and struct.unpack("<I", b[4:8])[0] == 1
    (n,), pos, out = struct.unpack("<I", b[8:12]), 12, {}
    for _ in range(n):
        (ln,) = struct.unpack("<H", b[pos : pos + 2])
        name = b[pos + 2 : pos + 2 + ln].decode()
        pos += 2 + ln
        nd = b[pos]
        dims = struct.unpack(f"<{nd}I", b[pos + 1 : pos + 1 + 4 * nd])
        pos += 1 + 4 * nd
        cnt = int(np.prod(dims))
        out[name] = np.frombuffer(b[pos : pos + 4 * cnt], "<f4").reshape(dims)
        pos += 4 * cnt
    assert pos == len(b)
    return out


@pytest.mark.skipif(not (MODELS / "spatial-aggregation.npz").exists(), reason="no spatial-aggregation model committed")
def test_spatial_aggregation_weights():
    from rgs_train.spatial import KEYS, forward_numpy

    z = np.load(MODELS / "spatial-aggregation.npz")
    assert sorted(z.files) == sorted(KEYS)
    st = {k: z[k] for k in z.files}
    assert st["conv2.weight"].shape == (32, 16, 3, 3) and st["fc1.weight"].shape == (128, 64)
    assert all(np.isfinite(v).all() for v in st.values()) and all((st[f"bn{i}.running_var"] >= 0).all() for i in (1, 2, 3))
    run = json.loads((MODELS / "spatial-aggregation.json").read_text())
    # the card's per-frame probabilities come back from the saved weights and stored grids
    frames = run["results"]["test"]["full_frames"]["per_frame"]
    assert frames
    for f in frames:
        assert forward_numpy(st, np.array(f["grid"], np.float32)) == pytest.approx(f["spatial_prob"], abs=1e-4)
    assert (MODELS / "spatial-aggregation.pt").exists() and (MODELS / "spatial-aggregation.md").exists()
    rgsw = MODELS / "spatial-aggregation.rgsw"
    if rgsw.exists():
        r = read_rgsw(rgsw)
        assert sorted(r) == sorted(KEYS)
        for k in KEYS:
            assert np.array_equal(r[k], st[k]), k


@pytest.mark.skipif(not (MODELS / "spatial-aggregation.json").exists(), reason="no spatial-aggregation model committed")
def test_spatial_card_grids_are_the_patch_model_s_on_the_photos(data_root):
    """The whole test photos' probability grids of the spatial card come back from the photos
    through its patch model, cut with the toolkit's grid (so they are the runtime's cells)."""
    from PIL import Image

    from rgs_train.export import session
    from rgs_train.spatial import Window, window_grid

    run = json.loads((MODELS / "spatial-aggregation.json").read_text())
    sess = session(ROOT / run["patch_model"], 2)
    frames = run["results"]["test"]["full_frames"]["per_frame"]
    assert frames
    for f in frames:
        photo = Image.open(data_root / "moorea-mcr-lter" / "images" / f["image"]).convert("RGB")
        win = Window(f["image"], 0, 0, photo.height, photo.width, {}, f["label"], full=True)
        got = window_grid(sess, photo, win)
        assert np.abs(got - np.array(f["grid"], np.float32)).max() < 1e-4, f["image"]


@pytest.mark.parametrize("name", ALL)
def test_card_is_what_the_tool_writes(name, tmp_path):
    """No hand edits: the committed card is exactly what `rgs-train card` writes from the JSON."""
    from rgs_train.cli import main

    src = tmp_path / f"{name}.json"
    src.write_text((MODELS / f"{name}.json").read_text())
    assert main(["card", str(src)]) == 0
    assert (tmp_path / f"{name}.md").read_text() == (MODELS / f"{name}.md").read_text()


@pytest.mark.parametrize("name", IMAGE)
def test_image_model_files(name):
    from rgs_train.image import CSV_COLUMNS

    for variant in (f"{name}.onnx", f"{name}.int8.onnx"):
        md = check_model(MODELS / variant)
        assert md["rgs.classes"] == ",".join(CLASSES)
        assert md["rgs.level"] == "image" and md["rgs.labeling_scheme"] == "human-image"
        assert (MODELS / variant).stat().st_size < 20e6
    with open(MODELS / f"{name}.frames.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows and list(rows[0]) == CSV_COLUMNS
    assert {r["split"] for r in rows} == {"train", "val", "test"}
    assert all((r["label"] == "deploy") == (r["class"] == "deploy") for r in rows)


@pytest.mark.parametrize("name", IMAGE)
def test_image_card_figures_reproduce(name, data_root):
    """The frames of the CSV, cut from the photos alone, give the card's test decisions."""
    from PIL import Image

    from rgs_train.image import crop_resized

    run = json.loads((MODELS / f"{name}.json").read_text())
    assert build_splits(data_root, seed=run["seed"], coralnet=False).images == run["splits"]
    with open(MODELS / f"{name}.frames.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["split"] == "test"]
    xs, photos = [], {}
    for r in rows:
        if r["image"] not in photos:
            photos[r["image"]] = Image.open(data_root / "moorea-mcr-lter" / "images" / r["image"]).convert("RGB")
        xs.append(crop_resized(photos[r["image"]], {k: int(r[k]) for k in ("top", "left", "height", "width")}))
    x = normalize(np.stack(xs))
    y = np.array([CLASSES.index(r["class"]) for r in rows])
    for variant in ("fp32", "int8"):
        path = MODELS / (f"{name}.onnx" if variant == "fp32" else f"{name}.int8.onnx")
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        pred = np.concatenate([sess.run(None, {"input": x[i : i + 16]})[0] for i in range(0, len(x), 16)]).argmax(1)
        card = run["results"][variant]["test"]
        assert report(y, pred)["confusion"] == card["classes"]["confusion"], variant
        c = card["decisions"]["confusion"]
        tp = int(((y == 2) & (pred == 2)).sum())
        fp = int(((y != 2) & (pred == 2)).sum())
        assert (tp, fp) == (c["tp"], c["fp"]), variant


"""`rgs-train label clip` (rgs_train/label_clip.py): the label rule, exercised cell by cell with
a CLIP stand-in whose outputs the test controls, and the whole pipeline on real Moorea photos
ending with a torch-free model that the real `rgs validate` accepts with the clip-pseudo profile."""

import csv

import numpy as np
import pytest
from conftest import skip
from onnx_standins import (clip_image_encoder, clip_text_encoder, rgs_binary, tiny_backbone, tiny_vocab,
                           validate_with_profile)
from PIL import Image

from rgs_train.cli import main
from rgs_train.clip_tokenizer import ClipTokenizer
from rgs_train.label_clip import (ClipLabelError, ClipOnnx, Prompts, label_images, load_prompts, patch_label,
                                  DEFAULT_PROMPTS)

WORDS = ["coral", "sand", "water", "rock", "photo"]
COLOURS = {"red": (255, 0, 0), "green": (0, 255, 0), "blue": (0, 0, 255), "black": (0, 0, 0)}
# the stand-in maps red -> coral, green -> sand, blue -> water, black -> rock
CLIP_CLASS = {"red": "coral", "green": "sand", "blue": "water", "black": "rock"}
PROMPTS = """\
logit_scale: 100
classes:
  coral: {role: coral, prompts: [a photo of coral]}
  sand: {role: no_deploy, prompts: [a photo of sand]}
  water: {role: no_deploy, prompts: [a photo of water, water]}
  rock: {role: other, prompts: [a photo of rock]}
"""


def colour_of(r, c):
    return list(COLOURS)[(r * 7 + c) % 4]


@pytest.fixture(scope="module")
def standin(tmp_path_factory):
    """CLIP stand-in: text embedding = sum of per-token rows (coral, sand, water, rock -> the
    axes e0..e3), image embedding = mean colour (R, G, B -> e0, e1, e2) + 0.5 e3."""
    d = tmp_path_factory.mktemp("clip")
    vocab = tiny_vocab(d / "vocab.txt.gz", WORDS)
    tok = ClipTokenizer(vocab)
    table = np.zeros((tok.vocab_size, 4), np.float32)
    for k, w in enumerate(["coral", "sand", "water", "rock"]):
        table[tok.encoder[w + "</w>"], k] = 1.0
    proj = np.eye(3, 4, dtype=np.float32)
    img = clip_image_encoder(d / "image.onnx", proj, np.array([0, 0, 0, 0.5], np.float32))
    txt = clip_text_encoder(d / "text.onnx", table)
    (d / "prompts.yaml").write_text(PROMPTS)
    return {"dir": d, "vocab": vocab, "image": img, "text": txt, "prompts": d / "prompts.yaml"}


@pytest.fixture(scope="module")
def synthetic_photos(tmp_path_factory):
    """Three 280 x 160 photos, every cell of the 4 x 7 grid one solid colour."""
    d = tmp_path_factory.mktemp("photos")
    for name in ("coral.png", "nodeploy.png", "deploy.png"):
        im = Image.new("RGB", (280, 160))
        for r in range(4):
            for c in range(7):
                im.paste(COLOURS[colour_of(r, c)], (c * 40, r * 40, c * 40 + 40, r * 40 + 40))
        im.save(d / name)
    return d


def test_rule_table():
    # image label x what CLIP matched -> label (paper: coral stays coral, sand/water ->
    # no_deploy, the rest of a Deploy image -> deploy; the rest elsewhere: dropped by default)
    for img in ("coral", "no_deploy", "deploy"):
        assert patch_label(img, "coral") == "coral"
        assert patch_label(img, "no_deploy") == "no_deploy"
    assert patch_label("deploy", None) == "deploy"
    assert patch_label("coral", None) is None and patch_label("no_deploy", None) is None
    assert patch_label("coral", None, "image-label") == "coral"
    assert patch_label("no_deploy", None, "image-label") == "no_deploy"
    assert patch_label("deploy", None, "image-label") == "deploy"


def test_default_prompts_have_the_papers_classes():
    p = load_prompts(DEFAULT_PROMPTS)
    roles = {c.name: c.role for c in p.classes}
    assert roles["coral"] == "coral" and roles["sand"] == roles["water"] == "no_deploy"
    assert "other" in roles.values()


def test_prompts_errors(tmp_path):
    bad = tmp_path / "p.yaml"
    bad.write_text("classes:\n  coral: {role: coral, prompts: [coral]}\n")
    with pytest.raises(ClipLabelError, match="role `no_deploy`"):
        load_prompts(bad)
    bad.write_text("classes:\n  coral: {role: reef, prompts: [coral]}\n")
    with pytest.raises(ClipLabelError, match="needs a role"):
        load_prompts(bad)


def test_each_rule_cell_by_cell(standin, synthetic_photos):
    clip = ClipOnnx(standin["image"], standin["text"], standin["vocab"])
    prompts = load_prompts(standin["prompts"])
    image_labels = {"coral.png": "coral", "nodeploy.png": "no_deploy", "deploy.png": "deploy"}
    cells = label_images(clip, prompts, image_labels, synthetic_photos, log=lambda m: None)
    assert len(cells) == 3 * 28
    for d in cells:
        colour = colour_of(d["row"], d["col"])
        assert d["clip_class"] == CLIP_CLASS[colour], d
        assert d["clip_prob"] > 0.99
        match = {"coral": "coral", "sand": "no_deploy", "water": "no_deploy", "rock": None}[d["clip_class"]]
        assert d["label"] == patch_label(d["image_label"], match), d
    by = {(d["image"], colour_of(d["row"], d["col"])): d["label"] for d in cells}
    assert by[("coral.png", "red")] == "coral" and by[("coral.png", "green")] == "no_deploy"
    assert by[("coral.png", "blue")] == "no_deploy" and by[("coral.png", "black")] is None
    assert by[("nodeploy.png", "black")] is None and by[("nodeploy.png", "red")] == "coral"
    assert by[("deploy.png", "black")] == "deploy" and by[("deploy.png", "red")] == "coral"
    assert by[("deploy.png", "green")] == by[("deploy.png", "blue")] == "no_deploy"


def test_min_prob_makes_patches_remaining(standin, synthetic_photos):
    clip = ClipOnnx(standin["image"], standin["text"], standin["vocab"])
    p = load_prompts(standin["prompts"])
    weak = Prompts(p.classes, logit_scale=1.0, min_prob=0.9)  # spread probabilities: nothing matches
    cells = label_images(clip, weak, {"deploy.png": "deploy", "coral.png": "coral"}, synthetic_photos,
                         log=lambda m: None)
    assert {d["label"] for d in cells if d["image"] == "deploy.png"} == {"deploy"}
    assert {d["label"] for d in cells if d["image"] == "coral.png"} == {None}


def test_cli_writes_the_labels_csv(standin, synthetic_photos, tmp_path):
    il = tmp_path / "image-labels.csv"
    il.write_text("image,label\ncoral.png,Coral\ndeploy.png,Deploy\nnodeploy.png,No Deploy\n")
    out = tmp_path / "labels.csv"
    assert main(["label", "clip", "--image-encoder", str(standin["image"]), "--text-encoder", str(standin["text"]),
                 "--vocab", str(standin["vocab"]), "--prompts", str(standin["prompts"]), "--image-labels", str(il),
                 "--images", str(synthetic_photos), "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out)))
    assert list(rows[0]) == ["image", "row", "col", "label"]
    # every cell but the rock (black) ones of the Coral and No Deploy photos: 7 of 28 each
    assert len(rows) == 3 * 28 - 2 * 7
    assert (tmp_path / "labels.details.csv").exists() and (tmp_path / "labels.summary.json").exists()


def test_moorea_end_to_end_validates(standin, data_root, tmp_path):
    """Moorea-derived image labels -> CLIP stand-in labels -> torch-free training -> the real
    `rgs validate` with a copy of profiles/clip-pseudo.yaml."""
    if rgs_binary() is None:
        skip("the rgs binary is not built (target/debug/rgs; `cargo build -p rgs` or set RGS_BIN)")
    # a stand-in that spreads real, greenish-grey patches over the classes by their colour
    # relative to the set's: redder -> coral, brighter -> sand, bluer -> water, darker -> rock
    proj = np.array([[1, 1, -1, -1], [-1, 1, 0, -1], [0, 1, 1, -1]], np.float32)
    centre = np.array([0.2, 0.5, 0.4], np.float32)
    img = clip_image_encoder(tmp_path / "image.onnx", proj, -centre @ proj)
    out = tmp_path / "clip-labels.csv"
    assert main(["label", "clip", "--image-encoder", str(img), "--text-encoder", str(standin["text"]),
                 "--vocab", str(standin["vocab"]), "--prompts", str(standin["prompts"]),
                 "--data", str(data_root), "--out", str(out)]) == 0
    derived = list(csv.DictReader(open(tmp_path / "clip-labels.image-labels.csv")))
    assert len(derived) == 17 and {r["label"] for r in derived} >= {"coral", "deploy"}
    labels = list(csv.DictReader(open(out)))
    assert {r["label"] for r in labels} == {"no_deploy", "coral", "deploy"}

    backbone = tiny_backbone(tmp_path / "tiny-conv.onnx")
    assert main(["patch", "--backbone-onnx", str(backbone), "--backbone-name", "tiny-test-conv",
                 "--labels", str(out), "--labeling-scheme", "clip-pseudo", "--data", str(data_root),
                 "--name", "tiny-clip-pseudo", "--out", str(tmp_path / "models"),
                 "--epochs", "3", "--epoch-size", "256", "--batch-size", "32"]) == 0
    model = tmp_path / "models" / "tiny-clip-pseudo.onnx"
    assert main(["check", str(model)]) == 0
    import onnx

    md = {p.key: p.value for p in onnx.load(str(model)).metadata_props}
    assert md["rgs.labeling_scheme"] == "clip-pseudo" and md["rgs.backbone"] == "tiny-test-conv"
    frame = data_root / "moorea-mcr-lter" / "images" / derived[0]["image"]
    res, prof = validate_with_profile("clip-pseudo.yaml", model, tmp_path, "tiny-test-conv", frame)
    assert res.returncode == 0, f"rgs validate {prof}:\n{res.stdout}\n{res.stderr}"

"""`rgs-train patch --finetune` (rgs_train/onnx_parent.py, onnx_train.py): the parent's head found
in its graph and taken over in the project's class order, its trunk cut before it; 0 epochs
give back the shipped model's outputs on real Moorea patches; a short fine-tune writes a model
that passes the contract, a card naming its parent, and the held-out cells; bad input is a
one-line message."""

import json

import numpy as np
import onnx
import pytest
from conftest import MODELS
from onnx_standins import tiny_backbone

from rgs_train.cli import main
from rgs_train.dataset import load_moorea, load_patches, moorea_samples, normalize
from rgs_train.onnx_head import (OnnxHeadError, feature_scale, head_logits, init_head, prepare_backbone, session,
                                 splice_head)
from rgs_train.onnx_meta import check_model, get_metadata, rgs_metadata
from rgs_train.onnx_parent import load_parent
from rgs_train.patch_labels import write_patch_labels

SHIPPED = MODELS / "mnv2-human-patch.onnx"


def _tiny_parent(tmp_path, classes="no_deploy,coral,deploy", seed=3):
    bb = tiny_backbone(tmp_path / "bb.onnx", features=6, seed=seed)
    model, feat = prepare_backbone(bb)
    rng = np.random.default_rng(seed)
    head = init_head(6, rng)
    md = rgs_metadata("tiny")
    md["rgs.classes"] = classes
    full = splice_head(model, feat, head, np.zeros(6), np.ones(6), md)
    full.ir_version = 8
    path = tmp_path / "parent.onnx"
    onnx.save(full, str(path))
    return path, model


def test_the_head_is_taken_over_in_the_projects_class_order(tmp_path):
    path, backbone = _tiny_parent(tmp_path, classes="deploy,no_deploy,coral")
    parent = load_parent(path)
    assert parent.features == 6 and parent.nodes == ["rgs_head_fc1", "rgs_head_relu", "rgs_head_fc2"]
    x = np.random.default_rng(0).normal(size=(4, 3, 256, 256)).astype(np.float32)
    want = session(path.read_bytes()).run(None, {"input": x})[0]  # deploy, no_deploy, coral
    f = session(parent.trunk).run(None, {"input": x})[0]
    got = head_logits(parent.head, f)  # no_deploy, coral, deploy
    assert np.abs(got - want[:, [1, 2, 0]]).max() < 1e-5
    # the trunk is the graph without the head: its output is the head's input
    assert [o.name for o in parent.trunk.graph.output] == [parent.feature]
    assert not {n.name for n in parent.trunk.graph.node} & set(parent.nodes)


def test_a_graph_without_the_head_is_refused_with_what_it_has(tmp_path):
    bb = tiny_backbone(tmp_path / "bb.onnx")
    with pytest.raises(OnnxHeadError, match="computed by GlobalAveragePool .* not the Gemm"):
        load_parent(bb)
    with pytest.raises(OnnxHeadError, match="image model|only a patch model"):
        load_parent(MODELS / "mnv2-human-image.onnx")


def test_standardised_head_is_the_same_function(tmp_path):
    path, _ = _tiny_parent(tmp_path)
    parent = load_parent(path)
    rng = np.random.default_rng(1)
    f = rng.normal(2, 3, (20, 6))
    f[:, 2] = 0.0  # a channel that never fires: left unscaled
    mean, std = feature_scale(f)
    assert std[2] == 1.0
    h = parent.standardised_head(mean, std)
    assert np.abs(head_logits(h, (f - mean) / std) - head_logits(parent.head, f)).max() < 1e-9


@pytest.fixture(scope="module")
def review_labels(data_root, tmp_path_factory):
    """Grid-cell labels of 4 Moorea photos the shipped model did not train on (its validation
    and test photos), as a reviewer gives them: the expert points' majority per cell."""
    run = json.loads((MODELS / "mnv2-human-patch.json").read_text())
    names = sorted(run["splits"]["val"] + run["splits"]["test"])[:4]
    images = load_moorea(data_root)
    cells = moorea_samples(images, names, kinds=("cell",))
    path = tmp_path_factory.mktemp("review") / "review.csv"
    write_patch_labels(path, [(s.image, s.row, s.col, s.label) for s in cells])
    return path, cells


def test_zero_epochs_give_back_the_shipped_models_outputs(data_root, review_labels, tmp_path):
    labels, cells = review_labels
    out = tmp_path / "models"
    rc = main(["patch", "--finetune", str(SHIPPED), "--labels", str(labels), "--data", str(data_root),
               "--name", "zero", "--out", str(out), "--val-images", "1", "--test-images", "1", "--epochs", "0"])
    assert rc == 0
    new = out / "zero.onnx"
    check_model(new)
    x, _ = load_patches(cells[:40])
    want = session(SHIPPED.read_bytes()).run(None, {"input": normalize(x)})[0]
    got = session(new.read_bytes()).run(None, {"input": normalize(x)})[0]
    assert np.abs(want).max() > 0.5  # real logits, not zeros
    assert np.abs(got - want).max() < 1e-5, np.abs(got - want).max()
    md = get_metadata(onnx.load(str(new)))
    parent_md = get_metadata(onnx.load(str(SHIPPED)))
    assert md["rgs.parent_model"] == "mnv2-human-patch"
    assert md["rgs.parent_sha256"] == load_parent(SHIPPED).sha256
    assert md["rgs.train_size"] == parent_md["rgs.train_size"] and md["rgs.backbone"] == parent_md["rgs.backbone"]
    run = json.loads((out / "zero.json").read_text())
    assert run["best_epoch"] == 0 and [r["epoch"] for r in run["train"]] == [0]


def test_a_short_finetune_moves_the_head_and_writes_card_and_held_out_cells(data_root, review_labels, tmp_path):
    labels, cells = review_labels
    out = tmp_path / "models"
    rc = main(["patch", "--finetune", str(SHIPPED), "--labels", str(labels), "--data", str(data_root),
               "--name", "reviewed", "--out", str(out), "--val-images", "1", "--test-images", "1", "--epochs", "3",
               "--epoch-size", "256", "--finetune-lr", "3e-4", "--finetune-replay", "40"])
    assert rc == 0
    run = json.loads((out / "reviewed.json").read_text())
    assert [r["epoch"] for r in run["train"]] == [0, 1, 2, 3]
    assert run["max_abs_diff_graph_vs_numpy"] < 1e-3
    assert run["parent"]["replay_cells"] == 40
    assert run["data"]["split_counts"]["train"]["replay"] and sum(run["data"]["split_counts"]["train"]["replay"]
                                                                      .values()) == 40
    # the replayed photos are the parent's training photos, none of the review's
    train_photos = set(json.loads((MODELS / "mnv2-human-patch.json").read_text())["splits"]["train"])
    assert not train_photos & {s.image for s in cells}
    card = (out / "reviewed.md").read_text()
    sha = load_parent(SHIPPED).sha256
    assert "fine-tuned from the parent model `mnv2-human-patch`" in card and sha in card
    split = (out / "reviewed.test-split.csv").read_text().splitlines()
    test_photo = run["splits"]["test"][0]
    assert split[0] == "image,row,col,label"
    assert len(split) - 1 == sum(1 for s in cells if s.image == test_photo) > 0
    # the head moved when the best epoch is not the parent's
    x, _ = load_patches(cells[:28])
    a = session(SHIPPED.read_bytes()).run(None, {"input": normalize(x)})[0]
    b = session((out / "reviewed.onnx").read_bytes()).run(None, {"input": normalize(x)})[0]
    assert (np.abs(a - b).max() > 1e-3) == (run["best_epoch"] != 0)


def test_bad_finetune_input_is_a_message(tmp_path, capsys, data_root):
    labels = tmp_path / "l.csv"
    write_patch_labels(labels, [("x.jpg", 0, 0, "coral")])
    rc = main(["patch", "--finetune", str(tmp_path / "missing.onnx"), "--labels", str(labels), "--name", "n",
               "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "--finetune" in err and "no such model file" in err and "Traceback" not in err
    rc = main(["patch", "--finetune", str(MODELS / "mnv2-human-image.onnx"), "--labels", str(labels), "--name", "n",
               "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "only a patch model" in err and "Traceback" not in err
    rc = main(["patch", "--backbone-onnx", str(SHIPPED), "--finetune", str(SHIPPED), "--labels", str(labels),
               "--name", "n", "--out", str(tmp_path)])
    assert rc == 2 and "give one" in capsys.readouterr().err

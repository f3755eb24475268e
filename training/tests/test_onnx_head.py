"""The torch-free patch classifier (rgs_train/onnx_head.py): the focal-loss gradient against
finite differences of the numpy reference, the head's training on separable features, and the
splice into a backbone graph that then meets the model contract."""

import numpy as np
import onnx
import pytest
from onnx_standins import tiny_backbone

from rgs_train.focal import class_weights, focal_loss
from rgs_train.onnx_head import (OnnxHeadError, fit_head, focal_grad, head_logits, head_step, init_head,
                                 prepare_backbone, session, splice_head)
from rgs_train.onnx_meta import check_model, rgs_metadata


def test_focal_grad_matches_finite_differences():
    rng = np.random.default_rng(0)
    z = rng.normal(0, 2, (7, 3))
    y = np.array([0, 1, 2, 2, 1, 0, 2])
    w = class_weights([2, 2, 3])
    loss, g = focal_grad(z, y, w)
    assert loss == pytest.approx(focal_loss(z, y, w, 2.0, "mean"), rel=1e-9)
    num = np.zeros_like(z)
    for i in range(z.shape[0]):
        for j in range(3):
            d = np.zeros_like(z)
            d[i, j] = 1e-6
            num[i, j] = (focal_loss(z + d, y, w, 2.0, "mean") - focal_loss(z - d, y, w, 2.0, "mean")) / 2e-6
    assert np.abs(g - num).max() < 1e-7


def test_head_step_gradients_without_dropout():
    rng = np.random.default_rng(1)
    p = init_head(5, rng)
    x, y, w = rng.normal(size=(6, 5)), np.array([0, 1, 2, 0, 1, 2]), np.array([0.5, 0.7, 0.8])
    _, g = head_step(p, x, y, w, rng, dropout=0.0)
    for k, idx in (("w1", (2, 7)), ("b1", (11,)), ("w2", (3, 1)), ("b2", (2,))):
        q = {a: b.copy() for a, b in p.items()}
        q[k][idx] += 1e-6
        up = focal_loss(head_logits(q, x), y, w, 2.0, "mean")
        q[k][idx] -= 2e-6
        down = focal_loss(head_logits(q, x), y, w, 2.0, "mean")
        assert g[k][idx] == pytest.approx((up - down) / 2e-6, abs=1e-7)


def test_fit_head_learns_separable_features():
    rng = np.random.default_rng(2)
    centres = rng.normal(0, 3, (3, 8))
    y = rng.integers(0, 3, 300)
    x = centres[y] + rng.normal(0, 0.5, (300, 8))
    head, hist = fit_head(x[:240], y[:240], x[240:], y[240:], epochs=4, epoch_size=512, batch_size=32,
                          lr=2e-3, log=lambda m: None)
    assert (head_logits(head, x[240:]).argmax(1) == y[240:]).mean() > 0.95
    assert len(hist) == 4 and hist[-1]["train_loss"] < hist[0]["train_loss"]


@pytest.mark.parametrize("size,opset", [(256, 17), (128, 13)])
def test_splice_meets_the_contract(tmp_path, size, opset):
    bb = tiny_backbone(tmp_path / "bb.onnx", features=6, size=size, opset=opset)
    model, feat = prepare_backbone(bb)
    rng = np.random.default_rng(3)
    head = init_head(6, rng)
    mean, std = rng.normal(size=6), rng.uniform(0.5, 2, 6)
    md = rgs_metadata("tiny", labeling_scheme="vlm-unsupervised")
    full = splice_head(model, feat, head, mean, std, md)
    got_md = check_model(full)
    assert got_md["rgs.labeling_scheme"] == "vlm-unsupervised"
    x = rng.normal(size=(5, 3, 256, 256)).astype(np.float32)
    f = session(model).run(None, {"input": x})[0].reshape(5, -1)
    out = session(full).run(None, {"input": x})[0]
    assert out.shape == (5, 3)
    assert np.abs(out - head_logits(head, (f - mean) / std)).max() < 1e-4
    assert max(o.version for o in full.opset_import if o.domain in ("", "ai.onnx")) >= 17


def test_backbone_without_dynamic_batch_is_refused(tmp_path):
    bb = tiny_backbone(tmp_path / "bb.onnx")
    m = onnx.load(str(bb))
    m.graph.input[0].type.tensor_type.shape.dim[0].dim_value = 1
    onnx.save(m, str(tmp_path / "fixed.onnx"))
    with pytest.raises(OnnxHeadError, match="dynamic batch"):
        prepare_backbone(tmp_path / "fixed.onnx")

"""Issue 13: multi-scale point crops, the pretrained MobileNetV2 / EfficientNet-Lite backbones and
fine-tuning their last blocks on cached trunk features."""

import numpy as np
import pytest

from rgs_train.dataset import Point, point_box, point_source
from rgs_train.finetune import parse_scales


def test_point_scales_parse():
    assert parse_scales("0.5,1,2") == (0.5, 1.0, 2.0)
    assert parse_scales("1") == (1.0,)
    with pytest.raises(ValueError):
        parse_scales("0,1")
    with pytest.raises(ValueError):
        parse_scales("")


def test_point_box_scales_keep_the_cell_aspect_and_stay_inside():
    h, w = 1960, 1960
    ch, cw = h // 4, w // 7
    for scale in (0.5, 1.0, 2.0):
        for p in (Point(0, 0, "coral"), Point(980, 980, "coral"), Point(1959, 1959, "coral")):
            l, t, r, b = point_box(p, h, w, scale=scale)
            assert 0 <= l < r <= w and 0 <= t < b <= h
            assert (b - t, r - l) == (min(h, round(ch * scale)), min(w, round(cw * scale)))
    # centred on an inner point
    l, t, r, b = point_box(Point(980, 980, "coral"), h, w, scale=0.5)
    assert abs((l + r) / 2 - 980) <= 1 and abs((t + b) / 2 - 980) <= 1
    assert point_source(1.0) == "moorea-point" and point_source(0.5) == "moorea-point-0.5x"
    assert point_source(2.0) == "moorea-point-2x"


def test_finetune_splits_and_trains_only_the_tail(tmp_path):
    torch = pytest.importorskip(
        "torch", reason="PyTorch not installed (training-only dependency): fine-tuning test skipped")
    from rgs_train import models
    from rgs_train.finetune import fit_tail, split_backbone

    torch.set_num_threads(1)
    for bb, n in (("mnv2", 5), ("effnet-lite0", 6)):
        m = models.build(bb, train_size=64, pretrained=False)
        x = torch.zeros(2, 3, 64, 64)
        part = split_backbone(bb, m.features, n)
        with torch.no_grad():
            m.eval()
            assert torch.allclose(part.tail(part.trunk(x)), m.features(x), atol=1e-5)
        rng = np.random.default_rng(0)
        xs = rng.integers(0, 255, (12, 256, 256, 3), dtype=np.uint8)
        ys = np.arange(12) % 3
        before = {k: v.clone() for k, v in m.state_dict().items()}
        tail_names = {f"features.{k}" for k, _ in
                      [(name, p) for name, p in m.features.named_parameters()
                       if any(p is q for q in part.parameters())]}
        h = fit_tail(m, bb, n, xs, ys, xs[:3], ys[:3], views=1, epochs=1, epoch_size=16, batch_size=8, lr=1e-2,
                     tail_lr=1e-2, weight_decay=0.0, seed=0, cache_file=tmp_path / f"{bb}.npy", log=lambda *_: None)
        assert (tmp_path / f"{bb}.npy").exists() and (tmp_path / f"{bb}.json").exists()
        assert h["feature_shape"][0] > 0 and h["finetune_blocks"] == n
        after = m.state_dict()
        for k, v in after.items():
            if "running" in k or "num_batches" in k:
                assert torch.equal(v, before[k]), f"{bb}: batch-norm statistics moved: {k}"
            elif k.startswith("features.") and k not in tail_names:
                assert torch.equal(v, before[k]), f"{bb}: frozen trunk parameter moved: {k}"
        # the cache is read back, with the time it took
        h2 = fit_tail(m, bb, n, xs, ys, xs[:3], ys[:3], views=1, epochs=1, epoch_size=16, batch_size=8, lr=1e-2,
                      tail_lr=1e-2, weight_decay=0.0, seed=0, cache_file=tmp_path / f"{bb}.npy", log=lambda *_: None)
        assert h2["features_from_cache"]

import math

import numpy as np
import pytest

from rgs_train.focal import class_weights, focal_loss
from rgs_train.metrics import confusion, format_report, report


def test_class_weights_by_hand():
    assert np.allclose(class_weights([2, 1, 1]), [0.5, 0.75, 0.75])
    assert np.allclose(class_weights([0, 10, 30]), [1.0, 0.75, 0.25])
    with pytest.raises(ValueError):
        class_weights([0, 0, 0])
    with pytest.raises(ValueError):
        class_weights([1, -1, 2])


def test_focal_loss_by_hand():
    # logits = log(p), so softmax gives p exactly.
    logits = np.log(np.array([[0.5, 0.25, 0.25], [0.1, 0.1, 0.8]]))
    targets = [0, 2]
    w = [0.5, 0.75, 0.75]
    # sample 0: p = 0.5 -> 0.5 * (0.5)^2 * -ln 0.5 = 0.5 * 0.25 * 0.693147 = 0.0866434
    # sample 1: p = 0.8 -> 0.75 * (0.2)^2 * -ln 0.8 = 0.75 * 0.04 * 0.223144 = 0.0066943
    assert focal_loss(logits, targets, w, gamma=2.0) == pytest.approx(0.0933377, abs=1e-6)
    assert focal_loss(logits, targets, w, gamma=2.0, reduction="mean") == pytest.approx(0.0933377 / 2, abs=1e-6)
    # gamma = 0: weighted cross-entropy
    assert focal_loss(logits, targets, w, gamma=0.0) == pytest.approx(0.5 * math.log(2) - 0.75 * math.log(0.8), abs=1e-9)


def test_focal_loss_focuses_on_hard_examples():
    easy = focal_loss(np.log([[0.9, 0.05, 0.05]]), [0], [1, 1, 1])
    hard = focal_loss(np.log([[0.3, 0.35, 0.35]]), [0], [1, 1, 1])
    ce_ratio = math.log(0.3) / math.log(0.9)
    assert hard / easy > ce_ratio  # focal down-weights the easy sample more than cross-entropy does


def test_focal_loss_bad_input():
    with pytest.raises(ValueError, match="targets"):
        focal_loss(np.zeros((1, 3)), [3], [1, 1, 1])
    with pytest.raises(ValueError, match="shapes"):
        focal_loss(np.zeros((2, 3)), [0], [1, 1, 1])


def test_metrics_by_hand():
    y = [0, 0, 1, 1, 1, 2, 2, 2, 2]
    p = [0, 1, 1, 1, 2, 2, 2, 2, 0]
    m = confusion(y, p)
    assert m.tolist() == [[1, 1, 0], [0, 2, 1], [1, 0, 3]]
    r = report(y, p)
    # no_deploy: P 1/2, R 1/2, F1 1/2; coral: P 2/3, R 2/3; deploy: P 3/4, R 3/4
    assert r["per_class"]["no_deploy"]["f1"] == pytest.approx(0.5)
    assert r["per_class"]["coral"]["precision"] == pytest.approx(2 / 3)
    assert r["per_class"]["deploy"]["recall"] == pytest.approx(0.75)
    assert r["macro_f1"] == pytest.approx((0.5 + 2 / 3 + 0.75) / 3)
    assert r["accuracy"] == pytest.approx(6 / 9)
    text = format_report(r)
    assert "| deploy | 75.00 | 75.00 | 75.00 | 4 |" in text


def test_metrics_absent_class_is_zero_not_nan():
    r = report([1, 1], [1, 1])
    assert r["per_class"]["deploy"] == {"precision": 0.0, "recall": 0.0, "f1": 0.0, "support": 0}
    with pytest.raises(ValueError):
        confusion([0, 3], [0, 0])


def test_macro_f1_averages_every_class_as_the_runtime():
    # The image-level card's test frames: no `no_deploy` frame, none predicted. The runtime's
    # `Confusion::macro_f1` (runtime/src/metrics.rs) has the same case and the same figure.
    y = [1] * 80 + [2] * 116
    p = [1] * 38 + [2] * 42 + [1] * 29 + [2] * 87
    r = report(y, p)
    coral, deploy = r["per_class"]["coral"]["f1"], r["per_class"]["deploy"]["f1"]
    assert r["per_class"]["no_deploy"]["f1"] == 0.0
    assert r["macro_f1"] == pytest.approx((coral + deploy) / 3, abs=1e-15)
    assert r["macro_f1"] == pytest.approx(0.40907029478458057, abs=1e-15)

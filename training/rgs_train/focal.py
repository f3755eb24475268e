"""The paper's multi-class weighted focal loss, numpy reference.

    L = - sum_k w_k * sum_{i in C_k} (1 - p_i)^gamma * log(p_i),   w_k = 1 - |C_k| / N

where p_i is the predicted probability of sample i's true class and |C_k| the number of
training samples of class k (N in total). The torch version in `train.py` is tested against it.
"""

from __future__ import annotations

import numpy as np


def class_weights(counts) -> np.ndarray:
    """w_k = 1 - |C_k| / N from per-class training counts."""
    c = np.asarray(counts, dtype=np.float64)
    if c.ndim != 1 or c.size == 0 or np.any(c < 0) or c.sum() <= 0:
        raise ValueError(f"class counts must be non-negative with a positive sum, got {counts!r}")
    return 1.0 - c / c.sum()


def softmax(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def focal_loss(logits, targets, weights, gamma: float = 2.0, reduction: str = "sum") -> float:
    """Loss of a batch of logits [N, M] with integer targets [N]; reduction "sum" (the
    paper's formula) or "mean" (divided by N, used for training)."""
    logits = np.asarray(logits, dtype=np.float64)
    targets = np.asarray(targets, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    if logits.ndim != 2 or targets.shape != (logits.shape[0],) or w.shape != (logits.shape[1],):
        raise ValueError(f"shapes do not fit: logits {logits.shape}, targets {targets.shape}, weights {w.shape}")
    if np.any(targets < 0) or np.any(targets >= logits.shape[1]):
        raise ValueError(f"targets outside 0..{logits.shape[1] - 1}: {targets}")
    z = logits - logits.max(axis=1, keepdims=True)
    logp_all = z - np.log(np.exp(z).sum(axis=1, keepdims=True))
    logp = logp_all[np.arange(len(targets)), targets]
    p = np.exp(logp)
    per = -w[targets] * (1.0 - p) ** gamma * logp
    if reduction == "sum":
        return float(per.sum())
    if reduction == "mean":
        return float(per.mean())
    raise ValueError(f"unknown reduction `{reduction}` (sum | mean)")

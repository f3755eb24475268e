"""Patch-classification metrics as the paper's Table IV: per-class precision, recall, F1,
macro F1 and the confusion matrix (rows = true class, columns = predicted class).

One definition, shared with the runtime (`rgs eval`, `runtime/src/metrics.rs`): precision,
recall and F1 are 0 where undefined, and the macro F1 is the mean F1 over every class of the
model, a class absent from both the truth and the predictions counting 0 (the image-level
card names such a class and gives the mean over the classes present beside it).

`decision_metrics`: the deploy / no-deploy decisions of the spatial and image-level models."""

from __future__ import annotations

import numpy as np

from . import CLASSES


def confusion(y_true, y_pred, n: int = len(CLASSES)) -> np.ndarray:
    y_true = np.asarray(y_true, dtype=np.int64)
    y_pred = np.asarray(y_pred, dtype=np.int64)
    if y_true.shape != y_pred.shape:
        raise ValueError(f"y_true {y_true.shape} and y_pred {y_pred.shape} differ in shape")
    for name, y in (("y_true", y_true), ("y_pred", y_pred)):
        if y.size and (y.min() < 0 or y.max() >= n):
            raise ValueError(f"{name} has class indices outside 0..{n - 1}")
    m = np.zeros((n, n), dtype=np.int64)
    np.add.at(m, (y_true, y_pred), 1)
    return m


def report(y_true, y_pred, classes=CLASSES) -> dict:
    """Per-class precision/recall/F1 (0 where undefined), macro F1 (the mean over every class
    of `classes`, present or not), accuracy, confusion."""
    m = confusion(y_true, y_pred, len(classes))
    per = {}
    f1s = []
    for k, name in enumerate(classes):
        tp = m[k, k]
        pp = m[:, k].sum()
        ap = m[k, :].sum()
        p = tp / pp if pp else 0.0
        r = tp / ap if ap else 0.0
        f1 = 2 * p * r / (p + r) if p + r else 0.0
        per[name] = {"precision": float(p), "recall": float(r), "f1": float(f1), "support": int(ap)}
        f1s.append(f1)
    total = m.sum()
    return {
        "classes": list(classes),
        "per_class": per,
        "macro_f1": float(np.mean(f1s)),
        "accuracy": float(np.trace(m) / total) if total else 0.0,
        "n": int(total),
        "confusion": m.tolist(),
    }


def format_report(rep: dict) -> str:
    """Markdown: the Table IV columns, then the confusion matrix."""
    cls = rep["classes"]
    lines = ["| class | precision | recall | F1 | support |", "|---|---:|---:|---:|---:|"]
    for c in cls:
        d = rep["per_class"][c]
        lines.append(f"| {c} | {100 * d['precision']:.2f} | {100 * d['recall']:.2f} | {100 * d['f1']:.2f} | {d['support']} |")
    lines.append(f"| **macro F1** | | | **{100 * rep['macro_f1']:.2f}** | {rep['n']} |")
    lines.append("")
    lines.append(f"Accuracy {100 * rep['accuracy']:.2f} %. Confusion matrix (rows = true, columns = predicted):")
    lines.append("")
    lines.append("| true \\ pred | " + " | ".join(cls) + " |")
    lines.append("|---|" + "---:|" * len(cls))
    for c, row in zip(cls, rep["confusion"]):
        lines.append(f"| {c} | " + " | ".join(str(v) for v in row) + " |")
    return "\n".join(lines)


def decision_metrics(y, pred) -> dict:
    """Deploy decisions (1 = deploy, 0 = not) against the truth: precision and recall of
    deploy, F1, accuracy, count and the confusion counts."""
    y, pred = np.asarray(y), np.asarray(pred)
    tp = int(((y == 1) & (pred == 1)).sum())
    fp = int(((y == 0) & (pred == 1)).sum())
    fn = int(((y == 1) & (pred == 0)).sum())
    tn = int(((y == 0) & (pred == 0)).sum())
    p = tp / (tp + fp) if tp + fp else 0.0
    r = tp / (tp + fn) if tp + fn else 0.0
    return {"deploy_precision": p, "deploy_recall": r, "f1": 2 * p * r / (p + r) if p + r else 0.0,
            "accuracy": (tp + tn) / len(y) if len(y) else 0.0, "n": int(len(y)),
            "confusion": {"tp": tp, "fp": fp, "fn": fn, "tn": tn}}

"""Training as the paper: weighted oversampling, colour/blur/flip augmentation, the
multi-class focal loss (w_k = 1 - |C_k|/N, gamma = 2), seeded. Needs PyTorch."""

from __future__ import annotations

import copy
import random
import time

import numpy as np
import torch
import torch.nn.functional as F

from . import MEAN, STD
from .focal import class_weights
from .metrics import report


def end_epoch(history, best, module, ep, epochs, loss, rep, t0, log):
    """One epoch's bookkeeping, shared by every training loop of the toolkit: the history row,
    the log line (when `log` is given), and the best validation macro F1 so far with a copy of
    `module`'s weights then. Returns the new `(macro_f1, state_dict, epoch)`."""
    history.append({"epoch": ep + 1, "loss": loss, "val_macro_f1": rep["macro_f1"],
                    "seconds": time.time() - t0})
    if log is not None:
        log(f"epoch {ep + 1}/{epochs}: loss {loss:.4f}  val macro F1 {rep['macro_f1']:.4f}  "
            f"({time.time() - t0:.0f} s)")
    if rep["macro_f1"] > best[0]:
        return (rep["macro_f1"], copy.deepcopy(module.state_dict()), ep + 1)
    return best

def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True, warn_only=True)


def focal_loss(logits: torch.Tensor, targets: torch.Tensor, weights: torch.Tensor, gamma: float = 2.0,
               reduction: str = "mean") -> torch.Tensor:
    """Torch version of `focal.focal_loss` (same formula; tested against it)."""
    logp = F.log_softmax(logits, dim=1).gather(1, targets[:, None])[:, 0]
    per = -weights[targets] * (1.0 - logp.exp()) ** gamma * logp
    if reduction == "sum":
        return per.sum()
    if reduction == "mean":
        return per.mean()
    raise ValueError(f"unknown reduction `{reduction}` (sum | mean)")


_MEAN = torch.tensor(MEAN).view(1, 3, 1, 1)
_STD = torch.tensor(STD).view(1, 3, 1, 1)


def to_input(batch_uint8: np.ndarray) -> torch.Tensor:
    """uint8 [B, H, W, 3] -> normalised float32 NCHW (as `dataset.normalize`)."""
    x = torch.from_numpy(batch_uint8).permute(0, 3, 1, 2).float() / 255.0
    return (x - _MEAN) / _STD


def downsample(batch_uint8: np.ndarray, size: int, chunk: int = 256) -> torch.Tensor:
    """uint8 [B, 256, 256, 3] -> float32 [B, 3, size, size] in [0,1] through the same bilinear
    resize as `PatchClassifier.forward`; feeding this to the model is then exact (its resize of
    a size x size input is the identity)."""
    out = []
    for i in range(0, len(batch_uint8), chunk):
        x = torch.from_numpy(batch_uint8[i : i + chunk]).permute(0, 3, 1, 2).float() / 255.0
        if x.shape[-1] != size:
            x = F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False)
        out.append(x)
    return torch.cat(out)


def augment(x: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """Per-sample random flips, brightness/contrast/saturation and per-channel colour cast
    (water tint), and Gaussian blur (p = 0.3, sigma 0.5..1.5) of float [B, 3, H, W] in [0,1];
    returns the normalised model input."""
    b = x.shape[0]

    def u(lo, hi, *shape):
        return lo + (hi - lo) * torch.rand(b, *shape, generator=gen)

    hf = torch.rand(b, generator=gen) < 0.5
    vf = torch.rand(b, generator=gen) < 0.5
    x = torch.where(hf.view(b, 1, 1, 1), x.flip(3), x)
    x = torch.where(vf.view(b, 1, 1, 1), x.flip(2), x)
    x = x * u(0.7, 1.3, 1, 1, 1)
    gray = (0.299 * x[:, 0] + 0.587 * x[:, 1] + 0.114 * x[:, 2]).unsqueeze(1)
    m = gray.mean(dim=(2, 3), keepdim=True)
    x = (x - m) * u(0.7, 1.3, 1, 1, 1) + m
    gray = (0.299 * x[:, 0] + 0.587 * x[:, 1] + 0.114 * x[:, 2]).unsqueeze(1)
    x = gray + (x - gray) * u(0.6, 1.4, 1, 1, 1)
    x = x * u(0.9, 1.1, 3, 1, 1)
    x = x.clamp(0.0, 1.0)
    from torchvision.transforms.functional import gaussian_blur

    blur = torch.rand(b, generator=gen) < 0.3
    sig = u(0.5, 1.5)
    for i in torch.nonzero(blur)[:, 0].tolist():
        s = float(sig[i])
        x[i] = gaussian_blur(x[i], kernel_size=[7, 7], sigma=[s, s])
    return (x - _MEAN) / _STD


@torch.no_grad()
def predict_tensor(model, x: torch.Tensor, batch: int = 128) -> np.ndarray:
    model.eval()
    return torch.cat([model(x[i : i + batch]) for i in range(0, len(x), batch)]).numpy()


@torch.no_grad()
def predict(model, x_uint8: np.ndarray, batch: int = 64) -> np.ndarray:
    model.eval()
    out = []
    for i in range(0, len(x_uint8), batch):
        out.append(model(to_input(x_uint8[i : i + batch])).numpy())
    return np.concatenate(out) if out else np.zeros((0, 3), np.float32)


def fit(model, x_train, y_train, x_val, y_val, *, epochs: int, epoch_size: int, batch_size: int,
        lr: float, weight_decay: float, seed: int, log=print) -> dict:
    """Trains in place; restores the epoch with the best validation macro F1. Returns the
    history and the class weights used."""
    seed_everything(seed)
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    counts = np.bincount(y_train, minlength=3)
    w = torch.tensor(class_weights(counts), dtype=torch.float32)
    sample_p = 1.0 / counts[y_train]
    sample_p = sample_p / sample_p.sum()
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay)
    steps = epochs * max(1, epoch_size // batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.15)
    best = (-1.0, None, -1)
    history = []
    t0 = time.time()
    yt = torch.from_numpy(y_train)
    xs = downsample(x_train, model.train_size)
    xv = (downsample(x_val, model.train_size) - _MEAN) / _STD
    for ep in range(epochs):
        model.train()
        idx = rng.choice(len(y_train), size=epoch_size, replace=True, p=sample_p)
        tot, nb = 0.0, 0
        for i in range(0, epoch_size - batch_size + 1, batch_size):
            bi = np.sort(idx[i : i + batch_size])
            xb = augment(xs[bi], gen)
            loss = focal_loss(model(xb), yt[bi], w)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            tot += float(loss.detach())
            nb += 1
        pred = predict_tensor(model, xv).argmax(1)
        best = end_epoch(history, best, model, ep, epochs, tot / max(nb, 1), report(y_val, pred), t0, log)
    model.load_state_dict(best[1])
    return {"history": history, "best_epoch": best[2], "best_val_macro_f1": best[0],
            "class_weights": w.tolist(), "train_counts": counts.tolist(), "seconds": time.time() - t0}


@torch.no_grad()
def features(model, x: torch.Tensor, batch: int = 64) -> torch.Tensor:
    model.eval()
    return torch.cat([model.features(x[i : i + batch]) for i in range(0, len(x), batch)])


def fit_frozen(model, x_train, y_train, x_val, y_val, *, views: int, epochs: int, epoch_size: int,
               batch_size: int, lr: float, weight_decay: float, seed: int, log=print) -> dict:
    """Frozen pretrained features: the backbone (batch norm in eval mode) runs once over the
    clean training patches and `views` augmented copies; the head trains on those features with
    the same oversampling and focal loss. Keeps the epoch with the best validation macro F1."""
    seed_everything(seed)
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    for p in model.features.parameters():
        p.requires_grad_(False)
    t0 = time.time()
    xs = downsample(x_train, model.train_size)
    feats = [features(model, (xs - _MEAN) / _STD)]
    for v in range(views):
        feats.append(torch.cat([features(model, augment(xs[i : i + 256].clone(), gen))
                                for i in range(0, len(xs), 256)]))
        log(f"features: view {v + 2}/{views + 1} done ({time.time() - t0:.0f} s)")
    f_all = torch.cat(feats)
    y_all = torch.from_numpy(np.tile(y_train, views + 1))
    fv = features(model, (downsample(x_val, model.train_size) - _MEAN) / _STD)
    log(f"features of {len(f_all)} training and {len(fv)} validation patches in {time.time() - t0:.0f} s")
    counts = np.bincount(y_train, minlength=3)
    w = torch.tensor(class_weights(counts), dtype=torch.float32)
    yy = y_all.numpy()
    sample_p = 1.0 / counts[yy]
    sample_p = sample_p / sample_p.sum()
    head = model.head
    opt = torch.optim.AdamW(head.parameters(), lr=lr, weight_decay=weight_decay)
    best = (-1.0, None, -1)
    history = []
    for ep in range(epochs):
        head.train()
        idx = rng.choice(len(yy), size=epoch_size, replace=True, p=sample_p)
        tot, nb = 0.0, 0
        for i in range(0, epoch_size - batch_size + 1, batch_size):
            bi = torch.from_numpy(idx[i : i + batch_size])
            loss = focal_loss(head(f_all[bi]), y_all[bi], w)
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss.detach())
            nb += 1
        head.eval()
        with torch.no_grad():
            rep = report(y_val, head(fv).argmax(1).numpy())
        best = end_epoch(history, best, head, ep, epochs, tot / max(nb, 1), rep, t0, None)
    log(f"head: best val macro F1 {best[0]:.4f} at epoch {best[2]}/{epochs} ({time.time() - t0:.0f} s)")
    head.load_state_dict(best[1])
    return {"history": history, "best_epoch": best[2], "best_val_macro_f1": best[0],
            "class_weights": w.tolist(), "train_counts": counts.tolist(), "seconds": time.time() - t0,
            "frozen_views": views}

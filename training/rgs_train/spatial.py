"""The spatial-aggregation CNN (shared/DESIGN.md): conv 3->16->32->64 (3x3, pad 1, batch
norm, ReLU), global average pool, MLP 64->128->64->1, sigmoid; trained on a patch model's
probability grids [3, 4, 7] over Moorea frames.

Frame labels come from the expert points, not from the model: a frame (or sub-window) is
`deploy` iff deploy / (no_deploy + coral) points inside its grid cells > `frame_alpha` (0.4 by
default, the paper's thresholding rule applied to the human labels). 17 photos make too few
frames, so each photo also gives random sub-windows (50-100 % of each side, random place),
and grids are flipped at random while training.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import CLASSES, GRID_COLS, GRID_ROWS, INPUT_SIZE
from .dataset import build_splits, load_moorea, normalize
from .grid import TILING, cell_boxes, cell_of
from .machine import machine
from .metrics import decision_metrics

KEYS = [f"{p}{i}.{n}" for i in (1, 2, 3) for p, ns in (("conv", ("weight", "bias")),
        ("bn", ("weight", "bias", "running_mean", "running_var"))) for n in ns] + \
       [f"fc{i}.{n}" for i in (1, 2, 3) for n in ("weight", "bias")]


def make_net():
    import torch
    from torch import nn

    class SpatialAggregationNet(nn.Module):
        def __init__(self):
            super().__init__()
            ch = (3, 16, 32, 64)
            for i in range(3):
                setattr(self, f"conv{i + 1}", nn.Conv2d(ch[i], ch[i + 1], 3, padding=1))
                setattr(self, f"bn{i + 1}", nn.BatchNorm2d(ch[i + 1]))
            self.fc1 = nn.Linear(64, 128)
            self.fc2 = nn.Linear(128, 64)
            self.fc3 = nn.Linear(64, 1)

        def forward(self, x):  # [N, 3, rows, cols] probabilities -> [N] deploy probability
            for i in (1, 2, 3):
                x = torch.relu(getattr(self, f"bn{i}")(getattr(self, f"conv{i}")(x)))
            x = x.mean(dim=(2, 3))
            x = torch.relu(self.fc1(x))
            x = torch.relu(self.fc2(x))
            return torch.sigmoid(self.fc3(x))[:, 0]

    return SpatialAggregationNet()


def plain_state(net) -> dict[str, np.ndarray]:
    """The state dict the plugin reads: exactly KEYS (no num_batches_tracked), float32."""
    sd = net.state_dict()
    return {k: sd[k].detach().cpu().numpy().astype(np.float32) for k in KEYS}


def forward_numpy(state: dict[str, np.ndarray], grid: np.ndarray, eps: float = 1e-5) -> float:
    """Reference forward pass of the saved weights in numpy (eval-mode batch norm), used to
    check the exported files."""
    x = grid.astype(np.float64)
    for i in (1, 2, 3):
        w, b = state[f"conv{i}.weight"], state[f"conv{i}.bias"]
        cin, rows, cols = x.shape
        pad = np.pad(x, ((0, 0), (1, 1), (1, 1)))
        y = np.zeros((w.shape[0], rows, cols))
        for dy in range(3):
            for dx in range(3):
                y += np.einsum("oc,chw->ohw", w[:, :, dy, dx], pad[:, dy : dy + rows, dx : dx + cols])
        y += b[:, None, None]
        g, beta = state[f"bn{i}.weight"], state[f"bn{i}.bias"]
        m, v = state[f"bn{i}.running_mean"], state[f"bn{i}.running_var"]
        y = (y - m[:, None, None]) / np.sqrt(v[:, None, None] + eps) * g[:, None, None] + beta[:, None, None]
        x = np.maximum(y, 0)
    v = x.mean(axis=(1, 2))
    for i in (1, 2, 3):
        v = state[f"fc{i}.weight"] @ v + state[f"fc{i}.bias"]
        if i < 3:
            v = np.maximum(v, 0)
    return float(1 / (1 + np.exp(-v[0])))


@dataclass
class Window:
    image: str
    top: int
    left: int
    height: int
    width: int
    counts: dict
    label: int  # 1 = deploy
    full: bool = False  # the whole photo


def frame_ratio(counts: dict, rule: str) -> float:
    """deploy / all labelled points ("all", the research code's ratio) or
    deploy / (no_deploy + coral) ("paper", the paper's ratio)."""
    if rule == "all":
        denom = sum(counts.values())
    elif rule == "paper":
        denom = counts["no_deploy"] + counts["coral"]
    else:
        raise ValueError(f"unknown frame ratio `{rule}` (all | paper)")
    return counts["deploy"] / denom if denom else float("inf")


def window_label(points, top, left, height, width, frame_alpha: float, rule: str = "all"):
    """Point counts inside the window's grid cells (`grid.cell_of`: the pixels the cells crop)
    and the frame label they give."""
    counts = {c: 0 for c in CLASSES}
    for p in points:
        if cell_of(p.row - top, p.col - left, height, width) is not None:
            counts[p.label] += 1
    return counts, int(frame_ratio(counts, rule) > frame_alpha)


def sample_windows(im, h, w, n: int, rng, frame_alpha: float, rule: str = "all", min_points: int = 20) -> list[Window]:
    out = []
    cands = [(0, 0, h, w)]
    tries = 0
    while len(cands) < n + 1 and tries < 20 * n:
        tries += 1
        hh = int(h * rng.uniform(0.5, 1.0))
        ww = int(w * rng.uniform(0.5, 1.0))
        cands.append((int(rng.integers(0, h - hh + 1)), int(rng.integers(0, w - ww + 1)), hh, ww))
    for k, (top, left, hh, ww) in enumerate(cands):
        counts, lab = window_label(im.points, top, left, hh, ww, frame_alpha, rule)
        if k == 0 or sum(counts.values()) >= min_points:
            out.append(Window(im.name, top, left, hh, ww, counts, lab, full=k == 0))
    return out


def softmax(z):
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def window_grid(sess, photo, win: Window) -> np.ndarray:
    """Probability grid [3, 4, 7] of the patch model over a window (cells cut as the runtime)."""
    from PIL import Image

    patches = np.empty((GRID_ROWS * GRID_COLS, INPUT_SIZE, INPUT_SIZE, 3), np.uint8)
    for r, c, (left, top, right, bottom) in cell_boxes(win.height, win.width):
        box = (win.left + left, win.top + top, win.left + right, win.top + bottom)
        patches[r * GRID_COLS + c] = np.asarray(photo.crop(box).resize((INPUT_SIZE, INPUT_SIZE), Image.BICUBIC))
    logits = sess.run(None, {sess.get_inputs()[0].name: normalize(patches)})[0]
    return softmax(logits).T.reshape(3, GRID_ROWS, GRID_COLS).astype(np.float32)


def window_data(args, splits, images, sess, rng, log=print) -> dict:
    """split -> (grids [N, 3, 4, 7], labels [N], windows): every photo's whole frame and random
    sub-windows (drawn from `rng` in split and photo order), gridded through the patch model."""
    from PIL import Image

    t0 = time.time()
    data = {}
    for split in ("train", "val", "test"):
        grids, labels, wins = [], [], []
        for name in splits.images[split]:
            im = images[name]
            photo = Image.open(im.path).convert("RGB")
            h, w = photo.height, photo.width
            for win in sample_windows(im, h, w, args.windows, rng, args.frame_alpha, args.frame_ratio):
                grids.append(window_grid(sess, photo, win))
                labels.append(win.label)
                wins.append(win)
        data[split] = (np.stack(grids), np.array(labels, np.float32), wins)
        log(f"{split}: {len(labels)} windows from {len(splits.images[split])} photos, "
            f"{int(sum(labels))} deploy ({time.time() - t0:.0f} s)")
    return data


def decision_results(data: dict, probs: dict) -> dict:
    """The card's figures per split from the grids, labels and the network's probabilities."""
    results = {}
    for split in ("train", "val", "test"):
        x, y, wins = data[split]
        prob = probs[split]
        # the paper's thresholding on the same grids, as a baseline: argmax per cell,
        # ratio deploy / (no_deploy + coral) > 0.4
        am = x.argmax(1).reshape(len(x), -1)
        nd = (am == 2).sum(1)
        other = (am != 2).sum(1)
        thr = (nd / np.maximum(other, 1) > 0.4).astype(int)
        thr_all = (nd / am.shape[1] > 0.4).astype(int)
        full = np.array([w.full for w in wins])
        results[split] = {
            "spatial_alpha_0.3": decision_metrics(y, (prob > 0.3).astype(int)),
            "spatial_alpha_0.5": decision_metrics(y, (prob > 0.5).astype(int)),
            "threshold_alpha_0.4": decision_metrics(y, thr),
            "threshold_all_alpha_0.4": decision_metrics(y, thr_all),
            "windows": len(y),
            "deploy_windows": int(y.sum()),
            "full_frames": {
                "spatial_alpha_0.3": decision_metrics(y[full], (prob[full] > 0.3).astype(int)),
                "threshold_alpha_0.4": decision_metrics(y[full], thr[full]),
                "per_frame": [{"image": w.image, "label": int(w.label), "spatial_prob": float(pr), "threshold": int(t),
                               "grid": g.round(6).tolist()}
                              for w, pr, t, g in zip([w for w in wins if w.full], prob[full], thr[full], x[full])],
            },
        }
    return results


def write_frames_csv(path: Path, data: dict) -> None:
    """The whole photos' frame labels and point counts, per split."""
    with open(path, "w", newline="") as f:
        wr = csv.writer(f, lineterminator="\n")
        wr.writerow(["image", "split", "label", "no_deploy_points", "coral_points", "deploy_points"])
        for split in ("train", "val", "test"):
            for win in data[split][2]:
                if win.full:
                    c = win.counts
                    wr.writerow([win.image, split, "deploy" if win.label else "no_deploy",
                                 c["no_deploy"], c["coral"], c["deploy"]])


def deploy_photos_by_rule(splits, images, frame_alpha: float) -> dict:
    """Whole photos labelled deploy per split under each frame ratio."""
    from PIL import Image

    label_rules = {}
    for rule in ("all", "paper"):
        per = {}
        for split in ("train", "val", "test"):
            per[split] = sum(window_label(images[n].points, 0, 0, *Image.open(images[n].path).size[::-1],
                                          frame_alpha, rule)[1] for n in splits.images[split])
        label_rules[rule] = per
    return label_rules


def run_spatial(args, log=print) -> dict:
    import torch

    from .export import session
    from .train import seed_everything

    torch.set_num_threads(args.threads)
    seed_everything(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    splits = build_splits(Path(args.data), args.seed, args.val_images, args.test_images, coralnet=False)
    images = {im.name: im for im in load_moorea(Path(args.data))}
    sess = session(Path(args.patch_model), args.threads)
    rng = np.random.default_rng(args.seed)
    t0 = time.time()
    data = window_data(args, splits, images, sess, rng, log)
    grid_s = time.time() - t0

    net = make_net()
    xtr, ytr, _ = data["train"]
    xt, yt = torch.from_numpy(xtr), torch.from_numpy(ytr)
    pos = float(ytr.mean())
    wpos, wneg = (1 - pos), pos  # class-balanced BCE, w_k = 1 - |C_k|/N as the patch loss
    opt = torch.optim.AdamW(net.parameters(), lr=3e-3, weight_decay=1e-4)
    gen = torch.Generator().manual_seed(args.seed)
    best = (-1.0, None, -1)
    xv = torch.from_numpy(data["val"][0])
    t1 = time.time()
    for ep in range(args.epochs):
        net.train()
        perm = torch.randperm(len(xt), generator=gen)
        for i in range(0, len(perm), 32):
            bi = perm[i : i + 32]
            if len(bi) < 2:
                continue
            xb = xt[bi]
            hf = torch.rand(len(bi), generator=gen) < 0.5
            vf = torch.rand(len(bi), generator=gen) < 0.5
            xb = torch.where(hf.view(-1, 1, 1, 1), xb.flip(3), xb)
            xb = torch.where(vf.view(-1, 1, 1, 1), xb.flip(2), xb)
            p = net(xb).clamp(1e-6, 1 - 1e-6)
            yb = yt[bi]
            loss = -(wpos * yb * torch.log(p) + wneg * (1 - yb) * torch.log(1 - p)).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        net.eval()
        with torch.no_grad():
            pv = net(xv).numpy()
        acc = decision_metrics(data["val"][1], (pv > 0.3).astype(int))["accuracy"]
        best = (acc, None, ep + 1)  # the last epoch is kept (validation is too small to select on)
    train_s = time.time() - t1
    log(f"trained {args.epochs} epochs in {train_s:.1f} s; last-epoch val accuracy (alpha 0.3) {best[0]:.4f}")

    net.eval()
    probs = {}
    for split in ("train", "val", "test"):
        with torch.no_grad():
            probs[split] = net(torch.from_numpy(data[split][0])).numpy()
    results = decision_results(data, probs)

    state = plain_state(net)
    pt = out / f"{args.name}.pt"
    npz = out / f"{args.name}.npz"
    torch.save({k: torch.from_numpy(v) for k, v in state.items()}, pt)
    np.savez(npz, **state)
    # the saved files must give the network's own outputs
    x0 = data["test"][0][0]
    with torch.no_grad():
        ref = float(net(torch.from_numpy(x0[None]))[0])
    back = {k: v.numpy() for k, v in torch.load(pt, weights_only=True).items()}
    z = np.load(npz)
    for tag, st in (("pt", back), ("npz", {k: z[k] for k in z.files})):
        got = forward_numpy(st, x0)
        if abs(got - ref) > 1e-5:
            raise RuntimeError(f"{tag} weights give {got} but the network {ref}")
    rgsw = None
    conv = Path(__file__).resolve().parents[2] / "plugins" / "spatial-aggregation" / "tools" / "convert_weights.py"
    if conv.exists():
        rgsw = out / f"{args.name}.rgsw"
        r = subprocess.run([sys.executable, str(conv), str(npz), str(rgsw)], capture_output=True, text=True)
        if r.returncode != 0:
            log(f"converter {conv} failed (rc {r.returncode}): {r.stderr.strip()} {r.stdout.strip()}")
            rgsw = None
        else:
            log(f"wrote {rgsw} with {conv}")
    else:
        log(f"no converter at {conv}: .rgsw not written")

    from .sources import moorea_record

    write_frames_csv(out / f"{args.name}.frames.csv", data)
    label_rules = deploy_photos_by_rule(splits, images, args.frame_alpha)
    run = {"name": args.name, "deploy_photos_by_rule": label_rules, "patch_model": str(args.patch_model), "windows_per_photo": args.windows,
           "frame_alpha": args.frame_alpha, "frame_ratio": args.frame_ratio, "epochs": args.epochs, "best_epoch": best[2], "seed": args.seed,
           "grid_seconds": grid_s, "train_seconds": train_s, "results": results, "splits": splits.images,
           "rgsw": str(rgsw) if rgsw else None, "command": "rgs-train " + " ".join(sys.argv[1:]), "tiling": TILING,
           "data": moorea_record(args, splits)}
    from .card import write_spatial_card

    run["machine"] = machine()
    (out / f"{args.name}.json").write_text(json.dumps(run, indent=1) + "\n")
    write_spatial_card(out / f"{args.name}.md", run)
    log(f"wrote {out / (args.name + '.md')}")
    return run

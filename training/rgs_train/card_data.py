"""The parts of a model card that say what the model learnt from, written from the run's data
record (`run["data"]`: `sources.LabelledSet.record` plus the photos and patches of each split,
`pipeline.data_record`), and the card of the torch-free `patch --backbone-onnx` path.

Runs recorded before the data record existed (every committed model under `models/`, all
trained on the whole Moorea set) keep the wording of `card.py` they were written with, so that
`rgs-train card` rewrites their cards byte for byte; every run made now carries its record, and
its card's figures (photos, point or cell labels per class, what each code became, the source
paths, the held-out split's size) are the data's.
"""

from __future__ import annotations

from pathlib import Path

from . import CLASSES
from .metrics import format_report

CELLS = ("floor(H/4) x floor(W/7) from the research code's `np.array_split` offsets, "
         "`training/rgs_train/grid.py`")
CUT = ("- Every patch is cut and resized exactly as the runtime does: crop, bicubic (PIL BICUBIC) "
       "to 256 x 256, [0,1], ImageNet mean/std, RGB, NCHW float32.")


def _n(k: int, word: str) -> str:
    return f"{k:,} {word}{'' if k == 1 else 's'}"


def _classes(per: dict) -> str:
    return ", ".join(f"{c} {per.get(c, 0):,}" for c in CLASSES)


def _split_total(d: dict, split: str, source: str) -> int:
    return sum(d["split_counts"].get(split, {}).get(source, {}).values())


def test_cells(d: dict) -> dict:
    """Class counts of the held-out grid cells."""
    counts = d["split_counts"].get("test", {})
    out = {c: 0 for c in CLASSES}
    for src in ("moorea-cell", "labels"):
        for c, n in counts.get(src, {}).items():
            out[c] += n
    return out


def mapping_table(d: dict) -> list[str]:
    lines = ["| code | class | points | rule |", "|---|---|---:|---|"]
    for r in d["mapping"]:
        lines.append(f"| `{r['code']}` | {r['class'] or 'dropped'} | {r['count']:,} | {r['rule']} |")
    return lines


def source_lines(d: dict) -> list[str]:
    """Where the labels come from and how many of each class: the first bullets of the data section."""
    kind = d["kind"]
    if kind in ("moorea", "points"):
        head = ("Moorea MCR LTER quadrats" if kind == "moorea" else "Point annotations")
        labelset = f", labelset `{d['labelset']}`" if d.get("labelset") else ", no labelset"
        return [
            f"- {head}: `{d['points']}` (photos in `{d['images']}`{labelset}): **{_n(d['photos'], 'photo')}, "
            f"{_n(d['point_labels'], 'point label')}**, {d['points_used']:,} mapped ({_classes(d['points_per_class'])}), "
            f"{d['points_dropped']:,} dropped.",
            "  Mapping of every code of the data (`--map` first, then the Moorea rule of `labels.py`: Off dropped; "
            "Porit, Monti, Fung, Pocill and every labelset code of functional group Hard coral coral; CCA deploy; "
            "Sand, Macro, Turf no_deploy; then a code spelt like a class; any other code dropped), and every "
            "`--map` the data lacks:",
            "",
            *("  " + line for line in mapping_table(d)),
            "",
        ]
    if kind == "patch-labels":
        return [f"- Grid-cell labels: `{d['labels']}` (photos in `{d['images']}`): **{_n(d['photos'], 'photo')}, "
                f"{_n(d['cell_labels'], 'grid-cell label')}** ({_classes(d['cells_per_class'])}), each the label of one "
                "cell of the 4 x 7 grid."]
    return [f"- Photo labels: `{d['labels']}` (photos in `{d['images']}`): **{_n(d['photos'], 'photo')}** "
            f"({_classes(d['image_labels_per_class'])}); every one of a photo's 28 grid cells takes the photo's "
            f"label (weak labels: a deploy photo's coral cells are labelled deploy too), "
            f"{_n(d['cell_labels'], 'grid-cell label')} ({_classes(d['cells_per_class'])})."]


def split_line(run: dict) -> str:
    n = run["data"]["split_photos"]
    return (f"  Splits are grouped by photo (no photo in two splits), chosen by a seeded shuffle (seed {run['seed']}): "
            f"{n['train']} / {n['val']} / {n['test']} photos for train / validation / test.")


def data_section(run: dict, coralnet_text: str, no_coralnet_text: str, point_crops: bool = True) -> str:
    """The card's `## Data` bullets of a run with a data record."""
    d = run["data"]
    lines = source_lines(d)
    if d["kind"] in ("moorea", "points"):
        lines.append(f"- Patches: the paper's 4 x 7 grid cells ({CELLS}, majority of the points inside, ties to "
                     "coral > no_deploy > deploy, cells without points dropped)"
                     + (" and point-centred crops of the cell's size (same scale/aspect as a cell)."
                        if point_crops else "; no point-centred crops on this path."))
    else:
        lines.append(f"- Patches: the labelled grid cells ({CELLS}).")
    lines.append(split_line(run))
    if d["kind"] == "moorea":
        lines.append(coralnet_text if d.get("coralnet") else no_coralnet_text)
    else:
        lines.append("- No CoralNet D3 patches: a set of `--images` is used alone.")
    lines.append(CUT)
    return "\n".join(lines)


def limits(run: dict, moorea_limits: str) -> str:
    """The card's `## Known limits` of a run with a data record."""
    d = run["data"]
    if "split_counts" in d:
        tc = test_cells(d)
        pts = _split_total(d, "test", "moorea-point")
        size = (f"- **Data size.** {_n(d['photos'], 'photo')} in all; the held-out split is "
                f"{_n(d['split_photos']['test'], 'photo')}, so the grid-cell test set is {_n(sum(tc.values()), 'cell')} "
                f"({_classes(tc)})"
                + (f" and {pts:,} point-centred crops" if pts else "")
                + "; a class with few test cells has a wide error bar on its F1.")
    else:  # a frame-level run (image, spatial): its frames are counted in its own tables
        size = (f"- **Data size.** {_n(d['photos'], 'photo')} in all; the held-out split is "
                f"{_n(d['split_photos']['test'], 'photo')}, so the test figures have wide error bars.")
    single = "- Labels are single points: a grid cell's label is the majority of the points in it."
    if d["kind"] == "moorea" and moorea_limits:
        out = []
        for b in moorea_limits.removeprefix("- ").split("\n- "):
            out.append(size if b.startswith("**Tiny data.**") else
                       single if b.startswith("Labels are single points") else "- " + b)
        return "\n".join(out)
    out = [f"- **Not the paper's data.** `{d['images']}`, not the Great Barrier Reef field imagery of the paper; "
           "figures here are not comparable with the paper's Table IV except in kind.", size]
    if d["kind"] in ("moorea", "points"):
        out += ["- **Labels are the mapping's**: a class is what the table above made of each code.", single]
    elif d["kind"] == "patch-labels":
        out.append(f"- Labels are the file's (`{d['labels']}`): pseudo-labels carry their labeler's errors.")
    else:
        out.append("- **Weak labels**: every cell of a photo has the photo's label.")
    return "\n".join(out)


def targets_note(run: dict, cell_counts) -> str:
    """The "what limits it" line of an issue-13 target section, from the run's data."""
    n = run["data"]["split_photos"]
    tc = test_cells(run["data"])
    return (f"- What limits it: the data ({n['train'] + n['val']} labelled photos to learn from, {n['train']} for "
            f"training and {n['val']} for model selection; the grid-cell test set is {sum(tc.values())} cells of "
            f"{n['test']} photos, with only {tc['no_deploy']} `no_deploy` cells, so one cell moves that class's F1 "
            "by several points; the validation macro F1 that picks the epoch is itself noisy) and CPU time (2 shared "
            "cores: the network sees 128 x 128, only the last blocks train, for a few epochs, on one cached "
            "augmented view per patch instead of fresh augmentation every step).")


def _pct(x):
    return f"{100 * x:.2f}"


def write_onnx_head_card(path: Path, run: dict) -> None:
    """The card of a `patch --backbone-onnx` run (numpy head on a frozen ONNX backbone) or of a
    `patch --finetune` run (`run["parent"]`: the parent model's name, path, sha256 and head)."""
    d = run["data"]
    name = run["name"]
    par = run.get("parent")
    if par:
        what = (f"fine-tuned from the parent model `{par['name']}` (`{par['path']}`, sha256 `{par['sha256']}`): "
                f"its trunk up to `{par['feature']}` ({run['features']} features per patch) frozen, its own head "
                f"({', '.join(f'`{n}`' for n in par['head_nodes'])}) trained further in numpy on the labels below, "
                "written by `training/` (`rgs-train patch --finetune`).")
        start = ("starting from the parent's weights (epoch 0 of the history is the parent's head, a candidate "
                 "like every epoch)")
    else:
        what = (f"the frozen ONNX backbone `{run['backbone']}` (`{run['backbone_onnx']}`, sha256 "
                f"`{run['backbone_onnx_sha256']}`, {run['features']} features per patch) with the paper's head "
                "trained in numpy, written by `training/` (`rgs-train patch --backbone-onnx`).")
        start = "from PyTorch's default initialisation"
    files = [f"- `{name}.onnx`: fp32, the {'trunk' if par else 'backbone'} and the head in one graph (no int8 "
             f"variant on this path); ONNX Runtime on the spliced graph gives the numpy head's logits within "
             f"{run['max_abs_diff_graph_vs_numpy']:.1e}.", f"- `{name}.json`: every figure of this card."]
    if run.get("test_split_csv"):
        files.append(f"- `{name}.test-split.csv`: the held-out test cells, `image,row,col,label` (the labels "
                     "trained from), for `rgs eval patches`.")
    replay = (f" The training split also has {par['replay_cells']} Moorea expert grid cells of the photos the "
              "parent trained on (`--finetune-replay`, source `replay`), so that it does not forget them."
              if par and par.get("replay_cells") else "")
    best = (f" Kept: epoch {run['best_epoch']}" + (" (the parent's head: no epoch beat it on the validation photos)"
                                                   if par and run["best_epoch"] == 0 else "") + "."
            if "best_epoch" in run else "")
    lines = [
        f"# Model card: `{name}`", "",
        f"Patch-level classifier (`rgs.level=patch`, `rgs.labeling_scheme={run['labeling_scheme']}`): {what}", "",
        "## Files", *files, "",
        "## Training",
        f"- Head Linear({run['features']}, 512) - ReLU - Dropout(0.15) - Linear(512, 3) on the standardised "
        f"features (the standardisation folded into the first layer), {start}, multi-class focal loss w_k = "
        f"1 - |C_k|/N, gamma = 2, weighted oversampling, AdamW with a cosine schedule, lr {run['lr']}, weight "
        f"decay {run['weight_decay']}, {run['epochs']} epochs x {run['epoch_size']} drawn samples, batch "
        f"{run['batch_size']}, seed {run['seed']}; the epoch with the best validation macro F1 is kept.{best}"
        f"{replay}",
        f"- Time: {run['seconds']:.0f} s, features included.", "",
        "## Data", "",
        data_section(run, "", "", point_crops=False), "",
        "Photo-grouped splits:", "",
    ]
    for split in ("train", "val", "test"):
        lines.append(f"- {split}: " + ", ".join(f"`{n}`" for n in run["splits"][split]))
    lines += ["", "| split | photos | " + " | ".join(CLASSES) + " | cells |", "|---|---:|" + "---:|" * (len(CLASSES) + 1)]
    for split in ("train", "val", "test"):
        per = {c: 0 for c in CLASSES}
        for counts in d["split_counts"].get(split, {}).values():
            for c, n in counts.items():
                per[c] += n
        lines.append(f"| {split} | {d['split_photos'][split]} | " + " | ".join(str(per[c]) for c in CLASSES)
                     + f" | {sum(per.values())} |")
    lines += ["", "## Held-out metrics", ""]
    titles = {"labels": "against the labels trained from", "expert_cells": "against the Moorea expert grid cells"}
    for split, res in run["results"].items():
        for src, rep in res.items():
            lines += [f"### {split} photos, {titles.get(src, src)}", "", format_report(rep), ""]
    if not run["results"]:
        lines += ["No validation or test photos: nothing was held out.", ""]
    lines += ["## Known limits", "", limits(run, ""), "- No int8 variant and no timing on this path.", "",
              "## Reproduce", "", "```", f".venv/bin/{run['command']}", "```", ""]
    path.write_text("\n".join(lines))

//! After the survey (issue 23 §3, docs/after-the-survey.md "Labels back into a model"): the
//! path from a survey's reviewed labels to a new model and what it would have changed, step by
//! step through the real programs, on real Moorea photos:
//!
//! 1. `rgs run` of the shipped patch profile on photos the shipped model never trained on;
//! 2. the reviewer's grid-cell labels for those photos (`image,row,col,label`, what `rgs review`
//!    writes), here the expert points' majority in each cell;
//! 3. `rgs-train patch --finetune` of the shipped model on them (short, CPU), which writes the
//!    new model, its card naming the parent, and the cells it held back;
//! 4. `rgs model pin` of the new model into a new profile;
//! 5. `rgs eval patches --compare` of the old and the new profile on the held-back cells;
//! 6. `rgs replay --reanalyse` of the survey's log with the new profile, whose list of changed
//!    decisions must be what the two logs say.

use crate::common::{moorea_images, python, repo_root, rgs, skip};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The shipped model's own validation and test photos (its card): new to its weights.
const SURVEY: [&str; 6] = [
    "mcr_lter1_fringingreef_pole1-2_qu3_20080415.jpg",
    "mcr_lter1_fringingreef_pole1-2_qu4_20080415.jpg",
    "mcr_lter1_fringingreef_pole1-2_qu5_20080415.jpg",
    "mcr_lter1_fringingreef_pole2-3_qu4_20080415.jpg",
    "mcr_lter1_fringingreef_pole2-3_qu8_20080415.jpg",
    "mcr_lter1_fringingreef_pole3-4_qu2_20080415.jpg",
];

/// The reviewer's labels: each grid cell of the survey's photos labelled with the majority of
/// the expert points inside it (the project's mapping of the Moorea codes), as `rgs review`
/// writes them.
const REVIEW: &str = r#"
import sys
from pathlib import Path
from rgs_train.dataset import load_moorea, moorea_samples
from rgs_train.patch_labels import write_patch_labels
data, out, names = Path(sys.argv[1]), sys.argv[2], sys.argv[3:]
cells = moorea_samples(load_moorea(data), names, kinds=("cell",))
print(write_patch_labels(out, [(c.image, c.row, c.col, c.label) for c in cells]))
"#;

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn ok(what: &str, o: Output) -> String {
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout).to_string(),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "{what} failed:\n{out}{err}");
    out
}

fn rgs_ok(what: &str, args: &[&str]) -> String {
    ok(what, rgs().args(args).output().expect("rgs runs"))
}

/// `rgs-train ARGS` as the docs give it (`rgs_train.cli` of `training/`, in the project's Python).
fn rgs_train(args: &[&str]) -> String {
    let o = Command::new(python())
        .args(["-m", "rgs_train.cli"])
        .args(args)
        .env("PYTHONPATH", repo_root().join("training"))
        .output()
        .expect("python runs");
    ok("rgs-train", o)
}

/// A copy of the shipped layout (profile, model with its card and results, plugin) in `dir`,
/// so the new profile goes beside the old one as `rgs model pin` wants.
fn layout(dir: &Path) -> PathBuf {
    let root = repo_root();
    for (sub, files) in [
        ("profiles", &["patch-threshold.yaml"][..]),
        (
            "models",
            &["mnv2-human-patch.onnx", "mnv2-human-patch.json"][..],
        ),
        ("plugins/dist", &["patch-threshold.wasm"][..]),
    ] {
        std::fs::create_dir_all(dir.join(sub)).expect("mkdir");
        for f in files {
            std::fs::copy(root.join(sub).join(f), dir.join(sub).join(f)).expect("copy");
        }
    }
    std::fs::create_dir_all(dir.join("demo/frames/down")).expect("mkdir");
    dir.join("profiles/patch-threshold.yaml")
}

#[test]
fn reviewed_labels_fine_tune_the_shipped_model_and_replay_lists_what_it_would_have_changed() {
    let Some(images) = moorea_images() else {
        return;
    };
    let data = images.parent().and_then(Path::parent).expect("data root");
    let t0 = std::time::Instant::now();
    let tmp = tempfile::tempdir().expect("tempdir");
    let old = layout(tmp.path());
    let frames = tmp.path().join("frames");
    std::fs::create_dir_all(&frames).expect("mkdir");
    for name in SURVEY {
        if !images.join(name).is_file() {
            skip::skip(format!("{} lacks {name}", images.display()));
            return;
        }
        std::fs::copy(images.join(name), frames.join(name)).expect("copy photo");
    }

    // 1. The survey.
    let survey = tmp.path().join("survey");
    rgs_ok(
        "rgs run",
        &[
            "run",
            "--profile",
            s(&old),
            "--frames",
            s(&frames),
            "--out",
            s(&survey),
            "--progress",
            "never",
        ],
    );
    let log = survey.join("decisions.jsonl");
    let recorded = rgs_log::read_log(&log).expect("survey log").records;
    assert_eq!(recorded.len(), SURVEY.len());

    // 2. The reviewer's labels for the survey's photos.
    let review = tmp.path().join("review.csv");
    let mut py = vec!["-c", REVIEW, s(data), s(&review)];
    py.extend(SURVEY);
    let o = Command::new(python())
        .args(&py)
        .env("PYTHONPATH", repo_root().join("training"))
        .output()
        .expect("python runs");
    let n_labels: usize = ok("review labels", o).trim().parse().expect("count");
    assert!(n_labels > 100, "{n_labels} reviewed cells");

    // 3. The fine-tune of the shipped model on them.
    let models = tmp.path().join("models");
    let parent = models.join("mnv2-human-patch.onnx");
    let t_train = std::time::Instant::now();
    let out = rgs_train(&[
        "patch",
        "--finetune",
        s(&parent),
        "--labels",
        s(&review),
        "--images",
        s(&frames),
        "--data",
        s(data),
        "--name",
        "mnv2-reviewed",
        "--out",
        s(&models),
        "--val-images",
        "1",
        "--test-images",
        "2",
        "--epochs",
        "5",
        "--epoch-size",
        "512",
        "--finetune-replay",
        "100",
    ]);
    let train_s = t_train.elapsed().as_secs_f64();
    eprintln!("{out}rgs-train patch --finetune: {train_s:.1} s");
    let new_model = models.join("mnv2-reviewed.onnx");
    let card = std::fs::read_to_string(models.join("mnv2-reviewed.md")).expect("card");
    let parent_sha = crate::common::fixtures::sha256(&parent);
    assert!(
        card.contains("fine-tuned from the parent model `mnv2-human-patch`")
            && card.contains(&parent_sha),
        "the card names its parent and its sha256:\n{card}"
    );
    let run: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(models.join("mnv2-reviewed.json")).expect("results"),
    )
    .expect("json");
    assert_eq!(run["parent"]["sha256"], parent_sha.as_str());
    assert!(
        run["best_epoch"].as_u64() > Some(0),
        "the fine-tune moved the head on these labels: {}",
        run["train"]
    );
    let held_back = models.join("mnv2-reviewed.test-split.csv");
    assert!(held_back.is_file());

    // 4. The new model pinned into a new profile beside the old one.
    let new = tmp.path().join("profiles/patch-threshold-reviewed.yaml");
    rgs_ok(
        "rgs model pin",
        &[
            "model",
            "pin",
            s(&new_model),
            "--profile",
            s(&old),
            "--out",
            s(&new),
        ],
    );
    let sha = crate::common::fixtures::sha256(&new_model);
    assert!(
        std::fs::read_to_string(&new)
            .expect("profile")
            .contains(&sha)
    );

    // 5. Old against new on the held-back cells.
    let compare = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "patches",
            "--profile",
            s(&old),
            "--compare",
            s(&new),
            s(&held_back),
            "--images",
            s(&frames),
            "--progress",
            "never",
        ];
        args.extend_from_slice(extra);
        rgs_ok("rgs eval patches --compare", &args)
    };
    let table = compare(&[]);
    eprintln!("{table}");
    let v: serde_json::Value = serde_json::from_str(&compare(&["--format", "json"])).expect("json");
    let m = |i: usize, k: &str| v["profiles"][i]["metrics"][k].as_f64().expect("figure");
    let cells = std::fs::read_to_string(&held_back)
        .expect("held-back")
        .lines()
        .count()
        - 1;
    assert!(cells > 0);
    assert_eq!(m(0, "samples") as usize, cells);
    assert_eq!(m(1, "samples") as usize, cells);
    eprintln!(
        "held-back cells {cells}: old accuracy {:.2}% macro F1 {:.2}%; new accuracy {:.2}% macro F1 {:.2}%",
        100.0 * m(0, "accuracy"),
        100.0 * m(0, "macro_f1"),
        100.0 * m(1, "accuracy"),
        100.0 * m(1, "macro_f1")
    );
    assert!(
        m(1, "accuracy") >= m(0, "accuracy") - 0.15 && m(1, "accuracy") > 0.4,
        "the new model is not broken: {v}"
    );
    assert!(table.contains("->") && table.contains(&format!("{cells} patches")));

    // 6. The survey again, with the new profile's model on the same photos.
    let replayed = tmp.path().join("replayed.jsonl");
    let replay = |extra: &[&str]| {
        let mut args = vec![
            "replay",
            s(&log),
            "--profile",
            s(&new),
            "--reanalyse",
            "--progress",
            "never",
        ];
        args.extend_from_slice(extra);
        rgs_ok("rgs replay --reanalyse", &args)
    };
    let rep: serde_json::Value =
        serde_json::from_str(&replay(&["--json", "--out", s(&replayed)])).expect("json");
    let again = rgs_log::read_log(&replayed).expect("replayed log").records;
    assert_eq!(again.len(), recorded.len());
    assert_eq!(rep["reanalysed"], recorded.len() as u64);
    let flipped: Vec<u64> = recorded
        .iter()
        .zip(&again)
        .filter(|(a, b)| a.decision.deploy != b.decision.deploy)
        .map(|(a, _)| a.seq)
        .collect();
    let listed: Vec<u64> = rep["changed"]
        .as_array()
        .expect("changed")
        .iter()
        .map(|d| d["seq"].as_u64().expect("seq"))
        .collect();
    assert_eq!(listed, flipped, "{rep}");
    assert_eq!(rep["deploy_changed"], flipped.len() as u64);
    let patches: usize = recorded
        .iter()
        .zip(&again)
        .map(|(a, b)| {
            let (x, y) = (&a.patch_classes["down"], &b.patch_classes["down"]);
            x.chars().zip(y.chars()).filter(|(p, q)| p != q).count()
        })
        .sum();
    assert!(patches > 0, "the new model calls some patches otherwise");
    assert_eq!(rep["patches_changed"], patches as u64);
    assert!(again.iter().all(|r| r.hashes.model == sha));
    // The text lists the same changes, one line each, with the photo.
    let text = replay(&[]);
    eprintln!("{text}");
    assert!(
        text.contains(&format!("{patches} patches changed class")),
        "{text}"
    );
    assert!(
        text.contains(&format!("{} changed deploy", flipped.len())),
        "{text}"
    );
    let lines: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("changed decisions"))
        .skip(1)
        .take_while(|l| l.starts_with("  seq"))
        .collect();
    assert_eq!(lines.len(), flipped.len(), "{text}");
    for (line, seq) in lines.iter().zip(&flipped) {
        let photo = &recorded[*seq as usize].frames[0].source;
        assert!(
            line.contains(&format!("seq {seq:>6}:")) && line.contains(photo.as_str()),
            "{line}"
        );
    }
    eprintln!(
        "after the survey: {} s in all, {train_s:.1} s of it fine-tuning",
        t0.elapsed().as_secs()
    );
}

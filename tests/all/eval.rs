//! `rgs eval` reproduces the figures of every committed model card (`models/*.json`) from
//! the held-out split, through the real binary on the real Moorea photos (skipped with a
//! message when ../shared/data is absent, a failure under `RGS_REQUIRE_DATA=1`); and
//! `rgs eval coverage` and `--plots` write what they say. A patch card's point-level figures
//! (a cell-sized crop centred on each expert point) come from `rgs eval patches --points` on
//! the annotations of its test photos.
//!
//! Every expectation comes from the committed results JSON, so the test follows retrained
//! models. The runtime resizes with fast_image_resize's Catmull-Rom, the cards' figures come
//! from PIL's bicubic: the same filter, different fixed-point rounding, so a sample near a
//! class boundary may flip. A confusion matrix may move by at most [`MAX_MOVED`] samples;
//! the metrics must then be the one definition (`runtime/src/metrics.rs`,
//! `training/rgs_train/metrics.py`) of the matrix each side counted, and equal the card's
//! when the matrices are equal.

use crate::common;

use common::{moorea_images, python, repo_root, rgs};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Samples a confusion matrix may move from the card's (resize rounding).
const MAX_MOVED: i64 = 2;

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{p:?}: {e}")))
        .unwrap_or_else(|e| panic!("{p:?}: {e}"))
}

/// `rgs eval ARGS... --format json` from the repository root; must succeed.
fn eval_json(args: &[&std::ffi::OsStr]) -> Value {
    let out = rgs()
        .current_dir(repo_root())
        .args(["--log-level", "error", "eval"])
        .args(args)
        .args(["--format", "json"])
        .output()
        .expect("rgs eval");
    assert!(
        out.status.success(),
        "rgs eval {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

fn os<S: AsRef<std::ffi::OsStr> + ?Sized>(s: &S) -> &std::ffi::OsStr {
    s.as_ref()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn matrix(v: &Value) -> Vec<Vec<i64>> {
    v.as_array()
        .expect("a matrix")
        .iter()
        .map(|r| {
            r.as_array()
                .expect("a row")
                .iter()
                .map(|x| x.as_i64().expect("a count"))
                .collect()
        })
        .collect()
}

/// Per-class (precision, recall, F1) and the macro F1 of `m[truth][predicted]` by the one
/// definition: 0 where undefined, the mean over every class.
fn scores(m: &[Vec<i64>]) -> (Vec<[f64; 3]>, f64) {
    let n = m.len();
    let per: Vec<[f64; 3]> = (0..n)
        .map(|k| {
            let tp = m[k][k] as f64;
            let predicted: i64 = m.iter().map(|r| r[k]).sum();
            let support: i64 = m[k].iter().sum();
            let p = if predicted > 0 {
                tp / predicted as f64
            } else {
                0.0
            };
            let r = if support > 0 {
                tp / support as f64
            } else {
                0.0
            };
            let f1 = if p + r > 0.0 {
                2.0 * p * r / (p + r)
            } else {
                0.0
            };
            [p, r, f1]
        })
        .collect();
    let macro_f1 = per.iter().map(|s| s[2]).sum::<f64>() / n as f64;
    (per, macro_f1)
}

fn close(a: f64, b: f64, what: &str) {
    assert!((a - b).abs() < 1e-9, "{what}: {a} vs {b}");
}

/// Compares `rgs eval`'s `metrics` with the card's three-class report (Python's
/// `metrics.report`: `per_class` by name, `macro_f1`, `accuracy`, `confusion`).
fn compare_classes(what: &str, got: &Value, card: &Value) {
    let classes: Vec<&str> = card["classes"]
        .as_array()
        .expect("the card's classes")
        .iter()
        .map(|c| c.as_str().expect("a class"))
        .collect();
    assert_eq!(got["classes"], card["classes"], "{what}: classes");
    let (gm, cm) = (matrix(&got["confusion"]), matrix(&card["confusion"]));
    let moved = moved(&gm, &cm);
    println!(
        "{what}: rgs eval macro F1 {:.4}, card {:.4}; confusion {gm:?}, card {cm:?} ({moved} moved)",
        f(&got["macro_f1"]),
        f(&card["macro_f1"])
    );
    assert!(moved <= MAX_MOVED, "{what}: {moved} samples moved");
    // Each side's figures are the one definition of its own matrix ...
    for (side, v, m) in [("rgs eval", got, &gm), ("card", card, &cm)] {
        let (per, macro_f1) = scores(m);
        close(
            f(&v["macro_f1"]),
            macro_f1,
            &format!("{what}: {side} macro F1"),
        );
        for (k, c) in classes.iter().enumerate() {
            let x = if side == "card" {
                v["per_class"][c].clone()
            } else {
                v["per_class"][k].clone()
            };
            for (j, key) in ["precision", "recall", "f1"].iter().enumerate() {
                close(f(&x[key]), per[k][j], &format!("{what}: {side} {c} {key}"));
            }
        }
    }
    // ... so equal matrices give the card's figures.
    if moved == 0 {
        close(f(&got["macro_f1"]), f(&card["macro_f1"]), what);
        close(f(&got["accuracy"]), f(&card["accuracy"]), what);
    }
    assert_eq!(got["samples"], card["n"], "{what}: samples");
}

fn moved(a: &[Vec<i64>], b: &[Vec<i64>]) -> i64 {
    a.iter()
        .flatten()
        .zip(b.iter().flatten())
        .map(|(x, y)| (x - y).abs())
        .sum::<i64>()
        / 2
}

/// Compares `rgs eval decisions` with a card's decision figures (`deploy_precision`,
/// `deploy_recall`, `f1`, `accuracy`, `n`, `confusion: {tp, fp, fn, tn}`).
fn compare_decisions(what: &str, got: &Value, card: &Value) {
    let c = &card["confusion"];
    let want = matrix(&serde_json::json!([[c["tn"], c["fp"]], [c["fn"], c["tp"]]]));
    let gm = matrix(&got["metrics"]["confusion"]);
    let moved = moved(&gm, &want);
    println!(
        "{what}: rgs eval deploy F1 {:.4} accuracy {:.4}, card {:.4} {:.4}; confusion {gm:?}, card {want:?} ({moved} moved)",
        f(&got["deploy"]["f1"]),
        f(&got["metrics"]["accuracy"]),
        f(&card["f1"]),
        f(&card["accuracy"])
    );
    assert_eq!(got["metrics"]["samples"], card["n"], "{what}: frames");
    assert!(moved <= MAX_MOVED, "{what}: {moved} frames moved");
    let (per, _) = scores(&gm);
    for (j, key) in ["precision", "recall", "f1"].iter().enumerate() {
        close(
            f(&got["deploy"][key]),
            per[1][j],
            &format!("{what}: deploy {key}"),
        );
    }
    if moved == 0 {
        close(
            f(&got["deploy"]["precision"]),
            f(&card["deploy_precision"]),
            what,
        );
        close(f(&got["deploy"]["recall"]), f(&card["deploy_recall"]), what);
        close(f(&got["deploy"]["f1"]), f(&card["f1"]), what);
        close(f(&got["metrics"]["accuracy"]), f(&card["accuracy"]), what);
    }
}

/// The first profile (by name) whose text names `file` under `../models/`.
fn profile_naming(file: &str) -> Option<PathBuf> {
    let mut profiles: Vec<PathBuf> = std::fs::read_dir(repo_root().join("profiles"))
        .expect("profiles/")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    profiles.sort();
    let want = format!("../models/{file}");
    profiles
        .into_iter()
        .find(|p| std::fs::read_to_string(p).is_ok_and(|t| t.contains(&want)))
}

/// The profile that evaluates `models/<file>`: the first that names it, else `template`
/// with its classifier model swapped for this one (a model trained since, without a
/// profile of its own yet), written under `tmp` with the repository's paths made absolute.
fn profile_for(file: &str, template: &str, tmp: &Path) -> PathBuf {
    if let Some(p) = profile_naming(file) {
        return p;
    }
    let model = repo_root().join("models").join(file);
    let o = std::process::Command::new(python())
        .args(["-c", "import hashlib, sys; print(hashlib.sha256(open(sys.argv[1], 'rb').read()).hexdigest())"])
        .arg(&model)
        .output()
        .expect("python");
    assert!(o.status.success(), "sha256 of {}", model.display());
    let sha = String::from_utf8_lossy(&o.stdout).trim().to_string();
    let text = std::fs::read_to_string(repo_root().join(template)).expect("template profile");
    let (mut out, mut in_model) = (String::new(), false);
    for line in text.lines() {
        let t = line.trim_start();
        let indent = &line[..line.len() - t.len()];
        in_model |= t.starts_with("model:");
        if in_model && t.starts_with("path:") {
            out.push_str(&format!("{indent}path: ../models/{file}\n"));
        } else if in_model && t.starts_with("sha256:") {
            out.push_str(&format!("{indent}sha256: \"{sha}\"\n"));
            in_model = false;
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    let out = out.replace("../", &format!("{}/", repo_root().display()));
    let p = tmp.join(format!("{file}.yaml"));
    std::fs::write(&p, out).unwrap();
    println!("no profile names models/{file}: {template} with its model swapped");
    p
}

/// Writes the spatial-aggregation card's windows (`rgs-train spatial`'s, drawn again from its
/// seed exactly as `rgs_train.spatial.window_data` draws them) as a frame CSV.
const WINDOWS_PY: &str = r#"
import csv, json, sys
from pathlib import Path
import numpy as np
from rgs_train.dataset import image_size, load_moorea
from rgs_train.spatial import sample_windows
run = json.load(open(sys.argv[1]))
images = {im.name: im for im in load_moorea(Path(sys.argv[2]))}
rng = np.random.default_rng(run["seed"])
with open(sys.argv[3], "w", newline="") as f:
    out = csv.writer(f, lineterminator="\n")
    out.writerow(["image", "split", "label", "top", "left", "height", "width", "full"])
    for split in ("train", "val", "test"):
        for name in run["splits"][split]:
            h, w = image_size(images[name].path)
            for win in sample_windows(images[name], h, w, run["windows_per_photo"], rng,
                                      run["frame_alpha"], run["frame_ratio"]):
                out.writerow([name, split, "deploy" if win.label else "no_deploy", win.top,
                              win.left, win.height, win.width, int(win.full)])
"#;

fn spatial_windows(card_json: &Path, data_root: &Path, out: &Path) {
    let o = std::process::Command::new(python())
        .current_dir(repo_root())
        .env("PYTHONPATH", repo_root().join("training"))
        .args([os("-c"), os(WINDOWS_PY), card_json.as_os_str()])
        .arg(data_root)
        .arg(out)
        .output()
        .expect("python");
    assert!(
        o.status.success(),
        "drawing the spatial card's windows: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn eval_reproduces_every_model_card() {
    let Some(images) = moorea_images() else {
        return;
    };
    let data_root = images.parent().and_then(Path::parent).expect("data root");
    let mut cards: Vec<PathBuf> = std::fs::read_dir(repo_root().join("models"))
        .expect("models/")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    cards.sort();
    assert!(!cards.is_empty(), "no model card results in models/");
    let tmp = tempfile::tempdir().unwrap();
    for path in &cards {
        let card = read_json(path);
        let name = card["name"].as_str().expect("the card's name").to_string();
        let results = &card["results"];
        if results["fp32"]["test"]["moorea-cell"].is_object() {
            // A patch model: the held-out grid cells (the int8 figures depend on the CPU's
            // integer instructions, see the cards, and are not compared here).
            let profile = profile_for(
                &format!("{name}.onnx"),
                "profiles/patch-threshold.yaml",
                tmp.path(),
            );
            let csv = repo_root().join(format!("models/{name}.test-split.csv"));
            let v = eval_json(&[
                os("patches"),
                os("--profile"),
                profile.as_os_str(),
                csv.as_os_str(),
                os("--images"),
                images.as_os_str(),
            ]);
            let want = &results["fp32"]["test"]["moorea-cell"];
            compare_classes(&format!("{name} grid cells"), &v["metrics"], want);
            assert_eq!(v["metrics"]["samples"], card["test_csv_rows"]);
            let want = &results["fp32"]["test"]["moorea-point"];
            if want.is_object() {
                // The point-level figures: a cell-sized crop centred on every expert point of
                // the test photos, from the annotations themselves.
                let moorea = data_root.join("moorea-mcr-lter");
                let (points, labelset) = (
                    moorea.join("all_annotations.csv"),
                    moorea.join("labelset.csv"),
                );
                let v = eval_json(&[
                    os("patches"),
                    os("--profile"),
                    profile.as_os_str(),
                    os("--points"),
                    points.as_os_str(),
                    os("--labelset"),
                    labelset.as_os_str(),
                    os("--images"),
                    images.as_os_str(),
                    os("--only"),
                    csv.as_os_str(),
                    os("--coralnet-csv"),
                    tmp.path().join(format!("{name}.coralnet.csv")).as_os_str(),
                ]);
                assert_eq!(v["level"], "points", "{name}: point level");
                // The model's class at each point, as CoralNet's annotation CSV: a row per
                // point used, and per class as many as the confusion's predicted column.
                let exported =
                    std::fs::read_to_string(tmp.path().join(format!("{name}.coralnet.csv")))
                        .expect("the CoralNet CSV");
                let mut lines = exported.lines();
                assert_eq!(lines.next(), Some("Name,Row,Column,Label"));
                let labels: Vec<String> = lines
                    .map(|l| l.rsplit(',').next().expect("label").to_string())
                    .collect();
                assert_eq!(Some(labels.len() as u64), v["points"].as_u64(), "{name}");
                let classes = v["metrics"]["classes"].as_array().expect("classes");
                let confusion = v["metrics"]["confusion"].as_array().expect("confusion");
                for (k, class) in classes.iter().enumerate() {
                    let predicted: u64 = confusion
                        .iter()
                        .map(|row| row[k].as_u64().expect("count"))
                        .sum();
                    let exported = labels.iter().filter(|l| Some(l.as_str()) == class.as_str());
                    assert_eq!(exported.count() as u64, predicted, "{name}: {class}");
                }
                assert_eq!(v["points"], want["n"], "{name}: points used");
                assert_eq!(
                    v["photos"].as_u64(),
                    card["splits"]["test"].as_array().map(|a| a.len() as u64),
                    "{name}: the test photos"
                );
                println!(
                    "{name} points: {} used, {} ignored {}",
                    v["points"], v["ignored"], v["ignored_labels"]
                );
                compare_classes(&format!("{name} points"), &v["metrics"], want);
            }
        } else if card["kind"] == "image" {
            // The image-level model: its test photos and their sub-windows, as classes
            // (Table IV) and as deploy decisions (Table III).
            let profile = profile_for(
                &format!("{name}.onnx"),
                "profiles/image-level.yaml",
                tmp.path(),
            );
            let csv = repo_root().join(format!("models/{name}.frames.csv"));
            let plots = tmp.path().join(&name);
            let v = eval_json(&[
                os("decisions"),
                os("--profile"),
                profile.as_os_str(),
                csv.as_os_str(),
                os("--split"),
                os("test"),
                os("--images"),
                images.as_os_str(),
                os("--plots"),
                plots.as_os_str(),
            ]);
            let test = &results["fp32"]["test"];
            compare_decisions(&format!("{name} decisions"), &v, &test["decisions"]);
            compare_classes(&format!("{name} classes"), &v["classes"], &test["classes"]);
            check_plots(&plots, &v, false);
        } else if card["rgsw"].is_string() {
            // The spatial-aggregation CNN: the test photos' windows at the profile's α, and
            // the whole test photos with their network probabilities.
            let rgsw = Path::new(card["rgsw"].as_str().unwrap());
            let rgsw = rgsw.file_name().unwrap().to_string_lossy();
            let profile = profile_naming(&rgsw)
                .unwrap_or_else(|| panic!("no profile in profiles/ uses models/{rgsw}"));
            let patch_model = card["patch_model"].as_str().expect("the patch model");
            assert!(
                std::fs::read_to_string(&profile)
                    .unwrap()
                    .contains(&format!("../{patch_model}")),
                "{}: the spatial CNN was trained on {patch_model}",
                profile.display()
            );
            let windows = tmp.path().join(format!("{name}.windows.csv"));
            spatial_windows(path, data_root, &windows);
            let plots = tmp.path().join(&name);
            let v = eval_json(&[
                os("decisions"),
                os("--profile"),
                profile.as_os_str(),
                windows.as_os_str(),
                os("--split"),
                os("test"),
                os("--images"),
                images.as_os_str(),
                os("--plots"),
                plots.as_os_str(),
            ]);
            let alpha = f(&v["alpha"]);
            let test = &results["test"];
            let key = test
                .as_object()
                .expect("the card's test results")
                .keys()
                .find(|k| {
                    k.strip_prefix("spatial_alpha_")
                        .and_then(|a| a.parse::<f64>().ok())
                        .is_some_and(|a| (a - alpha).abs() < 1e-6)
                })
                .unwrap_or_else(|| panic!("{name}: no test figures at the profile's α {alpha}"));
            compare_decisions(&format!("{name} windows, {key}"), &v, &test[key]);
            assert_eq!(v["metrics"]["samples"], test["windows"]);
            // The whole photos are the windows marked `full`, in the card's order.
            let rows = csv_rows(&windows);
            let full: Vec<&Value> = rows
                .iter()
                .filter(|r| r[1] == "test")
                .zip(v["frames"].as_array().expect("frames"))
                .filter(|(r, _)| r[7] == "1")
                .map(|(_, fr)| fr)
                .collect();
            let per_frame = test["full_frames"]["per_frame"].as_array().unwrap();
            assert_eq!(full.len(), per_frame.len(), "{name}: whole test photos");
            for (got, want) in full.iter().zip(per_frame) {
                let (g, w) = (f(&got["score"]), f(&want["spatial_prob"]));
                println!("{name} {}: p(deploy) {g:.4}, card {w:.4}", want["image"]);
                assert!(
                    got["frame"]
                        .as_str()
                        .unwrap()
                        .contains(want["image"].as_str().unwrap())
                );
                assert_eq!(got["label"], want["label"] == 1);
                assert!((g - w).abs() < 0.02, "{name} {}: {g} vs {w}", want["image"]);
            }
            check_plots(&plots, &v, true);
        } else {
            panic!(
                "{}: a model card this test does not know how to reproduce",
                path.display()
            );
        }
    }
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).expect("CSV");
    r.records()
        .map(|rec| rec.expect("a row").iter().map(str::to_string).collect())
        .collect()
}

/// `--plots DIR`: the PR curve over the score threshold (CSV rows = the JSON's `pr_curve`,
/// recomputed here from the frames' scores; an SVG that parses, a point per row; a PNG), and
/// the α sweep under its own name when the policy uses α.
fn check_plots(dir: &Path, v: &Value, with_alpha: bool) {
    let frames = v["frames"].as_array().expect("frames");
    let curve = v["pr_curve"].as_array().expect("pr_curve");
    let rows = csv_rows(&dir.join("pr-curve.csv"));
    assert!(!rows.is_empty());
    assert_eq!(rows.len(), curve.len());
    let mut last_recall = -1.0;
    for (row, point) in rows.iter().zip(curve) {
        let t: f64 = row[0].parse().unwrap();
        let (p, r): (f64, f64) = (row[1].parse().unwrap(), row[2].parse().unwrap());
        assert!((t - f(&point["threshold"])).abs() < 1e-6);
        let (mut tp, mut fp, mut fneg) = (0, 0, 0);
        for fr in frames {
            let (yes, label) = (
                f(&fr["score"]) >= f(&point["threshold"]),
                fr["label"] == true,
            );
            match (label, yes) {
                (true, true) => tp += 1,
                (false, true) => fp += 1,
                (true, false) => fneg += 1,
                _ => {}
            }
        }
        let want_p = if tp + fp > 0 {
            tp as f64 / (tp + fp) as f64
        } else {
            0.0
        };
        let want_r = if tp + fneg > 0 {
            tp as f64 / (tp + fneg) as f64
        } else {
            0.0
        };
        assert!(
            (p - want_p).abs() < 1e-6 && (r - want_r).abs() < 1e-6,
            "{row:?}"
        );
        assert!(
            r >= last_recall,
            "recall rises as the threshold falls: {row:?}"
        );
        last_recall = r;
    }
    assert!((last_recall - 1.0).abs() < 1e-9 || frames.iter().all(|fr| fr["label"] == false));
    check_svg(&dir.join("pr-curve.svg"), rows.len(), "score threshold");
    check_png(&dir.join("pr-curve.png"));
    let sweep = dir.join("alpha-sweep.csv");
    if !with_alpha {
        assert!(!sweep.exists(), "no α sweep for a policy without α");
        return;
    }
    let rows = csv_rows(&sweep);
    let json = v["sweep"].as_array().expect("sweep");
    assert_eq!(rows.len(), 21);
    assert_eq!(rows.len(), json.len());
    let alpha = f(&v["alpha"]);
    for (row, point) in rows.iter().zip(json) {
        let vals: Vec<f64> = row.iter().map(|x| x.parse().unwrap()).collect();
        for (k, key) in ["alpha", "precision", "recall", "accuracy", "f1"]
            .iter()
            .enumerate()
        {
            assert!((vals[k] - f(&point[key])).abs() < 1e-5, "{key}: {row:?}");
        }
        // The sweep's point at the profile's α is the decisions reported.
        if (vals[0] - alpha).abs() < 1e-6 {
            assert!((vals[1] - f(&v["deploy"]["precision"])).abs() < 1e-5);
            assert!((vals[2] - f(&v["deploy"]["recall"])).abs() < 1e-5);
            assert!((vals[3] - f(&v["metrics"]["accuracy"])).abs() < 1e-5);
        }
    }
    check_svg(&dir.join("alpha-sweep.svg"), 21, "alpha");
    check_png(&dir.join("alpha-sweep.png"));
}

fn check_svg(path: &Path, points: usize, title_has: &str) {
    let text = std::fs::read_to_string(path).expect("SVG");
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{}: not well-formed XML: {e}", path.display()));
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    let circles = doc
        .descendants()
        .filter(|n| n.tag_name().name() == "circle")
        .count();
    assert_eq!(circles, points, "{}: a point per row", path.display());
    assert!(
        doc.descendants()
            .filter(|n| n.tag_name().name() == "text")
            .filter_map(|n| n.text())
            .any(|t| t.contains(title_has)),
        "{}: title naming the {title_has}",
        path.display()
    );
}

fn check_png(path: &Path) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        (img.width(), img.height()),
        (480, 400),
        "{}",
        path.display()
    );
}

#[test]
fn eval_coverage_matches_the_point_counts_of_the_annotations() {
    let Some(base) = common::skip::data_dir("moorea-mcr-lter", "the Moorea MCR LTER set") else {
        return;
    };
    let (points, labelset, images) = (
        base.join("all_annotations.csv"),
        base.join("labelset.csv"),
        base.join("images"),
    );
    let args = [
        os("coverage"),
        os("--profile"),
        os("profiles/patch-threshold.yaml"),
        os("--points"),
        points.as_os_str(),
        os("--labelset"),
        labelset.as_os_str(),
        os("--images"),
        images.as_os_str(),
    ];
    let v = eval_json(&args);
    // The truth, counted here from the files: hard corals / points, `Off` not counted.
    let hard: Vec<String> = {
        let mut r = csv::Reader::from_path(&labelset).unwrap();
        let h = r.headers().unwrap().clone();
        let (code, group) = (
            h.iter().position(|c| c == "Short_Code").unwrap(),
            h.iter().position(|c| c == "Functional_Group").unwrap(),
        );
        r.records()
            .map(Result::unwrap)
            .filter(|rec| &rec[group] == "Hard coral")
            .map(|rec| rec[code].to_string())
            .collect()
    };
    let mut truth: std::collections::BTreeMap<String, (usize, usize)> = Default::default();
    let mut r = csv::Reader::from_path(&points).unwrap();
    let h = r.headers().unwrap().clone();
    let (name, label) = (
        h.iter().position(|c| c == "Name").unwrap(),
        h.iter().position(|c| c == "Label").unwrap(),
    );
    for rec in r.records().map(Result::unwrap) {
        if &rec[label] == "Off" {
            continue;
        }
        let e = truth.entry(rec[name].to_string()).or_default();
        e.1 += 1;
        e.0 += usize::from(hard.iter().any(|c| c == &rec[label]));
    }
    truth.retain(|n, _| images.join(n).is_file());
    let frames = v["frames"].as_array().expect("frames");
    assert_eq!(frames.len(), truth.len(), "one row per annotated photo");
    let mut abs = 0.0;
    for fr in frames {
        let n = fr["frame"].as_str().unwrap();
        let (coral, total) = truth[n];
        assert_eq!(fr["n_points"], total, "{n}");
        close(f(&fr["points"]), coral as f64 / total as f64, n);
        let predicted = f(&fr["predicted"]);
        let patches = predicted * 28.0;
        assert!(
            (patches - patches.round()).abs() < 1e-9,
            "{n}: {predicted} of 28 patches"
        );
        abs += (predicted - f(&fr["points"])).abs();
    }
    let mae = f(&v["mae"]);
    close(mae, abs / frames.len() as f64, "mean absolute error");
    println!(
        "coverage MAE {:.2} points over {} photos",
        mae * 100.0,
        frames.len()
    );
    // The table says the same.
    let out = rgs()
        .current_dir(repo_root())
        .args(["--log-level", "error", "eval"])
        .args(args)
        .output()
        .expect("rgs eval");
    assert!(out.status.success());
    let table = String::from_utf8_lossy(&out.stdout);
    let want = format!(
        "mean absolute error: {:.2} percentage points over {} frames",
        mae * 100.0,
        frames.len()
    );
    assert!(table.contains(&want), "{want:?} not in\n{table}");
    assert_eq!(table.lines().count(), frames.len() + 2, "{table}");
}

#[test]
fn eval_decisions_refuses_a_window_outside_the_photo_and_a_half_box() {
    let Some(images) = moorea_images() else {
        return;
    };
    let photo = std::fs::read_dir(&images)
        .expect("images")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .find(|n| n.ends_with(".jpg"))
        .expect("a photo");
    let dir = tempfile::tempdir().unwrap();
    for (file, text, needle) in [
        (
            "outside.csv",
            format!("image,label,top,left,height,width\n{photo},deploy,0,0,100000,10\n"),
            "reaches outside the",
        ),
        (
            "half.csv",
            format!("image,label,top,left\n{photo},deploy,0,0\n"),
            "missing height,width",
        ),
        (
            "words.csv",
            format!("image,label,top,left,height,width\n{photo},deploy,0,zero,10,10\n"),
            "line 2: left `zero` is not a whole number of pixels",
        ),
    ] {
        let csv = dir.path().join(file);
        std::fs::write(&csv, text).unwrap();
        let out = rgs()
            .current_dir(repo_root())
            .args([
                "eval",
                "decisions",
                "--profile",
                "profiles/image-level.yaml",
            ])
            .arg(&csv)
            .arg("--images")
            .arg(&images)
            .output()
            .expect("rgs eval");
        let err = String::from_utf8_lossy(&out.stderr);
        println!("{file}: {}", err.trim());
        assert!(!out.status.success());
        assert!(err.contains(file), "names the file: {err}");
        assert!(err.contains(needle), "{file}: {err}");
    }
}

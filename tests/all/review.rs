//! `rgs review`: a real survey (`rgs run` on demo frames, the tiny model), reviewed through
//! the real binary in headless Chromium with no route beyond loopback: verdicts and image
//! labels by key, cell corrections by click; the server is killed with SIGKILL mid-review
//! (and a torn journal line left behind) and restarted: the page resumes at the first set not
//! reviewed, nothing lost. The label files hold exactly what was given, `rgs eval` reads
//! them (patches, points, image labels) and so does `rgs-train`'s reader; a second reviewer
//! and `rgs review agreement` give the kappa computed by hand.

use crate::common;

use common::cdp::{Chromium, chromium_binary};
use common::fixtures::*;
use common::skip::skip;
use common::{http, repo_root, rgs};
use serde_json::{Value, json};
use std::io::Write;
use std::net::SocketAddr;
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

const CLASSES: [&str; 3] = ["no_deploy", "coral", "deploy"];

/// A running `rgs review`.
struct ReviewServer {
    child: std::process::Child,
    addr: SocketAddr,
    reader: std::thread::JoinHandle<String>,
}

impl ReviewServer {
    fn start(survey: &Path, reviewer: &str) -> ReviewServer {
        let mut child = rgs()
            .args([
                "review",
                "--order",
                "uncertainty",
                "--listen",
                "127.0.0.1:0",
            ])
            .arg(survey)
            .args(["--reviewer", reviewer])
            .current_dir(repo_root())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("rgs review runs");
        let (rx, reader) = common::stderr_lines(&mut child);
        let addr = common::printed_address(&rx, "review page http://");
        ReviewServer {
            child,
            addr,
            reader,
        }
    }

    /// SIGKILL; what it said on stderr.
    fn kill9(mut self) -> String {
        let pid = self.child.id().to_string();
        let sent = std::process::Command::new("kill")
            .args(["-KILL", &pid])
            .status()
            .expect("kill runs");
        assert!(sent.success());
        let _ = self.child.wait();
        self.reader.join().expect("stderr")
    }
}

fn post(addr: SocketAddr, body: Value) {
    let (code, text) = http(addr, "POST", "/api/label", &[], &body.to_string());
    assert_eq!(code, 200, "{body}: {text}");
}

/// A key pressed in the page (keyDown with its text, keyUp).
fn key(page: &mut Chromium, k: &str) {
    let code = match k {
        "ArrowLeft" | "ArrowRight" => k.to_string(),
        d if d.chars().all(|c| c.is_ascii_digit()) => format!("Digit{d}"),
        l => format!("Key{}", l.to_uppercase()),
    };
    let vk = match k {
        "ArrowLeft" => 37,
        "ArrowRight" => 39,
        l => u32::from(l.to_ascii_uppercase().as_bytes()[0]),
    };
    let text = if k.len() == 1 { k } else { "" };
    for kind in ["keyDown", "keyUp"] {
        page.call(
            "Input.dispatchKeyEvent",
            json!({"type": kind, "key": k, "code": code, "text": if kind == "keyDown" { text } else { "" }, "windowsVirtualKeyCode": vk}),
        );
    }
}

/// A left click in the middle of a grid cell of camera `down`.
fn click_cell(page: &mut Chromium, row: u32, col: u32) {
    let at = page.eval(&format!(
        "JSON.stringify((() => {{ const d = document.querySelector('#cam-down .cell[data-row=\"{row}\"][data-col=\"{col}\"]'); d.scrollIntoView({{block: 'center'}}); const b = d.getBoundingClientRect(); return [b.left + b.width / 2, b.top + b.height / 2]; }})())"
    ));
    let at: Vec<f64> = serde_json::from_str(at.as_str().expect("string")).expect("xy");
    for kind in ["mousePressed", "mouseReleased"] {
        page.call(
            "Input.dispatchMouseEvent",
            json!({"type": kind, "x": at[0], "y": at[1], "button": "left", "clickCount": 1}),
        );
    }
}

/// Waits until the page has `sent` answers and nothing in flight, without an error.
fn saved(page: &mut Chromium, sent: u32) {
    page.wait_for(
        &format!("window.rgsReview.pending === 0 && window.rgsReview.sent === {sent}"),
        Duration::from_secs(30),
    );
    assert_eq!(page.eval("window.rgsReview.errors.length"), Value::from(0));
}

/// The set the page shows.
fn shown_seq(page: &mut Chromium) -> u64 {
    page.eval("window.rgsReview.state.items[window.rgsReview.pos].seq")
        .as_u64()
        .expect("seq")
}

fn open_page(page: &mut Chromium, addr: SocketAddr) {
    page.eval("window.rgsOldPage = true; true");
    page.navigate(&format!("http://{addr}/"));
    page.wait_for(
        "!window.rgsOldPage && window.rgsReview && window.rgsReview.ready && document.querySelectorAll('#cam-down .cell').length === 28 && document.querySelector('#cam-down img').complete && document.querySelector('#cam-down img').naturalWidth > 0",
        Duration::from_secs(30),
    );
}

fn rows(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(text.ends_with('\n'), "{}", path.display());
    text.lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

fn eval_json(args: &[&str]) -> Value {
    let out = rgs()
        .args(args)
        .args(["--format", "json", "--progress", "never"])
        .current_dir(repo_root())
        .output()
        .expect("rgs eval runs");
    assert!(
        out.status.success(),
        "rgs {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("eval json")
}

#[test]
fn a_reviewer_labels_a_survey_by_keys_and_clicks_survives_kill_9_and_agrees_with_another() {
    let Some(chromium) = chromium_binary() else {
        skip("rgs review: chromium is not installed (cargo xtask setup installs it)");
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let (frames, profile, survey) = recorded_survey(tmp.path(), "survey", 6);
    let log = rgs_log::read_log(&survey.join("decisions.jsonl")).expect("log");
    assert_eq!(log.records.len(), 6);
    let rec = |seq: u64| log.records.iter().find(|r| r.seq == seq).expect("record");
    let image = |seq: u64| {
        Path::new(&rec(seq).frames[0].source)
            .file_name()
            .expect("name")
            .to_string_lossy()
            .to_string()
    };
    let model_class = |seq: u64, row: u32, col: u32| -> usize {
        let d = rec(seq).patch_classes["down"].as_bytes()[(row * 7 + col) as usize];
        usize::from(d - b'0')
    };
    // Uncertainty order: |score - α| ascending (α 0 as the reason says), ties by seq.
    let mut expected_order: Vec<(f64, u64)> = log
        .records
        .iter()
        .map(|r| (f64::from(r.decision.score).abs(), r.seq))
        .collect();
    expected_order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let expected_order: Vec<u64> = expected_order.into_iter().map(|(_, s)| s).collect();

    let server = ReviewServer::start(&survey, "ana");
    let mut page = Chromium::launch(chromium, 1280, 1500);
    open_page(&mut page, server.addr);
    let order: Vec<u64> = serde_json::from_str(
        page.eval("JSON.stringify(window.rgsReview.state.items.map(i => i.seq))")
            .as_str()
            .expect("order"),
    )
    .expect("order json");
    assert_eq!(order, expected_order, "score nearest α first");
    let (a, b, c, d) = (order[0], order[1], order[2], order[3]);
    assert_eq!(
        shown_seq(&mut page),
        a,
        "a new review starts at the first set"
    );
    // Set a: cell (0, 1) corrected once (the model's class, then the next), deploy, agree.
    click_cell(&mut page, 0, 1);
    key(&mut page, "3");
    key(&mut page, "a");
    saved(&mut page, 3);
    assert_eq!(shown_seq(&mut page), b, "a verdict moves to the next set");
    // Set b: cell (1, 2) clicked twice, coral, disagree.
    click_cell(&mut page, 1, 2);
    click_cell(&mut page, 1, 2);
    key(&mut page, "2");
    saved(&mut page, 6);
    assert_eq!(
        page.eval("document.querySelectorAll('#cam-down .cell.set').length"),
        Value::from(1)
    );
    let shot = tmp.path().join("review.png");
    page.screenshot(&shot);
    key(&mut page, "d");
    saved(&mut page, 7);
    // Killed mid-review, with half an entry written.
    let said = server.kill9();
    let journal = survey.join("review/ana/journal.jsonl");
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(&journal)
        .expect("journal");
    f.write_all(br#"{"format":1,"at_ms":1765929600123,"revie"#)
        .expect("torn line");
    drop(f);

    let server = ReviewServer::start(&survey, "ana");
    open_page(&mut page, server.addr);
    assert_eq!(
        shown_seq(&mut page),
        c,
        "resumes at the first set not reviewed"
    );
    assert_eq!(page.eval("window.rgsReview.state.entries"), Value::from(7));
    assert!(
        page.eval("document.getElementById('notes').textContent")
            .as_str()
            .is_some_and(|n| n.contains("torn last line")),
        "the page says the torn line was cut off"
    );
    // What set b was given is still there.
    key(&mut page, "ArrowLeft");
    assert_eq!(shown_seq(&mut page), b);
    assert_eq!(
        page.eval("[...document.querySelectorAll('#cam-down .cell.set')].map(e => e.dataset.row + ',' + e.dataset.col).join(' ') + ' ' + document.querySelector('#cam-down .image-label').textContent + ' ' + document.getElementById('verdict').textContent"),
        Value::from("1,2 coral DISAGREE")
    );
    key(&mut page, "ArrowRight");
    assert_eq!(shown_seq(&mut page), c);
    // Set c: no_deploy, the model's class confirmed on every cell, skip; set d: coral, agree.
    key(&mut page, "1");
    key(&mut page, "c");
    key(&mut page, "s");
    saved(&mut page, 3);
    assert_eq!(shown_seq(&mut page), d);
    key(&mut page, "2");
    key(&mut page, "a");
    saved(&mut page, 5);
    // Only loopback resources; a foreign Host is refused; a label that does not fit is too.
    let resources =
        page.eval("JSON.stringify(performance.getEntriesByType('resource').map(e => e.name))");
    let resources: Vec<String> =
        serde_json::from_str(resources.as_str().expect("string")).expect("json");
    assert!(resources.len() >= 4, "{resources:?}");
    for r in &resources {
        assert!(r.starts_with(&format!("http://{}/", server.addr)), "{r}");
    }
    let (code, _) = http(
        server.addr,
        "GET",
        "/api/state",
        &["Host: evil.example"],
        "",
    );
    assert_eq!(code, 421);
    let (code, body) = http(
        server.addr,
        "POST",
        "/api/label",
        &[],
        &json!({"kind": "image", "seq": a, "camera": "down", "label": "sand"}).to_string(),
    );
    assert_eq!(code, 400, "{body}");
    let said_after = server.kill9();
    assert!(said.contains("review page http://"), "{said}");
    assert!(said_after.contains("torn last line"), "{said_after}");

    // The files: exactly what was given.
    let dir = survey.join("review/ana");
    let journal_text = std::fs::read_to_string(&journal).expect("journal");
    assert_eq!(journal_text.lines().count(), 12, "{journal_text}");
    assert!(journal_text.ends_with('\n'));
    let next = |m: usize, k: usize| CLASSES[(m + k) % 3].to_string();
    let mut patches = vec![
        (image(a), 0, 1, next(model_class(a, 0, 1), 1)),
        (image(b), 1, 2, next(model_class(b, 1, 2), 2)),
    ];
    for r in 0..4 {
        for col in 0..7 {
            patches.push((
                image(c),
                r,
                col,
                CLASSES[model_class(c, r, col)].to_string(),
            ));
        }
    }
    patches.sort();
    let mut want = vec![vec![
        "image".to_string(),
        "row".into(),
        "col".into(),
        "label".into(),
    ]];
    want.extend(
        patches
            .iter()
            .map(|(i, r, c, l)| vec![i.clone(), r.to_string(), c.to_string(), l.clone()]),
    );
    assert_eq!(rows(&dir.join("patch-labels.csv")), want);
    let mut images = [
        (image(a), "deploy"),
        (image(b), "coral"),
        (image(c), "no_deploy"),
        (image(d), "coral"),
    ];
    images.sort();
    let mut want = vec![vec!["image".to_string(), "label".into()]];
    want.extend(images.iter().map(|(i, l)| vec![i.clone(), l.to_string()]));
    assert_eq!(rows(&dir.join("image-labels.csv")), want);
    // The points: where the middle of each clicked cell is (128 px cells of a 896 x 512 frame).
    let points = rows(&dir.join("points.csv"));
    assert_eq!(points[0], ["Name", "Row", "Column", "Label"]);
    let mut want_points = [
        (image(a), 64, 192, next(model_class(a, 0, 1), 1)),
        (image(b), 192, 320, next(model_class(b, 1, 2), 2)),
    ];
    want_points.sort();
    assert_eq!(points.len(), 3, "{points:?}");
    for (p, (name, row, col, label)) in points[1..].iter().zip(&want_points) {
        let (r, c): (i64, i64) = (p[1].parse().expect("row"), p[2].parse().expect("col"));
        assert!(
            p[0] == *name && p[3] == *label && (r - row).abs() <= 2 && (c - col).abs() <= 2,
            "{p:?} vs {name} {row} {col} {label}"
        );
    }
    let verdicts = rows(&dir.join("verdicts.csv"));
    assert_eq!(
        verdicts[0],
        [
            "seq", "images", "decision", "score", "verdict", "reviewer", "time"
        ]
    );
    let mut given = [(a, "agree"), (b, "disagree"), (c, "skip"), (d, "agree")];
    given.sort();
    assert_eq!(verdicts.len(), 5);
    for (row, (seq, v)) in verdicts[1..].iter().zip(&given) {
        let r = rec(*seq);
        assert_eq!(
            row[..6],
            [
                seq.to_string(),
                image(*seq),
                if r.decision.deploy {
                    "deploy"
                } else {
                    "no-deploy"
                }
                .to_string(),
                r.decision.score.to_string(),
                v.to_string(),
                "ana".to_string()
            ]
        );
        assert!(row[6].starts_with("20") && row[6].ends_with('Z'), "{row:?}");
    }

    // `rgs eval` and rgs-train read them.
    let frames_s = frames.to_str().expect("utf-8");
    let profile_s = profile.to_str().expect("utf-8");
    let p = eval_json(&[
        "eval",
        "patches",
        "-p",
        profile_s,
        dir.join("patch-labels.csv").to_str().expect("utf-8"),
        "--images",
        frames_s,
    ]);
    assert_eq!(p["metrics"]["samples"], 30, "{p}");
    let pts = eval_json(&[
        "eval",
        "patches",
        "-p",
        profile_s,
        "--points",
        dir.join("points.csv").to_str().expect("utf-8"),
        "--labelset",
        dir.join("labelset.csv").to_str().expect("utf-8"),
        "--images",
        frames_s,
    ]);
    assert_eq!(
        (pts["points"].clone(), pts["ignored"].clone()),
        (json!(2), json!(0)),
        "{pts}"
    );
    let dec = eval_json(&[
        "eval",
        "decisions",
        "-p",
        profile_s,
        dir.join("image-labels.csv").to_str().expect("utf-8"),
        "--log",
        survey.join("decisions.jsonl").to_str().expect("utf-8"),
    ]);
    assert_eq!(dec["metrics"]["samples"], 4, "{dec}");
    let check = r#"
import sys
sys.path.insert(0, "training")
from rgs_train.patch_labels import read_image_labels, read_patch_labels
print(len(read_patch_labels(sys.argv[1])), len(read_image_labels(sys.argv[2])))
"#;
    let py = std::process::Command::new(common::python())
        .args(["-c", check])
        .arg(dir.join("patch-labels.csv"))
        .arg(dir.join("image-labels.csv"))
        .current_dir(repo_root())
        .output()
        .expect("python");
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&py.stdout).trim(), "30 4");

    // A second reviewer, through the page's API.
    let ben = ReviewServer::start(&survey, "ben");
    for (seq, label) in [(a, "deploy"), (b, "coral"), (c, "coral"), (d, "coral")] {
        post(
            ben.addr,
            json!({"kind": "image", "seq": seq, "camera": "down", "label": label}),
        );
    }
    for (seq, v) in [(a, "agree"), (b, "agree"), (c, "disagree"), (d, "agree")] {
        post(
            ben.addr,
            json!({"kind": "verdict", "seq": seq, "verdict": v}),
        );
    }
    for (seq, row, col, label) in [
        (a, 0, 1, next(model_class(a, 0, 1), 1)),
        (b, 1, 2, next(model_class(b, 1, 2), 1)),
        (c, 0, 0, CLASSES[model_class(c, 0, 0)].to_string()),
    ] {
        post(
            ben.addr,
            json!({"kind": "cells", "seq": seq, "camera": "down", "cells": [{"row": row, "col": col, "label": label}]}),
        );
    }
    ben.kill9();
    let out = rgs()
        .args(["review", "agreement"])
        .arg(survey.join("review/ana"))
        .arg(survey.join("review/ben"))
        .args(["--format", "json"])
        .output()
        .expect("agreement");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let agreement: Value = serde_json::from_slice(&out.stdout).expect("json");
    let find = |what: &str, a: &str, b: &str| -> Value {
        agreement["comparisons"]
            .as_array()
            .expect("comparisons")
            .iter()
            .find(|k| k["what"] == what && k["a"] == a && k["b"] == b)
            .cloned()
            .unwrap_or_else(|| panic!("no {what} {a} vs {b}: {agreement}"))
    };
    let close = |v: &Value, x: f64| v.as_f64().is_some_and(|v| (v - x).abs() < 1e-9);
    // Photos: ana d c n c, ben d c c c: p_o 3/4, p_e 7/16, kappa 5/9.
    let images = find("images", "ana", "ben");
    assert_eq!(images["items"], 4);
    assert!(close(&images["kappa"], 5.0 / 9.0), "{images}");
    assert!(close(&images["expected"], 7.0 / 16.0), "{images}");
    // Verdicts, skips out: (agree, agree), (disagree, agree), (agree, agree): p_o 2/3 =
    // p_e, kappa 0.
    let verdicts = find("verdicts", "ana", "ben");
    assert_eq!(verdicts["items"], 3);
    assert!(close(&verdicts["kappa"], 0.0), "{verdicts}");
    // Cells both set: a's and c's the same, b's not.
    let cells = find("patches", "ana", "ben");
    assert_eq!(cells["items"], 3);
    assert!(close(&cells["observed"], 2.0 / 3.0), "{cells}");
    // Each against the model: ana's cells are 2 corrections and 28 confirmations.
    let ana_model = find("patches", "ana", "model");
    assert_eq!(ana_model["items"], 30);
    assert!(close(&ana_model["observed"], 28.0 / 30.0), "{ana_model}");
    let decisions = find("decisions", "ana", "model");
    assert_eq!(decisions["items"], 3);
    assert!(close(&decisions["observed"], 2.0 / 3.0), "{decisions}");
    let table = rgs()
        .args(["review", "agreement"])
        .arg(survey.join("review/ana"))
        .arg(survey.join("review/ben"))
        .output()
        .expect("agreement");
    let text = String::from_utf8_lossy(&table.stdout);
    assert!(text.contains("images") && text.contains("0.556"), "{text}");

    // A journal line that is no entry: refused at start, naming the file and line.
    let eve = survey.join("review/eve");
    std::fs::create_dir_all(&eve).expect("mkdir");
    let first = journal_text
        .lines()
        .next()
        .expect("line")
        .replace("\"ana\"", "\"eve\"");
    std::fs::write(
        eve.join("journal.jsonl"),
        format!("{first}\n{{\"kind\":\"verdict\"}}\n"),
    )
    .expect("write");
    let out = rgs()
        .args(["review", "--listen", "127.0.0.1:0", "--reviewer", "eve"])
        .arg(&survey)
        .output()
        .expect("rgs review");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("review/eve/journal.jsonl:2: "), "{err}");

    let png = image::open(&shot).expect("screenshot decodes");
    assert!(png.width() >= 1000 && png.height() >= 1000);
    let update = |k: &str| std::env::var_os(k).is_some_and(|v| v == "1");
    if update("RGS_BLESS") || update("RGS_UPDATE_DOCS") {
        std::fs::copy(&shot, repo_root().join("docs").join("review.png")).expect("docs");
    }
}

//! One door from a profile to what runs: a profile that `rgs validate` refuses for a plugin
//! check (the classifier level the plugin supports, the α it needs) is refused by every
//! command that takes `--profile` with the same diagnostic (file:line:column, key path,
//! code), exit 2, and nothing runs. And `--model` with `--profile` is refused.

use crate::common;

use common::fixtures::*;
use common::rgs;
use std::path::Path;
use std::process::Output;

/// The validator's finding `code` as it prints it: `error[CODE]: message` and the line
/// under it, `--> FILE:LINE:COLUMN (at `KEY`)`.
fn finding(out: &Output, code: &str) -> String {
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<&str> = text.lines().collect();
    let at = lines
        .iter()
        .position(|l| l.contains(&format!("[{code}]")))
        .unwrap_or_else(|| panic!("no [{code}] finding in:\n{text}"));
    lines[at..(at + 2).min(lines.len())].join("\n")
}

fn rgs_at(dir: &Path, args: &[&std::ffi::OsStr]) -> Output {
    rgs()
        .current_dir(dir)
        .env("NO_COLOR", "1")
        .args(args)
        .output()
        .expect("rgs")
}

fn os<S: AsRef<std::ffi::OsStr> + ?Sized>(s: &S) -> &std::ffi::OsStr {
    s.as_ref()
}

#[test]
fn a_profile_validate_refuses_for_its_plugin_runs_nowhere() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    make_frames(&frames, 3);
    let model = make_model(tmp.path(), "tiny");

    // A log to replay and labelled frames to evaluate, made with a profile that runs.
    let good_out = tmp.path().join("good");
    let good_dir = tmp.path().join("good-profile");
    std::fs::create_dir_all(&good_dir).expect("mkdir");
    let good = write_profile(
        &good_dir,
        &Setup::new(model.clone(), one_camera(&frames), good_out.clone()),
    );
    let ran = rgs_at(
        tmp.path(),
        &[
            os("run"),
            os("--profile"),
            os(&good),
            os("--progress"),
            os("never"),
        ],
    );
    assert!(
        ran.status.success(),
        "{}",
        String::from_utf8_lossy(&ran.stderr)
    );
    let log = good_out.join("decisions.jsonl");
    let frame = std::fs::read_dir(&frames)
        .expect("frames")
        .flatten()
        .map(|e| e.path())
        .min()
        .expect("a frame");
    let labelled = tmp.path().join("labelled");
    for class in ["Deploy", "No-Deploy"] {
        make_frames(&labelled.join(class), 2);
    }

    // The image-level plugin on a patch-level profile: its metadata says `levels: [image]`.
    let bad_out = tmp.path().join("bad");
    let bad = write_profile(
        tmp.path(),
        &Setup {
            plugin: "image-level",
            ..Setup::new(model, one_camera(&frames), bad_out.clone())
        },
    );
    let validated = rgs_at(tmp.path(), &[os("validate"), os(&bad)]);
    assert_eq!(validated.status.code(), Some(1), "validate refuses it");
    let expected = finding(&validated, "plugin-profile");
    assert!(
        expected.contains("profile.yaml:") && expected.contains("classifier.level"),
        "the finding names the file, line and key: {expected}"
    );

    let commands: Vec<(&str, Vec<&std::ffi::OsStr>)> = vec![
        (
            "run",
            vec![
                os("run"),
                os("--profile"),
                os(&bad),
                os("--progress"),
                os("never"),
            ],
        ),
        (
            "replay",
            vec![os("replay"), os(&log), os("--profile"), os(&bad)],
        ),
        (
            "analyze",
            vec![os("analyze"), os("--profile"), os(&bad), os(&frame)],
        ),
        (
            "bench",
            vec![os("bench"), os("--profile"), os(&bad), os(&frames)],
        ),
        ("doctor", vec![os("doctor"), os("--profile"), os(&bad)]),
        (
            "eval decisions",
            vec![
                os("eval"),
                os("decisions"),
                os("--profile"),
                os(&bad),
                os(&labelled),
                os("--progress"),
                os("never"),
            ],
        ),
    ];
    for (name, args) in commands {
        let out = rgs_at(tmp.path(), &args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "rgs {name}: {stderr}");
        assert_eq!(
            finding(&out, "plugin-profile"),
            expected,
            "rgs {name} refuses with validate's diagnostic"
        );
        assert!(
            stderr.contains("is not a valid profile"),
            "rgs {name}: {stderr}"
        );
    }
    assert!(
        !bad_out.join("decisions.jsonl").exists(),
        "the refused run decided nothing"
    );
}

#[test]
fn model_with_profile_is_refused_naming_which_to_give() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let frames = tmp.path().join("frames");
    make_frames(&frames, 1);
    let model = make_model(tmp.path(), "tiny");
    let other = tmp.path().join("other.onnx");
    std::fs::copy(&model, &other).expect("copy");
    let profile = write_profile(
        tmp.path(),
        &Setup::new(model, one_camera(&frames), tmp.path().join("out")),
    );
    for command in ["analyze", "bench"] {
        let out = rgs_at(
            tmp.path(),
            &[
                os(command),
                os("--profile"),
                os(&profile),
                os("--model"),
                os(&other),
                os(&frames),
            ],
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "rgs {command}: {stderr}");
        assert!(
            stderr.contains("--model") && stderr.contains("give --profile alone"),
            "rgs {command} says which to give: {stderr}"
        );
    }
}

#[test]
fn a_camera_folder_that_does_not_exist_is_refused_at_its_key_by_validate_and_run() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let model = make_model(tmp.path(), "tiny");
    let nowhere = tmp.path().join("no-such-folder");
    let out_dir = tmp.path().join("out");
    let profile = write_profile(
        tmp.path(),
        &Setup::new(model, one_camera(&nowhere), out_dir.clone()),
    );
    let validated = rgs_at(tmp.path(), &[os("validate"), os(&profile)]);
    assert_eq!(validated.status.code(), Some(1));
    let expected = finding(&validated, "missing-source");
    assert!(
        expected.contains("cameras[0].source.folder") && expected.contains("profile.yaml:"),
        "{expected}"
    );
    // off the boat (CI, pre-commit) the sources are not checked
    let ci = rgs_at(
        tmp.path(),
        &[os("validate"), os("--no-sources"), os(&profile)],
    );
    assert_eq!(
        ci.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&ci.stdout)
    );
    let ran = rgs_at(
        tmp.path(),
        &[
            os("run"),
            os("--profile"),
            os(&profile),
            os("--progress"),
            os("never"),
        ],
    );
    assert_eq!(ran.status.code(), Some(2));
    assert_eq!(finding(&ran, "missing-source"), expected);
    assert!(!out_dir.join("decisions.jsonl").exists());

    // An empty folder is a warning: validate passes, and says so at the key.
    std::fs::create_dir_all(&nowhere).expect("mkdir");
    let validated = rgs_at(tmp.path(), &[os("validate"), os(&profile)]);
    assert_eq!(validated.status.code(), Some(0));
    assert!(finding(&validated, "empty-source").contains("cameras[0].source.folder"));
}

//! Every shipped profile (`profiles/*.yaml`, each file found there) runs as shipped: `rgs
//! run` over frames of the demo generator's reef (`demo/make_frames.py --scene reef`, one
//! folder per camera folder the profile names, made here) decides every frame set and
//! writes its log. A profile whose header says `NOT RUNNABLE YET` (its model needs weights
//! that cannot be fetched here) must refuse to start for that reason, naming its missing
//! model; the test says so on stderr, and fails once the model exists, so that the line goes.

use crate::common::{python, repo_root, rgs};
use rgs_profile::Source;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Frame sets per run.
const FRAMES: usize = 5;

/// The marker of a shipped profile that cannot run here.
const NOT_RUNNABLE: &str = "NOT RUNNABLE YET";

/// `profiles/*.yaml`, sorted.
fn shipped_profiles() -> Vec<PathBuf> {
    let dir = repo_root().join("profiles");
    let mut out: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    out.sort();
    out
}

/// The reef as camera `name` sees it (`down`, `port`, `starboard`: the last part of the
/// profile's `demo/frames/<name>`), `FRAMES` frames in `dir`.
fn make_frames(dir: &Path, name: &str) {
    let out = std::process::Command::new(python())
        .arg(repo_root().join("demo").join("make_frames.py"))
        .arg(dir)
        .args(["--scene", "reef", "--camera", name])
        .args(["--count", &FRAMES.to_string()])
        .args(["--width", "896", "--height", "512"])
        .current_dir(repo_root())
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "demo/make_frames.py --camera {name}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Per camera id of the profile, the name of its `demo/frames/<name>` folder.
fn camera_folders(profile: &Path, parsed: &rgs_profile::Profile) -> BTreeMap<String, String> {
    parsed
        .cameras
        .iter()
        .map(|c| {
            let Source::Folder(dir) = &c.source else {
                panic!(
                    "{}: camera {} reads no folder: this test knows folder sources only",
                    profile.display(),
                    c.id
                );
            };
            let name = dir
                .as_str()
                .strip_prefix("../demo/frames/")
                .unwrap_or_else(|| {
                    panic!(
                        "{}: camera {} reads {}, not a folder of demo/frames/",
                        profile.display(),
                        c.id,
                        dir.as_str()
                    )
                });
            (c.id.to_string(), name.to_string())
        })
        .collect()
}

#[test]
fn every_shipped_profile_runs_on_the_demo_frames_and_decides_every_frame_set() {
    let profiles = shipped_profiles();
    assert!(!profiles.is_empty(), "no profile in profiles/");
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut made = BTreeMap::new();
    let mut ran = 0;
    for profile in &profiles {
        let file = profile
            .file_name()
            .expect("name")
            .to_string_lossy()
            .to_string();
        let text = std::fs::read_to_string(profile).expect("read profile");
        let parsed = rgs_profile::parse(&text)
            .unwrap_or_else(|d| panic!("{file}: {d:?}"))
            .profile;
        let mut args = vec![
            "run".to_string(),
            "--profile".to_string(),
            profile.display().to_string(),
            "--progress".to_string(),
            "never".to_string(),
        ];
        let folders = camera_folders(profile, &parsed);
        for (camera, name) in &folders {
            let dir = made
                .entry(name.clone())
                .or_insert_with(|| {
                    let dir = tmp.path().join("frames").join(name);
                    make_frames(&dir, name);
                    dir
                })
                .clone();
            args.push("--frames".to_string());
            args.push(format!("{camera}={}", dir.display()));
        }
        let out_dir = tmp.path().join("out").join(&file);
        args.push("--out".to_string());
        args.push(out_dir.display().to_string());
        let run = rgs()
            .args(&args)
            .current_dir(repo_root())
            .output()
            .expect("rgs runs");
        let stderr = String::from_utf8_lossy(&run.stderr);

        let model = parsed
            .classifier
            .model
            .path
            .resolve(&repo_root().join("profiles"));
        if text.contains(NOT_RUNNABLE) {
            assert!(
                !model.exists(),
                "{file} says {NOT_RUNNABLE} but its model {} exists: run it here and drop the line",
                model.display()
            );
            let model_name = model.file_name().expect("model name").to_string_lossy();
            assert!(
                run.status.code() == Some(2) && stderr.contains(model_name.as_ref()),
                "{file} ({NOT_RUNNABLE}) should refuse to start for its missing model {model_name}: {}\n{stderr:.4000}",
                run.status
            );
            eprintln!(
                "shipped_profiles: {file} does not run as shipped: its model {} is not in the repository (the profile says why)",
                model.display()
            );
            continue;
        }
        assert!(
            run.status.success(),
            "{file}: rgs run {}: {stderr:.4000}",
            run.status
        );
        assert!(
            stderr.contains(&format!("{FRAMES} frame sets decided")),
            "{file}: {stderr:.4000}"
        );
        let log = out_dir.join("decisions.jsonl");
        let records = rgs_log::read_log(&log)
            .unwrap_or_else(|e| panic!("{file}: {}: {e}", log.display()))
            .records;
        assert_eq!(records.len(), FRAMES, "{file}: one record per frame set");
        for (i, r) in records.iter().enumerate() {
            assert_eq!(r.seq, i as u64, "{file}");
            assert_eq!(
                r.frames.len(),
                folders.len(),
                "{file} #{i}: a frame of every camera: {:?}",
                r.frames
            );
            assert!(
                r.analysis.is_some() && !r.decision.fail_safe && r.fail_safe_cause.is_none(),
                "{file} #{i}: the model analysed the set and the policy decided: {:?}",
                r.fail_safe_cause
            );
            assert!(
                !r.actuation.is_empty(),
                "{file} #{i}: every dispenser considered the decision"
            );
        }
        ran += 1;
    }
    assert!(ran > 0, "no shipped profile ran: {profiles:?}");
}

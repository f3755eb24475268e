//! The survey fixtures shared by the `rgs run` tests: demo frames with deploy patches, the
//! tiny generated model, and a profile around them.

use super::{python, repo_root};
use std::path::{Path, PathBuf};
use std::process::Command;

pub fn sha256(path: &Path) -> String {
    rgs_profile::sha256_file(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

pub fn run_py(args: &[&str]) {
    let out = Command::new(python())
        .args(args)
        .current_dir(repo_root())
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "python {args:?} failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Frames from the demo generator (small, for speed). The tiny model never calls the demo's
/// sand, rock or coral `deploy`, so frame i gets i % 3 white cells (of the 4 x 7 grid, 128 px
/// square) in its top row, which it does: ratios 0, 1/27 and 2/26, EXIF kept. Without them
/// no frame set deploys and every drop count is zero.
pub fn make_frames(dir: &Path, count: usize) {
    super::demo_frames(dir, count, 7);
    let d = dir.to_str().expect("utf-8");
    let paint = r#"
import glob, sys
from PIL import Image
for i, f in enumerate(sorted(glob.glob(sys.argv[1] + "/*.jpg"))):
    im = Image.open(f)
    exif = im.info.get("exif", b"")
    im = im.convert("RGB")
    for k in range(i % 3):
        im.paste((255, 255, 255), (k * 128, 0, (k + 1) * 128, 128))
    im.save(f, quality=95, exif=exif)
"#;
    run_py(&["-c", paint, d]);
}

/// For a live run: `count` frames of [`make_frames`] made under `dir/made` (sorted, for the
/// test to copy in one at a time) and the empty folder `dir/frames` the run watches.
pub fn live_frames(dir: &Path, count: usize) -> (Vec<PathBuf>, PathBuf) {
    let made_dir = dir.join("made");
    make_frames(&made_dir, count);
    let mut made: Vec<_> = std::fs::read_dir(&made_dir)
        .expect("frames")
        .map(|e| e.expect("entry").path())
        .collect();
    made.sort();
    let frames = dir.join("frames");
    std::fs::create_dir(&frames).expect("mkdir");
    (made, frames)
}

/// A model from rgs-infer's generator: `tiny` (32x32) or `mobilenetv3_small` (256x256).
pub fn make_model(dir: &Path, name: &str) -> PathBuf {
    let d = dir.to_str().expect("utf-8");
    run_py(&["crates/infer/scripts/gen_models.py", d, name]);
    dir.join(format!("{name}.onnx"))
}

pub struct Setup {
    pub vessel: String,
    pub model: PathBuf,
    pub input: u32,
    pub plugin: &'static str,
    pub alpha: f64,
    pub cameras: String,
    pub fusion: &'static str,
    pub trigger: String,
    pub extra_decision: String,
    pub out: PathBuf,
}

impl Setup {
    /// The usual test setup: the tiny model, patch-threshold at alpha 0, unified, stdout.
    pub fn new(model: PathBuf, cameras: String, out: PathBuf) -> Setup {
        Setup {
            vessel: "{ name: RV Test, speed_mps: 1.0, footprint_along_track_m: 5.0 }".into(),
            model,
            input: 32,
            plugin: "patch-threshold",
            alpha: 0.0,
            cameras,
            fusion: "unified",
            trigger: "stdout".into(),
            extra_decision: String::new(),
            out,
        }
    }
}

pub fn plugin_path(name: &str) -> PathBuf {
    repo_root()
        .join("plugins")
        .join("dist")
        .join(format!("{name}.wasm"))
}

/// Points the profile at `wasm` (path and sha256 pin) instead of the built-in
/// patch-threshold that [`write_profile`] names: a profile for a plugin the test built.
pub fn use_plugin(profile: &Path, wasm: &Path) {
    let dist = plugin_path("patch-threshold");
    let text = std::fs::read_to_string(profile)
        .expect("profile")
        .replace(&dist.display().to_string(), &wasm.display().to_string())
        .replace(&sha256(&dist), &sha256(wasm));
    std::fs::write(profile, text).expect("write");
}

pub fn write_profile(dir: &Path, s: &Setup) -> PathBuf {
    let plugin = plugin_path(s.plugin);
    let text = format!(
        r#"version: 1
name: e2e
description: end-to-end test profile
vessel: {vessel}
labeling_scheme: human-patch
classifier:
  level: patch
  backbone: {{ other: test-model }}
  model: {{ path: "{model}", sha256: "{msha}" }}
  classes: [no_deploy, coral, deploy]
  input: {{ width: {input}, height: {input} }}
  output: logits
  grid: {{ rows: 4, cols: 7 }}
  execution_providers:
    - provider: tensorrt
    - provider: cuda
    - provider: cpu
cameras:
{cameras}
fusion: {fusion}
frame_sync: {{ tolerance_ms: 100, on_missing_camera: decide-on-available }}
decision:
  policy: {{ path: "{plugin}", sha256: "{psha}" }}
  alpha: {alpha}
{extra}
dispenser:
  min_spacing_m: 1.0
  inventory: 5
  when_empty: continue-survey
  trigger: {trigger}
outputs:
  decision_log: "{out}/decisions.jsonl"
  overlays: {{ enabled: true, dir: "{out}/overlays" }}
  geojson: "{out}/track.geojson"
  report: "{out}/report.html"
"#,
        vessel = s.vessel,
        model = s.model.display(),
        msha = sha256(&s.model),
        input = s.input,
        cameras = s.cameras,
        fusion = s.fusion,
        plugin = plugin.display(),
        psha = sha256(&plugin),
        alpha = s.alpha,
        extra = s.extra_decision,
        trigger = s.trigger,
        out = s.out.display(),
    );
    let p = dir.join("profile.yaml");
    std::fs::write(&p, text).expect("write profile");
    p
}

/// A survey recorded by `rgs run` (`dir/NAME`): `count` frames of [`make_frames`] in
/// `dir/frames`, one camera, the tiny model. Returns the frames folder, the profile and the
/// survey folder.
pub fn recorded_survey(dir: &Path, name: &str, count: usize) -> (PathBuf, PathBuf, PathBuf) {
    let frames = dir.join("frames");
    make_frames(&frames, count);
    let model = make_model(dir, "tiny");
    let survey = dir.join(name);
    let profile = write_profile(dir, &Setup::new(model, one_camera(&frames), survey.clone()));
    let ran = super::rgs()
        .args(["run", "--progress", "never", "--profile"])
        .arg(&profile)
        .current_dir(repo_root())
        .output()
        .expect("rgs run");
    assert!(
        ran.status.success(),
        "{}",
        String::from_utf8_lossy(&ran.stderr)
    );
    (frames, profile, survey)
}

/// A port and a starboard camera, each on its own folder.
pub fn two_cameras(port: &Path, starboard: &Path) -> String {
    format!(
        "  - {{ id: port, side: port, source: {{ folder: \"{}\" }} }}\n  - {{ id: starboard, side: starboard, source: {{ folder: \"{}\" }} }}",
        port.display(),
        starboard.display()
    )
}

pub fn one_camera(frames: &Path) -> String {
    format!(
        "  - {{ id: down, side: centre, source: {{ folder: \"{}\" }} }}",
        frames.display()
    )
}

/// A live `rgs run --live --profile P --frames F` (stderr read line by line), fed frame by
/// frame by the test: the shape of the GPS, depth and serial-trigger tests.
pub struct LiveRun {
    child: std::process::Child,
    lines: std::sync::mpsc::Receiver<String>,
    reader: std::thread::JoinHandle<String>,
    frames: PathBuf,
    log: PathBuf,
}

impl LiveRun {
    /// Starts the run at log level info; `log` is the decision log it writes.
    pub fn start(profile: &Path, frames: &Path, log: &Path) -> LiveRun {
        let mut child = super::rgs()
            .args([
                "--log-level",
                "info",
                "run",
                "--live",
                "--progress",
                "never",
            ])
            .arg("--profile")
            .arg(profile)
            .arg("--frames")
            .arg(frames)
            .current_dir(repo_root())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("rgs runs");
        let (lines, reader) = super::stderr_lines(&mut child);
        LiveRun {
            child,
            lines,
            reader,
            frames: frames.to_path_buf(),
            log: log.to_path_buf(),
        }
    }

    /// Waits (at most 60 s) for a stderr line containing `what`.
    pub fn wait_for_line(&self, what: &str) {
        loop {
            let line = self
                .lines
                .recv_timeout(std::time::Duration::from_secs(60))
                .unwrap_or_else(|e| panic!("rgs said no `{what}`: {e}"));
            if line.contains(what) {
                return;
            }
        }
    }

    /// The records written so far.
    pub fn records(&self) -> Vec<rgs_log::DecisionRecord> {
        rgs_log::read_log(&self.log)
            .map(|c| c.records)
            .unwrap_or_default()
    }

    /// Copies `made[i]` into the watched folder for each `i` of `range`, each time waiting
    /// (at most 60 s) for its record; a timeout shows what rgs said.
    pub fn feed(&self, made: &[PathBuf], range: std::ops::Range<usize>) {
        for i in range {
            let src = &made[i];
            std::fs::copy(src, self.frames.join(src.file_name().expect("name"))).expect("copy");
            let t = std::time::Instant::now();
            while self.records().len() <= i {
                if t.elapsed() > std::time::Duration::from_secs(60) {
                    let said: Vec<String> = self.lines.try_iter().collect();
                    panic!("no record {i}; rgs said:\n{}", said.join("\n"));
                }
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
        }
    }

    /// Sends `signal` to the run (`TERM`, `KILL`, with kill(1)) and waits for it to end;
    /// its exit status and all it said on stderr.
    pub fn signal(mut self, signal: &str) -> (std::process::ExitStatus, String) {
        let pid = self.child.id().to_string();
        let sent = Command::new("kill")
            .args([&format!("-{signal}"), &pid])
            .status()
            .expect("kill runs");
        assert!(sent.success(), "kill -{signal} {pid}");
        let status = self.child.wait().expect("rgs ends");
        (status, self.reader.join().expect("stderr"))
    }

    /// Ends the run (the `STOP` file); its exit status and all it said on stderr.
    pub fn stop(mut self) -> (std::process::ExitStatus, String) {
        std::fs::write(self.frames.join("STOP"), b"").expect("STOP");
        let status = self.child.wait().expect("rgs ends");
        (status, self.reader.join().expect("stderr"))
    }
}

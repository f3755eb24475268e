//! Pass 2: what the profile means. References exist and match their hashes, sections agree
//! with each other, and the numbers make sense for a boat. Every finding names its key path
//! and the line it is on; all findings are collected, not just the first.

use crate::diagnostic::{Diagnostic, Pass};
use crate::model::{FileRef, Fusion, Level, Profile, Side, Source};
use crate::yaml::Document;
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What pass 2 may look at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SemanticOptions {
    /// Check that referenced files exist and match their sha256 (off for schema-only runs).
    pub check_files: bool,
    /// Check that each camera's source exists (a folder, list or bag that is missing is an
    /// error, one with no frame a warning): on for what reads the cameras (`rgs run`) and
    /// for `rgs validate` (but `--no-sources`, on a machine that is not the boat); off for
    /// what reads a log or labelled frames instead (`replay`, `eval`, `analyze`, Python).
    pub check_sources: bool,
}

impl SemanticOptions {
    /// Every check, the cameras' sources included: what `rgs run` and `rgs validate` do.
    pub fn with_sources() -> SemanticOptions {
        SemanticOptions {
            check_files: true,
            check_sources: true,
        }
    }
}

impl Default for SemanticOptions {
    fn default() -> Self {
        SemanticOptions {
            check_files: true,
            check_sources: false,
        }
    }
}

/// A referenced file whose bytes matched their pin. The bytes are kept: what was hashed is
/// what runs (the model handed to ONNX Runtime, the plugin to wasmtime, the assets to `init`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pinned {
    /// The key path of the reference (`classifier.model`).
    pub key: String,
    /// The resolved path on disk.
    pub path: PathBuf,
    /// The sha256 of `bytes` (lowercase hex; equal to the pin).
    pub sha256: String,
    /// The file's bytes as they were read and hashed.
    pub bytes: Arc<[u8]>,
}

/// The result of pass 2.
#[derive(Debug, Default, Clone)]
pub struct SemanticReport {
    /// Errors and warnings.
    pub diagnostics: Vec<Diagnostic>,
    /// Files that exist and match their pin, with the bytes that were hashed (later passes
    /// and the run use these bytes, never the file again).
    pub verified_files: Vec<Pinned>,
}

/// Runs every semantic check.
pub fn check(
    profile: &Profile,
    doc: &Document,
    base_dir: &Path,
    opts: SemanticOptions,
) -> SemanticReport {
    let mut c = Checker {
        doc,
        base_dir,
        report: SemanticReport::default(),
    };
    c.labeling_and_level(profile);
    c.grid(profile);
    c.latency(profile);
    c.depth(profile);
    c.providers(profile);
    c.cameras(profile);
    c.fusion(profile);
    c.decision(profile);
    c.dispenser_and_outputs(profile);
    if opts.check_files {
        c.files(profile);
        if opts.check_sources {
            c.sources(profile);
        }
    }
    c.report
}

struct Checker<'a> {
    doc: &'a Document,
    base_dir: &'a Path,
    report: SemanticReport,
}

impl Checker<'_> {
    fn error(&mut self, code: &'static str, path: &str, message: String) {
        let pos = self.doc.position_of(path);
        self.report
            .diagnostics
            .push(Diagnostic::error(Pass::Semantic, code, path, message).at(pos));
    }

    fn warning(&mut self, code: &'static str, path: &str, message: String) {
        let pos = self.doc.position_of(path);
        self.report
            .diagnostics
            .push(Diagnostic::warning(Pass::Semantic, code, path, message).at(pos));
    }

    fn labeling_and_level(&mut self, p: &Profile) {
        let scheme = p.labeling_scheme;
        if scheme.level() != p.classifier.level {
            self.error(
                "level-mismatch",
                "classifier.level",
                format!(
                    "labeling scheme `{}` produces {} model, but `classifier.level` is `{}`",
                    scheme.as_str(),
                    match scheme.level() {
                        Level::Image => "an image-level",
                        Level::Patch => "a patch-level",
                    },
                    p.classifier.level.as_str()
                ),
            );
        }
    }

    fn grid(&mut self, p: &Profile) {
        let c = &p.classifier;
        if c.level == Level::Image && c.grid.is_some() {
            self.error(
                "grid-at-image-level",
                "classifier.grid",
                "an image-level classifier sees the whole frame: remove `classifier.grid` or set `classifier.level: patch`".to_string(),
            );
        }
        if let Some(g) = c.grid
            && g.cells() > 1024
        {
            self.error(
                "grid-too-large",
                "classifier.grid",
                format!(
                    "a {} x {} grid is {} patches per frame; at most 1024",
                    g.rows,
                    g.cols,
                    g.cells()
                ),
            );
        }
    }

    /// The depth range, its echo sounder, and the cameras' geometry.
    fn depth(&mut self, p: &Profile) {
        if let Some(range) = p.vessel.depth_m {
            if range.min.get() >= range.max.get() {
                self.error(
                    "depth-range",
                    "vessel.depth_m",
                    format!(
                        "`min` ({} m) must be less than `max` ({} m)",
                        range.min.get(),
                        range.max.get()
                    ),
                );
            }
            if p.gps.is_none() {
                self.error(
                    "depth-without-sounder",
                    "vessel.depth_m",
                    "the depth comes from the echo sounder's `DPT` or `DBT` sentences on the `gps:` input, and this profile has none: no device would ever drop".to_string(),
                );
            }
        }
        for (i, cam) in p.cameras.iter().enumerate() {
            if cam.fov_deg.is_some() && cam.draft_m.is_none() {
                self.warning(
                    "fov-without-draft",
                    &format!("cameras[{i}].fov_deg"),
                    format!(
                        "camera `{}` gives its field of view but not its `draft_m`: its footprint cannot follow the depth, the fixed footprint is used",
                        cam.id
                    ),
                );
            }
        }
    }

    fn latency(&mut self, p: &Profile) {
        let v = &p.vessel;
        match (v.time_in_view_ms(), v.latency_budget_ms) {
            (None, None) => self.error(
                "no-latency-budget",
                "vessel",
                "give `vessel.footprint_along_track_m` (the budget is derived from it and the speed) or `vessel.latency_budget_ms`".to_string(),
            ),
            (Some(in_view), Some(budget)) if budget.get() > in_view => self.error(
                "budget-exceeds-time-in-view",
                "vessel.latency_budget_ms",
                format!(
                    "a budget of {} ms is longer than the {:.0} ms a spot stays in view ({} m footprint at {} m/s): the boat would pass the spot before deciding",
                    budget.get(),
                    in_view,
                    v.footprint_along_track_m.map(|f| f.get()).unwrap_or_default(),
                    v.speed_mps.get()
                ),
            ),
            _ => {}
        }
        // A unit slip is the likely cause: 3.6 km/h is 1 m/s.
        if v.speed_mps.get() > 3.0 {
            self.warning(
                "fast-vessel",
                "vessel.speed_mps",
                format!(
                    "{} m/s ({:.1} knots) is fast for a survey (the paper: about 1 m/s): is this km/h? In m/s it is {:.2}",
                    v.speed_mps.get(),
                    v.speed_mps.get() * 3600.0 / 1852.0,
                    v.speed_mps.get() / 3.6
                ),
            );
        }
        // Reading, analysing and deciding a frame set takes time on any machine.
        if let Some(budget) = v.effective_latency_budget_ms()
            && budget < MIN_PLAUSIBLE_BUDGET_MS
        {
            let key = if v.latency_budget_ms.is_some() {
                "vessel.latency_budget_ms"
            } else {
                "vessel.footprint_along_track_m"
            };
            self.warning(
                "no-time-to-decide",
                key,
                format!(
                    "the latency budget is {budget:.0} ms: too little to read, analyse and decide a frame set (under {MIN_PLAUSIBLE_BUDGET_MS:.0} ms most would be late; `rgs bench` measures this machine's time per frame)"
                ),
            );
        }
        self.timed_drops(p);
        // The GPS refuses fixes faster than its maximum: at or below the survey speed it
        // would refuse the boat's own track.
        if let Some(g) = &p.gps
            && g.max_speed_mps.get() <= v.speed_mps.get()
        {
            self.error(
                "gps-max-speed-below-survey-speed",
                "gps.max_speed_mps",
                format!(
                    "the GPS would refuse fixes faster than {} m/s, but the boat surveys at {} m/s (`vessel.speed_mps`): give a maximum well above the survey speed (default 10)",
                    g.max_speed_mps.get(),
                    v.speed_mps.get()
                ),
            );
        }
    }

    /// A timed drop's lead: the time from capture to the dispenser over the spot, less the
    /// actuator's delay, is what is left to decide in.
    fn timed_drops(&mut self, p: &Profile) {
        let d = &p.dispenser;
        let Some(offset) = d.offset_m else {
            if d.lead_ms > 0 {
                self.warning(
                    "lead-without-offset",
                    "dispenser.lead_ms",
                    format!(
                        "`lead_ms: {}` is used only for timed drops: give `dispenser.offset_m` (where the dispenser sits from the camera's view centre), or triggers go out as soon as each decision is made",
                        d.lead_ms
                    ),
                );
            }
            return;
        };
        let speed = p.vessel.speed_mps.get();
        let left = offset.along.get() / speed * 1000.0 - f64::from(d.lead_ms);
        if left < MIN_PLAUSIBLE_BUDGET_MS {
            self.warning(
                "dispenser-too-close",
                "dispenser.offset_m.along",
                format!(
                    "a dispenser {} m aft of the view centre at {speed} m/s, with a {} ms lead, leaves {left:.0} ms from capture to trigger: too little to analyse and decide, most drops would be late",
                    offset.along.get(),
                    d.lead_ms
                ),
            );
        }
    }

    fn providers(&mut self, p: &Profile) {
        let mut seen = BTreeSet::new();
        for (i, ep) in p.classifier.execution_providers.iter().enumerate() {
            if !seen.insert(ep.name()) {
                self.error(
                    "duplicate-provider",
                    &format!("classifier.execution_providers[{i}]"),
                    format!("execution provider `{}` is listed twice", ep.name()),
                );
            }
        }
    }

    fn cameras(&mut self, p: &Profile) {
        let mut seen: BTreeMap<&str, usize> = BTreeMap::new();
        for (i, cam) in p.cameras.iter().enumerate() {
            if let Some(first) = seen.insert(cam.id.as_str(), i) {
                self.error(
                    "duplicate-camera-id",
                    &format!("cameras[{i}].id"),
                    format!("camera id `{}` is already used by cameras[{first}]", cam.id),
                );
            }
        }
    }

    fn fusion(&mut self, p: &Profile) {
        let Fusion::PerSide(sides) = &p.fusion else {
            return;
        };
        if sides.is_empty() {
            self.error(
                "per-side-without-sides",
                "fusion.per-side",
                "per-side fusion needs the sides that have a dispenser, e.g. `[port, starboard]`"
                    .to_string(),
            );
        }
        let mut seen = BTreeSet::new();
        for (i, side) in sides.iter().enumerate() {
            let path = format!("fusion.per-side[{i}]");
            if !seen.insert(*side) {
                self.error(
                    "duplicate-side",
                    &path,
                    format!("side `{}` is listed twice", side.as_str()),
                );
            }
            if *side == Side::Centre {
                self.error(
                    "centre-dispenser",
                    &path,
                    "per-side fusion is for dispensers on `port` and `starboard`; a `centre` camera belongs to unified fusion".to_string(),
                );
            } else if !p.cameras.iter().any(|c| c.side == *side) {
                self.error(
                    "side-without-camera",
                    &path,
                    format!(
                        "per-side fusion names side `{}` but no camera has `side: {}`",
                        side.as_str(),
                        side.as_str()
                    ),
                );
            }
        }
        for (i, cam) in p.cameras.iter().enumerate() {
            if !sides.contains(&cam.side) && cam.side != Side::Centre {
                self.error(
                    "camera-side-unused",
                    &format!("cameras[{i}].side"),
                    format!(
                        "camera `{}` looks at side `{}`, which per-side fusion does not name: its frames would never decide anything",
                        cam.id,
                        cam.side.as_str()
                    ),
                );
            }
        }
    }

    fn decision(&mut self, p: &Profile) {
        let mut names = BTreeSet::new();
        for (i, s) in p.decision.shadow.iter().enumerate() {
            if !names.insert(s.name.as_str()) {
                self.error(
                    "duplicate-shadow-name",
                    &format!("decision.shadow[{i}].name"),
                    format!("shadow policy name `{}` is used twice", s.name),
                );
            }
        }
        let budget = p.vessel.effective_latency_budget_ms();
        let call = f64::from(p.decision.limits.time_per_call_ms.get());
        if let Some(b) = budget
            && call > b
        {
            self.error(
                "plugin-time-exceeds-budget",
                "decision.limits.time_per_call_ms",
                format!(
                    "the policy may take {call} ms per call, more than the whole {b:.0} ms frame budget"
                ),
            );
        }
    }

    fn dispenser_and_outputs(&mut self, p: &Profile) {
        let o = &p.outputs;
        if o.overlays.enabled && o.overlays.dir.is_none() {
            self.error(
                "overlays-without-dir",
                "outputs.overlays",
                "overlays are enabled but `outputs.overlays.dir` is not set".to_string(),
            );
        }
        if let (Some(f), Some(d)) = (&o.frames, &o.overlays.dir)
            && f.dir.resolve(self.base_dir) == d.resolve(self.base_dir)
        {
            self.error(
                "output-collision",
                "outputs.frames.dir",
                "`outputs.frames.dir` is the overlays' folder: give the frame copies a folder of their own".to_string(),
            );
        }
        let mut targets: Vec<(&str, String)> = vec![(
            "outputs.decision_log",
            o.decision_log.resolve(self.base_dir).display().to_string(),
        )];
        if let Some(g) = &o.geojson {
            targets.push((
                "outputs.geojson",
                g.resolve(self.base_dir).display().to_string(),
            ));
        }
        if let Some(k) = &o.kml {
            targets.push((
                "outputs.kml",
                k.resolve(self.base_dir).display().to_string(),
            ));
        }
        if let Some(r) = &o.report {
            targets.push((
                "outputs.report",
                r.resolve(self.base_dir).display().to_string(),
            ));
        }
        for i in 0..targets.len() {
            for j in 0..i {
                if targets[i].1 == targets[j].1 {
                    let (a, b) = (targets[j].0, targets[i].0);
                    self.error(
                        "output-collision",
                        b,
                        format!("`{b}` is the same file as `{a}`: one would overwrite the other"),
                    );
                }
            }
        }
        if p.dispenser.inventory == 0 {
            self.warning(
                "empty-dispenser",
                "dispenser.inventory",
                "the dispenser starts empty: no device will be dropped".to_string(),
            );
        }
    }

    /// Each camera's source as `rgs run` will open it: missing, or not the kind of file the
    /// key says, is an error at the key; a folder or list with no frame in it is a warning
    /// (the run would decide every frame set fail-safe for want of that camera). A watched
    /// folder may start empty (the camera writes into it), but must exist.
    fn sources(&mut self, p: &Profile) {
        let streams = p
            .cameras
            .iter()
            .filter(|c| matches!(c.source, Source::Rtsp(_)))
            .count();
        for (i, cam) in p.cameras.iter().enumerate() {
            if streams > 0 && !matches!(cam.source, Source::Rtsp(_)) {
                // A stream survey is live: its frame sets are each camera's newest frame.
                self.error(
                    "mixed-sources",
                    &format!("cameras[{i}].source"),
                    format!(
                        "camera `{}` is not an `rtsp` stream, but {} of the profile's cameras {}: a survey on streams takes every camera from a stream (replace them all with --frames to analyse copies)",
                        cam.id,
                        streams,
                        if streams == 1 { "is" } else { "are" }
                    ),
                );
                continue;
            }
            let (key, rel, kind) = match &cam.source {
                // Reached when the run starts (and by `rgs doctor`), not when it is checked.
                Source::Rtsp(_) => continue,
                Source::Folder(d) => (format!("cameras[{i}].source.folder"), d, SourceKind::Folder),
                Source::Watch(w) => (
                    format!("cameras[{i}].source.watch.dir"),
                    &w.dir,
                    SourceKind::Watched,
                ),
                Source::List(l) => (format!("cameras[{i}].source.list"), l, SourceKind::List),
                Source::Mcap(m) => (
                    format!("cameras[{i}].source.mcap.path"),
                    &m.path,
                    SourceKind::Bag,
                ),
            };
            let path = rel.resolve(self.base_dir);
            let what = kind.noun();
            let meta = match std::fs::metadata(&path) {
                Ok(m) => m,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    self.error(
                        "missing-source",
                        &key,
                        format!(
                            "camera `{}`: the {what} `{rel}` does not exist (resolved to {})",
                            cam.id,
                            path.display()
                        ),
                    );
                    continue;
                }
                Err(e) => {
                    self.error(
                        "unreadable-source",
                        &key,
                        format!(
                            "camera `{}`: cannot open the {what} `{rel}` ({}): {e}",
                            cam.id,
                            path.display()
                        ),
                    );
                    continue;
                }
            };
            let want_dir = matches!(kind, SourceKind::Folder | SourceKind::Watched);
            if want_dir != meta.is_dir() {
                self.error(
                    "source-kind",
                    &key,
                    format!(
                        "camera `{}`: `{rel}` ({}) is {}, but the key names a {what}",
                        cam.id,
                        path.display(),
                        if meta.is_dir() {
                            "a folder"
                        } else {
                            "not a folder"
                        }
                    ),
                );
                continue;
            }
            let empty = match kind {
                SourceKind::Folder => std::fs::read_dir(&path).ok().map(|entries| {
                    !entries.flatten().any(|e| {
                        !e.file_name().to_string_lossy().starts_with('.')
                            && e.file_type().is_ok_and(|t| !t.is_dir())
                    })
                }),
                SourceKind::List => std::fs::read_to_string(&path).ok().map(|t| {
                    t.lines()
                        .all(|l| l.trim().is_empty() || l.trim_start().starts_with('#'))
                }),
                SourceKind::Watched | SourceKind::Bag => Some(false),
            };
            if empty == Some(true) {
                self.warning(
                    "empty-source",
                    &key,
                    format!(
                        "camera `{}`: the {what} `{rel}` ({}) has no frame in it: every frame set would be without this camera",
                        cam.id,
                        path.display()
                    ),
                );
            }
        }
    }

    fn files(&mut self, p: &Profile) {
        // An `oci://` plugin is resolved (cache, registry) and checked by the engine's
        // admission, which adds it to the verified files under the same key.
        let mut refs: Vec<(String, &FileRef)> =
            vec![("classifier.model".to_string(), &p.classifier.model)];
        if let Some(f) = p.decision.policy.as_file() {
            refs.push(("decision.policy".to_string(), f));
        }
        for (name, f) in &p.decision.assets {
            refs.push((format!("decision.assets.{name}"), f));
        }
        for (i, s) in p.decision.shadow.iter().enumerate() {
            if let Some(f) = s.policy.as_file() {
                refs.push((format!("decision.shadow[{i}].policy"), f));
            }
            for (name, f) in &s.assets {
                refs.push((format!("decision.shadow[{i}].assets.{name}"), f));
            }
        }
        for (key, f) in refs {
            let path = f.path.resolve(self.base_dir);
            match read_pinned_file(&path) {
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => self.error(
                    "missing-file",
                    &format!("{key}.path"),
                    format!(
                        "`{}` does not exist (resolved to {})",
                        f.path,
                        path.display()
                    ),
                ),
                Err(e) => self.error(
                    "unreadable-file",
                    &format!("{key}.path"),
                    format!("cannot read `{}` ({}): {e}", f.path, path.display()),
                ),
                Ok(bytes) => {
                    let actual = hex::encode(Sha256::digest(&bytes));
                    if actual != f.sha256.as_str() {
                        self.error(
                            "sha256-mismatch",
                            &format!("{key}.sha256"),
                            format!(
                                "`{}` has sha256 {actual}, but the profile pins {}: the file changed, or the pin is stale",
                                f.path, f.sha256
                            ),
                        );
                    } else {
                        self.report.verified_files.push(Pinned {
                            key,
                            path,
                            sha256: actual,
                            bytes: bytes.into(),
                        });
                    }
                }
            }
        }
    }
}

/// A latency budget under this (ms) leaves no time to decide: a warning.
const MIN_PLAUSIBLE_BUDGET_MS: f64 = 100.0;

/// What a camera's source key names.
#[derive(Clone, Copy)]
enum SourceKind {
    Folder,
    Watched,
    List,
    Bag,
}

impl SourceKind {
    fn noun(self) -> &'static str {
        match self {
            SourceKind::Folder => "folder",
            SourceKind::Watched => "watched folder",
            SourceKind::List => "frame list",
            SourceKind::Bag => "bag",
        }
    }
}

/// Largest file a profile may pin (model, plugin, asset): 4 GiB.
pub const MAX_PINNED_BYTES: u64 = 4 << 30;

/// Reads a pinned file whole (it is hashed and then used from memory).
fn read_pinned_file(path: &Path) -> std::io::Result<Vec<u8>> {
    let mut f = std::fs::File::open(path)?;
    let meta = f.metadata()?;
    if meta.is_dir() {
        return Err(std::io::Error::other("is a directory, not a file"));
    }
    if !meta.is_file() {
        return Err(std::io::Error::other(
            "not a regular file (a FIFO, socket or device)",
        ));
    }
    if meta.len() > MAX_PINNED_BYTES {
        return Err(std::io::Error::other(format!(
            "{} bytes, more than the {MAX_PINNED_BYTES} a pinned file may have",
            meta.len()
        )));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    (&mut f)
        .take(MAX_PINNED_BYTES + 1)
        .read_to_end(&mut bytes)?;
    Ok(bytes)
}

/// The SHA-256 of a file, as lowercase hex, read in blocks.
pub fn sha256_file(path: &Path) -> std::io::Result<String> {
    let mut f = std::fs::File::open(path)?;
    if f.metadata()?.is_dir() {
        return Err(std::io::Error::other("is a directory, not a file"));
    }
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex::encode(h.finalize()))
}

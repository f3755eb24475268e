//! `rgs run`: the survey loop. For every frame set: decode, analyse, decide, actuate,
//! record. A fault in one frame or one plugin never stops the run: the profile's fail-safe
//! decision is taken, logged and counted, and the next frame set goes on.

use crate::pipeline::{self, PolicySpec};
use rgs_policy_host::{Camera as WitCamera, FrameAnalysis as WitAnalysis, Plugin, PolicyHost};
use rgs_profile::{Fusion, OnMissingCamera, Profile, Side, Source, TriggerSink, WhenEmpty};
use rgs_survey::dispenser::{Dispenser, Outcome, TrackPoint};
use rgs_survey::frames::{self, Frame, FrameSet, Payload};
use rgs_survey::sink::{Sink, Trigger};
use rgs_survey::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Errors that stop a run before it starts (a run that has started never stops on a
/// frame's or a plugin's fault).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The model could not be loaded.
    #[error("model: {0}")]
    Model(#[from] rgs_infer::InferError),
    /// A plugin could not be loaded.
    #[error("{key}: {source}")]
    Plugin {
        /// Key path of the policy in the profile.
        key: String,
        /// Why.
        #[source]
        source: rgs_policy_host::LoadError,
    },
    /// The policy host could not start.
    #[error("policy host: {0}")]
    Host(rgs_policy_host::LoadError),
    /// A profile part could not be prepared.
    #[error(transparent)]
    Pipeline(#[from] pipeline::PipelineError),
    /// A frame source could not be read.
    #[error("camera `{camera}`: {source}")]
    Frames {
        /// The camera.
        camera: String,
        /// Why.
        #[source]
        source: frames::FrameError,
    },
    /// The decision log could not be opened or written.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The trigger sink could not be opened.
    #[error("dispenser.trigger: {0}")]
    Sink(#[from] sink::SinkError),
    /// An output could not be written.
    #[error("{what} {path}: {message}")]
    Output {
        /// Which output.
        what: &'static str,
        /// Where.
        path: String,
        /// Why.
        message: String,
    },
}

/// Where the outputs of a run go.
#[derive(Debug, Clone)]
pub struct OutputPaths {
    /// The decision log.
    pub decision_log: PathBuf,
    /// Overlay directory, when overlays are on.
    pub overlays: Option<PathBuf>,
    /// Overlay file extension.
    pub overlay_ext: &'static str,
    /// GeoJSON track.
    pub geojson: Option<PathBuf>,
    /// HTML report.
    pub report: Option<PathBuf>,
}

impl OutputPaths {
    /// The profile's outputs, or all under `out_dir` when given.
    pub fn from_profile(p: &Profile, base: &Path, out_dir: Option<&Path>) -> OutputPaths {
        let o = &p.outputs;
        let overlay_ext = match o.overlays.format {
            rgs_profile::OverlayFormat::Jpeg => "jpg",
            rgs_profile::OverlayFormat::Png => "png",
        };
        match out_dir {
            Some(d) => OutputPaths {
                decision_log: d.join("decisions.jsonl"),
                overlays: o.overlays.enabled.then(|| d.join("overlays")),
                overlay_ext,
                geojson: Some(d.join("track.geojson")),
                report: Some(d.join("report.html")),
            },
            None => OutputPaths {
                decision_log: o.decision_log.resolve(base),
                overlays: o
                    .overlays
                    .dir
                    .as_ref()
                    .filter(|_| o.overlays.enabled)
                    .map(|d| d.resolve(base)),
                overlay_ext,
                geojson: o.geojson.as_ref().map(|g| g.resolve(base)),
                report: o.report.as_ref().map(|r| r.resolve(base)),
            },
        }
    }
}

/// How a run is asked to go.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Continue an existing decision log after its last complete record.
    pub resume: bool,
    /// Watch the cameras' folders for new frames (live mode, newest frame set wins).
    pub live: bool,
    /// Per camera, a folder of frames replacing the profile's source.
    pub frames_override: BTreeMap<String, PathBuf>,
    /// Stop after this many frame sets (from the start of the survey).
    pub max_sets: Option<u64>,
    /// Explicit ONNX Runtime library.
    pub ort_dylib: Option<PathBuf>,
    /// Print a progress line on stderr.
    pub progress: bool,
    /// Sleep this long after each frame set (lets tests kill a run mid-way).
    pub throttle: Option<Duration>,
}

/// What a run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunSummary {
    /// Frame sets decided in this run.
    pub sets: u64,
    /// Frame sets already in the log when resuming.
    pub resumed: u64,
    /// Deploy decisions.
    pub deploy_decisions: u64,
    /// Devices dropped.
    pub drops: u64,
    /// Fail-safe decisions.
    pub fail_safe: u64,
    /// Frame sets dropped under backpressure.
    pub dropped_sets: u64,
    /// Frame sets over the latency budget.
    pub over_budget: u64,
    /// The execution provider in use.
    pub provider: String,
    /// Median ms of analysis + decision per frame set.
    pub median_analysis_decision_ms: f64,
    /// Median ms of the whole loop iteration (incl. actuation, record, fsync).
    pub median_loop_ms: f64,
    /// Median ms of the record write + fsync.
    pub median_record_ms: f64,
}

/// A loaded policy and its profile entry.
struct Policy {
    spec: PolicySpec,
    plugin: Plugin,
}

/// Everything a run holds.
pub struct Survey {
    profile: Profile,
    base: PathBuf,
    engine: rgs_infer::Engine,
    policies: Vec<Policy>,
    hashes: Hashes,
    camera_ids: Vec<String>,
    camera_sides: BTreeMap<String, String>,
}

impl std::fmt::Debug for Survey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Survey")
            .field("profile", &self.profile.name)
            .field("cameras", &self.camera_ids)
            .finish_non_exhaustive()
    }
}

fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(0)
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Loads every policy of a profile into one host.
pub fn load_policies(
    host: &PolicyHost,
    profile: &Profile,
    base: &Path,
) -> Result<Vec<(PolicySpec, Plugin)>, RunError> {
    let mut out = Vec::new();
    for spec in pipeline::policy_specs(profile, base)? {
        let plugin = host.load(&spec.config).map_err(|source| RunError::Plugin {
            key: format!("{}.policy", spec.key),
            source,
        })?;
        out.push((spec, plugin));
    }
    Ok(out)
}

/// The WIT analysis a policy decides on, from a recorded analysis.
pub fn wit_analysis(
    seq: u64,
    timestamp_ms: Option<i64>,
    a: &Analysis,
    alpha: Option<f32>,
) -> WitAnalysis {
    WitAnalysis {
        frame_index: seq,
        timestamp_ns: timestamp_ms
            .and_then(|t| u64::try_from(t).ok())
            .map(|t| t * 1_000_000),
        level: if a.level == "image" {
            rgs_policy_host::Level::Image
        } else {
            rgs_policy_host::Level::Patch
        },
        classes: a.classes.clone(),
        alpha,
        cameras: a
            .cameras
            .iter()
            .map(|c| WitCamera {
                id: c.id.clone(),
                side: c.side.clone(),
                rows: c.rows,
                cols: c.cols,
                probs: c.probs.clone(),
            })
            .collect(),
    }
}

/// Runs one policy on an analysis and turns its outcome into a log entry.
pub fn decide(policy: &mut Plugin, name: &str, fa: &WitAnalysis) -> PolicyDecision {
    let o = policy.decide(fa);
    if o.alarm {
        tracing::error!(
            policy = name,
            failures = o.consecutive_failures,
            "policy plugin failed {} frame sets in a row: decisions are fail-safe until it recovers",
            o.consecutive_failures
        );
    }
    PolicyDecision {
        policy: name.to_string(),
        deploy: o.decision.deploy,
        score: o.decision.score,
        reason: o.decision.reason.clone(),
        per_side: o
            .decision
            .sides
            .iter()
            .map(|s| SideDecision {
                side: s.side.clone(),
                deploy: s.deploy,
                score: s.score,
            })
            .collect(),
        coverage: o.decision.coverage,
        fail_safe: o.fail_safe,
        cause: o.cause.as_ref().map(|c| format!("{} ({})", c, c.kind())),
        latency_us: o.latency.as_micros() as u64,
    }
}

/// A fail-safe decision taken without asking the policy (no analysis to decide on).
pub fn fail_safe_decision(name: &str, cause: &str) -> PolicyDecision {
    PolicyDecision {
        policy: name.to_string(),
        deploy: false,
        score: 0.0,
        reason: format!("fail-safe: {cause}"),
        per_side: vec![],
        coverage: None,
        fail_safe: true,
        cause: Some(cause.to_string()),
        latency_us: 0,
    }
}

/// A single-slot mailbox: the newest frame set wins, replaced ones are counted.
struct Mailbox {
    slot: Mutex<(Option<FrameSet>, u64, bool)>,
    cv: Condvar,
}

impl Mailbox {
    fn put(&self, set: FrameSet) {
        let mut g = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        if g.0.replace(set).is_some() {
            g.1 += 1;
        }
        self.cv.notify_one();
    }
    fn close(&self) {
        let mut g = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        g.2 = true;
        self.cv.notify_one();
    }
    /// The next set and how many were dropped before it; None when closed and empty.
    fn take(&self) -> Option<(FrameSet, u64)> {
        let mut g = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if let Some(s) = g.0.take() {
                let dropped = std::mem::take(&mut g.1);
                return Some((s, dropped));
            }
            if g.2 {
                return None;
            }
            g = self.cv.wait(g).unwrap_or_else(|e| e.into_inner());
        }
    }
}

impl Survey {
    /// Loads the model and the plugins of a profile.
    pub fn load(
        profile: Profile,
        profile_path: &Path,
        ort_dylib: Option<PathBuf>,
    ) -> Result<Survey, RunError> {
        let base = profile_path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        let mut cfg = pipeline::inference_config(&profile, &base);
        cfg.dylib_path = ort_dylib;
        let engine = rgs_infer::Engine::new(cfg)?;
        let host =
            PolicyHost::new(rgs_policy_host::HostOptions::default()).map_err(RunError::Host)?;
        let policies = load_policies(&host, &profile, &base)?
            .into_iter()
            .map(|(spec, plugin)| Policy { spec, plugin })
            .collect::<Vec<_>>();
        let hashes = Hashes {
            profile: rgs_profile::sha256_file(profile_path).unwrap_or_default(),
            model: profile.classifier.model.sha256.to_string(),
            plugin: profile.decision.policy.sha256.to_string(),
        };
        let camera_ids = profile.cameras.iter().map(|c| c.id.to_string()).collect();
        let camera_sides = profile
            .cameras
            .iter()
            .map(|c| (c.id.to_string(), c.side.as_str().to_string()))
            .collect();
        Ok(Survey {
            profile,
            base,
            engine,
            policies,
            hashes,
            camera_ids,
            camera_sides,
        })
    }

    /// The execution provider running the model.
    pub fn provider(&self) -> String {
        self.engine.provider().as_str().to_string()
    }

    /// What the frame file sources accept (the profile's `max_bytes`; links refused).
    fn folder_options(&self) -> frames::FolderOptions {
        frames::FolderOptions::new(self.profile.classifier.frame_limits.max_bytes.get())
    }

    fn batch_sources(&self, opts: &RunOptions) -> Result<Option<Vec<FrameSet>>, RunError> {
        let fopts = self.folder_options();
        let mut per_camera = Vec::new();
        for cam in &self.profile.cameras {
            let id = cam.id.to_string();
            let err = |source| RunError::Frames {
                camera: id.clone(),
                source,
            };
            let frames = if let Some(dir) = opts.frames_override.get(&id) {
                frames::folder(&id, dir, &fopts).map_err(err)?
            } else {
                match &cam.source {
                    Source::Folder(d) => {
                        frames::folder(&id, &d.resolve(&self.base), &fopts).map_err(err)?
                    }
                    Source::List(f) => {
                        frames::list(&id, &f.resolve(&self.base), &fopts).map_err(err)?
                    }
                    Source::Mcap(m) => {
                        frames::mcap(&id, &m.path.resolve(&self.base), m.topic.as_str())
                            .map_err(err)?
                    }
                    Source::Watch(_) => return Ok(None),
                }
            };
            per_camera.push(frames);
        }
        Ok(Some(frames::match_frame_sets(
            &self.camera_ids,
            per_camera,
            self.profile.frame_sync.tolerance_ms.get(),
        )))
    }

    /// Runs the survey to its end (or `max_sets`), writing the outputs.
    pub fn run(&mut self, out: &OutputPaths, opts: &RunOptions) -> Result<RunSummary, RunError> {
        let (mut log, resumed) = DecisionLog::open(&out.decision_log, opts.resume)?;
        let earlier = if resumed.is_some() {
            read_log(&out.decision_log)?.records
        } else {
            Vec::new()
        };
        if let Some(r) = &resumed {
            tracing::info!(
                records = r.records,
                torn_bytes = r.dropped_torn_bytes,
                "resuming the decision log"
            );
        }
        let mut dispensers = self.dispensers(&earlier);
        let mut sink = match &self.profile.dispenser.trigger {
            TriggerSink::Stdout => Sink::Stdout,
            TriggerSink::File(p) => Sink::file(&p.resolve(&self.base))?,
            TriggerSink::Udp(a) => Sink::udp(a.as_str())?,
            TriggerSink::Tcp(a) => Sink::tcp(a.as_str())?,
        };
        let mut summary = RunSummary {
            resumed: earlier.len() as u64,
            provider: self.provider(),
            ..RunSummary::default()
        };
        let skip = log.next_seq();
        let budget = self.profile.vessel.effective_latency_budget_ms();
        let started = Instant::now();
        let mut t_analysis_decision = Vec::new();
        let mut t_loop = Vec::new();
        let mut t_record = Vec::new();
        let mut last_record_ms = 0.0;
        let mut overlays = Vec::new();
        let mailbox = Arc::new(Mailbox {
            slot: Mutex::new((None, 0, false)),
            cv: Condvar::new(),
        });
        let batch = if opts.live {
            None
        } else {
            self.batch_sources(opts)?
        };
        let total_sets = batch.as_ref().map(|b| b.len() as u64);
        let mut batch_iter = batch.map(|b| b.into_iter().skip(skip as usize));
        let producer = if batch_iter.is_none() {
            Some(self.start_live(mailbox.clone(), opts)?)
        } else {
            None
        };
        let mut seq = skip;
        let mut live_seen: u64 = 0;
        loop {
            if opts.max_sets.is_some_and(|m| seq >= m) {
                break;
            }
            let (set, dropped_before) = match batch_iter.as_mut() {
                Some(it) => match it.next() {
                    Some(s) => (s, 0),
                    None => break,
                },
                None => match mailbox.take() {
                    Some((s, d)) => {
                        live_seen += 1;
                        // On resume, live frames already decided are skipped by count.
                        if live_seen <= skip {
                            continue;
                        }
                        (s, d)
                    }
                    None => break,
                },
            };
            if dropped_before > 0 {
                tracing::warn!(
                    seq,
                    dropped = dropped_before,
                    "backpressure: newer frame sets replaced older ones that were never analysed"
                );
            }
            summary.dropped_sets += dropped_before;
            let t0 = Instant::now();
            let mut rec = self.process(seq, &set, dropped_before, out, &mut overlays);
            let analysis_decision_ms = t0.elapsed().as_secs_f64() * 1e3;
            // Actuate.
            let ta = Instant::now();
            let at = TrackPoint {
                gps: rec.gps,
                time_ms: rec
                    .timestamp_ms
                    .unwrap_or_else(|| started.elapsed().as_millis() as i64),
            };
            rec.actuation = self.actuate(&rec, at, &mut dispensers, &mut sink);
            rec.latency_ms.actuate = ta.elapsed().as_secs_f64() * 1e3;
            rec.latency_ms.decide += 0.0;
            rec.latency_ms.total = t0.elapsed().as_secs_f64() * 1e3;
            rec.latency_ms.record = last_record_ms;
            if let Some(b) = budget
                && rec.latency_ms.total > b
            {
                summary.over_budget += 1;
                tracing::warn!(
                    seq,
                    total_ms = rec.latency_ms.total,
                    budget_ms = b,
                    "frame set over its latency budget"
                );
            }
            let tr = Instant::now();
            log.append(&rec)?;
            last_record_ms = tr.elapsed().as_secs_f64() * 1e3;
            t_record.push(last_record_ms);
            t_analysis_decision.push(analysis_decision_ms);
            t_loop.push(t0.elapsed().as_secs_f64() * 1e3);
            summary.sets += 1;
            summary.deploy_decisions += u64::from(rec.decision.deploy);
            summary.drops += rec.actuation.iter().filter(|a| a.triggered).count() as u64;
            summary.fail_safe += u64::from(rec.decision.fail_safe || rec.fail_safe_cause.is_some());
            if opts.progress {
                progress(seq + 1, total_sets, started, summary.sets);
            }
            seq += 1;
            if self.profile.dispenser.when_empty == WhenEmpty::StopRun
                && dispensers.values().all(Dispenser::is_empty)
            {
                tracing::warn!(
                    "every dispenser is empty and the profile says stop-run: ending the survey"
                );
                break;
            }
            if let Some(t) = opts.throttle {
                std::thread::sleep(t);
            }
        }
        mailbox.close();
        if let Some(p) = producer {
            let _ = p.join();
        }
        if opts.progress {
            eprintln!();
        }
        summary.median_analysis_decision_ms = median(t_analysis_decision);
        summary.median_loop_ms = median(t_loop);
        summary.median_record_ms = median(t_record);
        self.write_products(out, &overlays, summary.dropped_sets)?;
        Ok(summary)
    }

    fn start_live(
        &self,
        mailbox: Arc<Mailbox>,
        opts: &RunOptions,
    ) -> Result<std::thread::JoinHandle<()>, RunError> {
        let mut watches = Vec::new();
        for cam in &self.profile.cameras {
            let id = cam.id.to_string();
            let (dir, idle) = match (&cam.source, opts.frames_override.get(&id)) {
                (Source::Watch(w), Some(d)) => (
                    d.clone(),
                    Duration::from_secs_f64(w.stop_after_idle_s.map(|s| s.get()).unwrap_or(10.0)),
                ),
                (_, Some(d)) => (d.clone(), Duration::from_secs(10)),
                (Source::Watch(w), None) => (
                    w.dir.resolve(&self.base),
                    Duration::from_secs_f64(w.stop_after_idle_s.map(|s| s.get()).unwrap_or(30.0)),
                ),
                (_, None) => {
                    return Err(RunError::Frames {
                        camera: id,
                        source: frames::FrameError::Io {
                            path: PathBuf::from("<profile>"),
                            source: std::io::Error::other(
                                "live mode needs every camera to be a `watch` source",
                            ),
                        },
                    });
                }
            };
            watches.push(frames::Watch::new(&id, &dir, idle, self.folder_options()));
        }
        let ids = self.camera_ids.clone();
        Ok(std::thread::spawn(move || {
            loop {
                let mut set = FrameSet {
                    frames: Vec::new(),
                    missing: Vec::new(),
                };
                let mut ended = 0;
                for (i, w) in watches.iter_mut().enumerate() {
                    match w.next_frame() {
                        Ok(Some(f)) => set.frames.push(f),
                        Ok(None) => {
                            ended += 1;
                            set.missing.push(ids[i].clone());
                        }
                        Err(e) => {
                            tracing::error!(camera = %ids[i], error = %e, "camera watch failed");
                            ended += 1;
                            set.missing.push(ids[i].clone());
                        }
                    }
                }
                if ended == watches.len() {
                    break;
                }
                mailbox.put(set);
            }
            mailbox.close();
        }))
    }

    fn dispensers(&self, earlier: &[DecisionRecord]) -> BTreeMap<String, Dispenser> {
        let d = &self.profile.dispenser;
        let names: Vec<String> = match &self.profile.fusion {
            Fusion::Unified => vec!["boat".to_string()],
            Fusion::PerSide(sides) => sides.iter().map(|s| s.as_str().to_string()).collect(),
        };
        names
            .into_iter()
            .map(|n| {
                let mut disp = Dispenser::new(
                    n.clone(),
                    d.min_spacing_m.get(),
                    self.profile.vessel.speed_mps.get(),
                    d.inventory,
                );
                // Restore what the log says was already dropped.
                let mut dropped = 0;
                let mut last = None;
                for r in earlier {
                    if r.actuation.iter().any(|a| a.dispenser == n && a.triggered) {
                        dropped += 1;
                        last = Some(TrackPoint {
                            gps: r.gps,
                            time_ms: r.timestamp_ms.unwrap_or(0),
                        });
                    }
                }
                disp.restore(dropped, last);
                (n, disp)
            })
            .collect()
    }

    /// Analyse and decide one frame set (never fails: faults become fail-safe decisions).
    fn process(
        &mut self,
        seq: u64,
        set: &FrameSet,
        dropped_before: u64,
        out: &OutputPaths,
        overlays: &mut Vec<(u64, String)>,
    ) -> DecisionRecord {
        let mut lat = StageLatency::default();
        let mut cams = Vec::new();
        let mut faults = Vec::new();
        let classes = self.profile.classifier.classes.names().to_vec();
        let mut overlay_frames = Vec::new();
        for f in &set.frames {
            match self.analyze_frame(f) {
                Ok(a) => {
                    lat.read += a.timings.read_ms;
                    lat.decode += a.timings.decode_ms;
                    lat.preprocess += a.timings.preprocess_ms;
                    lat.inference += a.timings.inference_ms;
                    let mut probs = Vec::with_capacity(a.patches.len() * classes.len());
                    for p in &a.patches {
                        probs.extend_from_slice(&p.probabilities);
                    }
                    if out.overlays.is_some() {
                        overlay_frames.push((
                            f.camera.clone(),
                            a.patches.iter().map(|p| p.argmax).collect::<Vec<_>>(),
                        ));
                    }
                    cams.push(CameraAnalysis {
                        id: f.camera.clone(),
                        side: self
                            .camera_sides
                            .get(&f.camera)
                            .cloned()
                            .unwrap_or_default(),
                        rows: a.rows,
                        cols: a.cols,
                        probs,
                    });
                }
                Err(e) => {
                    tracing::error!(seq, camera = %f.camera, frame = %f.source, error = %e, "frame could not be analysed");
                    faults.push(format!("camera {} frame {}: {e}", f.camera, f.source));
                }
            }
        }
        let analysis = (!cams.is_empty()).then(|| Analysis {
            level: self.profile.classifier.level.as_str().to_string(),
            classes: classes.clone(),
            cameras: cams,
        });
        let missing: Vec<String> = set
            .missing
            .iter()
            .cloned()
            .chain(
                set.frames
                    .iter()
                    .filter(|f| {
                        faults
                            .iter()
                            .any(|x| x.starts_with(&format!("camera {} ", f.camera)))
                    })
                    .map(|f| f.camera.clone()),
            )
            .collect();
        let mut cause = faults.first().cloned();
        if !set.missing.is_empty() {
            tracing::warn!(seq, missing = ?set.missing, "frame set without a frame from every camera");
            if self.profile.frame_sync.on_missing_camera == OnMissingCamera::FailSafe {
                cause.get_or_insert_with(|| {
                    format!("no frame from camera(s) {}", set.missing.join(", "))
                });
            }
        }
        let must_fail_safe = analysis.is_none()
            || (!missing.is_empty()
                && self.profile.frame_sync.on_missing_camera == OnMissingCamera::FailSafe);
        let timestamp_ms = set.timestamp_ms();
        let td = Instant::now();
        let mut decisions = Vec::new();
        for p in &mut self.policies {
            let d = match (&analysis, must_fail_safe) {
                (Some(a), false) => {
                    let fa = wit_analysis(seq, timestamp_ms, a, p.spec.alpha);
                    decide(&mut p.plugin, &p.spec.name, &fa)
                }
                _ => fail_safe_decision(
                    &p.spec.name,
                    cause.as_deref().unwrap_or("no analysis for this frame set"),
                ),
            };
            decisions.push(d);
        }
        lat.decide = td.elapsed().as_secs_f64() * 1e3;
        let decision = decisions.remove(0);
        if decision.fail_safe && cause.is_none() {
            cause = decision.cause.clone();
        }
        let coverage = analysis.as_ref().and_then(Analysis::coral_coverage);
        let rec = DecisionRecord {
            format: LOG_FORMAT,
            seq,
            written_at_ms: now_ms(),
            timestamp_ms,
            gps: set.gps(),
            frames: set
                .frames
                .iter()
                .map(|f| FrameRef {
                    camera: f.camera.clone(),
                    source: f.source.clone(),
                    timestamp_ms: f.timestamp_ms,
                })
                .collect(),
            missing_cameras: missing,
            dropped_before,
            patch_classes: analysis
                .as_ref()
                .map(Analysis::patch_classes)
                .unwrap_or_default(),
            analysis,
            coverage,
            decision,
            shadow: decisions,
            actuation: Vec::new(),
            fail_safe_cause: cause,
            provider: Some(self.provider()),
            hashes: self.hashes.clone(),
            latency_ms: lat,
        };
        if let Some(dir) = &out.overlays {
            for (camera, argmax) in overlay_frames {
                match self.write_overlay(dir, out.overlay_ext, seq, &camera, &argmax, &rec) {
                    Ok(rel) => overlays.push((seq, rel)),
                    Err(e) => {
                        tracing::warn!(seq, camera = %camera, error = %e, "overlay not written")
                    }
                }
            }
        }
        rec
    }

    fn analyze_frame(&mut self, f: &Frame) -> Result<rgs_infer::FrameAnalysis, String> {
        match &f.payload {
            Payload::File(p) => {
                // Read here, without following a link swapped in since listing.
                let t = Instant::now();
                let mut bytes = Vec::new();
                frames::read_frame(p, self.engine.config().max_bytes, &mut bytes)
                    .map_err(|r| r.to_string())?;
                let read_ms = t.elapsed().as_secs_f64() * 1e3;
                let mut a = self
                    .engine
                    .analyze_bytes(p, &bytes)
                    .map_err(|e| e.to_string())?;
                a.timings.read_ms += read_ms;
                Ok(a)
            }
            Payload::Refused { reason } => Err(reason.to_string()),
            Payload::Encoded { bytes, .. } => self
                .engine
                .analyze_bytes(Path::new(&f.source), bytes)
                .map_err(|e| e.to_string()),
            Payload::Raw {
                width,
                height,
                encoding,
                step,
                data,
            } => {
                let rgb = raw_to_rgb(*width, *height, encoding, *step, data)?;
                self.engine
                    .analyze_rgb(Path::new(&f.source), *width, *height, &rgb)
                    .map_err(|e| e.to_string())
            }
        }
    }

    fn write_overlay(
        &self,
        dir: &Path,
        ext: &str,
        seq: u64,
        camera: &str,
        argmax: &[usize],
        rec: &DecisionRecord,
    ) -> Result<String, String> {
        let frame = self.engine.last_decoded();
        let rows = rec
            .analysis
            .as_ref()
            .and_then(|a| a.cameras.iter().find(|c| c.id == camera))
            .map(|c| (c.rows, c.cols))
            .unwrap_or((1, 1));
        let d = &rec.decision;
        let banner = format!(
            "#{seq} {camera}: {} {:.2} - {}",
            if d.deploy { "DEPLOY" } else { "NO DEPLOY" },
            d.score,
            d.reason
        );
        let spec = overlay::OverlaySpec {
            rows: rows.0,
            cols: rows.1,
            patch_classes: argmax,
            classes: self.profile.classifier.classes.names(),
            deploy: d.deploy,
            banner: &banner,
        };
        let img = overlay::render(&frame.rgb, frame.width, frame.height, &spec, 960)
            .map_err(|e| e.to_string())?;
        let name = format!("{seq:06}-{camera}.{ext}");
        overlay::save(&img, &dir.join(&name)).map_err(|e| e.to_string())?;
        Ok(name)
    }

    fn actuate(
        &self,
        rec: &DecisionRecord,
        at: TrackPoint,
        dispensers: &mut BTreeMap<String, Dispenser>,
        sink: &mut Sink,
    ) -> Vec<Actuation> {
        let mut out = Vec::new();
        for (name, disp) in dispensers.iter_mut() {
            let wants = if name == "boat" {
                rec.decision.deploy
            } else {
                match rec.decision.per_side.iter().find(|s| &s.side == name) {
                    Some(s) => s.deploy,
                    // A policy that gave no per-side decision decides for every side only
                    // when that side's camera was in the analysis.
                    None => {
                        rec.decision.deploy
                            && rec
                                .analysis
                                .as_ref()
                                .is_some_and(|a| a.cameras.iter().any(|c| &c.side == name))
                    }
                }
            };
            let before = disp.last_drop();
            let outcome = disp.consider(wants, at);
            let mut triggered = false;
            let mut outcome_name = outcome.as_str().to_string();
            if outcome == Outcome::Deployed {
                let t = Trigger {
                    kind: "drop",
                    seq: rec.seq,
                    dispenser: name.clone(),
                    time_ms: at.time_ms,
                    lat: at.gps.map(|g| g.lat),
                    lon: at.gps.map(|g| g.lon),
                    inventory_left: disp.inventory(),
                };
                match sink.send(&t) {
                    Ok(()) => triggered = true,
                    Err(e) => {
                        tracing::error!(seq = rec.seq, dispenser = %name, error = %e, "trigger not delivered: the drop is not counted");
                        disp.undo_drop(before);
                        outcome_name = "sink-failed".to_string();
                    }
                }
            } else if outcome == Outcome::Empty {
                tracing::warn!(dispenser = %name, "deploy decided but the dispenser is empty");
            }
            out.push(Actuation {
                dispenser: name.clone(),
                triggered,
                outcome: outcome_name,
                inventory_left: disp.inventory(),
            });
        }
        out
    }

    fn write_products(
        &self,
        out: &OutputPaths,
        overlays: &[(u64, String)],
        dropped_sets: u64,
    ) -> Result<(), RunError> {
        if out.geojson.is_none() && out.report.is_none() {
            return Ok(());
        }
        let records = read_log(&out.decision_log)?.records;
        if let Some(g) = &out.geojson {
            write_file(
                g,
                "geojson",
                &serde_json::to_string_pretty(&geo::track_geojson(&records)).unwrap_or_default(),
            )?;
        }
        if let Some(r) = &out.report {
            let rel = |name: &String| -> String {
                match (&out.overlays, r.parent()) {
                    (Some(dir), Some(rdir)) => relative(rdir, &dir.join(name)),
                    _ => name.clone(),
                }
            };
            let info = report::ReportInfo {
                profile_name: self.profile.name.to_string(),
                description: self.profile.description.clone(),
                overlays: overlays.iter().map(|(s, n)| (*s, rel(n))).collect(),
                dropped_sets,
            };
            write_file(r, "report", &report::render(&records, &info))?;
        }
        Ok(())
    }
}

fn write_file(path: &Path, what: &'static str, text: &str) -> Result<(), RunError> {
    let err = |e: std::io::Error| RunError::Output {
        what,
        path: path.display().to_string(),
        message: e.to_string(),
    };
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(err)?;
    }
    std::fs::write(path, text).map_err(err)
}

/// `to` relative to the directory `from` (both as given; falls back to `to`).
fn relative(from: &Path, to: &Path) -> String {
    let (Ok(a), Ok(b)) = (
        std::fs::canonicalize(from),
        std::fs::canonicalize(to.parent().unwrap_or(to)),
    ) else {
        return to.display().to_string();
    };
    let name = to
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let common = a
        .components()
        .zip(b.components())
        .take_while(|(x, y)| x == y)
        .count();
    let mut p = PathBuf::new();
    for _ in a.components().skip(common) {
        p.push("..");
    }
    for c in b.components().skip(common) {
        p.push(c);
    }
    p.push(name);
    p.display().to_string()
}

/// Converts a ROS raw image to RGB8.
pub fn raw_to_rgb(
    width: u32,
    height: u32,
    encoding: &str,
    step: u32,
    data: &[u8],
) -> Result<Vec<u8>, String> {
    let (w, h, step) = (width as usize, height as usize, step as usize);
    let px = |bpp: usize| -> Result<(), String> {
        if step < w * bpp || data.len() < step * h {
            Err(format!(
                "{encoding} image {w}x{h} with step {step} has {} bytes",
                data.len()
            ))
        } else {
            Ok(())
        }
    };
    let mut out = Vec::with_capacity(w * h * 3);
    match encoding {
        "rgb8" | "bgr8" => {
            px(3)?;
            for y in 0..h {
                for x in 0..w {
                    let i = y * step + x * 3;
                    let (r, g, b) = (data[i], data[i + 1], data[i + 2]);
                    if encoding == "rgb8" {
                        out.extend_from_slice(&[r, g, b]);
                    } else {
                        out.extend_from_slice(&[b, g, r]);
                    }
                }
            }
        }
        "rgba8" | "bgra8" => {
            px(4)?;
            for y in 0..h {
                for x in 0..w {
                    let i = y * step + x * 4;
                    let (r, g, b) = (data[i], data[i + 1], data[i + 2]);
                    if encoding == "rgba8" {
                        out.extend_from_slice(&[r, g, b]);
                    } else {
                        out.extend_from_slice(&[b, g, r]);
                    }
                }
            }
        }
        "mono8" => {
            px(1)?;
            for y in 0..h {
                for x in 0..w {
                    let v = data[y * step + x];
                    out.extend_from_slice(&[v, v, v]);
                }
            }
        }
        other => {
            return Err(format!(
                "raw image encoding `{other}` is not supported (rgb8, bgr8, rgba8, bgra8, mono8)"
            ));
        }
    }
    Ok(out)
}

fn progress(done: u64, total: Option<u64>, started: Instant, sets: u64) {
    let el = started.elapsed().as_secs_f64();
    let fps = if el > 0.0 { sets as f64 / el } else { 0.0 };
    let eta = match total {
        Some(t) if fps > 0.0 && t >= done => format!(" ETA {:.0} s", (t - done) as f64 / fps),
        _ => String::new(),
    };
    let of = total.map(|t| format!("/{t}")).unwrap_or_default();
    let bar = match total {
        Some(t) if t > 0 => {
            let n = (done * 30 / t) as usize;
            format!("[{}{}] ", "#".repeat(n.min(30)), ".".repeat(30 - n.min(30)))
        }
        _ => String::new(),
    };
    eprint!("\r{bar}{done}{of} frame sets, {fps:.1} frames/s{eta}   ");
}

/// Sides that per-side fusion gives dispensers to.
pub fn dispenser_sides(p: &Profile) -> Vec<Side> {
    match &p.fusion {
        Fusion::Unified => vec![],
        Fusion::PerSide(s) => s.clone(),
    }
}

//! What the page shows, kept up to date record by record: the latest decision, counters,
//! dispensers, rates and stage latencies, the recent track. Serialized once per record into
//! the message every client gets.

use crate::ConsoleConfig;
use rgs_log::{ControlRecord, DecisionRecord, StageLatency};
use rgs_overlay::{DropState, sides};
use serde::Serialize;
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

/// Records the rates and stage medians are taken over.
const WINDOW: usize = 50;

/// One point of the track the page draws: a frame set's position (when it had one), its
/// decision and coral coverage.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TrackPoint {
    /// Frame-set index.
    pub seq: u64,
    /// Latitude, when the set had a position.
    pub lat: Option<f64>,
    /// Longitude, when the set had a position.
    pub lon: Option<f64>,
    /// The actuating policy said deploy.
    pub deploy: bool,
    /// A device was dropped.
    pub dropped: bool,
    /// What became of the set's drops, the most telling of its dispensers'
    /// ([`rgs_overlay::sides::track_state`]): `dropped`, `late`, `held`, `spacing`, ...,
    /// `no-drop`.
    pub state: Option<&'static str>,
    /// The fail-safe decision was taken.
    pub fail_safe: bool,
    /// Fraction of patches classified coral.
    pub coverage: Option<f64>,
}

/// The boat's GPS as the page shows it.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct GpsView {
    /// No fix within the profile's limit.
    pub lost: bool,
    /// Age of the newest fix (ms), when there is one.
    pub last_fix_age_ms: Option<f64>,
    /// Sentences used.
    pub sentences_ok: u64,
    /// Sentences refused for a bad checksum.
    pub bad_checksum: u64,
    /// Fixes refused as out of reach of the track at the profile's `gps.max_speed_mps`.
    pub implausible: u64,
    /// Fixes refused as older than the newest fix.
    pub out_of_order: u64,
    /// Fixes refused as dated ahead of this machine's clock.
    pub future: u64,
    /// Times the track started again from refused fixes that agreed with each other.
    pub restarts: u64,
    /// Datagrams dropped for coming from a sender not in `gps.nmea_udp.senders`.
    pub foreign_datagrams: u64,
    /// The last refused fix, and why, in words.
    pub last_refusal: Option<String>,
}

/// A camera's RTSP stream as the page shows it.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct StreamView {
    /// The camera.
    pub camera: String,
    /// The URL, without credentials.
    pub url: String,
    /// `connecting`, `playing`, `reconnecting` or `ended`.
    pub state: &'static str,
    /// Sessions started.
    pub sessions: u64,
    /// Times it was lost, or could not connect, and was tried again.
    pub reconnects: u64,
    /// Frames decoded.
    pub frames: u64,
    /// Age of its newest frame (ms).
    pub last_frame_age_ms: Option<f64>,
    /// Its newest frame's time basis: `rtcp` or `arrival`.
    pub capture_basis: Option<&'static str>,
    /// Why it was last lost, or could not connect.
    pub last_error: Option<String>,
}

#[derive(Debug, Clone, Serialize, Default)]
struct Decision {
    seq: u64,
    deploy: bool,
    score: f32,
    reason: String,
    fail_safe: bool,
    cause: Option<String>,
    late_by_ms: Option<f64>,
    paused: bool,
    written_at_ms: u64,
    /// What the actuating policy logged on this set (WIT 1.1), `LEVEL: message`.
    log: Vec<String>,
    /// Each dispenser's side: its own decision and what became of its drop (one, `boat`,
    /// with unified fusion).
    sides: Vec<SideOut>,
}

/// One dispenser's side on the latest frame set.
#[derive(Debug, Clone, Serialize)]
struct SideOut {
    dispenser: String,
    deploy: bool,
    score: f32,
    /// The operator's word and why, `held (crew pause)`; absent while not known.
    state: Option<String>,
    /// The word alone, `held` (the page writes it as large as the decision).
    state_word: Option<String>,
    /// Why it was held: `crew pause`, `stop signal`, `depth`, `boat stationary`.
    state_why: Option<&'static str>,
    /// Its CSS class: `dropped`, `late`, `held`, `spacing`, ..., `no-drop`, `other`.
    state_key: Option<&'static str>,
    /// The outcome as the record writes it.
    outcome: Option<String>,
    /// Deploy patches of the side's cameras (all cameras for the boat), when known.
    deploy_patches: Option<usize>,
    /// Patches of the side's cameras.
    patches: usize,
}

fn side_outs(rec: &DecisionRecord) -> Vec<SideOut> {
    let cams: Vec<sides::CameraView> = rec
        .analysis
        .iter()
        .flat_map(|a| a.cameras.iter())
        .map(|c| sides::camera(rec, &c.id))
        .collect();
    sides::sides(rec)
        .into_iter()
        .map(|v| {
            let own: Vec<_> = cams
                .iter()
                .filter(|c| c.view.dispenser == v.dispenser)
                .collect();
            let state = v.state_or_decided();
            SideOut {
                deploy_patches: own
                    .iter()
                    .map(|c| c.deploy_patches)
                    .sum::<Option<usize>>()
                    .filter(|_| !own.is_empty()),
                patches: own.iter().map(|c| c.patches).sum(),
                state: state.as_ref().map(DropState::label),
                state_word: state.as_ref().map(|s| s.word().to_string()),
                state_why: state.as_ref().and_then(DropState::why),
                state_key: state.as_ref().map(DropState::key),
                outcome: v.outcome,
                dispenser: v.dispenser,
                deploy: v.deploy,
                score: v.score,
            }
        })
        .collect()
}

#[derive(Debug, Clone, Serialize)]
struct Camera {
    id: String,
    /// The seq of its latest frame (the page asks for `/api/frame/{id}?seq=…`).
    seq: Option<u64>,
    patch_classes: Option<String>,
}

#[derive(Debug, Clone, Serialize, Default)]
struct Dispenser {
    name: String,
    inventory_left: u32,
    /// Frame sets its side decided to deploy on.
    decided: u64,
    drops: u64,
    late: u64,
    /// Held by the crew's pause, a stop signal, the depth or a boat making no way.
    held: u64,
    /// Kept back for `min_spacing_m`.
    spacing: u64,
    /// Empty, refused by the sink, cancelled, or an outcome this build does not know.
    other: u64,
}

#[derive(Debug, Clone, Serialize, Default)]
struct Counters {
    frame_sets: u64,
    deploy_decisions: u64,
    drops: u64,
    fail_safe: u64,
    late: u64,
    over_budget: u64,
    paused_sets: u64,
    missing_cameras: u64,
}

/// The page's state.
#[derive(Debug)]
pub(crate) struct Live {
    profile: String,
    classes: Vec<String>,
    alpha: Option<f64>,
    budget_ms: Option<f64>,
    decision: Option<Decision>,
    cameras: Vec<Camera>,
    dispensers: BTreeMap<String, Dispenser>,
    counters: Counters,
    recent: VecDeque<(u64, StageLatency)>,
    track: VecDeque<TrackPoint>,
    track_len: usize,
    pub(crate) paused: Option<ControlRecord>,
    pub(crate) gps: Option<GpsView>,
    pub(crate) streams: Vec<StreamView>,
    pub(crate) ended: Option<String>,
}

#[derive(Serialize)]
struct ViewOut<'a> {
    profile: &'a str,
    classes: &'a [String],
    alpha: Option<f64>,
    budget_ms: Option<f64>,
    decision: &'a Option<Decision>,
    cameras: &'a [Camera],
    dispensers: Vec<&'a Dispenser>,
    counters: &'a Counters,
    frames_per_s: Option<f64>,
    stage_median_ms: Option<BTreeMap<&'static str, f64>>,
    paused: &'a Option<ControlRecord>,
    gps: &'a Option<GpsView>,
    streams: &'a [StreamView],
    ended: &'a Option<String>,
}

/// Whether a fail-safe cause is a plugin over one of its budgets (time, fuel, memory).
pub(crate) fn over_budget(cause: &str) -> bool {
    cause.contains("time budget")
        || cause.contains("out of fuel")
        || cause.contains("memory refused")
}

impl Live {
    pub(crate) fn new(cfg: &ConsoleConfig) -> Live {
        Live {
            profile: cfg.profile_name.clone(),
            classes: cfg.classes.clone(),
            alpha: cfg.alpha,
            budget_ms: cfg.budget_ms,
            decision: None,
            cameras: cfg
                .cameras
                .iter()
                .map(|id| Camera {
                    id: id.clone(),
                    seq: None,
                    patch_classes: None,
                })
                .collect(),
            dispensers: BTreeMap::new(),
            counters: Counters::default(),
            recent: VecDeque::with_capacity(WINDOW),
            track: VecDeque::with_capacity(cfg.track_points),
            track_len: cfg.track_points.max(1),
            paused: None,
            gps: None,
            streams: Vec::new(),
            ended: None,
        }
    }

    /// Takes in one record; returns its track point.
    pub(crate) fn apply(
        &mut self,
        rec: &DecisionRecord,
        inventories: &[(String, u32)],
    ) -> TrackPoint {
        let d = &rec.decision;
        let fail_safe = d.fail_safe || rec.fail_safe_cause.is_some();
        let paused = rec
            .actuation
            .iter()
            .any(|a| a.outcome == rgs_log::PAUSED_OUTCOME);
        let dropped = rec.actuation.iter().any(|a| a.triggered);
        let c = &mut self.counters;
        c.frame_sets += 1;
        c.deploy_decisions += u64::from(d.deploy);
        c.drops += rec.actuation.iter().filter(|a| a.triggered).count() as u64;
        c.fail_safe += u64::from(fail_safe);
        c.late += u64::from(rec.late_by_ms.is_some());
        c.over_budget += u64::from(
            rec.fail_safe_cause
                .as_deref()
                .or(d.cause.as_deref())
                .is_some_and(over_budget),
        );
        c.paused_sets += u64::from(paused);
        c.missing_cameras += u64::from(!rec.missing_cameras.is_empty());
        self.decision = Some(Decision {
            seq: rec.seq,
            deploy: d.deploy,
            score: d.score,
            reason: d.reason.clone(),
            fail_safe,
            cause: rec.fail_safe_cause.clone().or_else(|| d.cause.clone()),
            late_by_ms: rec.late_by_ms,
            paused,
            written_at_ms: rec.written_at_ms,
            log: d
                .log
                .iter()
                .map(|l| format!("{}: {}", policy_log_level(l.level), l.message))
                .chain(
                    (d.log_dropped > 0).then(|| format!("({} more lines dropped)", d.log_dropped)),
                )
                .collect(),
            sides: side_outs(rec),
        });
        for cam in &mut self.cameras {
            if rec.frames.iter().any(|f| f.camera == cam.id)
                && !rec.missing_cameras.contains(&cam.id)
            {
                cam.seq = Some(rec.seq);
            }
            if let Some(pc) = rec.patch_classes.get(&cam.id) {
                cam.patch_classes = Some(pc.clone());
            }
        }
        for a in &rec.actuation {
            let e = self
                .dispensers
                .entry(a.dispenser.clone())
                .or_insert_with(|| Dispenser {
                    name: a.dispenser.clone(),
                    ..Dispenser::default()
                });
            e.inventory_left = a.inventory_left;
            e.drops += u64::from(a.triggered);
            e.decided += u64::from(sides::side(rec, &a.dispenser).deploy);
            match DropState::from_outcome(&a.outcome) {
                DropState::Dropped | DropState::Scheduled | DropState::NoDrop => {}
                DropState::Late => e.late += 1,
                DropState::Held(_) => e.held += 1,
                DropState::Spacing => e.spacing += 1,
                _ => e.other += 1,
            }
        }
        for (name, left) in inventories {
            let e = self
                .dispensers
                .entry(name.clone())
                .or_insert_with(|| Dispenser {
                    name: name.clone(),
                    ..Dispenser::default()
                });
            e.inventory_left = *left;
        }
        if self.recent.len() == WINDOW {
            self.recent.pop_front();
        }
        self.recent.push_back((rec.written_at_ms, rec.latency_ms));
        let point = TrackPoint {
            seq: rec.seq,
            lat: rec.gps.map(|g| g.lat),
            lon: rec.gps.map(|g| g.lon),
            deploy: d.deploy,
            dropped,
            state: sides::track_state(rec).as_ref().map(DropState::key),
            fail_safe,
            coverage: rec.coverage,
        };
        if self.track.len() == self.track_len {
            self.track.pop_front();
        }
        self.track.push_back(point.clone());
        point
    }

    fn frames_per_s(&self) -> Option<f64> {
        let (first, last) = (self.recent.front()?.0, self.recent.back()?.0);
        let n = self.recent.len();
        (n >= 2 && last > first).then(|| (n - 1) as f64 * 1e3 / (last - first) as f64)
    }

    fn stage_medians(&self) -> Option<BTreeMap<&'static str, f64>> {
        if self.recent.is_empty() {
            return None;
        }
        let names = StageLatency::default().named().map(|(name, _)| name);
        Some(
            names
                .iter()
                .enumerate()
                .map(|(i, name)| {
                    let mut v: Vec<f64> = self.recent.iter().map(|(_, l)| l.named()[i].1).collect();
                    v.sort_by(f64::total_cmp);
                    (*name, v[v.len() / 2])
                })
                .collect(),
        )
    }

    fn out(&self) -> ViewOut<'_> {
        ViewOut {
            profile: &self.profile,
            classes: &self.classes,
            alpha: self.alpha,
            budget_ms: self.budget_ms,
            decision: &self.decision,
            cameras: &self.cameras,
            dispensers: self.dispensers.values().collect(),
            counters: &self.counters,
            frames_per_s: self.frames_per_s(),
            stage_median_ms: self.stage_medians(),
            paused: &self.paused,
            gps: &self.gps,
            streams: &self.streams,
            ended: &self.ended,
        }
    }

    /// `/healthz`: the console is up; how far the run has got.
    pub(crate) fn health(&self) -> serde_json::Value {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_millis() as u64)
            .unwrap_or(0);
        serde_json::json!({
            "status": "ok",
            "frame_sets": self.counters.frame_sets,
            "last_seq": self.decision.as_ref().map(|d| d.seq),
            "ms_since_last_record": self.decision.as_ref().map(|d| now.saturating_sub(d.written_at_ms)),
            "paused": self.paused.is_some(),
            "gps_lost": self.gps.as_ref().map(|g| g.lost),
            "streams": self.streams.iter().map(|s| (s.camera.clone(), s.state)).collect::<BTreeMap<_, _>>(),
            "ended": self.ended,
        })
    }

    /// The message a page gets when it connects: everything, the whole recent track.
    pub(crate) fn state_message(&self) -> Arc<str> {
        #[derive(Serialize)]
        struct State<'a> {
            view: ViewOut<'a>,
            track: &'a VecDeque<TrackPoint>,
        }
        message(&State {
            view: self.out(),
            track: &self.track,
        })
    }

    /// The message every page gets after a record: everything but the track, and the
    /// record's track point.
    pub(crate) fn update_message(&self, point: Option<TrackPoint>) -> Arc<str> {
        #[derive(Serialize)]
        struct Update<'a> {
            view: ViewOut<'a>,
            point: Option<TrackPoint>,
        }
        message(&Update {
            view: self.out(),
            point,
        })
    }
}

fn message<T: Serialize>(v: &T) -> Arc<str> {
    // Serializing plain structs of strings and numbers cannot fail; a NaN becomes null.
    Arc::from(serde_json::to_string(v).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}")))
}

/// A policy log line's level as the page shows it.
fn policy_log_level(l: rgs_log::PolicyLogLevel) -> &'static str {
    match l {
        rgs_log::PolicyLogLevel::Debug => "debug",
        rgs_log::PolicyLogLevel::Info => "info",
        rgs_log::PolicyLogLevel::Warn => "warn",
        rgs_log::PolicyLogLevel::Error => "error",
    }
}

#[cfg(test)]
mod tests {
    use rgs_overlay::{DropState, hex};

    /// The page draws each drop state in the colours of the overlay bands.
    #[test]
    fn the_page_uses_the_overlay_colours_of_every_drop_state() {
        let css = include_str!("../assets/style.css");
        let js = include_str!("../assets/app.js");
        for s in DropState::legend() {
            let p = s.palette();
            let (key, bg, fg) = (s.key(), hex(p.bg), hex(p.fg));
            let rule = css
                .lines()
                .find(|l| l.starts_with(&format!(".state-{key} ")))
                .unwrap_or_else(|| panic!("style.css has no .state-{key}"));
            assert!(rule.contains(&format!("background: {bg}")), "{rule}");
            let fg_short = if fg == "#ffffff" { "#fff" } else { "#000" };
            assert!(rule.contains(&format!("color: {fg_short}")), "{rule}");
            let quoted = if key.contains('-') {
                format!("\"{key}\": \"{bg}\"")
            } else {
                format!("{key}: \"{bg}\"")
            };
            assert!(js.contains(&quoted), "app.js colours {key} {bg}");
        }
    }
}

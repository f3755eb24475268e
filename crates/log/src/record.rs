//! One line of the decision log: everything that happened to one frame set.
//!
//! The shape is versioned (`format`), documented in `docs/decision-log.md` and described by
//! `schemas/decision-log.schema.json` (generated from these types; a test fails on drift).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

pub use rgs_profile::{Level, Side};

/// The decision log format this runtime writes and reads.
pub const LOG_FORMAT: u32 = 1;

/// One frame set: its frames, analysis, every policy's decision, what was actuated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "RGS decision log record")]
pub struct DecisionRecord {
    /// Log format version (1).
    pub format: u32,
    /// Frame-set index in the survey, from 0, contiguous across resumes.
    pub seq: u64,
    /// Wall-clock time the record was written, ms since the Unix epoch.
    pub written_at_ms: u64,
    /// Frame-set time (ms since the Unix epoch, from the frames), when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timestamp_ms: Option<i64>,
    /// Position of the frame set: from the profile's `gps` source (the boat's NMEA fix
    /// nearest the set's time), or else from the first frame's EXIF.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gps: Option<Gps>,
    /// Where `gps` came from and how old the fix was, when a position source or EXIF gave one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gps_fix: Option<GpsFix>,
    /// The frames of the set, one per camera that delivered one.
    pub frames: Vec<FrameRef>,
    /// Cameras that had no frame in this set.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub missing_cameras: Vec<String>,
    /// Frame sets dropped under backpressure since the previous record.
    #[serde(default)]
    pub dropped_before: u64,
    /// The classifier's analysis (absent when analysis failed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub analysis: Option<Analysis>,
    /// Per camera: the argmax class index of each patch, row-major, one digit per patch.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub patch_classes: BTreeMap<String, String>,
    /// Fraction of patches classified `coral`, over all cameras.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coverage: Option<f64>,
    /// The actuating policy's decision.
    pub decision: PolicyDecision,
    /// Shadow policies' decisions (never actuate).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub shadow: Vec<PolicyDecision>,
    /// What each dispenser did.
    #[serde(default)]
    pub actuation: Vec<Actuation>,
    /// Why the fail-safe decision was taken for this set, if it was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fail_safe_cause: Option<String>,
    /// The execution provider that ran the model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provider: Option<String>,
    /// SHA-256 of the profile, model and plugin in use.
    pub hashes: Hashes,
    /// The runtime that wrote the record (absent in logs written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub runtime: Option<RuntimeInfo>,
    /// Latency of each stage, in milliseconds.
    pub latency_ms: StageLatency,
    /// When the decision was ready after the latency budget: by how many ms. A late frame
    /// set does not actuate unless the profile says `vessel.on_late: actuate`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub late_by_ms: Option<f64>,
    /// The water depth at the set's time and what follows from it (the echo sounder's
    /// `DPT`/`DBT` on the GPS input), when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<SeabedDepth>,
    /// The latency budget this set was held to (ms): from the depth-derived footprint when
    /// known, else the profile's fixed one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub budget_ms: Option<f64>,
    /// The boat's speed and course over ground at the set's time, from the GPS, when fresh.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<Motion>,
    /// This machine's clock minus GPS time (ms), from the newest fix: past 1 s the run warns,
    /// as frame times, GPS placement and timed drops disagree by that much.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gps_clock_offset_ms: Option<f64>,
}

/// A GPS fix (WGS 84 degrees).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Gps {
    /// Latitude in degrees, north positive.
    pub lat: f64,
    /// Longitude in degrees, east positive.
    pub lon: f64,
}

impl From<rgs_exif::Gps> for Gps {
    /// The log keeps latitude and longitude (the altitude EXIF may carry is not logged).
    fn from(g: rgs_exif::Gps) -> Gps {
        Gps {
            lat: g.latitude,
            lon: g.longitude,
        }
    }
}

/// Where a record's position came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GpsFix {
    /// `nmea` (the profile's `gps` source) or `exif` (the frame's own tags).
    pub source: FixSource,
    /// For `nmea`: ms between the set's time and the nearest fix.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub age_ms: Option<f64>,
    /// For `nmea`: the position is interpolated between the two fixes around the set's time.
    #[serde(default)]
    pub interpolated: bool,
}

/// The source of a position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum FixSource {
    /// The boat's GPS (NMEA 0183), through the profile's `gps` source.
    Nmea,
    /// The frame's EXIF GPS tags.
    Exif,
}

/// A frame of a frame set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FrameRef {
    /// Camera id.
    pub camera: String,
    /// Where the frame came from (a file path, `bag.mcap#topic@index`, or a stream's
    /// `rtsp://HOST/PATH#session=N&t=SECONDS`: its session since the run started and its RTP
    /// time in that session).
    pub source: String,
    /// Frame time (ms since the Unix epoch), when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timestamp_ms: Option<i64>,
    /// A stream frame's time basis: `rtcp` (the camera's clock, from its RTCP sender
    /// reports) or `arrival` (this machine's clock when the frame arrived, before any sender
    /// report). Absent for files and bags.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capture_basis: Option<CaptureBasis>,
}

/// Where a stream frame's capture time comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum CaptureBasis {
    /// The stream's RTCP sender reports: the camera's clock, mapped from its RTP time.
    Rtcp,
    /// This machine's clock when the frame arrived (no sender report yet).
    Arrival,
}

/// The classifier's output for a frame set: what a policy decides on, and what
/// `rgs replay` re-decides from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Analysis {
    /// `image` or `patch`.
    pub level: Level,
    /// Class names in output order.
    pub classes: Vec<String>,
    /// One entry per camera.
    pub cameras: Vec<CameraAnalysis>,
}

/// One camera's analysis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraAnalysis {
    /// Camera id.
    pub id: String,
    /// `port`, `starboard` or `centre`.
    pub side: Side,
    /// Grid rows (1 at image level).
    pub rows: u32,
    /// Grid columns (1 at image level).
    pub cols: u32,
    /// Probabilities, row-major: patch by patch, class by class (rows x cols x classes).
    pub probs: Vec<f32>,
}

impl Analysis {
    /// Argmax class of each patch of each camera, as one digit string per camera
    /// (classes beyond 10 use letters).
    pub fn patch_classes(&self) -> BTreeMap<String, String> {
        let n = self.classes.len().max(1);
        self.cameras
            .iter()
            .map(|c| {
                let s: String =
                    c.probs
                        .chunks(n)
                        .map(|p| {
                            let (best, _) =
                                p.iter()
                                    .enumerate()
                                    .fold((0usize, f32::MIN), |acc, (i, v)| {
                                        if *v > acc.1 { (i, *v) } else { acc }
                                    });
                            char::from_digit(best as u32, 36).unwrap_or('?')
                        })
                        .collect();
                (c.id.clone(), s)
            })
            .collect()
    }

    /// Fraction of patches whose argmax is `coral`, over all cameras.
    pub fn coral_coverage(&self) -> Option<f64> {
        let coral = self.classes.iter().position(|c| c == "coral")?;
        let n = self.classes.len();
        let (mut hits, mut total) = (0usize, 0usize);
        for c in &self.cameras {
            for p in c.probs.chunks(n) {
                total += 1;
                let best = p
                    .iter()
                    .enumerate()
                    .fold(
                        (0usize, f32::MIN),
                        |acc, (i, v)| if *v > acc.1 { (i, *v) } else { acc },
                    )
                    .0;
                if best == coral {
                    hits += 1;
                }
            }
        }
        (total > 0).then(|| hits as f64 / total as f64)
    }
}

/// A policy's decision on one frame set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PolicyDecision {
    /// `primary` for the actuating policy, the shadow's name otherwise.
    pub policy: String,
    /// Deploy or not (for the boat, or any side with per-side fusion).
    pub deploy: bool,
    /// Score in [0, 1].
    pub score: f32,
    /// Short reason an operator reads.
    pub reason: String,
    /// Per-side decisions, with per-side fusion.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_side: Vec<SideDecision>,
    /// Coral coverage if the policy computed it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coverage: Option<f32>,
    /// True when this is the fail-safe decision, taken because the policy failed.
    #[serde(default)]
    pub fail_safe: bool,
    /// What went wrong, when `fail_safe`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cause: Option<String>,
    /// Time the decision took (µs).
    #[serde(default)]
    pub latency_us: u64,
    /// What the policy logged on this frame set (WIT 1.1 `host.log`), bounded by the host:
    /// at most 16 lines of at most 512 bytes each.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub log: Vec<PolicyLogLine>,
    /// Lines the policy logged past the host's bound, not kept.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub log_dropped: u32,
}

fn is_zero(n: &u32) -> bool {
    *n == 0
}

/// The seabed under a frame set: depth, and the cameras' height and footprint from it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SeabedDepth {
    /// Water depth, metres.
    pub depth_m: f64,
    /// ms between the set's time and the depth reading.
    pub age_ms: u64,
    /// The lowest camera's height above the seabed (depth − its `draft_m`), metres, when a
    /// camera gives its draft.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub altitude_m: Option<f64>,
    /// The shortest seabed length along the track a camera sees (2 · altitude ·
    /// tan(`fov_deg.along` / 2)), metres, when a camera gives its draft and field of view.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub footprint_along_m: Option<f64>,
}

/// One line a policy logged.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PolicyLogLine {
    /// `debug`, `info`, `warn` or `error`.
    pub level: PolicyLogLevel,
    /// The text (control characters escaped by the host).
    pub message: String,
}

/// Severity of a policy's log line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum PolicyLogLevel {
    /// Detail for the researcher.
    Debug,
    /// What the policy is doing.
    Info,
    /// Something the operator should notice.
    Warn,
    /// Something wrong (the decision still stands).
    Error,
}

/// A side's own decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SideDecision {
    /// `port`, `starboard` or `centre`.
    pub side: String,
    /// Deploy or not.
    pub deploy: bool,
    /// Score in [0, 1].
    pub score: f32,
}

/// What one dispenser did for this frame set.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Actuation {
    /// The dispenser's side (`boat` with unified fusion).
    pub dispenser: String,
    /// True when a drop was triggered and the trigger was sent.
    pub triggered: bool,
    /// Why (or why not): `deployed`, `no-deploy`, `too-close`, `empty`, `late`, `depth`,
    /// `paused`, `stopping`, `sink-failed`; for a timed drop `scheduled` when written, then
    /// (folded in from its trigger line by every reader) `deployed`, `sink-failed` or
    /// `cancelled`.
    pub outcome: String,
    /// Devices left after this set.
    pub inventory_left: u32,
    /// ms from sending the trigger to the controller's `ack` (a serial sink that awaits
    /// acks).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ack_ms: Option<f64>,
    /// The controller sent no `ack` within `ack_timeout_ms` (the trigger was sent).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub ack_missing: bool,
    /// A timed drop (`dispenser.offset_m`): when its trigger is due, from what, and where
    /// the device should land.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<Schedule>,
    /// When the trigger was sent, ms since the Unix epoch.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sent_ms: Option<i64>,
    /// Why a timed drop was cancelled or failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// What a frame set's capture time was taken from, for a schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum TimeBasis {
    /// The frames' own times (corrected by `cameras[].clock_offset_ms`), which are on this
    /// machine's clock.
    Capture,
    /// When the runtime had the frame set: the frames carry no time, or one not on this
    /// machine's clock (an archive, a camera whose clock is not set).
    Arrival,
}

/// Where the speed used for a schedule came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SpeedSource {
    /// Speed over ground from the GPS (`RMC`), fresh at the set's time.
    Gps,
    /// The profile's `vessel.speed_mps`.
    Profile,
}

/// When a dispenser is over the decided spot, and so when its trigger is sent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// When the trigger is to be sent, ms since the Unix epoch: capture time +
    /// `offset_m.along` / speed - `lead_ms`.
    pub due_ms: i64,
    /// The capture time it counts from, ms since the Unix epoch.
    pub capture_ms: i64,
    /// What the capture time was taken from.
    pub basis: TimeBasis,
    /// Speed over ground used, m/s.
    pub speed_mps: f64,
    /// Where that speed came from.
    pub speed_source: SpeedSource,
    /// Where the device should land: the decided spot, moved `offset_m.across` outboard of
    /// the track when the course is known; absent without a position.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub landing: Option<Gps>,
    /// ms the decision was ready after `due_ms` (the moment had passed), when it was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub late_by_ms: Option<f64>,
}

/// The boat's motion at a frame set's time, from the GPS (`RMC`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Motion {
    /// Speed over ground, m/s.
    pub sog_mps: f64,
    /// Course over ground, degrees true, when the receiver gives one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cog_deg: Option<f64>,
    /// |set time - the sentence's time|, ms.
    pub age_ms: u64,
}

/// Hashes of what produced the record.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Hashes {
    /// SHA-256 of the profile file.
    pub profile: String,
    /// SHA-256 of the model.
    pub model: String,
    /// SHA-256 of the actuating plugin.
    pub plugin: String,
}

/// The runtime that wrote a record: what `rgs --version` prints.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RuntimeInfo {
    /// The `rgs` version (the crate's).
    pub version: String,
    /// The git commit it was built from (`unknown` when built outside a checkout).
    pub commit: String,
    /// The WIT package versions of `rgs:policy` it hosts.
    pub wit: Vec<String>,
    /// The ONNX Runtime library it loaded: its version and build string.
    pub onnxruntime: String,
}

/// Per-stage latency, ms.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StageLatency {
    /// Reading the frames' bytes.
    pub read: f64,
    /// Decoding.
    pub decode: f64,
    /// Tiling, resizing, normalizing.
    pub preprocess: f64,
    /// Model inference.
    pub inference: f64,
    /// Policy decisions (primary and shadows).
    pub decide: f64,
    /// Dispenser and trigger.
    pub actuate: f64,
    /// Writing and fsyncing the record (of the previous record: a record cannot time its
    /// own fsync).
    pub record: f64,
    /// The whole frame set, from the first read to the decision.
    pub total: f64,
}

impl StageLatency {
    /// Each stage with its name, in pipeline order.
    pub fn named(&self) -> [(&'static str, f64); 8] {
        [
            ("read", self.read),
            ("decode", self.decode),
            ("preprocess", self.preprocess),
            ("inference", self.inference),
            ("decide", self.decide),
            ("actuate", self.actuate),
            ("record", self.record),
            ("total", self.total),
        ]
    }
}

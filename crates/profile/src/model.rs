//! The operational profile: one vessel, one programme, every choice on the path from camera
//! frame to drop decision. `version: 1`. Unknown keys are refused everywhere.

use crate::dispenser::Dispenser;
use crate::gps::Gps;
use crate::newtypes::{
    ClassList, FovDegrees, Id, Label, NonNegative, Positive, RelPath, UnitInterval, Version,
};
pub use crate::plugins::FileRef;
use crate::plugins::{PluginRef, Plugins};
use crate::vessel::Vessel;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::num::{NonZeroU16, NonZeroU32, NonZeroU64};

/// An RGS operational profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "RGS operational profile")]
pub struct Profile {
    /// Profile format version; must be 1.
    pub version: Version,
    /// Short name of this configuration, shown in logs and reports.
    pub name: Label,
    /// What this profile is for, for the crew and the programme.
    pub description: String,
    /// The vessel and the time it leaves for each decision.
    pub vessel: Vessel,
    /// How the labels that trained the model were produced (the paper's four schemes).
    pub labeling_scheme: LabelingScheme,
    /// The classifier: model, its input contract and where it runs.
    pub classifier: Classifier,
    /// The cameras looking at the seabed (at least one).
    #[serde(deserialize_with = "non_empty")]
    #[schemars(length(min = 1))]
    pub cameras: Vec<Camera>,
    /// How the analyses of several cameras combine.
    #[serde(default)]
    pub fusion: Fusion,
    /// How frame sets from several cameras are matched.
    #[serde(default)]
    pub frame_sync: FrameSync,
    /// The decision policy plugin and its settings.
    pub decision: Decision,
    /// The device dispenser(s).
    pub dispenser: Dispenser,
    /// Where the run writes what it did.
    pub outputs: Outputs,
    /// The boat's GPS (NMEA 0183 over UDP or a serial port), a live position for frames
    /// that carry none: `gps: {nmea_udp: "0.0.0.0:10110", max_fix_age_ms: 2000}` or
    /// `gps: {nmea_serial: {device: /dev/ttyUSB0, baud: 4800}}`. `max_fix_age_ms`
    /// (default 2000): a frame whose nearest fix is further away in time gets no position.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gps: Option<Gps>,
    /// What every policy plugin must satisfy: `plugins: {trust: {keys: [programme.pub]}}`
    /// refuses a plugin without a valid signature by one of the keys.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plugins: Option<Plugins>,
}

/// A list that must have at least one item.
fn non_empty<'de, D, T>(d: D) -> Result<Vec<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    let v = Vec::<T>::deserialize(d)?;
    if v.is_empty() {
        Err(serde::de::Error::custom("must list at least one entry"))
    } else {
        Ok(v)
    }
}

/// How the training labels were produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum LabelingScheme {
    /// Marine scientists labelled whole images Deploy / No-Deploy.
    HumanImage,
    /// Marine scientists labelled patches.
    HumanPatch,
    /// CLIP pseudo-labels for patches, from image labels.
    ClipPseudo,
    /// Unsupervised patch labels from a vision-language model.
    VlmUnsupervised,
}

impl LabelingScheme {
    /// The classifier level a model trained on these labels works at.
    pub fn level(self) -> Level {
        match self {
            LabelingScheme::HumanImage => Level::Image,
            _ => Level::Patch,
        }
    }
    /// The YAML spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            LabelingScheme::HumanImage => "human-image",
            LabelingScheme::HumanPatch => "human-patch",
            LabelingScheme::ClipPseudo => "clip-pseudo",
            LabelingScheme::VlmUnsupervised => "vlm-unsupervised",
        }
    }
}

/// Classifier level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Level {
    /// One class for the whole frame.
    Image,
    /// A grid of patches, one class each.
    Patch,
}

impl Level {
    /// The YAML spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Level::Image => "image",
            Level::Patch => "patch",
        }
    }
}

/// The classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Classifier {
    /// `image` or `patch`.
    pub level: Level,
    /// The network architecture of the model.
    pub backbone: Backbone,
    /// The ONNX model file.
    pub model: FileRef,
    /// Class names in the model's output order; exactly one is `deploy`.
    pub classes: ClassList,
    /// Model input size in pixels (default 256 x 256).
    #[serde(default)]
    pub input: InputSize,
    /// Per-channel normalization applied after scaling to [0, 1] (default: ImageNet).
    #[serde(default)]
    pub normalization: Normalization,
    /// Whether the model outputs logits (softmax applied by the runtime) or probabilities.
    pub output: OutputKind,
    /// Patch grid, rows x cols (patch level only; default 4 x 7).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<Grid>,
    /// Execution providers in order of preference; the first that registers is used.
    #[serde(default = "default_providers", deserialize_with = "non_empty")]
    #[schemars(length(min = 1))]
    pub execution_providers: Vec<ExecutionProvider>,
    /// What happens when the first provider of `execution_providers` does not start:
    /// `warn` (the default) takes the next one that does, with a warning on stderr; `refuse`
    /// stops `rgs run` (exit 2) rather than run on another provider.
    #[serde(default, skip_serializing_if = "ProviderFallback::is_default")]
    pub provider_fallback: ProviderFallback,
    /// Intra-op threads for inference (default: the number of cores).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threads: Option<NonZeroU16>,
    /// Limits on input frames, against decompression bombs.
    #[serde(default)]
    pub frame_limits: FrameLimits,
}

impl Classifier {
    /// The grid in use: the declared one, or the paper's 4 x 7 at patch level; 1 x 1 at
    /// image level.
    pub fn effective_grid(&self) -> Grid {
        match (self.level, self.grid) {
            (Level::Image, _) => Grid::ONE,
            (Level::Patch, Some(g)) => g,
            (Level::Patch, None) => Grid::PAPER,
        }
    }
}

fn default_providers() -> Vec<ExecutionProvider> {
    vec![ExecutionProvider::Cpu(CpuOptions::default())]
}

/// A network architecture.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Backbone {
    /// MobileNetV3-small (the paper's choice).
    MobilenetV3Small,
    /// MobileNetV3-large.
    MobilenetV3Large,
    /// EfficientNet-B0.
    EfficientnetB0,
    /// ResNet-18.
    #[serde(rename = "resnet-18")]
    Resnet18,
    /// Another architecture, by name: `backbone: {other: efficientnet-lite0}`.
    Other(Label),
}

impl Backbone {
    /// The name recorded in model metadata (`rgs.backbone`).
    pub fn name(&self) -> &str {
        match self {
            Backbone::MobilenetV3Small => "mobilenet-v3-small",
            Backbone::MobilenetV3Large => "mobilenet-v3-large",
            Backbone::EfficientnetB0 => "efficientnet-b0",
            Backbone::Resnet18 => "resnet-18",
            Backbone::Other(n) => n.as_str(),
        }
    }
}

/// Model input size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InputSize {
    /// Width in pixels.
    pub width: NonZeroU32,
    /// Height in pixels.
    pub height: NonZeroU32,
}

impl Default for InputSize {
    fn default() -> Self {
        InputSize {
            width: NonZeroU32::new(256).unwrap_or(NonZeroU32::MIN),
            height: NonZeroU32::new(256).unwrap_or(NonZeroU32::MIN),
        }
    }
}

/// Per-channel (RGB) normalization: `(x / 255 - mean) / std`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Normalization {
    /// Channel means (R, G, B) in [0, 1].
    pub mean: [UnitInterval; 3],
    /// Channel standard deviations (R, G, B), > 0.
    pub std: [Positive; 3],
}

impl Default for Normalization {
    fn default() -> Self {
        let u = UnitInterval::known;
        let p = Positive::known;
        Normalization {
            mean: [u(0.485), u(0.456), u(0.406)],
            std: [p(0.229), p(0.224), p(0.225)],
        }
    }
}

/// What the model's output holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum OutputKind {
    /// Raw scores; the runtime applies softmax.
    Logits,
    /// Probabilities that sum to 1.
    Probabilities,
}

impl OutputKind {
    /// The YAML spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            OutputKind::Logits => "logits",
            OutputKind::Probabilities => "probabilities",
        }
    }
}

/// A patch grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// Rows of patches.
    pub rows: NonZeroU16,
    /// Columns of patches.
    pub cols: NonZeroU16,
}

impl Grid {
    /// The paper's 4 x 7 grid.
    pub const PAPER: Grid = Grid {
        rows: match NonZeroU16::new(4) {
            Some(v) => v,
            None => NonZeroU16::MIN,
        },
        cols: match NonZeroU16::new(7) {
            Some(v) => v,
            None => NonZeroU16::MIN,
        },
    };
    /// A single cell (image level).
    pub const ONE: Grid = Grid {
        rows: NonZeroU16::MIN,
        cols: NonZeroU16::MIN,
    };
    /// Number of patches.
    pub fn cells(self) -> usize {
        usize::from(self.rows.get()) * usize::from(self.cols.get())
    }
}

/// An ONNX Runtime execution provider and its options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "provider", rename_all = "kebab-case")]
pub enum ExecutionProvider {
    /// NVIDIA TensorRT (on the vessel's Jetson).
    #[serde(rename = "tensorrt")]
    TensorRt(TensorRtOptions),
    /// NVIDIA CUDA.
    Cuda(CudaOptions),
    /// The CPU (always available).
    Cpu(CpuOptions),
}

impl ExecutionProvider {
    /// The provider's name as written in the profile.
    pub fn name(&self) -> &'static str {
        match self {
            ExecutionProvider::TensorRt(_) => "tensorrt",
            ExecutionProvider::Cuda(_) => "cuda",
            ExecutionProvider::Cpu(_) => "cpu",
        }
    }
}

/// Whether a run may use a later provider of `execution_providers` than the first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ProviderFallback {
    /// Fall back to the next provider that starts, with a warning.
    #[default]
    Warn,
    /// Do not start without the first provider.
    Refuse,
}

impl ProviderFallback {
    /// The YAML spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            ProviderFallback::Warn => "warn",
            ProviderFallback::Refuse => "refuse",
        }
    }

    fn is_default(&self) -> bool {
        *self == ProviderFallback::Warn
    }
}

/// TensorRT options.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TensorRtOptions {
    /// GPU device id.
    #[serde(default)]
    pub device_id: u32,
    /// Build fp16 engines.
    #[serde(default)]
    pub fp16: bool,
    /// Directory for built engines, relative to the profile; the engines of a model go to
    /// `<dir>/<model sha256>/<TensorRT version>/`, so a re-pinned model or another TensorRT
    /// never reuses a stale engine.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine_cache_dir: Option<RelPath>,
}

/// CUDA options.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CudaOptions {
    /// GPU device id.
    #[serde(default)]
    pub device_id: u32,
}

/// CPU options.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CpuOptions {}

/// Limits on input frames, checked before a frame is decoded in full.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FrameLimits {
    /// Largest accepted frame, in pixels (width x height).
    pub max_pixels: NonZeroU64,
    /// Largest accepted frame file, in bytes.
    pub max_bytes: NonZeroU64,
}

impl Default for FrameLimits {
    fn default() -> Self {
        FrameLimits {
            max_pixels: NonZeroU64::new(64_000_000).unwrap_or(NonZeroU64::MIN),
            max_bytes: NonZeroU64::new(128 * 1024 * 1024).unwrap_or(NonZeroU64::MIN),
        }
    }
}

/// A camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Unique camera id.
    pub id: Id,
    /// Which side of the vessel it looks at.
    pub side: Side,
    /// Where its frames come from.
    pub source: Source,
    /// Optional calibration: seabed length covered along the track (m), overriding the
    /// vessel's footprint for this camera.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub footprint_along_track_m: Option<Positive>,
    /// Optional calibration: seabed width covered across the track (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub footprint_across_track_m: Option<Positive>,
    /// Symbolic links among the frames of a `folder`, `watch` or `list` source: `refuse`
    /// (the default: each gets an error record and is not read) or `within-folder` (a link
    /// whose target stays inside the source's folder is read; any other is refused).
    #[serde(default, skip_serializing_if = "Symlinks::is_default")]
    pub symlinks: Symlinks,
    /// How far below the waterline the camera is (m): its height above the seabed is the
    /// water depth less this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub draft_m: Option<NonNegative>,
    /// The camera's field of view (degrees): with its height above the seabed it gives the
    /// footprint along the track, and so the time a spot stays in view, per frame set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fov_deg: Option<FieldOfView>,
    /// Added to this camera's frame times (ms) to put them on this machine's clock (a camera
    /// whose clock runs 1.2 s behind: `1200`); GPS placement and timed drops use the
    /// corrected times.
    #[serde(default, skip_serializing_if = "is_zero_ms")]
    pub clock_offset_ms: i32,
}

fn is_zero_ms(v: &i32) -> bool {
    *v == 0
}

/// A camera's field of view, degrees, each more than 0 and less than 180.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FieldOfView {
    /// Along the track (the boat's heading).
    pub along: FovDegrees,
    /// Across the track.
    pub across: FovDegrees,
}

impl Camera {
    /// Seabed length along the track this camera sees from `altitude_m` above the seabed.
    pub fn footprint_along_at(&self, altitude_m: f64) -> Option<f64> {
        let fov = self.fov_deg?;
        (altitude_m > 0.0).then(|| 2.0 * altitude_m * (fov.along.get().to_radians() / 2.0).tan())
    }
}

/// Whether frames that are symbolic links are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Symlinks {
    /// Every symbolic link is refused with an error record.
    #[default]
    Refuse,
    /// A link whose target resolves inside the source's folder is read.
    WithinFolder,
}

impl Symlinks {
    fn is_default(&self) -> bool {
        *self == Symlinks::Refuse
    }
}

/// A side of the vessel.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum Side {
    /// Port (left).
    Port,
    /// Starboard (right).
    Starboard,
    /// Centre line.
    Centre,
}

impl Side {
    /// The YAML spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Side::Port => "port",
            Side::Starboard => "starboard",
            Side::Centre => "centre",
        }
    }
}

/// Where a camera's frames come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Source {
    /// A folder of frames (JPEG/PNG/TIFF), sorted by EXIF time then name.
    Folder(RelPath),
    /// A folder watched for new frames as the camera writes them.
    Watch(WatchSource),
    /// A text file listing frame paths, one per line.
    List(RelPath),
    /// A recorded ROS 2 bag (MCAP), one image topic.
    Mcap(McapSource),
    /// An RTSP stream (H.264), decoded in-process, reconnected with backoff when it stops:
    /// `rtsp: {url: "rtsp://10.0.0.5:8554/port", transport: tcp}`. A survey with one is
    /// live (the newest frame wins); every camera of it must be a stream.
    Rtsp(crate::stream::RtspSource),
}

/// A watched folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WatchSource {
    /// The folder.
    pub dir: RelPath,
    /// Stop when no new frame arrived for this many seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_after_idle_s: Option<Positive>,
}

/// A ROS 2 bag topic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct McapSource {
    /// The `.mcap` file.
    pub path: RelPath,
    /// The `sensor_msgs/Image` or `sensor_msgs/CompressedImage` topic.
    pub topic: Label,
}

/// How the analyses of several cameras combine.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Fusion {
    /// One decision for the boat from all cameras.
    #[default]
    Unified,
    /// Each named side's dispenser decides for itself from that side's cameras:
    /// `fusion: {per-side: [port, starboard]}`.
    PerSide(Vec<Side>),
}

/// Matching frames of several cameras into frame sets.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FrameSync {
    /// Frames whose timestamps differ by at most this many ms belong to one frame set.
    pub tolerance_ms: Positive,
    /// What to do when a camera has no frame for a set.
    pub on_missing_camera: OnMissingCamera,
}

impl Default for FrameSync {
    fn default() -> Self {
        FrameSync {
            tolerance_ms: Positive::known(100.0),
            on_missing_camera: OnMissingCamera::FailSafe,
        }
    }
}

/// What to do when a camera's frame is missing from a frame set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum OnMissingCamera {
    /// Decide on the cameras that are there.
    DecideOnAvailable,
    /// Take the fail-safe decision for the set.
    FailSafe,
}

/// The decision policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Decision {
    /// The policy plugin (a WebAssembly component): `{path, sha256}`, or
    /// `oci://REGISTRY/REPO@sha256:DIGEST` (fetched once into the plugin cache).
    pub policy: PluginRef,
    /// The deployment threshold α in [0, 1] (the paper: 0.4 thresholding, 0.3 spatial
    /// aggregation). Required when the policy needs it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<UnitInterval>,
    /// The plugin's own settings, validated against the schema the plugin declares.
    #[serde(default, skip_serializing_if = "serde_json::Map::is_empty")]
    pub settings: serde_json::Map<String, serde_json::Value>,
    /// Named files handed to the plugin's `init` (e.g. CNN weights).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub assets: BTreeMap<Id, FileRef>,
    /// Resource limits per call.
    #[serde(default)]
    pub limits: PluginLimits,
    /// The decision taken when the plugin fails (trap, timeout, garbage).
    #[serde(default)]
    pub fail_safe: FailSafe,
    /// Report loudly after this many failures in a row.
    #[serde(default = "default_max_failures")]
    pub max_consecutive_failures: NonZeroU32,
    /// Policies evaluated and logged beside the real one; they never actuate.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub shadow: Vec<ShadowPolicy>,
}

fn default_max_failures() -> NonZeroU32 {
    NonZeroU32::new(5).unwrap_or(NonZeroU32::MIN)
}

/// Limits the host puts on each plugin call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PluginLimits {
    /// Linear memory cap, in MiB.
    pub memory_mib: NonZeroU32,
    /// Wall-clock deadline per call, in ms.
    pub time_per_call_ms: NonZeroU32,
    /// Fuel (a deterministic instruction budget) per call.
    pub fuel: NonZeroU64,
}

impl Default for PluginLimits {
    fn default() -> Self {
        PluginLimits {
            memory_mib: NonZeroU32::new(64).unwrap_or(NonZeroU32::MIN),
            time_per_call_ms: NonZeroU32::new(50).unwrap_or(NonZeroU32::MIN),
            fuel: NonZeroU64::new(100_000_000).unwrap_or(NonZeroU64::MIN),
        }
    }
}

/// The fail-safe decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum FailSafe {
    /// Do not deploy.
    #[default]
    NoDeploy,
}

/// A shadow policy: evaluated on the same analyses, logged, never actuating.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ShadowPolicy {
    /// Unique name in logs.
    pub name: Id,
    /// The policy plugin (`{path, sha256}` or `oci://REGISTRY/REPO@sha256:DIGEST`).
    pub policy: PluginRef,
    /// Its α.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<UnitInterval>,
    /// Its settings.
    #[serde(default, skip_serializing_if = "serde_json::Map::is_empty")]
    pub settings: serde_json::Map<String, serde_json::Value>,
    /// Its assets.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub assets: BTreeMap<Id, FileRef>,
}

/// Outputs of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Outputs {
    /// The append-only decision log (JSON lines).
    pub decision_log: RelPath,
    /// Overlay images (each frame rebuilt from its patches, tinted by class).
    #[serde(default)]
    pub overlays: Overlays,
    /// GeoJSON of the track.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geojson: Option<RelPath>,
    /// KML of the track (Google Earth): the same sets, styled by what was dropped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kml: Option<RelPath>,
    /// Offline HTML report.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub report: Option<RelPath>,
    /// A copy of what the cameras saw, `frames: {dir, every_n, quality}`: JPEG files
    /// `DIR/CAMERA/CAMERA-SEQ.jpg` with their capture time in their EXIF, which `rgs run
    /// --frames CAMERA=DIR/CAMERA` and `rgs-batch` read back like any folder survey (under
    /// `retention`, removed oldest first with the overlays).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames: Option<crate::stream::FrameCopies>,
    /// The outputs' byte budget (overlays and frame copies removed oldest first; the log
    /// never).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub retention: Option<crate::retention::Retention>,
}

/// Overlay settings.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Overlays {
    /// Write overlays.
    #[serde(default)]
    pub enabled: bool,
    /// Directory for overlay images (required when enabled).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dir: Option<RelPath>,
    /// Image format.
    #[serde(default)]
    pub format: OverlayFormat,
}

/// Overlay image format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum OverlayFormat {
    /// JPEG.
    #[default]
    Jpeg,
    /// PNG.
    Png,
}

//! `vessel:`: the boat's survey speed, the seabed a frame covers and the latency budget it
//! gives, what a late decision does, and the water depths devices drop in.

use crate::newtypes::{Label, NonNegative, Positive};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The vessel. The per-frame latency budget is derived from speed and footprint, or given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Vessel {
    /// Vessel name.
    pub name: Label,
    /// Survey speed over ground, in metres per second (the paper: about 1 m/s).
    pub speed_mps: Positive,
    /// Length of seabed one frame covers along the track, in metres. With the speed it
    /// gives the time a spot stays under the camera: the latency budget.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub footprint_along_track_m: Option<Positive>,
    /// An explicit per-frame latency budget in milliseconds (must not exceed the time a
    /// spot stays in view when a footprint is given too).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency_budget_ms: Option<Positive>,
    /// What to do with a deploy decision that is ready after the latency budget: the spot
    /// has left the camera's view, so a device dropped now lands somewhere else. `skip`
    /// (the default) does not actuate; `actuate` drops anyway. Either way the record says
    /// the frame set was late and by how many ms.
    #[serde(default, skip_serializing_if = "OnLate::is_default")]
    pub on_late: OnLate,
    /// The water depths devices are dropped in (the paper worked at 1.4 to 10.4 m), from
    /// the echo sounder's `DPT`/`DBT` sentences on the `gps:` input. Outside it, or with no
    /// depth known, no device drops (outcome `depth`); every set is still decided and
    /// logged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_m: Option<DepthRange>,
}

/// A range of water depths, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DepthRange {
    /// The shallowest depth devices drop in.
    pub min: NonNegative,
    /// The deepest.
    pub max: Positive,
}

impl DepthRange {
    /// Whether `depth_m` is in the range (both ends included).
    pub fn contains(&self, depth_m: f64) -> bool {
        (self.min.get()..=self.max.get()).contains(&depth_m)
    }
}

/// What the runtime does with a decision that is ready after the latency budget.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum OnLate {
    /// Do not actuate: the spot the decision is about has left the view.
    #[default]
    Skip,
    /// Actuate anyway (the device lands behind the spot that was decided on).
    Actuate,
}

impl OnLate {
    /// The YAML spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            OnLate::Skip => "skip",
            OnLate::Actuate => "actuate",
        }
    }

    fn is_default(&self) -> bool {
        *self == OnLate::Skip
    }
}

impl Vessel {
    /// The time (ms) a spot stays under the camera, when a footprint is given.
    pub fn time_in_view_ms(&self) -> Option<f64> {
        self.footprint_along_track_m
            .map(|f| f.get() / self.speed_mps.get() * 1000.0)
    }

    /// The latency budget the runtime enforces: the explicit budget, else the time in view.
    pub fn effective_latency_budget_ms(&self) -> Option<f64> {
        self.latency_budget_ms
            .map(Positive::get)
            .or_else(|| self.time_in_view_ms())
    }
}

//! `dispenser:`: the device dispenser (one per side with per-side fusion) and where its
//! drop triggers go.

use crate::newtypes::{BaudRate, DevicePath, Label, NonNegative, RelPath};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::num::NonZeroU32;

/// The device dispenser (one per side with per-side fusion, with the same settings).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Dispenser {
    /// Minimum distance between two drops along the track, in metres.
    pub min_spacing_m: NonNegative,
    /// Devices loaded per dispenser at the start of the run.
    pub inventory: u32,
    /// What to do when a dispenser is empty.
    pub when_empty: WhenEmpty,
    /// Where triggers are sent.
    #[serde(default)]
    pub trigger: TriggerSink,
    /// Where the dispenser sits from its cameras' view centre (m): `along` aft of it, along
    /// the track, and `across` outboard (away from the centreline; with unified fusion,
    /// towards starboard). With it a deploy decision is a timed drop: the trigger is sent
    /// when the dispenser is over the decided spot, at capture time + `along` / speed -
    /// `lead_ms` (speed over ground from the GPS when fresh, else `vessel.speed_mps`); a
    /// moment already past is late (`vessel.on_late`). Without it the trigger is sent as
    /// soon as the decision is made.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_m: Option<DispenserOffset>,
    /// The actuator's own delay (ms) from receiving a trigger to releasing the device: the
    /// trigger goes out this much earlier (a timed drop only).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub lead_ms: u32,
}

fn is_zero(v: &u32) -> bool {
    *v == 0
}

/// A dispenser's place relative to its cameras' view centre, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DispenserOffset {
    /// Aft of the view centre along the track (>= 0: a dispenser ahead of the camera passes
    /// a spot before it is seen).
    pub along: NonNegative,
    /// Outboard of the view centre across the track (negative: inboard). Moves where the
    /// device lands, not when.
    #[serde(default)]
    pub across: AcrossMetres,
}

/// A finite distance across the track, metres, either way (at most 100 m).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Default, Serialize, Deserialize)]
#[serde(try_from = "f64", into = "f64")]
pub struct AcrossMetres(f64);

impl AcrossMetres {
    /// The value.
    pub fn get(self) -> f64 {
        self.0
    }
}

impl TryFrom<f64> for AcrossMetres {
    type Error = crate::newtypes::ValueError;
    fn try_from(v: f64) -> Result<Self, Self::Error> {
        if v.is_finite() && v.abs() <= 100.0 {
            Ok(AcrossMetres(v))
        } else {
            Err(crate::newtypes::ValueError::AcrossOutOfRange(v))
        }
    }
}

impl From<AcrossMetres> for f64 {
    fn from(v: AcrossMetres) -> f64 {
        v.0
    }
}

impl JsonSchema for AcrossMetres {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "AcrossMetres".into()
    }
    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({ "type": "number", "minimum": -100, "maximum": 100 })
    }
}

/// Behaviour once a dispenser is empty.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum WhenEmpty {
    /// Keep surveying and logging decisions; no triggers are sent.
    ContinueSurvey,
    /// End the run.
    StopRun,
}

/// Where drop triggers go.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum TriggerSink {
    /// JSON lines on standard output.
    #[default]
    Stdout,
    /// JSON lines appended to a file.
    File(RelPath),
    /// Line protocol over UDP to `host:port`.
    Udp(Label),
    /// Line protocol over TCP to `host:port`.
    Tcp(Label),
    /// Line protocol on a serial port to the dispenser's controller:
    /// `serial: {device: /dev/ttyUSB1, baud: 9600, ack_timeout_ms: 200}`.
    Serial(SerialTrigger),
}

/// A dispenser controller on a serial port.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SerialTrigger {
    /// The serial device, an absolute path (`/dev/serial/by-id/...` keeps naming the same
    /// controller when it is plugged back in). Reopened when it was unplugged.
    pub device: DevicePath,
    /// Line speed in baud, a standard rate (default 4800). Raw, 8N1, no flow control.
    #[serde(default)]
    pub baud: BaudRate,
    /// Wait up to this long (ms) after each trigger for the controller's reply, a line
    /// `ack` (optionally followed by the frame set's seq) or `{"type":"ack", ...}`; its
    /// delay goes in the record (`ack_ms`), a missing one is logged (`ack_missing`).
    /// Absent: no reply is awaited.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ack_timeout_ms: Option<NonZeroU32>,
}

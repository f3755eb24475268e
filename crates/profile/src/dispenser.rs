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

//! Crew control records: a pause or a resume of actuation, asked for from the live console.
//!
//! They are lines of the decision log like the frame-set records, written (and synced) the
//! moment the crew asks, so the log says who held the drops, from which frame set, and when.
//! While actuation is paused the survey goes on: every frame set is still analysed, decided
//! and recorded, and a dispenser that would have dropped records the outcome `paused`.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The outcome a dispenser records for a drop it held because the crew paused actuation.
pub const PAUSED_OUTCOME: &str = "paused";

/// What the crew asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ControlAction {
    /// Hold every trigger from the next frame set on (decisions are still made and logged).
    Pause,
    /// Send triggers again from the next frame set on.
    Resume,
}

impl ControlAction {
    /// `pause` or `resume`.
    pub fn as_str(self) -> &'static str {
        match self {
            ControlAction::Pause => "pause",
            ControlAction::Resume => "resume",
        }
    }
}

/// One crew control line of the decision log.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "RGS decision log crew control")]
pub struct ControlRecord {
    /// Log format version (1).
    pub format: u32,
    /// What was asked.
    pub control: ControlAction,
    /// Wall-clock time it was asked and written, ms since the Unix epoch.
    pub at_ms: u64,
    /// Who asked: the client's address and the name it gave (`127.0.0.1:50112 bridge-tablet`).
    pub client: String,
    /// The first frame set it applies to (the `seq` of the next frame-set record).
    pub from_seq: u64,
}

/// Whether actuation is paused after these control records (the last one says).
pub fn paused_after(controls: &[ControlRecord]) -> Option<&ControlRecord> {
    controls
        .last()
        .filter(|c| c.control == ControlAction::Pause)
}

//! Timed drops: what became of a trigger scheduled for the moment a dispenser is over the
//! decided spot.
//!
//! A frame set's record is written when it is decided; a dispenser set behind the camera
//! (`dispenser.offset_m`) gets the outcome `scheduled` there, with its [`Schedule`] (the due
//! time, the speed it came from, where the device should land). The trigger is sent later,
//! while the next sets are analysed, and a [`TriggerRecord`] line is then appended to the
//! log: `sent`, `failed` (the sink refused it) or `cancelled` (the run stopped, the crew
//! paused, the dispenser ran out, or a resumed run found it never sent). Readers of the log
//! ([`crate::read_log`], [`crate::LogReader`]) fold each trigger line into its record, so a
//! record read back says `deployed` (with `sent_ms`), `sink-failed` or `cancelled`.

use crate::record::{Actuation, DecisionRecord};
pub use crate::record::{Schedule, SpeedSource, TimeBasis};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// The outcome a record carries for a trigger scheduled but not yet sent when it was written.
pub const SCHEDULED_OUTCOME: &str = "scheduled";

/// The outcome of a scheduled trigger that was cancelled before it was sent.
pub const CANCELLED_OUTCOME: &str = "cancelled";

/// The outcome of a trigger the sink could not deliver.
pub const SINK_FAILED_OUTCOME: &str = "sink-failed";

/// What became of a scheduled trigger.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum TriggerEvent {
    /// Sent to the sink at its time.
    Sent,
    /// The sink could not deliver it: the device was not dropped.
    Failed,
    /// Never sent: the run stopped, the crew paused, or a resumed run found it pending.
    Cancelled,
}

impl TriggerEvent {
    /// `sent`, `failed`, `cancelled`.
    pub fn as_str(self) -> &'static str {
        match self {
            TriggerEvent::Sent => "sent",
            TriggerEvent::Failed => "failed",
            TriggerEvent::Cancelled => "cancelled",
        }
    }
}

/// One trigger line of the decision log: what became of a scheduled trigger.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "RGS decision log trigger")]
pub struct TriggerRecord {
    /// Log format version (1).
    pub format: u32,
    /// What became of it.
    pub trigger: TriggerEvent,
    /// The frame set whose decision scheduled it.
    pub seq: u64,
    /// The dispenser (`port`, `starboard`, `boat`).
    pub dispenser: String,
    /// When it was due, ms since the Unix epoch (the schedule's `due_ms`).
    pub due_ms: i64,
    /// When it was sent, refused or cancelled, ms since the Unix epoch.
    pub at_ms: i64,
    /// ms from sending to the controller's `ack` (a serial sink that awaits acks).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ack_ms: Option<f64>,
    /// The controller sent no `ack` in time (the trigger was sent).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub ack_missing: bool,
    /// Why it was cancelled or failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

impl TriggerRecord {
    /// Folds this line into its record's actuation (the dispenser's `scheduled` entry);
    /// false when the record has no such entry.
    pub fn apply_to(&self, rec: &mut DecisionRecord) -> bool {
        let Some(a) = rec
            .actuation
            .iter_mut()
            .find(|a| a.dispenser == self.dispenser && a.outcome == SCHEDULED_OUTCOME)
        else {
            return false;
        };
        self.apply(a);
        true
    }

    fn apply(&self, a: &mut Actuation) {
        match self.trigger {
            TriggerEvent::Sent => {
                a.triggered = true;
                a.outcome = "deployed".to_string();
                a.sent_ms = Some(self.at_ms);
                a.ack_ms = self.ack_ms;
                a.ack_missing = self.ack_missing;
            }
            TriggerEvent::Failed => {
                a.outcome = SINK_FAILED_OUTCOME.to_string();
                a.reason = self.reason.clone();
            }
            TriggerEvent::Cancelled => {
                a.outcome = CANCELLED_OUTCOME.to_string();
                a.reason = self.reason.clone();
            }
        }
    }
}

/// True when the record has a trigger scheduled and not yet resolved by a trigger line.
pub fn awaits_trigger(rec: &DecisionRecord) -> bool {
    rec.actuation.iter().any(|a| a.outcome == SCHEDULED_OUTCOME)
}

/// The most records held back while their triggers are awaited (a trigger line follows its
/// record by the time the boat takes to bring the dispenser over the spot: a few sets).
pub const MAX_AWAITING: usize = 4096;

/// Holds records back, in order, until the trigger lines of their scheduled drops have
/// been read, so that a streaming reader yields records as [`crate::read_log`] does.
#[derive(Debug, Default)]
pub struct Reconciler {
    held: VecDeque<DecisionRecord>,
}

impl Reconciler {
    /// Takes a record; it comes out of [`Reconciler::ready`] once nothing before it waits.
    pub fn record(&mut self, rec: DecisionRecord) {
        self.held.push_back(rec);
    }

    /// Takes a trigger line, folding it into the held record it belongs to. False when no
    /// held record has that scheduled drop (a line whose record was already given out).
    pub fn trigger(&mut self, t: &TriggerRecord) -> bool {
        self.held
            .iter_mut()
            .rev()
            .find(|r| r.seq == t.seq)
            .is_some_and(|r| t.apply_to(r))
    }

    /// The next record nothing waits for (or the oldest, past [`MAX_AWAITING`]).
    pub fn ready(&mut self) -> Option<DecisionRecord> {
        let front = self.held.front()?;
        if awaits_trigger(front) && self.held.len() <= MAX_AWAITING {
            return None;
        }
        self.held.pop_front()
    }

    /// The next held record, waiting or not (at the end of the log).
    pub fn flush(&mut self) -> Option<DecisionRecord> {
        self.held.pop_front()
    }
}

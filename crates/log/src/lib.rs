//! The RGS decision log: one JSON line per frame set ([`record`]: what was seen, decided and
//! done, and where), the crew's pause and resume lines ([`control`]), what became of
//! timed drops ([`trigger`]), the writer that syncs
//! each line and the reader that names a damaged line ([`log`]), and the lock that keeps one
//! run per log ([`lock`]). The runtime, the console, replay, evaluation and the Python package
//! read and write the log through this crate alone.

pub mod control;
pub mod lock;
pub mod log;
pub mod record;
pub mod schema;
pub mod trigger;

pub use control::{ControlAction, ControlRecord, PAUSED_OUTCOME};
pub use lock::{LogLock, RunEnd};
pub use log::{DecisionLog, LogContents, LogError, LogLine, LogReader, Resumed, read_log};
pub use record::*;
pub use schema::{record_schema, record_schema_text};
pub use trigger::{
    CANCELLED_OUTCOME, SCHEDULED_OUTCOME, SINK_FAILED_OUTCOME, Schedule, SpeedSource, TimeBasis,
    TriggerEvent, TriggerRecord,
};

//! The RGS decision log: one JSON line per frame set ([`record`]: what was seen, decided and
//! done, and where), the crew's pause and resume lines ([`control`]), the writer that syncs
//! each line and the reader that names a damaged line ([`log`]), and the lock that keeps one
//! run per log ([`lock`]). The runtime, the console, replay, evaluation and the Python package
//! read and write the log through this crate alone.

pub mod control;
pub mod lock;
pub mod log;
pub mod record;

pub use control::{ControlAction, ControlRecord, PAUSED_OUTCOME};
pub use lock::{LogLock, RunEnd};
pub use log::{DecisionLog, LogContents, LogError, LogLine, LogReader, Resumed, read_log};
pub use record::*;

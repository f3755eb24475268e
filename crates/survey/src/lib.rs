//! The building blocks of an RGS survey run: where frames come from ([`frames`]), the
//! durable decision log ([`log`], [`record`]), the dispensers ([`dispenser`]) and their
//! trigger sinks ([`sink`]), and what people look at afterwards ([`geo`], [`report`]).

pub mod control;
pub mod dispenser;
pub mod frames;
pub mod geo;
pub mod lock;
pub mod log;
pub mod overlay;
pub mod record;
pub mod report;
pub mod sink;

pub use control::{ControlAction, ControlRecord, PAUSED_OUTCOME};
pub use lock::{LogLock, RunEnd};
pub use log::{DecisionLog, LogContents, LogError, LogLine, LogReader, Resumed, read_log};
pub use record::*;

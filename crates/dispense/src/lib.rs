//! Dispensers and their triggers: a dispenser's device count and minimum spacing along the
//! track ([`dispenser`]), and the sinks a drop is sent to ([`sink`]: stdout, a file, UDP,
//! TCP, a serial port to the controller ([`serial`])), and the timer that sends a timed drop
//! when the dispenser is over the decided spot ([`schedule`]).

pub mod delivery;
pub mod dispenser;
pub mod schedule;
pub mod serial;
pub mod sink;

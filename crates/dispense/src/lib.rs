//! Dispensers and their triggers: a dispenser's device count and minimum spacing along the
//! track ([`dispenser`]), and the sinks a drop is sent to ([`sink`]: stdout, a file, UDP,
//! TCP, a serial port to the controller ([`serial`])).

pub mod delivery;
pub mod dispenser;
pub mod serial;
pub mod sink;

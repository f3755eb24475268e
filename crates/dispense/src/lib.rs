//! Dispensers and their triggers: a dispenser's device count and minimum spacing along the
//! track ([`dispenser`]), and the sinks a drop is sent to ([`sink`]: stdout, a file, UDP).

pub mod dispenser;
pub mod sink;

//! What sending a trigger gives back: the delivery (a controller's `ack`) or the error.
//! Shared by every sink ([`crate::sink`], [`crate::serial`]).

/// What came back from a delivered trigger.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Delivery {
    /// ms from sending to the controller's `ack`, when one was awaited and came.
    pub ack_ms: Option<f64>,
    /// An `ack` was awaited and did not come in time.
    pub ack_missing: bool,
}

/// Sink errors.
#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    /// A serial port's rate is not a standard one.
    #[error("trigger port: {baud} baud is not a standard rate")]
    Baud {
        /// The rate asked for.
        baud: u32,
    },
    /// The endpoint address is not `host:port`.
    #[error("trigger endpoint `{0}` is not host:port")]
    BadAddress(String),
    /// Sending failed.
    #[error("trigger sink {target}: {source}")]
    Io {
        /// Where it was going.
        target: String,
        /// Why it failed.
        #[source]
        source: std::io::Error,
    },
}

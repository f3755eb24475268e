//! What a plugin says through WIT 1.1's `host.log`: bounded lines kept per store (one
//! frame set's call, or the load), handed back with the call's outcome.

use crate::text::bounded;
use rgs_policy_types::LogLevel;

/// Most lines kept per frame set (and per load); the rest are counted.
pub const MAX_LOG_LINES: usize = 16;

/// Most bytes of one line (escaped; a longer one is cut and says so).
pub const MAX_LOG_MESSAGE_BYTES: usize = 512;

/// One line a policy logged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogLine {
    /// Its severity.
    pub level: LogLevel,
    /// The text, at most [`MAX_LOG_MESSAGE_BYTES`], control characters escaped.
    pub message: String,
}

/// The lines of one store.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PolicyLog {
    /// Kept lines, oldest first.
    pub lines: Vec<LogLine>,
    /// Lines past [`MAX_LOG_LINES`], not kept.
    pub dropped: u32,
}

impl PolicyLog {
    /// Whether a further line would be dropped.
    pub(crate) fn is_full(&self) -> bool {
        self.lines.len() >= MAX_LOG_LINES
    }

    /// Counts a line not kept.
    pub(crate) fn count_dropped(&mut self) {
        self.dropped = self.dropped.saturating_add(1);
    }

    /// `message` as a line keeps it.
    pub(crate) fn bounded_message(message: &str) -> String {
        bounded(message, MAX_LOG_MESSAGE_BYTES)
    }

    /// Keeps a line (already bounded), or counts it when full.
    pub(crate) fn push(&mut self, level: LogLevel, message: String) {
        if self.is_full() {
            self.count_dropped();
        } else {
            self.lines.push(LogLine { level, message });
        }
    }

    /// Whether nothing was logged.
    pub fn is_empty(&self) -> bool {
        self.lines.is_empty() && self.dropped == 0
    }

    /// Writes the lines to `tracing` at their levels, tagged with the plugin and `frame`
    /// (`None`: at load).
    pub fn trace(&self, plugin: &str, frame: Option<u64>) {
        for l in &self.lines {
            let m = &l.message;
            match (l.level, frame) {
                (LogLevel::Debug, Some(f)) => tracing::debug!(plugin, frame = f, "policy log: {m}"),
                (LogLevel::Info, Some(f)) => tracing::info!(plugin, frame = f, "policy log: {m}"),
                (LogLevel::Warn, Some(f)) => tracing::warn!(plugin, frame = f, "policy log: {m}"),
                (LogLevel::Error, Some(f)) => tracing::error!(plugin, frame = f, "policy log: {m}"),
                (LogLevel::Debug, None) => tracing::debug!(plugin, "policy log at load: {m}"),
                (LogLevel::Info, None) => tracing::info!(plugin, "policy log at load: {m}"),
                (LogLevel::Warn, None) => tracing::warn!(plugin, "policy log at load: {m}"),
                (LogLevel::Error, None) => tracing::error!(plugin, "policy log at load: {m}"),
            }
        }
        if self.dropped > 0 {
            tracing::warn!(
                plugin,
                frame,
                "policy logged {} more line(s) than the {MAX_LOG_LINES} kept",
                self.dropped
            );
        }
    }
}

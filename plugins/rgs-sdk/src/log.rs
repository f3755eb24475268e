//! Lines a policy writes to the decision log and the operator's console (WIT 1.1's
//! `host.log`), tagged by the host with the policy and the frame set.
//!
//! The host keeps at most 16 lines per call (`init` or `decide`), each cut at 512 bytes;
//! the rest are counted as dropped. Natively (the plugin's own `cargo test`) they are
//! kept on the thread, for [`take`].

use rgs_policy_types::LogLevel;

#[cfg(not(target_arch = "wasm32"))]
thread_local! {
    static LINES: std::cell::RefCell<Vec<(LogLevel, String)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// Writes one line at `level`.
pub fn log(level: LogLevel, message: impl AsRef<str>) {
    let message = message.as_ref();
    #[cfg(target_arch = "wasm32")]
    crate::bindings::log(level, message);
    #[cfg(not(target_arch = "wasm32"))]
    LINES.with(|l| l.borrow_mut().push((level, message.to_string())));
}

/// [`log`] at [`LogLevel::Debug`].
pub fn debug(message: impl AsRef<str>) {
    log(LogLevel::Debug, message);
}

/// [`log`] at [`LogLevel::Info`].
pub fn info(message: impl AsRef<str>) {
    log(LogLevel::Info, message);
}

/// [`log`] at [`LogLevel::Warn`].
pub fn warn(message: impl AsRef<str>) {
    log(LogLevel::Warn, message);
}

/// [`log`] at [`LogLevel::Error`].
pub fn error(message: impl AsRef<str>) {
    log(LogLevel::Error, message);
}

/// The lines logged on this thread so far, oldest first, and forgets them (native builds:
/// a policy's unit tests check what it says).
#[cfg(not(target_arch = "wasm32"))]
pub fn take() -> Vec<(LogLevel, String)> {
    LINES.with(|l| std::mem::take(&mut *l.borrow_mut()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_kept_in_order_and_taken_once() {
        info("first");
        warn(String::from("second"));
        assert_eq!(
            take(),
            vec![
                (LogLevel::Info, "first".to_string()),
                (LogLevel::Warn, "second".to_string())
            ]
        );
        assert!(take().is_empty());
    }
}

//! The console's threads yield to the survey loop: each runs at nice [`CONSOLE_NICE`] (on
//! Linux the nice value is a thread's own, so the loop's threads keep theirs).
#![allow(unsafe_code)]

/// How much lower than the run the console's threads are scheduled.
pub(crate) const CONSOLE_NICE: i32 = 10;

/// Lowers the calling thread's priority by [`CONSOLE_NICE`] (best effort: a failure leaves
/// the thread at the run's priority and is logged).
pub(crate) fn lower_this_thread() {
    // SAFETY: `getpriority`/`setpriority` take plain integers and touch no memory of ours;
    // `PRIO_PROCESS` with who = 0 names the calling thread on Linux.
    let (now, r) = unsafe {
        let now = libc::getpriority(libc::PRIO_PROCESS, 0);
        (
            now,
            libc::setpriority(libc::PRIO_PROCESS, 0, (now + CONSOLE_NICE).min(19)),
        )
    };
    if r != 0 {
        tracing::debug!(nice = now, "console: thread priority left as it is");
    }
}

//! `rgs run` as a boat's service: systemd's notify protocol and the stop signals.
//!
//! - [`Notifier`] speaks the protocol itself (`sd-notify`; nothing is sent when
//!   `NOTIFY_SOCKET` is unset): `READY=1` once the plan is checked and every source is open,
//!   `WATCHDOG=1` only from the survey loop, after a frame set is recorded or while a live
//!   source is healthily waiting for frames (never from a timer of its own: a loop stuck on
//!   a blocked trigger sink or source stops the pings, and systemd restarts the unit), paced
//!   by `WATCHDOG_USEC`; `STATUS=` with the sets done and drops; `STOPPING=1` when the run
//!   ends or a signal asks it to.
//! - [`Stop`] turns SIGTERM and SIGINT into a flag the loop reads between frame sets and
//!   before actuating: the set in hand is finished and recorded with no trigger sent, the
//!   products are written, and the run exits 0. A second signal exits at once (130 for
//!   SIGINT, 143 for SIGTERM): records are whole fsynced lines, so at worst the last line is
//!   torn, and a resumed run drops it.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Exit status of a second SIGINT (the first one asked the run to stop).
pub const SECOND_SIGINT_EXIT: i32 = 130;
/// Exit status of a second SIGTERM.
pub const SECOND_SIGTERM_EXIT: i32 = 143;

/// Whether the run was asked to stop, and by which signal.
#[derive(Debug, Clone, Default)]
pub struct Stop {
    flag: Arc<AtomicBool>,
    signal: Arc<AtomicUsize>,
}

impl Stop {
    /// A stop flag that only [`Stop::request`] raises (no signal handler).
    pub fn new() -> Stop {
        Stop::default()
    }

    /// Installs the SIGTERM and SIGINT handlers: the first signal raises the flag, a second
    /// one exits at once.
    pub fn install() -> std::io::Result<Stop> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let stop = Stop::new();
        for (sig, second) in [(SIGTERM, SECOND_SIGTERM_EXIT), (SIGINT, SECOND_SIGINT_EXIT)] {
            // Order matters: the shutdown checks the flag before this signal raises it.
            signal_hook::flag::register_conditional_shutdown(sig, second, stop.flag.clone())?;
            signal_hook::flag::register_usize(sig, stop.signal.clone(), sig as usize)?;
            signal_hook::flag::register(sig, stop.flag.clone())?;
        }
        Ok(stop)
    }

    /// Raises the flag (as a signal would).
    pub fn request(&self) {
        self.flag.store(true, Ordering::SeqCst);
    }

    /// True once a stop was asked for.
    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }

    /// The signal that asked, by name (`SIGTERM`, `SIGINT`), or `a stop request`.
    pub fn cause(&self) -> &'static str {
        match self.signal.load(Ordering::SeqCst) as i32 {
            signal_hook::consts::SIGTERM => "SIGTERM",
            signal_hook::consts::SIGINT => "SIGINT",
            _ => "a stop request",
        }
    }

    /// Sleeps `d`, waking early when a stop is asked for.
    pub fn sleep(&self, d: Duration) {
        let end = Instant::now() + d;
        while !self.requested() {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            std::thread::sleep(left.min(Duration::from_millis(20)));
        }
    }
}

/// The service manager's side of the run (a no-op without `NOTIFY_SOCKET`).
#[derive(Debug)]
pub struct Notifier {
    enabled: bool,
    watchdog: Option<Duration>,
    last: Option<Instant>,
    warned: bool,
}

/// Status pings without a watchdog: at most one a second.
const STATUS_EVERY: Duration = Duration::from_secs(1);

impl Notifier {
    /// From the environment systemd gives a `Type=notify` unit (`NOTIFY_SOCKET`,
    /// `WATCHDOG_USEC`, `WATCHDOG_PID`).
    pub fn from_env() -> Notifier {
        let enabled = std::env::var_os("NOTIFY_SOCKET").is_some();
        Notifier {
            enabled,
            watchdog: sd_notify::watchdog_enabled().filter(|_| enabled),
            last: None,
            warned: false,
        }
    }

    /// The watchdog interval systemd asked for, if any.
    pub fn watchdog(&self) -> Option<Duration> {
        self.watchdog
    }

    fn send(&mut self, states: &[sd_notify::NotifyState<'_>]) {
        if !self.enabled {
            return;
        }
        if let Err(e) = sd_notify::notify(states)
            && !self.warned
        {
            self.warned = true;
            tracing::warn!(error = %e, "cannot notify the service manager (NOTIFY_SOCKET)");
        }
    }

    /// `READY=1`: the plan is checked and every source is open.
    pub fn ready(&mut self, status: &str) {
        use sd_notify::NotifyState;
        self.send(&[NotifyState::Ready, NotifyState::Status(status)]);
        self.last = Some(Instant::now());
    }

    /// The loop is alive: a frame set was recorded, or a live source is healthily waiting.
    /// Sends `WATCHDOG=1` (with the watchdog on) and `STATUS=`, at most every quarter of
    /// the watchdog interval (every second without one).
    pub fn alive(&mut self, status: impl FnOnce() -> String) {
        use sd_notify::NotifyState;
        if !self.enabled {
            return;
        }
        let every = self.watchdog.map(|w| w / 4).unwrap_or(STATUS_EVERY);
        if self.last.is_some_and(|t| t.elapsed() < every) {
            return;
        }
        let status = status();
        match self.watchdog {
            Some(_) => self.send(&[NotifyState::Watchdog, NotifyState::Status(&status)]),
            None => self.send(&[NotifyState::Status(&status)]),
        }
        self.last = Some(Instant::now());
    }

    /// `STOPPING=1`: the run is ending (a signal, or its end).
    pub fn stopping(&mut self, status: &str) {
        use sd_notify::NotifyState;
        self.send(&[NotifyState::Stopping, NotifyState::Status(status)]);
    }
}

//! Timed triggers: a drop decided now is sent when the dispenser is over the decided spot.
//!
//! A [`Scheduler`] owns the run's trigger [`Sink`] and one timer thread. A trigger can be
//! sent at once ([`Scheduler::send_now`]) or queued for its due [`Instant`]
//! ([`Scheduler::schedule`]); the thread sends each queued trigger at its time, while the
//! loop analyses the next frame sets, and hands what happened ([`Fired`]) to the run's
//! callback (which writes the log line) and to [`Scheduler::drain`] (for the counts).
//! [`Scheduler::cancel_all`] takes every trigger not yet sent off the queue (a stop, a
//! pause, an empty dispenser): none of them is ever sent.
//!
//! Locks: the thread holds the queue only to take a due trigger off it and the sink only
//! while sending; it calls the callback holding neither, so the callback may take the run's
//! own lock (the one the loop holds while it schedules and records) without a deadlock.

use crate::sink::{Delivery, Sink, SinkError, Trigger};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A trigger waiting for its time.
#[derive(Debug, Clone)]
pub struct Pending {
    /// The trigger to send (it carries its due time).
    pub trigger: Trigger,
    /// When to send it.
    pub due: Instant,
    /// The same moment, ms since the Unix epoch (as recorded).
    pub due_ms: i64,
}

/// What became of a scheduled trigger.
#[derive(Debug)]
pub enum Fired {
    /// Sent at `at_ms` (ms since the Unix epoch).
    Sent {
        /// The trigger.
        pending: Pending,
        /// When it went out.
        at_ms: i64,
        /// What came back (a controller's `ack`).
        delivery: Delivery,
    },
    /// The sink refused it: the device was not dropped.
    Failed {
        /// The trigger.
        pending: Pending,
        /// When it was tried.
        at_ms: i64,
        /// Why it failed.
        error: SinkError,
    },
    /// Not sent at its time: the hold said why (the crew paused, a stop signal came).
    Held {
        /// The trigger.
        pending: Pending,
        /// When it was due and held.
        at_ms: i64,
        /// Why.
        reason: String,
    },
}

impl Fired {
    /// The trigger this is about.
    pub fn pending(&self) -> &Pending {
        match self {
            Fired::Sent { pending, .. }
            | Fired::Failed { pending, .. }
            | Fired::Held { pending, .. } => pending,
        }
    }
}

/// Called on the timer thread after each scheduled trigger was sent, refused or held.
pub type OnFired = Box<dyn FnMut(&Fired) + Send>;

/// Asked on the timer thread just before a trigger goes out: `Some(why)` holds it (it is
/// never sent), `None` lets it go.
pub type Hold = Box<dyn Fn() -> Option<String> + Send>;

/// What the timer thread runs with.
#[derive(Default)]
pub struct Hooks {
    /// After each scheduled trigger.
    pub on_fired: Option<OnFired>,
    /// Before each scheduled trigger.
    pub hold: Option<Hold>,
}

impl std::fmt::Debug for Hooks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Hooks")
            .field("on_fired", &self.on_fired.is_some())
            .field("hold", &self.hold.is_some())
            .finish()
    }
}

#[derive(Debug, Default)]
struct Queue {
    /// Sorted by due time, soonest last (popped from the end).
    waiting: Vec<Pending>,
    /// A trigger taken off the queue and being sent now.
    sending: bool,
    stop: bool,
}

struct Shared {
    queue: Mutex<Queue>,
    wake: Condvar,
    sink: Mutex<Sink>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Epoch ms now.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// The run's trigger sink and its timer thread.
pub struct Scheduler {
    shared: Arc<Shared>,
    fired: Receiver<Fired>,
    thread: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for Scheduler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scheduler")
            .field("waiting", &lock(&self.shared.queue).waiting.len())
            .finish()
    }
}

impl Scheduler {
    /// A scheduler sending to `sink`; on the timer thread, `hooks.hold` is asked before
    /// each scheduled trigger and `hooks.on_fired` runs after it (to log it the moment it
    /// happened). Fails only when the thread cannot be started.
    pub fn start(sink: Sink, hooks: Hooks) -> std::io::Result<Scheduler> {
        let shared = Arc::new(Shared {
            queue: Mutex::new(Queue::default()),
            wake: Condvar::new(),
            sink: Mutex::new(sink),
        });
        let (tx, rx) = channel();
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("rgs-triggers".into())
            .spawn(move || timer(&s, hooks, &tx))?;
        Ok(Scheduler {
            shared,
            fired: rx,
            thread: Some(thread),
        })
    }

    /// Sends a trigger now, from the caller's thread.
    pub fn send_now(&self, t: &Trigger) -> Result<Delivery, SinkError> {
        lock(&self.shared.sink).send(t)
    }

    /// Queues a trigger for `due`.
    pub fn schedule(&self, p: Pending) {
        let mut q = lock(&self.shared.queue);
        let at = q.waiting.partition_point(|w| w.due > p.due);
        q.waiting.insert(at, p);
        drop(q);
        self.shared.wake.notify_all();
    }

    /// Triggers waiting, soonest first.
    pub fn waiting(&self) -> Vec<Pending> {
        let mut v = lock(&self.shared.queue).waiting.clone();
        v.reverse();
        v
    }

    /// Takes every trigger not yet sent off the queue (soonest first) and waits for one
    /// being sent at this moment to finish: after it, nothing more is sent.
    pub fn cancel_all(&self) -> Vec<Pending> {
        let mut q = lock(&self.shared.queue);
        let mut taken = std::mem::take(&mut q.waiting);
        while q.sending {
            q = self
                .shared
                .wake
                .wait_timeout(q, Duration::from_millis(50))
                .map(|(g, _)| g)
                .unwrap_or_else(|e| e.into_inner().0);
        }
        drop(q);
        taken.reverse();
        taken
    }

    /// Waits until every queued trigger was sent (the run reached the end of its frames),
    /// at most `limit`; what is still waiting then is returned, not sent.
    pub fn finish(&self, limit: Duration) -> Vec<Pending> {
        let end = Instant::now() + limit;
        let mut q = lock(&self.shared.queue);
        while (!q.waiting.is_empty() || q.sending) && Instant::now() < end {
            let left = end.saturating_duration_since(Instant::now());
            q = self
                .shared
                .wake
                .wait_timeout(q, left.min(Duration::from_millis(50)))
                .map(|(g, _)| g)
                .unwrap_or_else(|e| e.into_inner().0);
        }
        drop(q);
        self.cancel_all()
    }

    /// What the timer thread did since the last call.
    pub fn drain(&self) -> Vec<Fired> {
        self.fired.try_iter().collect()
    }
}

impl Drop for Scheduler {
    fn drop(&mut self) {
        lock(&self.shared.queue).stop = true;
        self.shared.wake.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Sends one trigger taken off the queue.
fn send(shared: &Shared, p: Pending) -> Fired {
    let result = lock(&shared.sink).send(&p.trigger);
    let at_ms = now_ms();
    match result {
        Ok(delivery) => Fired::Sent {
            pending: p,
            at_ms,
            delivery,
        },
        Err(error) => Fired::Failed {
            pending: p,
            at_ms,
            error,
        },
    }
}

fn timer(shared: &Shared, mut hooks: Hooks, tx: &Sender<Fired>) {
    let mut q = lock(&shared.queue);
    loop {
        if q.stop {
            return;
        }
        let now = Instant::now();
        let wait = match q.waiting.last() {
            Some(p) if p.due <= now => None,
            Some(p) => Some(p.due - now),
            None => Some(Duration::from_secs(3600)),
        };
        if let Some(wait) = wait {
            q = shared
                .wake
                .wait_timeout(q, wait)
                .map(|(g, _)| g)
                .unwrap_or_else(|e| e.into_inner().0);
            continue;
        }
        let Some(p) = q.waiting.pop() else { continue };
        q.sending = true;
        drop(q);
        let fired = match hooks.hold.as_ref().and_then(|h| h()) {
            Some(reason) => Fired::Held {
                pending: p,
                at_ms: now_ms(),
                reason,
            },
            None => send(shared, p),
        };
        if let Some(f) = hooks.on_fired.as_mut() {
            f(&fired);
        }
        let _ = tx.send(fired);
        q = lock(&shared.queue);
        q.sending = false;
        shared.wake.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trigger(seq: u64) -> Trigger {
        Trigger {
            kind: "drop",
            seq,
            dispenser: "boat".into(),
            time_ms: 0,
            lat: None,
            lon: None,
            inventory_left: 1,
            due_ms: None,
        }
    }

    fn pending(seq: u64, in_ms: u64) -> Pending {
        Pending {
            trigger: trigger(seq),
            due: Instant::now() + Duration::from_millis(in_ms),
            due_ms: now_ms() + in_ms as i64,
        }
    }

    #[test]
    fn triggers_go_out_at_their_time_in_order_and_cancelled_ones_never() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("t.jsonl");
        let s =
            Scheduler::start(Sink::file(&path).expect("file"), Hooks::default()).expect("starts");
        let t0 = Instant::now();
        s.schedule(pending(2, 150));
        s.schedule(pending(1, 60));
        s.schedule(pending(3, 5_000));
        std::thread::sleep(Duration::from_millis(300));
        let fired = s.drain();
        assert_eq!(fired.len(), 2, "{fired:?}");
        assert_eq!(fired[0].pending().trigger.seq, 1);
        assert_eq!(fired[1].pending().trigger.seq, 2);
        assert!(t0.elapsed() >= Duration::from_millis(150));
        let cancelled = s.cancel_all();
        assert_eq!(cancelled.len(), 1);
        assert_eq!(cancelled[0].trigger.seq, 3);
        let text = std::fs::read_to_string(&path).expect("read");
        assert_eq!(text.lines().count(), 2, "{text}");
        assert!(s.finish(Duration::from_millis(10)).is_empty());
    }

    #[test]
    fn a_hold_keeps_a_due_trigger_from_going_out_and_says_why() {
        let held = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let h = held.clone();
        let hooks = Hooks {
            on_fired: None,
            hold: Some(Box::new(move || {
                h.load(std::sync::atomic::Ordering::SeqCst)
                    .then(|| "paused".to_string())
            })),
        };
        let s = Scheduler::start(Sink::Discard, hooks).expect("starts");
        s.schedule(pending(1, 10));
        std::thread::sleep(Duration::from_millis(100));
        held.store(true, std::sync::atomic::Ordering::SeqCst);
        s.schedule(pending(2, 10));
        std::thread::sleep(Duration::from_millis(100));
        let fired = s.drain();
        assert!(matches!(fired[0], Fired::Sent { .. }), "{fired:?}");
        assert!(
            matches!(&fired[1], Fired::Held { reason, .. } if reason == "paused"),
            "{fired:?}"
        );
    }

    #[test]
    fn finish_waits_for_what_is_due_soon() {
        let s = Scheduler::start(Sink::Discard, Hooks::default()).expect("starts");
        s.schedule(pending(1, 80));
        assert!(s.finish(Duration::from_secs(2)).is_empty());
        assert_eq!(s.drain().len(), 1);
        s.schedule(pending(2, 10_000));
        let left = s.finish(Duration::from_millis(50));
        assert_eq!(left.len(), 1);
    }
}

//! `/metrics`: the run in the Prometheus text format (the official Rust client's registry and
//! encoder): frame sets, decisions, drops, fail-safe decisions by cause, late decisions,
//! paused sets, per-stage latency histograms, the GPS, the cameras' streams and the
//! console's own clients.

use crate::GpsView;
use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::Registry;
use rgs_log::DecisionRecord;
use std::sync::atomic::AtomicU64;

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct DecisionLabels {
    decision: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct DispenserLabels {
    dispenser: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct CauseLabels {
    cause: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct ReasonLabels {
    reason: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct CameraLabels {
    camera: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct StageLabels {
    stage: &'static str,
}

/// The kind of a fail-safe cause, a bounded set of label values (the cause itself is in the
/// decision log).
pub fn cause_kind(cause: &str) -> &'static str {
    const KINDS: [(&str, &str); 10] = [
        ("time budget", "plugin-timeout"),
        ("out of fuel", "plugin-fuel"),
        ("memory refused", "plugin-memory"),
        ("stack overflow", "plugin-stack"),
        ("trapped", "plugin-trap"),
        ("returned an error", "plugin-error"),
        ("malformed decision", "plugin-malformed"),
        ("instantiated", "plugin-instantiate"),
        ("missing", "missing-camera"),
        ("frame", "frame-fault"),
    ];
    KINDS
        .iter()
        .find(|(needle, _)| cause.contains(needle))
        .map_or("other", |(_, kind)| kind)
}

fn latency_buckets() -> impl Iterator<Item = f64> {
    [
        0.000_1, 0.000_5, 0.001, 0.002_5, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0,
    ]
    .into_iter()
}

/// The run's metrics.
pub struct Metrics {
    registry: Registry,
    frame_sets: Counter,
    decisions: Family<DecisionLabels, Counter>,
    drops: Family<DispenserLabels, Counter>,
    fail_safe: Family<CauseLabels, Counter>,
    late: Counter,
    paused_sets: Counter,
    paused: Gauge,
    stage: Family<StageLabels, Histogram>,
    gps_lost: Gauge,
    gps_fix_age: Gauge<f64, AtomicU64>,
    gps_refused: Family<ReasonLabels, Counter>,
    gps_restarts: Counter,
    stream_up: Family<CameraLabels, Gauge>,
    stream_reconnects: Family<CameraLabels, Counter>,
    stream_frame_age: Family<CameraLabels, Gauge<f64, AtomicU64>>,
    /// Pages connected to the event stream.
    pub(crate) clients: Gauge,
    /// Clients dropped for falling behind or stalling.
    pub(crate) clients_dropped: Counter,
    /// Controls refused for a missing or wrong token.
    pub(crate) controls_refused: Counter,
    /// Requests refused for a Host the console does not answer to.
    pub(crate) hosts_refused: Counter,
}

impl std::fmt::Debug for Metrics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Metrics").finish_non_exhaustive()
    }
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics::new()
    }
}

impl Metrics {
    /// A registry with every metric registered (prefix `rgs_`).
    pub fn new() -> Metrics {
        let mut registry = Registry::with_prefix("rgs");
        let m = Metrics {
            frame_sets: Counter::default(),
            decisions: Family::default(),
            drops: Family::default(),
            fail_safe: Family::default(),
            late: Counter::default(),
            paused_sets: Counter::default(),
            paused: Gauge::default(),
            stage: Family::new_with_constructor(|| Histogram::new(latency_buckets())),
            gps_lost: Gauge::default(),
            gps_fix_age: Gauge::default(),
            gps_refused: Family::default(),
            gps_restarts: Counter::default(),
            stream_up: Family::default(),
            stream_reconnects: Family::default(),
            stream_frame_age: Family::default(),
            clients: Gauge::default(),
            clients_dropped: Counter::default(),
            controls_refused: Counter::default(),
            hosts_refused: Counter::default(),
            registry: Registry::default(),
        };
        registry.register(
            "frame_sets",
            "Frame sets decided and recorded",
            m.frame_sets.clone(),
        );
        registry.register(
            "decisions",
            "Decisions of the actuating policy, by decision",
            m.decisions.clone(),
        );
        registry.register("drops", "Devices dropped, by dispenser", m.drops.clone());
        registry.register(
            "fail_safe",
            "Fail-safe decisions (do not deploy), by kind of cause",
            m.fail_safe.clone(),
        );
        registry.register(
            "late",
            "Frame sets whose decision was ready after the latency budget",
            m.late.clone(),
        );
        registry.register(
            "paused_sets",
            "Frame sets decided while the crew held actuation",
            m.paused_sets.clone(),
        );
        registry.register(
            "actuation_paused",
            "1 while the crew holds actuation from the console",
            m.paused.clone(),
        );
        registry.register(
            "stage_latency_seconds",
            "Latency of each stage of a frame set",
            m.stage.clone(),
        );
        registry.register(
            "gps_lost",
            "1 while the boat's GPS has no fresh fix",
            m.gps_lost.clone(),
        );
        registry.register(
            "gps_fix_age_seconds",
            "Age of the boat's newest GPS fix",
            m.gps_fix_age.clone(),
        );
        registry.register(
            "gps_refused",
            "GPS fixes and datagrams refused, by reason (implausible: out of reach at gps.max_speed_mps; out-of-order; future: ahead of this machine's clock; foreign-sender: a datagram from a sender not in gps.nmea_udp.senders)",
            m.gps_refused.clone(),
        );
        registry.register(
            "gps_track_restarts",
            "Times the GPS track started again from refused fixes that agreed with each other",
            m.gps_restarts.clone(),
        );
        registry.register(
            "camera_stream_up",
            "1 while a camera's RTSP stream plays, by camera",
            m.stream_up.clone(),
        );
        registry.register(
            "camera_stream_reconnects",
            "Times a camera's RTSP stream was lost or could not connect and was tried again, by camera",
            m.stream_reconnects.clone(),
        );
        registry.register(
            "camera_stream_frame_age_seconds",
            "Age of a camera's newest stream frame, by camera",
            m.stream_frame_age.clone(),
        );
        registry.register(
            "console_clients",
            "Pages connected to the live console",
            m.clients.clone(),
        );
        registry.register(
            "console_clients_dropped",
            "Console clients dropped for falling behind or stalling",
            m.clients_dropped.clone(),
        );
        registry.register(
            "console_controls_refused",
            "Crew controls refused for a missing or wrong token",
            m.controls_refused.clone(),
        );
        registry.register(
            "console_hosts_refused",
            "Requests refused (421) for a Host the console does not answer to",
            m.hosts_refused.clone(),
        );
        Metrics { registry, ..m }
    }

    /// Counts a written record.
    pub fn record(&self, rec: &DecisionRecord) {
        self.frame_sets.inc();
        let d = &rec.decision;
        self.decisions
            .get_or_create(&DecisionLabels {
                decision: if d.deploy { "deploy" } else { "no_deploy" },
            })
            .inc();
        for a in &rec.actuation {
            let c = self.drops.get_or_create(&DispenserLabels {
                dispenser: a.dispenser.clone(),
            });
            if a.triggered {
                c.inc();
            }
        }
        if d.fail_safe || rec.fail_safe_cause.is_some() {
            let cause = rec
                .fail_safe_cause
                .as_deref()
                .or(d.cause.as_deref())
                .unwrap_or("");
            self.fail_safe
                .get_or_create(&CauseLabels {
                    cause: cause_kind(cause),
                })
                .inc();
        }
        if rec.late_by_ms.is_some() {
            self.late.inc();
        }
        if rec
            .actuation
            .iter()
            .any(|a| a.outcome == rgs_log::PAUSED_OUTCOME)
        {
            self.paused_sets.inc();
        }
        for (stage, ms) in rec.latency_ms.named() {
            self.stage
                .get_or_create(&StageLabels { stage })
                .observe(ms / 1e3);
        }
    }

    /// Whether the crew holds actuation.
    pub fn set_paused(&self, paused: bool) {
        self.paused.set(i64::from(paused));
    }

    /// The boat's GPS.
    pub fn set_gps(&self, g: &GpsView) {
        self.gps_lost.set(i64::from(g.lost));
        self.gps_fix_age
            .set(g.last_fix_age_ms.map_or(f64::NAN, |ms| ms / 1e3));
        // The source's counts are totals: the counters catch up with them.
        for (reason, total) in [
            ("implausible", g.implausible),
            ("out-of-order", g.out_of_order),
            ("future", g.future),
            ("foreign-sender", g.foreign_datagrams),
        ] {
            let c = self.gps_refused.get_or_create(&ReasonLabels { reason });
            c.inc_by(total.saturating_sub(c.get()));
        }
        self.gps_restarts
            .inc_by(g.restarts.saturating_sub(self.gps_restarts.get()));
    }

    /// The cameras' streams.
    pub fn set_streams(&self, streams: &[crate::StreamView]) {
        for s in streams {
            let camera = CameraLabels {
                camera: s.camera.clone(),
            };
            self.stream_up
                .get_or_create(&camera)
                .set(i64::from(s.state == "playing"));
            let c = self.stream_reconnects.get_or_create(&camera);
            c.inc_by(s.reconnects.saturating_sub(c.get()));
            self.stream_frame_age
                .get_or_create(&camera)
                .set(s.last_frame_age_ms.map_or(f64::NAN, |ms| ms / 1e3));
        }
    }

    /// The text format.
    pub fn encode(&self) -> String {
        let mut out = String::with_capacity(8 * 1024);
        // Writing to a String cannot fail.
        let _ = prometheus_client::encoding::text::encode(&mut out, &self.registry);
        out
    }
}

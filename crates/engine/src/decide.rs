//! Deciding a frame set: the one path from an analysis to the logged decisions, used by
//! `rgs run`, `rgs replay` and `rgs eval` alike. It builds the WIT analysis, calls the
//! actuating policy and the shadows (each in a fresh sandbox), and applies the runtime's
//! fail-safe rule (no analysis, or a missing camera when the profile says so) once.

use crate::admit;
use crate::plan::{PolicySpec, RunPlan};
use rgs_log::{Analysis, Gps, GpsFix, PolicyDecision, PolicyLogLevel, PolicyLogLine, SideDecision};
use rgs_policy_host::log::PolicyLog;
use rgs_policy_host::{
    Camera as WitCamera, FrameAnalysis as WitAnalysis, FrameContext, LogLevel, Plugin, PolicyHost,
    Position,
};
use rgs_profile::OnMissingCamera;

/// Why the policies could not be loaded (a command stops before its first frame set).
#[derive(Debug, thiserror::Error)]
pub enum PolicyLoadError {
    /// The policy host (wasmtime engine, epoch ticker) could not start.
    #[error("policy host: {0}")]
    Host(rgs_policy_host::LoadError),
    /// A policy did not load, or cannot run this profile (its classifier level, α): the
    /// profile is refused with the findings `rgs validate` reports for it
    /// ([`crate::admit`]), file:line:column and key path.
    #[error("{} is not a valid profile ({} error(s) of its policies); run `rgs validate {}` for the same report", .0.name, .0.errors(), .0.name)]
    Refused(Box<crate::file_report::FileReport>),
}

/// A loaded policy and its profile entry.
#[derive(Debug)]
pub struct Policy {
    /// The profile entry.
    pub spec: PolicySpec,
    /// The plugin.
    pub plugin: Plugin,
}

/// The actuating policy and its shadows, loaded on one host that lives as long as they do
/// (the host's epoch ticker enforces `time_per_call_ms`).
#[derive(Debug)]
pub struct Policies {
    /// The actuating policy first, then the shadows, in profile order.
    pub list: Vec<Policy>,
    on_missing_camera: OnMissingCamera,
    alarmed: bool,
    _host: PolicyHost,
}

/// The decisions of one frame set: the actuating policy's and the shadows'.
#[derive(Debug, Clone, PartialEq)]
pub struct Decided {
    /// The actuating policy's decision.
    pub decision: PolicyDecision,
    /// The shadows' decisions, in profile order.
    pub shadow: Vec<PolicyDecision>,
    /// The cause of a fail-safe decision the runtime took without asking the policies.
    pub forced: Option<String>,
}

impl Policies {
    /// Loads every policy of a plan from its verified bytes and admits it as `rgs validate`
    /// does ([`crate::admit`]): a policy that does not load, or cannot run the profile's
    /// classifier level or α, refuses the profile with every such finding.
    pub fn load(plan: &RunPlan) -> Result<Policies, PolicyLoadError> {
        let host = PolicyHost::new(rgs_policy_host::HostOptions::default())
            .map_err(PolicyLoadError::Host)?;
        let mut list = Vec::with_capacity(plan.policies.len());
        let mut findings = Vec::new();
        let level = plan.profile.classifier.level;
        for spec in &plan.policies {
            match host.load(&spec.config) {
                Ok(plugin) => {
                    findings.extend(admit::profile_diagnostic(
                        &plan.document,
                        spec,
                        level,
                        &plugin,
                    ));
                    list.push(Policy {
                        spec: spec.clone(),
                        plugin,
                    });
                }
                Err(e) => findings.extend(admit::load_diagnostics(&plan.document, spec, &e)),
            }
        }
        if !findings.is_empty() {
            return Err(PolicyLoadError::Refused(admit::refusal(
                &plan.report,
                findings,
            )));
        }
        Ok(Policies {
            list,
            on_missing_camera: plan.profile.frame_sync.on_missing_camera,
            alarmed: false,
            _host: host,
        })
    }

    /// The actuating policy.
    pub fn primary(&mut self) -> &mut Policy {
        &mut self.list[0]
    }

    /// The runtime's fail-safe rule: a frame set without an analysis, or with a camera
    /// missing (its frame absent or unreadable) when `frame_sync.on_missing_camera` is
    /// `fail-safe`, is not handed to the policies. `cause` is the first fault seen.
    pub fn forced_fail_safe(
        &self,
        analysis: Option<&Analysis>,
        missing: &[String],
        cause: Option<&str>,
    ) -> Option<String> {
        if analysis.is_none() {
            return Some(
                cause
                    .unwrap_or("no analysis for this frame set")
                    .to_string(),
            );
        }
        if !missing.is_empty() && self.on_missing_camera == OnMissingCamera::FailSafe {
            return Some(
                cause
                    .map(str::to_string)
                    .unwrap_or_else(|| format!("no frame from camera(s) {}", missing.join(", "))),
            );
        }
        None
    }

    /// Decides one frame set: the fail-safe rule, else every policy in its sandbox, each
    /// given `context` (from WIT 1.1 on).
    pub fn decide(
        &mut self,
        seq: u64,
        timestamp_ms: Option<i64>,
        context: &FrameContext,
        analysis: Option<&Analysis>,
        missing: &[String],
        cause: Option<&str>,
    ) -> Decided {
        let forced = self.forced_fail_safe(analysis, missing, cause);
        let mut all = Vec::with_capacity(self.list.len());
        for p in &mut self.list {
            all.push(match (&forced, analysis) {
                (None, Some(a)) => {
                    let fa = wit_analysis(seq, timestamp_ms, a, p.spec.alpha);
                    let (d, alarm) = decide_noting_alarm(&mut p.plugin, &p.spec.name, &fa, context);
                    self.alarmed |= alarm;
                    d
                }
                (Some(c), _) => fail_safe_decision(&p.spec.name, c),
                (None, None) => fail_safe_decision(&p.spec.name, "no analysis for this frame set"),
            });
        }
        let decision = all.remove(0);
        Decided {
            decision,
            shadow: all,
            forced,
        }
    }

    /// True when any policy has raised its consecutive-failure alarm during this run.
    pub fn alarm_raised(&self) -> bool {
        self.alarmed
    }
}

/// The WIT analysis a policy decides on, from a recorded analysis.
pub fn wit_analysis(
    seq: u64,
    timestamp_ms: Option<i64>,
    a: &Analysis,
    alpha: Option<f32>,
) -> WitAnalysis {
    WitAnalysis {
        frame_index: seq,
        timestamp_ns: timestamp_ms
            .and_then(|t| u64::try_from(t).ok())
            .map(|t| t * 1_000_000),
        level: crate::plan::wit_level(a.level),
        classes: a.classes.clone(),
        alpha,
        cameras: a
            .cameras
            .iter()
            .map(|c| WitCamera {
                id: c.id.clone(),
                side: c.side.as_str().to_string(),
                rows: c.rows,
                cols: c.cols,
                probs: c.probs.clone(),
            })
            .collect(),
    }
}

/// What a policy is told of the boat for a frame set (WIT 1.1's frame context): the set's
/// position and the fix's age, the survey speed, the water depth and the lowest camera's
/// height above the seabed when the echo sounder gives a depth, and the set's budget.
pub fn frame_context(
    plan: &RunPlan,
    gps: Option<&Gps>,
    fix: Option<&GpsFix>,
    depth: Option<&rgs_log::SeabedDepth>,
    budget_ms: Option<f64>,
) -> FrameContext {
    FrameContext {
        position: gps.map(|g| Position {
            latitude: g.lat,
            longitude: g.lon,
            age_ms: fix
                .and_then(|f| f.age_ms)
                .filter(|a| a.is_finite() && *a >= 0.0)
                .map(|a| a.round() as u64),
        }),
        speed_over_ground_mps: Some(plan.profile.vessel.speed_mps.get() as f32),
        depth_m: depth.map(|d| d.depth_m as f32),
        altitude_m: depth.and_then(|d| d.altitude_m).map(|a| a as f32),
        latency_budget_ms: budget_ms
            .filter(|b| b.is_finite() && *b >= 0.0)
            .map(|b| b.round().min(f64::from(u32::MAX)) as u32),
    }
}

/// Runs one policy on an analysis (and its context) and turns its outcome into a log entry.
pub fn decide(
    policy: &mut Plugin,
    name: &str,
    fa: &WitAnalysis,
    context: &FrameContext,
) -> PolicyDecision {
    decide_noting_alarm(policy, name, fa, context).0
}

/// The lines a policy logged, as the decision log keeps them.
fn log_lines(log: &PolicyLog) -> Vec<PolicyLogLine> {
    log.lines
        .iter()
        .map(|l| PolicyLogLine {
            level: match l.level {
                LogLevel::Debug => PolicyLogLevel::Debug,
                LogLevel::Info => PolicyLogLevel::Info,
                LogLevel::Warn => PolicyLogLevel::Warn,
                LogLevel::Error => PolicyLogLevel::Error,
            },
            message: l.message.clone(),
        })
        .collect()
}

/// [`decide`], and whether the policy's consecutive-failure alarm fired on this call.
fn decide_noting_alarm(
    policy: &mut Plugin,
    name: &str,
    fa: &WitAnalysis,
    context: &FrameContext,
) -> (PolicyDecision, bool) {
    let o = policy.decide_in(fa, context);
    if o.alarm {
        tracing::error!(
            policy = name,
            failures = o.consecutive_failures,
            "policy plugin failed {} frame sets in a row: decisions are fail-safe until it recovers",
            o.consecutive_failures
        );
    }
    let d = PolicyDecision {
        policy: name.to_string(),
        deploy: o.decision.deploy,
        score: o.decision.score,
        reason: o.decision.reason.clone(),
        per_side: o
            .decision
            .sides
            .iter()
            .map(|s| SideDecision {
                side: s.side.clone(),
                deploy: s.deploy,
                score: s.score,
            })
            .collect(),
        coverage: o.decision.coverage,
        fail_safe: o.fail_safe,
        cause: o.cause.as_ref().map(|c| format!("{} ({})", c, c.kind())),
        latency_us: o.latency.as_micros() as u64,
        log: log_lines(&o.log),
        log_dropped: o.log.dropped,
    };
    (d, o.alarm)
}

/// A fail-safe decision taken without asking the policy (no analysis to decide on).
pub fn fail_safe_decision(name: &str, cause: &str) -> PolicyDecision {
    PolicyDecision {
        policy: name.to_string(),
        deploy: false,
        score: 0.0,
        reason: format!("fail-safe: {cause}"),
        per_side: vec![],
        coverage: None,
        fail_safe: true,
        cause: Some(cause.to_string()),
        latency_us: 0,
        log: Vec::new(),
        log_dropped: 0,
    }
}

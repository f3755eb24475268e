//! `rgs run --serve`: the run's side of the live console. The decision log and the crew's
//! pause live together under one lock ([`CrewLog`]), so a pause is written to the log and in
//! force from the very next frame set, and a frame set's actuation and record are never split
//! by a control.

use rgs_console::{ConsoleConfig, ControlOutcome, Controls, LiveFrame};
use rgs_engine::analyse::CameraFrame;
use rgs_engine::plan::RunPlan;
use rgs_log::{ControlAction, ControlRecord, DecisionLog, DecisionRecord, LogError};
use std::net::SocketAddr;
use std::sync::{Mutex, MutexGuard, PoisonError};

/// The environment variable that gives the console's control token.
pub const TOKEN_ENV: &str = "RGS_CONSOLE_TOKEN";

/// How the console is asked for.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// Where to listen.
    pub addr: SocketAddr,
    /// The control token.
    pub token: String,
    /// The token came from [`TOKEN_ENV`] (it is then not printed).
    pub token_from_env: bool,
    /// Host names the console answers to besides its address and localhost
    /// (`--serve-host`).
    pub hosts: Vec<String>,
}

impl ServeOptions {
    /// The line `rgs run` prints once the console listens.
    pub fn banner(&self, addr: SocketAddr) -> String {
        if self.token_from_env {
            format!("rgs run: live console http://{addr}/ (controls need the token in {TOKEN_ENV})")
        } else {
            format!(
                "rgs run: live console http://{addr}/#token={} (the token, {}, lets the page pause and resume drops; without it the page is read-only)",
                self.token, self.token
            )
        }
    }
}

/// The decision log and the crew's pause in force.
#[derive(Debug)]
pub struct CrewState {
    /// The run's decision log.
    pub log: DecisionLog,
    /// The pause in force, if the crew holds actuation.
    pub paused: Option<ControlRecord>,
}

/// The decision log shared by the loop and the console's control handler.
#[derive(Debug)]
pub struct CrewLog(Mutex<CrewState>);

fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(0)
}

impl CrewLog {
    /// The log, with the pause a resumed log left in force.
    pub fn new(log: DecisionLog, paused: Option<ControlRecord>) -> CrewLog {
        CrewLog(Mutex::new(CrewState { log, paused }))
    }

    /// The log and the pause, locked for one frame set's actuation and record.
    pub fn lock(&self) -> MutexGuard<'_, CrewState> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Pause or resume: the control is written and synced, then in force.
    pub fn apply(&self, action: ControlAction, client: &str) -> Result<ControlOutcome, LogError> {
        let mut g = self.lock();
        let unchanged = match action {
            ControlAction::Pause => g.paused.is_some(),
            ControlAction::Resume => g.paused.is_none(),
        };
        if unchanged {
            return Ok(ControlOutcome::Unchanged(g.paused.clone()));
        }
        let rec = g.log.append_control(action, client, now_ms())?;
        g.paused = (action == ControlAction::Pause).then(|| rec.clone());
        tracing::warn!(
            control = action.as_str(),
            client,
            from_seq = rec.from_seq,
            "crew control written to the decision log"
        );
        Ok(ControlOutcome::Applied(rec))
    }
}

impl Controls for CrewLog {
    fn control(&self, action: ControlAction, client: &str) -> Result<ControlOutcome, LogError> {
        self.apply(action, client)
    }
}

/// The console's configuration for a plan.
pub fn config(plan: &RunPlan, serve: &ServeOptions) -> ConsoleConfig {
    let p = &plan.profile;
    let mut cfg = ConsoleConfig::new(serve.addr, serve.token.clone());
    cfg.profile_name = p.name.to_string();
    cfg.classes = p.classifier.classes.names().to_vec();
    cfg.cameras = p.cameras.iter().map(|c| c.id.to_string()).collect();
    cfg.alpha = p.decision.alpha.map(|a| a.get());
    cfg.budget_ms = plan.budget_ms();
    cfg.hosts = serve.hosts.clone();
    cfg
}

/// The frames of a record, moved into the console's shape (no pixel is copied).
pub fn live_frames(frames: Vec<CameraFrame>, rec: &DecisionRecord) -> Vec<LiveFrame> {
    frames
        .into_iter()
        .map(|cam| LiveFrame {
            // The record as written, its dispensers' outcomes in: each camera's side's own.
            banner: super::products::overlay_banner(rec, &cam.camera),
            camera: cam.camera,
            width: cam.frame.width,
            height: cam.frame.height,
            rgb: cam.frame.rgb,
            cells: cam.cells,
            argmax: cam.argmax,
        })
        .collect()
}

/// A fresh random token (24 hex digits from the kernel's random source).
pub fn random_token() -> std::io::Result<String> {
    use std::io::Read;
    let mut b = [0u8; 12];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut b)?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

/// The cameras' streams' states into the console (the page's stream pills, `/metrics`).
pub fn publish_streams(
    console: &rgs_console::Console,
    streams: &[rgs_sources::rtsp::StatusHandle],
) {
    if streams.is_empty() {
        return;
    }
    let views = streams
        .iter()
        .map(|h| {
            let s = h.status();
            rgs_console::StreamView {
                camera: s.camera,
                url: s.url,
                state: s.state.as_str(),
                sessions: s.sessions,
                reconnects: s.reconnects,
                frames: s.frames,
                last_frame_age_ms: s.last_frame_age.map(|d| d.as_secs_f64() * 1e3),
                capture_basis: s.capture_basis.map(rgs_frames::CaptureBasis::as_str),
                last_error: s.last_error,
            }
        })
        .collect();
    console.set_streams(views);
}

//! Re-deciding an archived survey from analyses made elsewhere (the Ray actors of
//! `rgs-batch`): the frames are sorted and matched into frame sets as `rgs run` sorts and
//! matches a folder's, and every set is decided, actuated (on dispensers whose triggers go
//! nowhere) and recorded by the same code as `rgs run` ([`crate::run::record`]). The log is
//! written next to its final name and renamed when complete, so a complete log is one that
//! exists.

use crate::decide::Policies;
use crate::plan::RunPlan;
use crate::run::analyse::{CameraResult, assemble};
use crate::run::record::{Actuator, SetInfo, decide_set, frame_ref};
use crate::run::survey_loop::camera_sides;
use crate::run::{RunError, RunSummary};
use rgs_survey::frames::{FrameSet, Timed, match_frame_sets, sort_frames};
use rgs_survey::sink::Sink;
use rgs_survey::{DecisionLog, Gps, LogError};
use std::path::{Path, PathBuf};

/// One frame of an archived survey, analysed (or not) elsewhere.
#[derive(Debug, Clone, PartialEq)]
pub struct ArchivedFrame {
    /// Camera id (one of the profile's cameras).
    pub camera: String,
    /// Where the frame came from (its path or URI), as the log names it.
    pub source: String,
    /// Capture time, ms since the Unix epoch.
    pub timestamp_ms: Option<i64>,
    /// Position, when known.
    pub gps: Option<Gps>,
    /// The model's result, or why the frame could not be analysed.
    pub result: Result<CameraResult, String>,
    /// A file entry the frame source refused before reading it (a link, not a regular file,
    /// too large): matched into frame sets as `rgs run` matches refused entries.
    pub refused: bool,
}

impl Timed for ArchivedFrame {
    fn time_ms(&self) -> Option<i64> {
        self.timestamp_ms
    }
    fn source(&self) -> &str {
        &self.source
    }
    fn refused(&self) -> bool {
        self.refused
    }
}

/// Why an archived survey could not be decided.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// A frame names a camera the profile does not have.
    #[error("frame {frame}: camera `{camera}` is not one of the profile's cameras ({known})")]
    UnknownCamera {
        /// The frame.
        frame: String,
        /// Its camera.
        camera: String,
        /// The profile's cameras.
        known: String,
    },
    /// The run could not go on (the log could not be written).
    #[error(transparent)]
    Run(#[from] RunError),
    /// The log could not be written or renamed.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The finished log could not be moved into place.
    #[error("{path}: {source}")]
    Io {
        /// The log.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// The frame sets of an archived survey: each camera's frames sorted as a folder source
/// sorts them (time, then name), then matched within the profile's `frame_sync`.
pub fn frame_sets(
    plan: &RunPlan,
    frames: Vec<ArchivedFrame>,
) -> Result<Vec<FrameSet<ArchivedFrame>>, BatchError> {
    let ids: Vec<String> = plan
        .profile
        .cameras
        .iter()
        .map(|c| c.id.to_string())
        .collect();
    let mut per_camera: Vec<Vec<ArchivedFrame>> = ids.iter().map(|_| Vec::new()).collect();
    for f in frames {
        let Some(i) = ids.iter().position(|id| *id == f.camera) else {
            return Err(BatchError::UnknownCamera {
                frame: f.source,
                camera: f.camera,
                known: ids.join(", "),
            });
        };
        per_camera[i].push(f);
    }
    for fs in &mut per_camera {
        sort_frames(fs);
    }
    Ok(match_frame_sets(
        &ids,
        per_camera,
        plan.profile.frame_sync.tolerance_ms.get(),
    ))
}

/// The log being written for `log` (renamed to `log` when complete).
pub fn partial_path(log: &Path) -> PathBuf {
    let mut name = log.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    log.with_file_name(name)
}

/// Decides every frame set of an archived survey and writes its decision log at `log`.
/// `provider` is the execution provider that ran the model.
pub fn decide_survey(
    plan: &RunPlan,
    policies: &mut Policies,
    provider: &str,
    frames: Vec<ArchivedFrame>,
    log: &Path,
) -> Result<RunSummary, BatchError> {
    let sets = frame_sets(plan, frames)?;
    let partial = partial_path(log);
    // A partial log is an attempt that did not finish (a lost worker, a killed job): this
    // attempt re-decides the whole survey, so it starts the log afresh.
    if partial.exists() {
        std::fs::remove_file(&partial).map_err(|source| BatchError::Io {
            path: partial.clone(),
            source,
        })?;
    }
    let (mut writer, _) = DecisionLog::open(&partial, false)?;
    let mut actuator = Actuator::new(plan, &[], Sink::Discard);
    let mut summary = RunSummary {
        provider: provider.to_string(),
        ..RunSummary::default()
    };
    let p = &plan.profile;
    let classes = p.classifier.classes.names().to_vec();
    let sides = camera_sides(plan);
    for (i, set) in sets.into_iter().enumerate() {
        let seq = i as u64;
        let frames = set
            .frames
            .iter()
            .map(|f| frame_ref(&f.camera, &f.source, f.timestamp_ms))
            .collect();
        let gps = set.frames.iter().find_map(|f| f.gps);
        let info = SetInfo::new(seq, frames, gps, 0);
        let results = set
            .frames
            .into_iter()
            .map(|f| (f.camera, f.result))
            .collect();
        let analysed = assemble(
            &set.missing,
            results,
            &sides,
            p.classifier.level,
            &classes,
            seq,
        );
        let mut rec = decide_set(plan, policies, provider, info, analysed, None);
        actuator.apply(&mut rec, &mut summary, false);
        writer.append(&rec)?;
        summary.count(&rec);
        if let Some(why) = actuator.stop_reason() {
            summary.stopped_early = Some(why.to_string());
            break;
        }
    }
    drop(writer);
    std::fs::rename(&partial, log).map_err(|source| BatchError::Io {
        path: log.to_path_buf(),
        source,
    })?;
    summary.alarm = policies.alarm_raised();
    Ok(summary)
}

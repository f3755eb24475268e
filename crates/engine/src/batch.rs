//! Re-deciding an archived survey from analyses made elsewhere (the Ray actors of
//! `rgs-batch`): the frames are sorted and matched into frame sets as `rgs run` sorts and
//! matches a folder's, and every set is decided, actuated (on dispensers whose triggers go
//! nowhere) and recorded by the same code as `rgs run` ([`crate::record`]). The log is
//! written next to its final name and renamed when complete, so a complete log is one that
//! exists.
//!
//! Each survey gets a folder of its own, named by [`survey_folder`]: an injective encoding
//! of the survey id into one path component (never `.`, `..` or empty, at most
//! [`MAX_FOLDER_NAME`] bytes), so that no id can name `--out`, its parent or another
//! survey's folder.

use crate::analyse::camera_sides;
use crate::analyse::{AnalysisFault, CameraResult, ReportedFault, assemble};
use crate::decide::Policies;
use crate::plan::RunPlan;
use crate::record::{Actuator, SetInfo, decide_set, frame_ref};
use crate::summary::RunSummary;
use rgs_dispense::sink::Sink;
use rgs_frames::{FrameSet, Timed, match_frame_sets, sort_frames};
use rgs_log::{DecisionLog, Gps, LogError};
use sha2::{Digest, Sha256};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The longest folder name [`survey_folder`] gives (bytes): well under the 255-byte name
/// limit of the common filesystems, leaving room for the job's temporary prefix and suffix
/// (`.partial-<name>-<32 hex>`).
pub const MAX_FOLDER_NAME: usize = 160;

/// Bytes of a long id's encoding kept readable before its hash.
const LONG_PREFIX: usize = MAX_FOLDER_NAME - 1 - 64;

/// A survey id that cannot name a survey.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SurveyIdError {
    /// The empty id.
    #[error("an empty survey id")]
    Empty,
}

/// The folder name of a survey id: ASCII letters, digits, `-` and `_` as they are, every
/// other byte of the id's UTF-8 (`.`, `/`, `%`, a space, `~`, ...) as `%XX` (upper-case
/// hex). Percent-encoding with `%` itself escaped is injective and never gives `.`, `..`,
/// a `/` or a NUL. An encoding longer than [`MAX_FOLDER_NAME`] bytes is cut to a readable
/// prefix (never inside an escape) followed by `~` and the SHA-256 of the whole id in hex:
/// `~` never appears in a short name (it is escaped), so long and short names never meet,
/// and two long ids share a name only if their SHA-256 collide.
pub fn survey_folder(id: &str) -> Result<String, SurveyIdError> {
    if id.is_empty() {
        return Err(SurveyIdError::Empty);
    }
    let mut name = String::with_capacity(id.len());
    for b in id.bytes() {
        if b.is_ascii_alphanumeric() || b == b'-' || b == b'_' {
            name.push(char::from(b));
        } else {
            let _ = write!(name, "%{b:02X}");
        }
    }
    if name.len() <= MAX_FOLDER_NAME {
        return Ok(name);
    }
    // Cut before an escape that would straddle the prefix's end.
    let mut cut = LONG_PREFIX;
    if let Some(p) = name[..cut].rfind('%')
        && p + 3 > cut
    {
        cut = p;
    }
    name.truncate(cut);
    name.push('~');
    for b in Sha256::digest(id.as_bytes()) {
        let _ = write!(name, "{b:02x}");
    }
    Ok(name)
}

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
    pub result: Result<CameraResult, ReportedFault>,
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
    /// The trigger timer thread could not start.
    #[error("the trigger timer could not start: {0}")]
    Timer(#[source] std::io::Error),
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
    let mut actuator =
        Actuator::new(plan, &[], Sink::Discard, Default::default()).map_err(BatchError::Timer)?;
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
        let info = SetInfo::new(seq, frames, gps, 0).correct_clocks(plan);
        let results = set
            .frames
            .into_iter()
            .map(|f| (f.camera, f.result.map_err(AnalysisFault::Elsewhere)))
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The id of a short folder name (the left inverse that makes the encoding injective).
    fn decode(name: &str) -> String {
        let b = name.as_bytes();
        let mut out = Vec::new();
        let mut i = 0;
        while i < b.len() {
            if b[i] == b'%' {
                let hex = std::str::from_utf8(&b[i + 1..i + 3]).expect("ascii");
                out.push(u8::from_str_radix(hex, 16).expect("hex"));
                i += 3;
            } else {
                out.push(b[i]);
                i += 1;
            }
        }
        String::from_utf8(out).expect("the id was UTF-8")
    }

    fn one_component(name: &str) -> bool {
        let mut c = Path::new(name).components();
        matches!(c.next(), Some(std::path::Component::Normal(n)) if n == name) && c.next().is_none()
    }

    fn check(id: &str) -> Result<String, TestCaseError> {
        let name = survey_folder(id).expect("a non-empty id");
        prop_assert_eq!(&survey_folder(id).expect("again"), &name, "deterministic");
        prop_assert!(!name.is_empty() && name != "." && name != "..");
        prop_assert!(!name.contains('/') && !name.contains('\0'));
        prop_assert!(name.len() <= MAX_FOLDER_NAME && name.len() <= 255);
        prop_assert!(one_component(&name), "{name:?} is not one path component");
        if let Some((prefix, hash)) = name.split_once('~') {
            prop_assert!(survey_folder_len(id) > MAX_FOLDER_NAME);
            prop_assert_eq!(hash, hex_sha256(id));
            prop_assert!(id_encoding(id).starts_with(prefix));
        } else {
            prop_assert_eq!(decode(&name), id, "short names decode to their id");
        }
        Ok(name)
    }

    fn id_encoding(id: &str) -> String {
        let mut s = String::new();
        for b in id.bytes() {
            if b.is_ascii_alphanumeric() || b == b'-' || b == b'_' {
                s.push(char::from(b));
            } else {
                s.push_str(&format!("%{b:02X}"));
            }
        }
        s
    }

    fn survey_folder_len(id: &str) -> usize {
        id_encoding(id).len()
    }

    fn hex_sha256(id: &str) -> String {
        Sha256::digest(id.as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    #[test]
    fn the_hostile_ids() {
        assert_eq!(survey_folder(""), Err(SurveyIdError::Empty));
        assert_eq!(survey_folder(".").as_deref(), Ok("%2E"));
        assert_eq!(survey_folder("..").as_deref(), Ok("%2E%2E"));
        assert_eq!(survey_folder("a/b").as_deref(), Ok("a%2Fb"));
        assert_eq!(survey_folder("a_b").as_deref(), Ok("a_b"));
        assert_eq!(survey_folder("a b").as_deref(), Ok("a%20b"));
        assert_eq!(survey_folder("a%20b").as_deref(), Ok("a%2520b"));
        assert_eq!(survey_folder("s1-demo").as_deref(), Ok("s1-demo"));
        let long = "x".repeat(300);
        let name = survey_folder(&long).expect("long");
        assert_eq!(name.len(), MAX_FOLDER_NAME);
        assert!(name.starts_with(&"x".repeat(LONG_PREFIX)));
        assert_ne!(name, survey_folder(&"x".repeat(301)).expect("long"));
        // a cut never splits an escape
        let dots = ".".repeat(200);
        let name = survey_folder(&dots).expect("long");
        let prefix = name.split_once('~').expect("hashed").0;
        assert!(
            prefix.len().is_multiple_of(3) && prefix.len() > LONG_PREFIX - 3,
            "{prefix}"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn any_id_is_one_folder_name(id in any::<String>()) {
            prop_assume!(!id.is_empty());
            check(&id)?;
        }

        /// Ids from a few confusable characters, so that distinct ids that could collide
        /// (`a/b`, `a_b`, `a b`, `a%2Fb`, ...) are drawn often; long ones are hashed.
        #[test]
        fn distinct_ids_get_distinct_names(
            a in "[a_/ .%~-]{1,8}|[a.]{150,180}",
            b in "[a_/ .%~-]{1,8}|[a.]{150,180}",
        ) {
            let (na, nb) = (check(&a)?, check(&b)?);
            prop_assert_eq!(a == b, na == nb, "{:?} -> {:?}, {:?} -> {:?}", a, na, b, nb);
        }
    }
}

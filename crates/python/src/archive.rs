//! What `rgs-batch` reads of an archive, through the runtime's own frame reader: a survey
//! folder listed as `rgs run` lists a camera's folder, a frame file read by the rules of a
//! file source (`lstat` first, the size limit before a byte is read, regular files only,
//! symbolic links as the profile's camera `symlinks` allows), an object-store entry
//! checked by the same rules from its metadata, and each survey id's folder name.

use crate::errors::FrameError;
use pyo3::prelude::*;
use rgs_engine::plan::RunPlan;
use rgs_frames::files::{self, FolderOptions, Refusal};
use rgs_frames::{self as frames, Frame};
use std::path::Path;

/// A [`FrameError`] for a frame the reader refused or could not read, with the message
/// `rgs run` writes in the frame's error record (`frame SOURCE: why`) and `refused`: true
/// when the entry was refused before a byte of it was read or decoded.
pub fn frame_error(py: Python<'_>, source: &str, why: &Refusal) -> PyErr {
    let err = FrameError::new_err(format!("frame {source}: {why}"));
    let refused = !matches!(why, Refusal::Unreadable { .. });
    match err.value(py).setattr("refused", refused) {
        Ok(()) => err,
        Err(e) => e,
    }
}

/// The frame-source options of `camera` (the profile's first camera when `None`).
pub fn options(plan: &RunPlan, camera: Option<&str>) -> PyResult<FolderOptions> {
    let cams = &plan.profile.cameras;
    let cam = match camera {
        None => cams.first(),
        Some(id) => cams.iter().find(|c| c.id.as_str() == id),
    };
    let cam = cam.ok_or_else(|| {
        pyo3::exceptions::PyValueError::new_err(format!(
            "camera `{}` is not one of the profile's cameras ({})",
            camera.unwrap_or_default(),
            cams.iter()
                .map(|c| c.id.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })?;
    Ok(rgs_engine::plan::folder_options(plan, cam))
}

/// Reads a frame file: with `root`, as an entry of that folder (`lstat`, links as the
/// camera's `symlinks` allows, inside `root` only); without, a path a listing already
/// accepted (opened without following a link, checked again on the opened file).
pub fn read_frame(
    path: &Path,
    root: Option<&Path>,
    opts: &FolderOptions,
    buf: &mut Vec<u8>,
) -> Result<(), Refusal> {
    match root {
        Some(root) => files::read_entry(path, root, opts, buf).map(|_| ()),
        None => files::read_frame(path, opts.max_bytes, buf),
    }
}

/// The refusal of an object-store entry from its metadata (before any byte is read): the
/// same rules, and the same words, as a file entry's. `kind` is pyarrow's `FileType` name.
pub fn check_object(kind: &str, size: Option<u64>, max_bytes: u64) -> Option<Refusal> {
    match kind {
        "File" => match size {
            Some(0) => Some(Refusal::Empty),
            Some(bytes) if bytes > max_bytes => Some(Refusal::TooLarge {
                bytes,
                max: max_bytes,
            }),
            Some(_) => None,
            None => Some(Refusal::Unreadable {
                reason: "the object's size is unknown".to_string(),
            }),
        },
        "Directory" => Some(Refusal::NotRegular { kind: "directory" }),
        "NotFound" => Some(Refusal::Unreadable {
            reason: "no such file or object".to_string(),
        }),
        _ => Some(Refusal::NotRegular {
            kind: "special file",
        }),
    }
}

/// Why a survey folder could not be listed.
#[derive(Debug, thiserror::Error)]
pub enum ScanError {
    /// Several cameras, and no sub-folder named for any of them.
    #[error(
        "{}: a survey folder for a profile with several cameras needs one sub-folder per camera ({cameras})",
        folder.display()
    )]
    NoCameraFolders {
        /// The survey folder.
        folder: std::path::PathBuf,
        /// The profile's cameras.
        cameras: String,
    },
    /// A camera's folder could not be listed.
    #[error("camera `{camera}`: {error}")]
    Camera {
        /// The camera.
        camera: String,
        /// Why.
        error: frames::SourceError,
    },
}

/// A survey folder's frames, listed as `rgs run` lists a camera's folder: one sub-folder
/// per camera id, or the frames themselves when the profile has one camera and the folder
/// has no such sub-folder. With `root` (the archive), the survey folder is an entry of it
/// and each camera sub-folder an entry of the survey: a symbolic link among them is refused
/// (one refused frame per camera, named by the folder) unless the camera's `symlinks`
/// allows links inside `root`.
pub fn scan_survey(
    plan: &RunPlan,
    folder: &Path,
    root: Option<&Path>,
) -> Result<Vec<Frame>, ScanError> {
    let cams = &plan.profile.cameras;
    let mut folder = folder.to_path_buf();
    if let Some(root) = root {
        // The strictest camera decides for the survey folder (it holds them all).
        let symlinks = if cams
            .iter()
            .all(|c| c.symlinks == rgs_profile::Symlinks::WithinFolder)
        {
            frames::Symlinks::WithinFolder
        } else {
            frames::Symlinks::Refuse
        };
        match files::resolve_folder(&folder, root, symlinks) {
            Ok(Some(d)) => folder = d,
            Ok(None) => return Ok(Vec::new()),
            Err(reason) => {
                return Ok(cams
                    .iter()
                    .map(|c| Frame::refused(c.id.as_str(), &folder, reason.clone()))
                    .collect());
            }
        }
    }
    let mut out = Vec::new();
    // A camera sub-folder that is a link counts as one where links are judged (it is
    // refused or resolved below), as `rgs run` would be handed it.
    let has_sub = cams.iter().any(|c| {
        let sub = folder.join(c.id.as_str());
        sub.is_dir() || (root.is_some() && sub.is_symlink())
    });
    for cam in cams {
        let o = rgs_engine::plan::folder_options(plan, cam);
        let dir = if has_sub {
            let sub = folder.join(cam.id.as_str());
            if std::fs::symlink_metadata(&sub).is_err() {
                continue;
            }
            match root.map(|r| files::resolve_folder(&sub, r, o.symlinks)) {
                None => sub,
                Some(Ok(Some(d))) => d,
                Some(Ok(None)) => continue,
                Some(Err(reason)) => {
                    out.push(Frame::refused(cam.id.as_str(), &sub, reason));
                    continue;
                }
            }
        } else if cams.len() == 1 {
            folder.clone()
        } else {
            return Err(ScanError::NoCameraFolders {
                folder,
                cameras: cams
                    .iter()
                    .map(|c| c.id.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        };
        if !dir.is_dir() {
            continue;
        }
        out.extend(frames::folder(cam.id.as_str(), &dir, &o).map_err(|error| {
            ScanError::Camera {
                camera: cam.id.to_string(),
                error,
            }
        })?);
    }
    Ok(out)
}

/// The folder name of a survey id under `--out/surveys/` (see
/// [`rgs_engine::batch::survey_folder`]): injective, one path component, never `.`, `..` or
/// empty, at most `rgs_engine::batch::MAX_FOLDER_NAME` bytes. Raises `ValueError` for an empty id.
#[pyfunction]
pub fn survey_folder(id: &str) -> PyResult<String> {
    rgs_engine::batch::survey_folder(id)
        .map_err(|e| pyo3::exceptions::PyValueError::new_err(format!("{e} ({id:?})")))
}

/// What the runtime's EXIF reader finds in a frame's bytes (only the first 256 KiB are
/// looked at): the capture time and position `rgs run` lists a frame file by, as
/// `{"timestamp_ms", "lat", "lon"}`, each `None` when absent. `rgs-batch` reads a synced
/// survey's frame copies from object storage and times them by this.
#[pyfunction]
pub fn frame_exif(py: Python<'_>, data: &[u8]) -> PyResult<Py<pyo3::types::PyDict>> {
    let exif = rgs_exif::parse(data);
    let d = pyo3::types::PyDict::new(py);
    d.set_item("timestamp_ms", exif.timestamp_ms)?;
    d.set_item("lat", exif.gps.map(|g| g.latitude))?;
    d.set_item("lon", exif.gps.map(|g| g.longitude))?;
    Ok(d.unbind())
}

//! A survey folder as a reviewer sees it: each frame set of its decision log with the
//! decision, score, α and reason, and each camera's frame with its overlay, its grid cells
//! (in the frame's pixels, cut as the model cut them) and the model's class of each cell.
//!
//! The label files name a photo by its path relative to [`Survey::images_root`], the
//! deepest folder that holds every frame of the survey (a one-folder survey: the file
//! name): `rgs eval patches --images ROOT` and `rgs-train --images ROOT` find them there.

use crate::ReviewError;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One camera's frame of a frame set.
#[derive(Debug, Clone, Serialize)]
pub struct ItemCamera {
    /// Camera id.
    pub id: String,
    /// The photo's name in the label files (relative to the images root).
    pub image: String,
    /// The frame file, when found.
    #[serde(skip)]
    pub frame: Option<PathBuf>,
    /// The overlay `rgs run` drew, when the survey has it.
    #[serde(skip)]
    pub overlay: Option<PathBuf>,
    /// Whether the page can show the overlay.
    pub has_overlay: bool,
    /// Whether the page can show the frame itself.
    pub has_frame: bool,
    /// Grid rows.
    pub rows: u32,
    /// Grid columns.
    pub cols: u32,
    /// The model's class (index into the survey's classes) of each cell, row-major.
    pub model: Vec<usize>,
    /// The frame's size after EXIF orientation (width, height), when the frame was found.
    pub size: Option<(u32, u32)>,
    /// Each cell as `[left, top, width, height]` in frame pixels (when the size is known).
    pub cells: Vec<[u32; 4]>,
    /// The decision of this camera's side (the boat's with unified fusion).
    pub side_deploy: bool,
}

/// One frame set to review.
#[derive(Debug, Clone, Serialize)]
pub struct Item {
    /// Frame-set index.
    pub seq: u64,
    /// Frame-set time, ms since the Unix epoch, when known.
    pub timestamp_ms: Option<i64>,
    /// The actuating policy's decision.
    pub deploy: bool,
    /// Its score.
    pub score: f32,
    /// Its reason.
    pub reason: String,
    /// The fail-safe decision was taken.
    pub fail_safe: bool,
    /// The α the decision was held to (`--alpha`, else the one the policy's reason names).
    pub alpha: Option<f64>,
    /// Mean patch entropy of the set's cameras, in [0, 1] (divided by ln of the classes).
    pub entropy: Option<f64>,
    /// The cameras with an analysis.
    pub cameras: Vec<ItemCamera>,
}

impl Item {
    /// The camera `id`.
    pub fn camera(&self, id: &str) -> Option<&ItemCamera> {
        self.cameras.iter().find(|c| c.id == id)
    }
}

/// A survey folder.
#[derive(Debug, Clone)]
pub struct Survey {
    /// The folder.
    pub dir: PathBuf,
    /// Its decision log.
    pub log: PathBuf,
    /// The model's classes, in output order.
    pub classes: Vec<String>,
    /// The deepest folder holding every frame found (what the label files are relative to).
    pub images_root: Option<PathBuf>,
    /// The frame sets with an analysis, in survey order.
    pub items: Vec<Item>,
    /// Bytes of a torn last line of the log (a run cut mid-write), ignored.
    pub torn_log_bytes: u64,
    /// Frames the log names that were not found (their photos have no file for the page,
    /// and no clicked points).
    pub missing_frames: usize,
}

/// How to read a survey.
#[derive(Debug, Clone, Default)]
pub struct SurveyOptions {
    /// α for every frame set, instead of the one the policy's reason names.
    pub alpha: Option<f64>,
    /// Look for frames by file name in this folder first (frames moved off the boat).
    pub frames: Option<PathBuf>,
}

impl Survey {
    /// The frame set `seq`.
    pub fn item(&self, seq: u64) -> Option<&Item> {
        self.items
            .binary_search_by_key(&seq, |i| i.seq)
            .ok()
            .map(|k| &self.items[k])
    }

    /// Reads the survey folder `dir` (its `decisions.jsonl`, `overlays/`, the frames it
    /// names).
    pub fn open(dir: &Path, opts: &SurveyOptions) -> Result<Survey, ReviewError> {
        let log = dir.join("decisions.jsonl");
        if !log.is_file() {
            return Err(ReviewError::Survey {
                path: dir.to_path_buf(),
                why: "not a survey folder: it has no decisions.jsonl (give the folder `rgs run --out` wrote)".into(),
            });
        }
        let contents = rgs_log::read_log(&log)?;
        let overlays = dir.join("overlays");
        let mut classes: Vec<String> = Vec::new();
        let mut items = Vec::new();
        let mut found: Vec<(usize, usize, PathBuf)> = Vec::new();
        let mut missing_frames = 0;
        for rec in &contents.records {
            let Some(a) = &rec.analysis else { continue };
            if classes.is_empty() {
                classes = a.classes.clone();
            } else if classes != a.classes {
                return Err(ReviewError::Survey {
                    path: log.clone(),
                    why: format!(
                        "frame set {} has classes {:?}, earlier ones {:?}: one survey, one model",
                        rec.seq, a.classes, classes
                    ),
                });
            }
            let n = a.classes.len().max(1);
            let mut cams = Vec::new();
            let mut entropy = (0.0, 0usize);
            for c in &a.cameras {
                let source = rec
                    .frames
                    .iter()
                    .find(|f| f.camera == c.id)
                    .map(|f| f.source.as_str())
                    .unwrap_or("");
                let frame = resolve_frame(source, opts.frames.as_deref());
                if frame.is_none() {
                    missing_frames += 1;
                }
                let size = frame.as_deref().and_then(frame_size);
                let model: Vec<usize> = c.probs.chunks(n).map(argmax).collect();
                for p in c.probs.chunks(n) {
                    entropy.0 += patch_entropy(p);
                    entropy.1 += 1;
                }
                let cells = size
                    .map(|(w, h)| {
                        rgs_infer::preprocess::grid_cells(w, h, c.rows, c.cols)
                            .into_iter()
                            .map(|(_, _, l, t, cw, ch)| [l, t, cw, ch])
                            .collect()
                    })
                    .unwrap_or_default();
                let overlay = ["jpg", "png"]
                    .iter()
                    .map(|ext| overlays.join(format!("{:06}-{}.{ext}", rec.seq, c.id)))
                    .find(|p| p.is_file());
                if let Some(f) = &frame {
                    found.push((items.len(), cams.len(), f.clone()));
                }
                cams.push(ItemCamera {
                    id: c.id.clone(),
                    image: file_name(source),
                    has_overlay: overlay.is_some(),
                    has_frame: frame.is_some(),
                    frame,
                    overlay,
                    rows: c.rows,
                    cols: c.cols,
                    model,
                    size,
                    cells,
                    side_deploy: side_decision(rec, &c.id),
                });
            }
            items.push(Item {
                seq: rec.seq,
                timestamp_ms: rec.timestamp_ms,
                deploy: rec.decision.deploy,
                score: rec.decision.score,
                reason: rec.decision.reason.clone(),
                fail_safe: rec.decision.fail_safe || rec.fail_safe_cause.is_some(),
                alpha: opts.alpha.or_else(|| alpha_in(&rec.decision.reason)),
                entropy: (entropy.1 > 0).then(|| entropy.0 / entropy.1 as f64),
                cameras: cams,
            });
        }
        if items.is_empty() {
            return Err(ReviewError::Survey {
                path: log,
                why: "no frame set with an analysis to review".into(),
            });
        }
        let images_root = common_folder(found.iter().map(|(_, _, p)| p.as_path()));
        if let Some(root) = &images_root {
            for (i, c, path) in &found {
                if let Ok(rel) = path.strip_prefix(root) {
                    items[*i].cameras[*c].image = rel.to_string_lossy().replace('\\', "/");
                }
            }
        }
        Ok(Survey {
            dir: dir.to_path_buf(),
            log,
            classes,
            images_root,
            items,
            torn_log_bytes: contents.torn_tail_bytes,
            missing_frames,
        })
    }
}

/// The decision of a camera's side (per-side fusion), else the boat's.
fn side_decision(rec: &rgs_log::DecisionRecord, camera: &str) -> bool {
    let side = rec
        .analysis
        .as_ref()
        .and_then(|a| a.cameras.iter().find(|c| c.id == camera))
        .map(|c| c.side.as_str());
    rec.decision
        .per_side
        .iter()
        .find(|p| Some(p.side.as_str()) == side)
        .map_or(rec.decision.deploy, |p| p.deploy)
}

/// The file name of a logged source (`a/b/frame.jpg`: `frame.jpg`; a bag's
/// `bag.mcap#topic@index` as it is).
fn file_name(source: &str) -> String {
    if source.contains('#') {
        return source.to_string();
    }
    Path::new(source)
        .file_name()
        .map_or_else(|| source.to_string(), |n| n.to_string_lossy().to_string())
}

/// The frame file of a logged source: by its file name in `frames` when given, else the
/// path as logged (relative paths from the working folder, as `rgs run` was started).
fn resolve_frame(source: &str, frames: Option<&Path>) -> Option<PathBuf> {
    if source.is_empty() || source.contains('#') {
        return None;
    }
    let logged = Path::new(source);
    let by_name = frames.and_then(|d| logged.file_name().map(|n| d.join(n)));
    by_name
        .into_iter()
        .chain(std::iter::once(logged.to_path_buf()))
        .find(|p| p.is_file())
        .and_then(|p| std::fs::canonicalize(&p).ok())
}

/// A frame's size as the model saw it: EXIF orientation 5 to 8 swaps width and height.
fn frame_size(path: &Path) -> Option<(u32, u32)> {
    let (w, h) = image::image_dimensions(path).ok()?;
    let orientation = std::fs::File::open(path)
        .ok()
        .and_then(|f| rgs_exif::read(f).ok())
        .map_or(1, |e| e.orientation);
    Some(if (5..=8).contains(&orientation) {
        (h, w)
    } else {
        (w, h)
    })
}

/// The deepest folder holding every path.
fn common_folder<'a>(paths: impl Iterator<Item = &'a Path>) -> Option<PathBuf> {
    let mut root: Option<PathBuf> = None;
    for p in paths {
        let dir = p.parent()?;
        root = Some(match root {
            None => dir.to_path_buf(),
            Some(r) => r
                .components()
                .zip(dir.components())
                .take_while(|(a, b)| a == b)
                .map(|(a, _)| a)
                .collect(),
        });
    }
    root
}

/// The first `alpha X` of a policy's reason (the built-ins write `... > alpha 0.300`).
fn alpha_in(reason: &str) -> Option<f64> {
    let rest = reason.split("alpha ").nth(1)?;
    let num: String = rest
        .chars()
        .take_while(|c| c.is_ascii_digit() || *c == '.')
        .collect();
    num.parse().ok()
}

/// Index of the largest value (the first of equals).
pub(crate) fn argmax(p: &[f32]) -> usize {
    p.iter()
        .enumerate()
        .fold(
            (0usize, f32::MIN),
            |acc, (i, v)| {
                if *v > acc.1 { (i, *v) } else { acc }
            },
        )
        .0
}

/// A patch's entropy over its classes, in [0, 1] (the probabilities normalised first).
fn patch_entropy(p: &[f32]) -> f64 {
    let sum: f64 = p.iter().map(|v| f64::from(v.max(0.0))).sum();
    if sum <= 0.0 || p.len() < 2 {
        return 0.0;
    }
    let h: f64 = p
        .iter()
        .map(|v| f64::from(v.max(0.0)) / sum)
        .filter(|q| *q > 0.0)
        .map(|q| -q * q.ln())
        .sum();
    h / (p.len() as f64).ln()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alpha_from_reasons() {
        assert_eq!(
            alpha_in("spatial network p(deploy) = 1.000 > alpha 0.300"),
            Some(0.3)
        );
        assert_eq!(
            alpha_in("3 of 28 patches deploy; deploy/all = 0.107 <= alpha 0.400"),
            Some(0.4)
        );
        assert_eq!(alpha_in("image class `coral` (p=0.91): hold"), None);
    }

    #[test]
    fn entropy_is_zero_for_certain_and_one_for_uniform_patches() {
        assert!(patch_entropy(&[1.0, 0.0, 0.0]).abs() < 1e-12);
        assert!((patch_entropy(&[1.0, 1.0, 1.0]) - 1.0).abs() < 1e-12);
        let h = patch_entropy(&[0.5, 0.5, 0.0]);
        assert!((h - 2f64.ln() / 3f64.ln()).abs() < 1e-12, "{h}");
    }

    #[test]
    fn common_folders() {
        let p = [
            Path::new("/d/frames/port/a.jpg"),
            Path::new("/d/frames/starboard/b.jpg"),
        ];
        assert_eq!(
            common_folder(p.into_iter()),
            Some(PathBuf::from("/d/frames"))
        );
        let one = [Path::new("/d/f/a.jpg"), Path::new("/d/f/b.jpg")];
        assert_eq!(common_folder(one.into_iter()), Some(PathBuf::from("/d/f")));
    }
}

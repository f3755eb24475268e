//! `rgs eval`: measures a profile's model and policy the way the paper does.
//!
//! - patches: per-class precision, recall, F1, macro F1 and the confusion matrix (Table IV)
//!   from folders of patches per class, a CSV of `image,row,col,label` grid cells, or at
//!   point level from CoralNet-style point annotations (a cell-sized crop centred on each
//!   expert point, `points.rs`);
//! - decisions: deploy precision / recall / accuracy / F1 (Table III) from frames in
//!   `Deploy/` and `No-Deploy/` folders (or a CSV `image,label`), the same over a sweep of α
//!   (the α sweep) and the PR curve over the decision score threshold (each as CSV, SVG and
//!   PNG), and an image-level model's class metrics when the CSV has a `class` column;
//! - coverage: per frame, predicted coral coverage against the point-count coverage of
//!   CoralNet-style point annotations, and the mean absolute error.
//!
//! Decisions and coverage also work from a recorded decision log (no model needed).

use crate::decide::PolicyLoadError;
use crate::metrics::Confusion;
use crate::plan::RunPlan;
use rgs_log::{Analysis, CameraAnalysis};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod coverage;
mod decisions;
mod points;
pub use coverage::{CoverageRow, coverage, coverage_mae, point_coverage};
pub use decisions::{
    DecisionEval, FrameDecision, SweepPoint, ThresholdPoint, decisions, evaluate_decisions,
    pr_curve, pr_curve_csv, sweep_csv,
};
pub use points::{
    PointEval, PointPrediction, PointSet, coralnet_csv, patches_from_points, point_window,
};

/// Evaluation errors.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file could not be read.
    #[error("{path}: {message}")]
    Input {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// A label does not map onto the profile's classes.
    #[error(
        "{path}:{line}: label `{label}` is none of the classes ({classes}); map it with --map {label}=CLASS"
    )]
    Label {
        /// The file.
        path: String,
        /// Line.
        line: usize,
        /// The label.
        label: String,
        /// The classes.
        classes: String,
    },
    /// Loading the model failed.
    #[error("classifier.model: {0}")]
    Model(rgs_infer::InferError),
    /// Loading the policy failed.
    #[error(transparent)]
    Policies(#[from] PolicyLoadError),
    /// Inference failed on an image.
    #[error(transparent)]
    Infer(#[from] rgs_infer::InferError),
}

fn input_err(path: &Path, message: impl std::fmt::Display) -> EvalError {
    EvalError::Input {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

/// Maps a dataset label onto a class name: explicit `--map` entries first, then the class
/// itself, case-insensitive, with `-` and spaces read as `_` (`No-Deploy` -> `no_deploy`).
#[derive(Debug, Clone, Default)]
pub struct LabelMap {
    /// Explicit label -> class.
    pub explicit: BTreeMap<String, String>,
}

impl LabelMap {
    /// The class index of `label`, if any.
    pub fn class_of(&self, label: &str, classes: &[String]) -> Option<usize> {
        let name = self
            .explicit
            .get(label)
            .cloned()
            .unwrap_or_else(|| label.trim().to_ascii_lowercase().replace(['-', ' '], "_"));
        if name == "-" || name == "ignore" {
            return None;
        }
        classes.iter().position(|c| *c == name)
    }

    /// True when the label is explicitly dropped (`--map Off=ignore`).
    pub fn ignored(&self, label: &str) -> bool {
        self.explicit.get(label).is_some_and(|c| c == "ignore")
    }
}

fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>), EvalError> {
    let mut r = csv::ReaderBuilder::new()
        .flexible(true)
        .from_path(path)
        .map_err(|e| input_err(path, e))?;
    let header = r
        .headers()
        .map_err(|e| input_err(path, e))?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    let mut rows = Vec::new();
    for rec in r.records() {
        rows.push(
            rec.map_err(|e| input_err(path, e))?
                .iter()
                .map(str::to_string)
                .collect(),
        );
    }
    Ok((header, rows))
}

fn column(path: &Path, header: &[String], names: &[&str]) -> Result<usize, EvalError> {
    names
        .iter()
        .find_map(|n| header.iter().position(|h| h.eq_ignore_ascii_case(n)))
        .ok_or_else(|| {
            input_err(
                path,
                format!(
                    "no column {} (columns: {})",
                    names.join(" or "),
                    header.join(", ")
                ),
            )
        })
}

fn images_in(dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| input_err(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                ["jpg", "jpeg", "png", "tif", "tiff"].contains(&e.to_ascii_lowercase().as_str())
            })
        })
        .collect();
    v.sort();
    Ok(v)
}

/// Patch classification from folders of patch images, one folder per class (each image is
/// one patch, resized whole to the model input).
pub fn patches_from_folders(
    progress: crate::progress::Mode,
    plan: &RunPlan,
    dir: &Path,
    map: &LabelMap,
) -> Result<Confusion, EvalError> {
    let mut cfg = plan.inference.clone();
    cfg.grid_rows = 1;
    cfg.grid_cols = 1;
    let classes = cfg.classes.clone();
    let mut engine = rgs_infer::Engine::new(cfg).map_err(EvalError::Model)?;
    let mut conf = Confusion::new(classes.clone());
    let mut folders: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| input_err(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    folders.sort();
    let mut images = Vec::new();
    for f in folders {
        let label = f
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        if map.ignored(&label) {
            continue;
        }
        let Some(truth) = map.class_of(&label, &classes) else {
            return Err(EvalError::Label {
                path: f.display().to_string(),
                line: 0,
                label,
                classes: classes.join(", "),
            });
        };
        images.extend(images_in(&f)?.into_iter().map(|img| (img, truth)));
    }
    let bar = crate::progress::Progress::new(progress, Some(images.len() as u64), "patches");
    let truths: Vec<usize> = images.iter().map(|(_, t)| *t).collect();
    let paths = images.into_iter().map(|(img, _)| img).collect();
    analyse_in_order(&mut engine, paths, |i, a| {
        conf.add(truths[i], a.patches[0].argmax);
        bar.inc(1);
        Ok(())
    })?;
    bar.finish();
    Ok(conf)
}

/// Patch classification from a CSV of grid cells `image,row,col,label`; image paths are
/// relative to `images` (default: the CSV's folder).
pub fn patches_from_csv(
    progress: crate::progress::Mode,
    plan: &RunPlan,
    csv_path: &Path,
    images: Option<&Path>,
    map: &LabelMap,
) -> Result<Confusion, EvalError> {
    let cfg = plan.inference.clone();
    let classes = cfg.classes.clone();
    let cols_n = cfg.grid_cols;
    let mut engine = rgs_infer::Engine::new(cfg).map_err(EvalError::Model)?;
    let (header, rows) = read_csv(csv_path)?;
    let (ci, cr, cc, cl) = (
        column(csv_path, &header, &["image", "name", "file"])?,
        column(csv_path, &header, &["row"])?,
        column(csv_path, &header, &["col", "column"])?,
        column(csv_path, &header, &["label", "class"])?,
    );
    let dir = images
        .map(Path::to_path_buf)
        .unwrap_or_else(|| csv_path.parent().unwrap_or(Path::new(".")).to_path_buf());
    let mut by_image: BTreeMap<String, Vec<(usize, u32, u32, usize)>> = BTreeMap::new();
    for (i, r) in rows.iter().enumerate() {
        let get = |k: usize| r.get(k).map(String::as_str).unwrap_or("");
        let label = get(cl).to_string();
        if map.ignored(&label) {
            continue;
        }
        let truth = map
            .class_of(&label, &classes)
            .ok_or_else(|| EvalError::Label {
                path: csv_path.display().to_string(),
                line: i + 2,
                label: label.clone(),
                classes: classes.join(", "),
            })?;
        let parse = |k: usize| {
            get(k).trim().parse::<u32>().map_err(|_| {
                input_err(
                    csv_path,
                    format!("line {}: `{}` is not a grid index", i + 2, get(k)),
                )
            })
        };
        by_image
            .entry(get(ci).to_string())
            .or_default()
            .push((i, parse(cr)?, parse(cc)?, truth));
    }
    let mut conf = Confusion::new(classes);
    let bar = crate::progress::Progress::new(progress, Some(by_image.len() as u64), "images");
    let by_image: Vec<_> = by_image.into_iter().collect();
    let paths = by_image.iter().map(|(image, _)| dir.join(image)).collect();
    analyse_in_order(&mut engine, paths, |i, a| {
        let (image, cells) = &by_image[i];
        bar.inc(1);
        for &(_, r, c, truth) in cells {
            let k = (r * cols_n + c) as usize;
            let p = a.patches.get(k).ok_or_else(|| {
                input_err(
                    csv_path,
                    format!("{image}: cell {r},{c} is outside the grid"),
                )
            })?;
            conf.add(truth, p.argmax);
        }
        Ok(())
    })?;
    bar.finish();
    Ok(conf)
}

/// A frame with its deploy label, analysed.
#[derive(Debug, Clone)]
pub struct LabelledAnalysis {
    /// The frame.
    pub frame: String,
    /// Expert label: deploy or not.
    pub deploy: bool,
    /// The frame's class (index into the profile's classes), from a CSV `class` column.
    pub class: Option<usize>,
    /// What the classifier saw.
    pub analysis: Analysis,
}

/// Frames from `Deploy/` and `No-Deploy/` folders (or a CSV `image,label`, optionally with
/// a window `top,left,height,width` in pixels per row: that part of the photo is the frame),
/// analysed with the profile's model; `sel` picks the CSV's rows and image folder.
pub fn analyse_labelled_frames(
    progress: crate::progress::Mode,
    plan: &RunPlan,
    source: &Path,
    sel: &CsvSelection<'_>,
) -> Result<Vec<LabelledAnalysis>, EvalError> {
    let classes = plan.inference.classes.clone();
    let mut frames: Vec<(PathBuf, Truth, Option<Window>)> = Vec::new();
    if source.is_dir() {
        for (folder, deploy) in [("Deploy", true), ("No-Deploy", false)] {
            let d = source.join(folder);
            if d.is_dir() {
                frames.extend(
                    images_in(&d)?
                        .into_iter()
                        .map(|p| (p, (deploy, None), None)),
                );
            }
        }
        if frames.is_empty() {
            return Err(input_err(source, "no frames in Deploy/ or No-Deploy/"));
        }
    } else {
        let (header, rows) = read_csv(source)?;
        let (ci, cl) = (
            column(source, &header, &["image", "file"])?,
            column(source, &header, &["label", "deploy"])?,
        );
        let dir = sel
            .images
            .map(Path::to_path_buf)
            .unwrap_or_else(|| source.parent().unwrap_or(Path::new(".")).to_path_buf());
        let boxes = region_columns(source, &header)?;
        let split_col = match sel.split {
            Some(_) => Some(column(source, &header, &["split"])?),
            None => None,
        };
        let class_col = header.iter().position(|h| h.eq_ignore_ascii_case("class"));
        for (i, r) in rows.iter().enumerate() {
            if let (Some(want), Some(c)) = (sel.split, split_col)
                && r.get(c).map(|v| v.trim()) != Some(want)
            {
                continue;
            }
            let region = match &boxes {
                Some(cols) => Some((region_of(source, i + 2, r, cols)?, i + 2)),
                None => None,
            };
            let l = r
                .get(cl)
                .map(|s| s.trim().to_ascii_lowercase().replace(['-', ' '], "_"))
                .unwrap_or_default();
            let deploy = match l.as_str() {
                "deploy" | "1" | "true" | "yes" => true,
                "no_deploy" | "0" | "false" | "no" => false,
                _ => {
                    return Err(input_err(
                        source,
                        format!(
                            "line {}: label `{l}` is neither deploy nor no-deploy",
                            i + 2
                        ),
                    ));
                }
            };
            let class = match class_col.and_then(|c| r.get(c)) {
                Some(label) => Some(LabelMap::default().class_of(label, &classes).ok_or_else(
                    || EvalError::Label {
                        path: source.display().to_string(),
                        line: i + 2,
                        label: label.clone(),
                        classes: classes.join(", "),
                    },
                )?),
                None => None,
            };
            frames.push((
                dir.join(r.get(ci).map(String::as_str).unwrap_or("")),
                (deploy, class),
                region,
            ));
        }
    }
    let mut engine = rgs_infer::Engine::new(plan.inference.clone()).map_err(EvalError::Model)?;
    let side = plan
        .profile
        .cameras
        .first()
        .map(|c| c.side)
        .unwrap_or(rgs_profile::Side::Centre);
    let id = plan
        .profile
        .cameras
        .first()
        .map(|c| c.id.to_string())
        .unwrap_or_else(|| "camera".into());
    let mut analysed = Vec::with_capacity(frames.len());
    let bar = crate::progress::Progress::new(progress, Some(frames.len() as u64), "frames");
    if frames.iter().all(|(_, _, region)| region.is_none()) {
        // Whole photos: decode workers run ahead of the model.
        let paths = frames.iter().map(|(p, _, _)| p.clone()).collect();
        analyse_in_order(&mut engine, paths, |i, a| {
            bar.inc(1);
            analysed.push((a, frames[i].0.display().to_string(), frames[i].1));
            Ok(())
        })?;
    } else {
        // Windows of photos: each photo decoded once for all its windows, in order.
        let mut photo = FullFrame::default();
        for (p, truth, region) in frames {
            bar.inc(1);
            let (a, frame) = match region {
                None => (engine.analyze(&p)?, p.display().to_string()),
                Some((reg, line)) => {
                    let name = PathBuf::from(format!(
                        "{}[top {}, left {}, {} x {}]",
                        p.display(),
                        reg.top,
                        reg.left,
                        reg.height,
                        reg.width
                    ));
                    let (w, h, rgb) = photo
                        .crop(&p, &reg, engine.config())
                        .map_err(|e| input_err(source, format!("line {line}: {e}")))?;
                    (
                        engine.analyze_rgb(&name, w, h, &rgb)?,
                        name.display().to_string(),
                    )
                }
            };
            analysed.push((a, frame, truth));
        }
    }
    let mut out = Vec::with_capacity(analysed.len());
    for (a, frame, (deploy, class)) in analysed {
        out.push(LabelledAnalysis {
            frame,
            deploy,
            class,
            analysis: Analysis {
                level: plan.profile.classifier.level,
                classes: classes.clone(),
                cameras: vec![CameraAnalysis {
                    id: id.clone(),
                    side,
                    rows: a.rows,
                    cols: a.cols,
                    probs: a
                        .patches
                        .iter()
                        .flat_map(|p| p.probabilities.iter().copied())
                        .collect(),
                }],
            },
        });
    }
    bar.finish();
    Ok(out)
}

/// A window of a photo with the CSV line that asked for it.
type Window = (Region, usize);

/// A frame's labels: deploy or not, and its class when the CSV gives one.
type Truth = (bool, Option<usize>);

/// Which rows of a frame CSV are read, and where their images are.
#[derive(Debug, Clone, Copy, Default)]
pub struct CsvSelection<'a> {
    /// Folder the CSV's image names are relative to (default: the CSV's folder).
    pub images: Option<&'a Path>,
    /// Only rows whose `split` column is this.
    pub split: Option<&'a str>,
}

/// A window of a photo, in pixels of the decoded (orientation-corrected) photo.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    /// First row.
    pub top: u32,
    /// First column.
    pub left: u32,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
}

const REGION_COLUMNS: [&str; 4] = ["top", "left", "height", "width"];

/// Indices of the `top,left,height,width` columns: all four or none.
fn region_columns(path: &Path, header: &[String]) -> Result<Option<[usize; 4]>, EvalError> {
    let found: Vec<Option<usize>> = REGION_COLUMNS
        .iter()
        .map(|c| header.iter().position(|h| h.trim().eq_ignore_ascii_case(c)))
        .collect();
    if found.iter().all(Option::is_none) {
        return Ok(None);
    }
    let missing: Vec<&str> = REGION_COLUMNS
        .iter()
        .zip(&found)
        .filter(|(_, f)| f.is_none())
        .map(|(c, _)| *c)
        .collect();
    if !missing.is_empty() {
        return Err(input_err(
            path,
            format!(
                "a window needs all of top,left,height,width; missing {}",
                missing.join(",")
            ),
        ));
    }
    Ok(Some([
        found[0].unwrap_or_default(),
        found[1].unwrap_or_default(),
        found[2].unwrap_or_default(),
        found[3].unwrap_or_default(),
    ]))
}

fn region_of(
    path: &Path,
    line: usize,
    row: &[String],
    cols: &[usize; 4],
) -> Result<Region, EvalError> {
    let mut v = [0u32; 4];
    for (k, (&c, name)) in cols.iter().zip(REGION_COLUMNS).enumerate() {
        let cell = row.get(c).map(|s| s.trim()).unwrap_or("");
        v[k] = cell.parse().map_err(|_| {
            input_err(
                path,
                format!("line {line}: {name} `{cell}` is not a whole number of pixels"),
            )
        })?;
    }
    if v[2] == 0 || v[3] == 0 {
        return Err(input_err(
            path,
            format!("line {line}: the window is empty ({} x {})", v[2], v[3]),
        ));
    }
    Ok(Region {
        top: v[0],
        left: v[1],
        height: v[2],
        width: v[3],
    })
}

/// The last photo decoded at full resolution, kept while consecutive rows crop it.
#[derive(Default)]
struct FullFrame {
    path: Option<PathBuf>,
    bytes: Vec<u8>,
    frame: rgs_infer::frame::DecodedFrame,
    decoder: rgs_infer::frame::FrameDecoder,
}

impl FullFrame {
    /// Decodes `path` at full resolution unless it is the photo held; its width and height.
    fn load(
        &mut self,
        path: &Path,
        cfg: &rgs_infer::InferenceConfig,
    ) -> Result<(u32, u32), EvalError> {
        let limits = rgs_infer::frame::Limits {
            max_pixels: cfg.max_pixels,
            max_bytes: cfg.max_bytes,
        };
        if self.path.as_deref() != Some(path) {
            self.path = None;
            let frame_err = |source| {
                EvalError::Infer(rgs_infer::InferError::Frame {
                    path: path.to_path_buf(),
                    source,
                })
            };
            rgs_infer::frame::read_file(path, &limits, &mut self.bytes).map_err(frame_err)?;
            self.decoder
                .decode(&self.bytes, &limits, None, &mut self.frame)
                .map_err(frame_err)?;
            self.path = Some(path.to_path_buf());
        }
        Ok((self.frame.width, self.frame.height))
    }

    fn crop(
        &mut self,
        path: &Path,
        reg: &Region,
        cfg: &rgs_infer::InferenceConfig,
    ) -> Result<(u32, u32, Vec<u8>), EvalError> {
        self.load(path, cfg)?;
        let f = &self.frame;
        let (bottom, right) = (
            u64::from(reg.top) + u64::from(reg.height),
            u64::from(reg.left) + u64::from(reg.width),
        );
        if bottom > u64::from(f.height) || right > u64::from(f.width) {
            return Err(input_err(
                path,
                format!(
                    "window top {}, left {}, {} x {} reaches outside the {} x {} photo",
                    reg.top, reg.left, reg.height, reg.width, f.height, f.width
                ),
            ));
        }
        let (w, h) = (reg.width as usize, reg.height as usize);
        let mut rgb = Vec::with_capacity(w * h * 3);
        for y in reg.top as usize..reg.top as usize + h {
            let start = (y * f.width as usize + reg.left as usize) * 3;
            rgb.extend_from_slice(&f.rgb[start..start + w * 3]);
        }
        Ok((reg.width, reg.height, rgb))
    }
}

/// Frames and labels from a recorded decision log and a CSV `image,label` whose `image`
/// matches the end of each record's frame source.
pub fn labelled_from_log(log: &Path, labels: &Path) -> Result<Vec<LabelledAnalysis>, EvalError> {
    let (header, rows) = read_csv(labels)?;
    let (ci, cl) = (
        column(labels, &header, &["image", "file"])?,
        column(labels, &header, &["label", "deploy"])?,
    );
    let mut want: Vec<(String, bool)> = Vec::new();
    for r in &rows {
        let l = r
            .get(cl)
            .map(|s| s.trim().to_ascii_lowercase().replace(['-', ' '], "_"))
            .unwrap_or_default();
        want.push((
            r.get(ci).cloned().unwrap_or_default(),
            matches!(l.as_str(), "deploy" | "1" | "true" | "yes"),
        ));
    }
    let mut out = Vec::new();
    for rec in rgs_log::LogReader::open(log).map_err(|e| input_err(log, e))? {
        let rec = rec.map_err(|e| input_err(log, e))?;
        let (Some(a), Some(f)) = (rec.analysis, rec.frames.first()) else {
            continue;
        };
        if let Some((_, deploy)) = want
            .iter()
            .find(|(img, _)| !img.is_empty() && f.source.ends_with(img.as_str()))
        {
            out.push(LabelledAnalysis {
                frame: f.source.clone(),
                deploy: *deploy,
                class: None,
                analysis: a,
            });
        }
    }
    Ok(out)
}

/// Analyses `paths` through the engine's decode pipeline (workers ahead of the model);
/// `each` gets the index and analysis of every frame in order. The first error, a frame's or
/// `each`'s, ends it.
fn analyse_in_order(
    engine: &mut rgs_infer::Engine,
    paths: Vec<PathBuf>,
    mut each: impl FnMut(usize, rgs_infer::FrameAnalysis) -> Result<(), EvalError>,
) -> Result<(), EvalError> {
    let options = rgs_infer::PipelineOptions::for_engine(engine);
    let mut i = 0;
    let mut failed = None;
    engine.analyze_all(paths, options, |_, r| {
        let r = r
            .map_err(|e| EvalError::Infer(e.into_infer()))
            .and_then(|a| each(i, a.analysis));
        i += 1;
        match r {
            Ok(()) => std::ops::ControlFlow::Continue(()),
            Err(e) => {
                failed = Some(e);
                std::ops::ControlFlow::Break(())
            }
        }
    })?;
    failed.map_or(Ok(()), Err)
}

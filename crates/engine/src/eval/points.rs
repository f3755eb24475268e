//! `rgs eval patches --points`: point-level patch classification from CoralNet-style point
//! annotations (the model cards' "point" figures, the CoralNet task).
//!
//! Each expert point gets a crop of a grid cell's size (floor(H / rows) x floor(W / cols) of
//! the profile's grid) centred on it (top = row - ch / 2, left = col - cw / 2) and shifted to
//! stay inside the photo, as `point_box` of `training/rgs_train/dataset.py`. The crop is cut
//! from the full-resolution photo and handed to the engine as a one-cell frame, so it is
//! resized and normalised by the same code as a grid cell (`rgs_infer::preprocess`: the
//! Catmull-Rom filter sees only the crop). Labels map as `training/rgs_train/labels.py`:
//! `--map` first, then the Moorea rule (coral = Porit, Monti, Fung, Pocill and every code
//! whose labelset functional group is `Hard coral`; deploy = CCA; no_deploy = Sand, Macro,
//! Turf; Off dropped), then a label named like a class; any other label is ignored and counted.

use super::{EvalError, FullFrame, LabelMap, Region, column, input_err, read_csv};
use crate::metrics::Confusion;
use crate::plan::RunPlan;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const MOOREA_CORAL: [&str; 4] = ["Porit", "Monti", "Fung", "Pocill"];
const MOOREA_DEPLOY: [&str; 1] = ["CCA"];
const MOOREA_NO_DEPLOY: [&str; 3] = ["Sand", "Macro", "Turf"];
const MOOREA_DROP: [&str; 1] = ["Off"];

/// Where the points come from.
#[derive(Debug, Clone, Copy)]
pub struct PointSet<'a> {
    /// CoralNet export: `Name`, `Row`, `Column`, `Label`.
    pub points: &'a Path,
    /// The labelset: `Short_Code`, `Functional_Group` (hard corals are coral).
    pub labelset: &'a Path,
    /// Folder of the annotated photos.
    pub images: &'a Path,
    /// Only the photos this CSV lists (column `image`, `name` or `file`).
    pub only: Option<&'a Path>,
}

/// Point-level metrics and what was counted.
#[derive(Debug, Clone)]
pub struct PointEval {
    /// Truth against the crop's argmax.
    pub confusion: Confusion,
    /// Photos with at least one point used.
    pub photos: usize,
    /// Points of the selected photos whose label maps to no class, by label.
    pub ignored: BTreeMap<String, u64>,
    /// The model's class at every point used, in photo then CSV order.
    pub predictions: Vec<PointPrediction>,
}

/// The model's class at one annotated point.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PointPrediction {
    /// The photo, as the points CSV names it.
    pub name: String,
    /// Pixel row of the point.
    pub row: i64,
    /// Pixel column of the point.
    pub col: i64,
    /// Index of the predicted class in the profile's classes.
    pub class: usize,
}

/// The predictions as CoralNet's annotation CSV (`Name,Row,Column,Label`, the label a class
/// name of the profile), to compare with CoralNet's own classifier on the same points.
pub fn coralnet_csv(predictions: &[PointPrediction], classes: &[String]) -> String {
    let field = |s: &str| {
        if s.contains([',', '"', '\n', '\r']) {
            format!("\"{}\"", s.replace('"', "\"\""))
        } else {
            s.to_string()
        }
    };
    let mut out = String::from("Name,Row,Column,Label\n");
    for p in predictions {
        let label = classes.get(p.class).map_or("?", String::as_str);
        out.push_str(&format!(
            "{},{},{},{}\n",
            field(&p.name),
            p.row,
            p.col,
            field(label)
        ));
    }
    out
}

impl PointEval {
    /// Points ignored in all.
    pub fn ignored_total(&self) -> u64 {
        self.ignored.values().sum()
    }
}

/// The class of a point label, `Ok(None)` when it is dropped.
fn point_class(
    label: &str,
    map: &LabelMap,
    hard: &BTreeSet<String>,
    classes: &[String],
    path: &Path,
) -> Result<Option<usize>, EvalError> {
    let pick = |name: &str, how: &str| {
        classes
            .iter()
            .position(|c| c == name)
            .map(Some)
            .ok_or_else(|| {
                input_err(
                    path,
                    format!(
                        "label `{label}` maps to `{name}` ({how}), none of the classes ({}); map it with --map {label}=CLASS",
                        classes.join(", ")
                    ),
                )
            })
    };
    if let Some(c) = map.explicit.get(label) {
        if c == "ignore" || c == "-" {
            return Ok(None);
        }
        return pick(c, "--map");
    }
    if MOOREA_DROP.contains(&label) {
        return Ok(None);
    }
    if MOOREA_CORAL.contains(&label) || hard.contains(label) {
        return pick("coral", "Moorea mapping");
    }
    if MOOREA_DEPLOY.contains(&label) {
        return pick("deploy", "Moorea mapping");
    }
    if MOOREA_NO_DEPLOY.contains(&label) {
        return pick("no_deploy", "Moorea mapping");
    }
    Ok(LabelMap::default().class_of(label, classes))
}

/// Short codes whose functional group is `Hard coral`.
fn hard_corals(labelset: &Path) -> Result<BTreeSet<String>, EvalError> {
    let (h, rows) = read_csv(labelset)?;
    let (code, group) = (
        column(labelset, &h, &["short_code"])?,
        column(labelset, &h, &["functional_group"])?,
    );
    Ok(rows
        .iter()
        .filter(|r| r.get(group).is_some_and(|g| g.trim() == "Hard coral"))
        .filter_map(|r| r.get(code).map(|c| c.trim().to_string()))
        .collect())
}

/// The cell-sized window centred on (row, col), shifted to stay inside a `w x h` photo
/// (`point_box` of the training toolkit).
pub fn point_window(row: i64, col: i64, w: u32, h: u32, rows: u32, cols: u32) -> Region {
    let (ch, cw) = (h / rows.max(1), w / cols.max(1));
    let top = (row - i64::from(ch / 2)).max(0).min(i64::from(h - ch));
    let left = (col - i64::from(cw / 2)).max(0).min(i64::from(w - cw));
    Region {
        top: top as u32,
        left: left as u32,
        height: ch,
        width: cw,
    }
}

/// Point-level patch classification: a cell-sized crop centred on every mapped point of the
/// selected photos, classified by the profile's model.
pub fn patches_from_points(
    progress: crate::progress::Mode,
    plan: &RunPlan,
    set: &PointSet<'_>,
    map: &LabelMap,
) -> Result<PointEval, EvalError> {
    let full = plan.inference.clone();
    if full.level != rgs_infer::Level::Patch {
        return Err(input_err(
            set.points,
            "point crops are a grid cell's size: a patch-level profile is needed",
        ));
    }
    let (grid_rows, grid_cols) = (full.grid_rows, full.grid_cols);
    let classes = full.classes.clone();
    let only: Option<BTreeSet<String>> = match set.only {
        Some(p) => {
            let (h, rows) = read_csv(p)?;
            let c = column(p, &h, &["image", "name", "file"])?;
            Some(
                rows.iter()
                    .filter_map(|r| r.get(c).map(|v| v.trim().to_string()))
                    .collect(),
            )
        }
        None => None,
    };
    let hard = hard_corals(set.labelset)?;
    let (ph, prows) = read_csv(set.points)?;
    let (cn, cr, cc, cl) = (
        column(set.points, &ph, &["name", "image"])?,
        column(set.points, &ph, &["row"])?,
        column(set.points, &ph, &["column", "col"])?,
        column(set.points, &ph, &["label"])?,
    );
    let mut by_photo: BTreeMap<String, Vec<(i64, i64, usize)>> = BTreeMap::new();
    let mut ignored: BTreeMap<String, u64> = BTreeMap::new();
    for (i, r) in prows.iter().enumerate() {
        let get = |k: usize| r.get(k).map(|s| s.trim()).unwrap_or("");
        let name = get(cn);
        if only.as_ref().is_some_and(|o| !o.contains(name)) {
            continue;
        }
        let label = get(cl);
        let Some(truth) = point_class(label, map, &hard, &classes, set.points)? else {
            *ignored.entry(label.to_string()).or_default() += 1;
            continue;
        };
        let parse = |k: usize| {
            get(k).parse::<i64>().map_err(|_| {
                input_err(
                    set.points,
                    format!("line {}: `{}` is not a pixel coordinate", i + 2, get(k)),
                )
            })
        };
        by_photo
            .entry(name.to_string())
            .or_default()
            .push((parse(cr)?, parse(cc)?, truth));
    }
    let n_points: usize = by_photo.values().map(Vec::len).sum();
    if n_points == 0 {
        return Err(input_err(set.points, "no point maps to a class"));
    }
    let mut cfg = full.clone();
    cfg.grid_rows = 1;
    cfg.grid_cols = 1;
    let mut engine = rgs_infer::Engine::new(cfg).map_err(EvalError::Model)?;
    let mut conf = Confusion::new(classes);
    let mut predictions = Vec::with_capacity(n_points);
    let bar = crate::progress::Progress::new(progress, Some(n_points as u64), "points");
    let mut photo = FullFrame::default();
    for (name, points) in &by_photo {
        let path = set.images.join(name);
        let (w, h) = photo.load(&path, &full)?;
        if w < grid_cols || h < grid_rows {
            return Err(input_err(
                &path,
                format!("a {w} x {h} photo is smaller than the {grid_rows} x {grid_cols} grid"),
            ));
        }
        for &(row, col, truth) in points {
            let reg = point_window(row, col, w, h, grid_rows, grid_cols);
            let (cw, ch, rgb) = photo.crop(&path, &reg, &full)?;
            let crop_name = PathBuf::from(format!("{}[point {row}, {col}]", path.display()));
            let a = engine.analyze_rgb(&crop_name, cw, ch, &rgb)?;
            conf.add(truth, a.patches[0].argmax);
            predictions.push(PointPrediction {
                name: name.clone(),
                row,
                col,
                class: a.patches[0].argmax,
            });
            bar.inc(1);
        }
    }
    bar.finish();
    Ok(PointEval {
        confusion: conf,
        photos: by_photo.len(),
        ignored,
        predictions,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_is_centred_and_kept_inside_as_point_box() {
        // 1880 x 1956 photo, 4 x 7 grid: cells 268 wide, 489 high.
        let r = point_window(1000, 900, 1880, 1956, 4, 7);
        assert_eq!(
            (r.top, r.left, r.height, r.width),
            (1000 - 244, 900 - 134, 489, 268)
        );
        let r = point_window(3, 5, 1880, 1956, 4, 7);
        assert_eq!((r.top, r.left), (0, 0));
        let r = point_window(1955, 1879, 1880, 1956, 4, 7);
        assert_eq!((r.top, r.left), (1956 - 489, 1880 - 268));
        let r = point_window(-50, 99_999, 1880, 1956, 4, 7);
        assert_eq!((r.top, r.left), (0, 1880 - 268));
    }

    #[test]
    fn coralnet_csv_quotes_what_needs_it() {
        let classes: Vec<String> = ["no_deploy", "coral", "deploy"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let p = |name: &str, class| PointPrediction {
            name: name.to_string(),
            row: 10,
            col: 20,
            class,
        };
        assert_eq!(
            coralnet_csv(&[p("a.jpg", 1), p("b, \"2\".jpg", 2)], &classes),
            "Name,Row,Column,Label\na.jpg,10,20,coral\n\"b, \"\"2\"\".jpg\",10,20,deploy\n"
        );
    }

    #[test]
    fn moorea_mapping_with_overrides() {
        let classes: Vec<String> = ["no_deploy", "coral", "deploy"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let hard: BTreeSet<String> = ["Acrop".to_string()].into();
        let p = Path::new("points.csv");
        let m = LabelMap::default();
        let of = |l: &str, m: &LabelMap| point_class(l, m, &hard, &classes, p).unwrap();
        assert_eq!(of("Porit", &m), Some(1));
        assert_eq!(of("Acrop", &m), Some(1));
        assert_eq!(of("CCA", &m), Some(2));
        assert_eq!(of("Turf", &m), Some(0));
        assert_eq!(of("Off", &m), None);
        assert_eq!(of("Soft", &m), None);
        let mut m = LabelMap::default();
        m.explicit.insert("Soft".into(), "no_deploy".into());
        m.explicit.insert("Turf".into(), "ignore".into());
        assert_eq!(of("Soft", &m), Some(0));
        assert_eq!(of("Turf", &m), None);
        m.explicit.insert("CCA".into(), "rubble".into());
        assert!(point_class("CCA", &m, &hard, &classes, p).is_err());
    }
}

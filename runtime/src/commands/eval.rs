//! `rgs eval patches|decisions|coverage`: the paper's tables for a profile's model and
//! policy, as a readable table or `--format json` (shape in docs/eval-json.md).

use anyhow::{Context, Result, bail};
use rgs_engine::eval::{self, LabelMap};
use rgs_products::report::plot::{self, PlotError, PrPoint};
use std::path::PathBuf;
use std::process::ExitCode;

/// Output format of `rgs eval`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EvalFormat {
    /// Tables for people.
    Table,
    /// One JSON document.
    Json,
}

/// `rgs eval ...`.
#[derive(Debug, clap::Subcommand)]
pub enum EvalCmd {
    /// Patch classification (Table IV): folders of patches per class, a CSV
    /// `image,row,col,label` of grid cells, or (`--points`) a cell-sized crop centred on each
    /// expert point of CoralNet-style point annotations.
    Patches {
        /// The profile (model, classes, grid).
        #[arg(long, short)]
        profile: PathBuf,
        /// A folder with one sub-folder of patch images per class, or a grid-cell CSV.
        #[arg(required_unless_present = "points", conflicts_with = "points")]
        input: Option<PathBuf>,
        /// Folder the CSV's image names are relative to (default: the CSV's folder); with
        /// `--points`, the folder of the annotated photos.
        #[arg(long)]
        images: Option<PathBuf>,
        /// Point level: point annotations (CoralNet export: `Name`, `Row`, `Column`, `Label`).
        #[arg(long, requires = "labelset", requires = "images")]
        points: Option<PathBuf>,
        /// With `--points`, the labelset (`Short_Code`, `Functional_Group`): hard corals are
        /// coral (besides Porit, Monti, Fung, Pocill; CCA is deploy; Sand, Macro, Turf are
        /// no_deploy; Off and other labels are ignored, unless `--map` says otherwise).
        #[arg(long, requires = "points")]
        labelset: Option<PathBuf>,
        /// With `--points`, only the photos this CSV lists (its `image` column, e.g. a
        /// model's `*.test-split.csv`).
        #[arg(long, requires = "points")]
        only: Option<PathBuf>,
        /// Label mapping, `LABEL=CLASS` (or `LABEL=ignore`), repeatable.
        #[arg(long = "map", value_name = "LABEL=CLASS")]
        map: Vec<String>,
        /// With `--points`, also write the model's class at every point used as CoralNet's
        /// annotation CSV (`Name,Row,Column,Label`), to compare with CoralNet's classifier.
        #[arg(long, value_name = "CSV", requires = "points")]
        coralnet_csv: Option<PathBuf>,
        /// Also measure this profile (e.g. the one `rgs model pin` wrote) on the same
        /// patches, and print both and the change: old against new on one labelled set.
        #[arg(long, value_name = "PROFILE", conflicts_with = "points")]
        compare: Option<PathBuf>,
        /// Output format.
        #[arg(long, value_enum, default_value_t = EvalFormat::Table)]
        format: EvalFormat,
        /// Progress on stderr (rate, ETA): auto (when a terminal), always, never.
        #[arg(long, value_enum, default_value_t = rgs_engine::progress::Mode::Auto)]
        progress: rgs_engine::progress::Mode,
    },
    /// Deployment decisions (Table III), the α sweep and the PR curve over the decision score
    /// threshold; an image-level model's class metrics when the CSV has a `class` column.
    Decisions {
        /// The profile (model and policy).
        #[arg(long, short)]
        profile: PathBuf,
        /// Frames in `Deploy/` and `No-Deploy/` folders, or a CSV `image,label` (with
        /// optional `top,left,height,width` columns: a window of the photo is the frame);
        /// with `--log`, the CSV of labels for the logged frames.
        input: PathBuf,
        /// Take the analyses from this decision log instead of running the model (a path,
        /// or a synced survey's `s3://.../decisions.jsonl`).
        #[arg(long)]
        log: Option<PathBuf>,
        /// Folder the CSV's image names are relative to (default: the CSV's folder).
        #[arg(long, conflicts_with = "log")]
        images: Option<PathBuf>,
        /// Only the CSV rows whose `split` column is this (e.g. `test`).
        #[arg(long, conflicts_with = "log")]
        split: Option<String>,
        /// Write the PR curve over the score threshold (`pr-curve.csv`, `.svg`, `.png`) and,
        /// for a policy that uses α, the α sweep (`alpha-sweep.csv`, `.svg`, `.png`) here.
        #[arg(long)]
        plots: Option<PathBuf>,
        /// Output format.
        #[arg(long, value_enum, default_value_t = EvalFormat::Table)]
        format: EvalFormat,
        /// Progress on stderr (rate, ETA): auto (when a terminal), always, never.
        #[arg(long, value_enum, default_value_t = rgs_engine::progress::Mode::Auto)]
        progress: rgs_engine::progress::Mode,
    },
    /// Coral coverage per frame against point annotations, and its mean absolute error.
    Coverage {
        /// The profile (model, grid).
        #[arg(long, short)]
        profile: PathBuf,
        /// Point annotations (CoralNet export: `Name`, `Row`, `Column`, `Label`).
        #[arg(long)]
        points: PathBuf,
        /// The labelset (`Short_Code`, `Functional_Group`): hard corals count as coral.
        #[arg(long)]
        labelset: PathBuf,
        /// Folder of the annotated images.
        #[arg(long)]
        images: PathBuf,
        /// Labels not counted (default: Off, the quadrat frame and tape).
        #[arg(long, default_value = "Off")]
        ignore: Vec<String>,
        /// Output format.
        #[arg(long, value_enum, default_value_t = EvalFormat::Table)]
        format: EvalFormat,
        /// Progress on stderr (rate, ETA): auto (when a terminal), always, never.
        #[arg(long, value_enum, default_value_t = rgs_engine::progress::Mode::Auto)]
        progress: rgs_engine::progress::Mode,
    },
}

fn label_map(pairs: &[String]) -> Result<LabelMap> {
    let mut m = LabelMap::default();
    for p in pairs {
        let Some((l, c)) = p.split_once('=') else {
            bail!("--map {p}: write LABEL=CLASS")
        };
        m.explicit.insert(l.to_string(), c.to_string());
    }
    Ok(m)
}

/// `--plots DIR`: the PR curve over the score threshold, and the α sweep when there is one.
fn write_plots(dir: &std::path::Path, name: &str, e: &eval::DecisionEval) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let write = |file: &str, bytes: &[u8]| {
        std::fs::write(dir.join(file), bytes)
            .with_context(|| format!("writing {}", dir.join(file).display()))
    };
    let title = format!("{name}: deploy PR over the score threshold");
    write("pr-curve.csv", eval::pr_curve_csv(&e.pr_curve).as_bytes())?;
    write(
        "pr-curve.svg",
        pr_curve_svg(&e.pr_curve, &title)?.as_bytes(),
    )?;
    write("pr-curve.png", &pr_curve_png(&e.pr_curve, &title)?)?;
    if !e.alpha_sweep.is_empty() {
        let title = format!("{name}: deploy PR over alpha");
        write(
            "alpha-sweep.csv",
            eval::sweep_csv(&e.alpha_sweep).as_bytes(),
        )?;
        write(
            "alpha-sweep.svg",
            sweep_svg(&e.alpha_sweep, &title)?.as_bytes(),
        )?;
        write("alpha-sweep.png", &sweep_png(&e.alpha_sweep, &title)?)?;
    }
    Ok(())
}

fn sweep_points(sweep: &[eval::SweepPoint]) -> Vec<PrPoint> {
    sweep
        .iter()
        .map(|p| PrPoint {
            alpha: f64::from(p.alpha),
            precision: p.precision,
            recall: p.recall,
        })
        .collect()
}

fn threshold_points(curve: &[eval::ThresholdPoint]) -> Vec<PrPoint> {
    curve
        .iter()
        .map(|p| PrPoint {
            alpha: f64::from(p.threshold),
            precision: p.precision,
            recall: p.recall,
        })
        .collect()
}

/// The α sweep as an SVG plot (recall on x, precision on y, α labels), drawn by plotters.
fn sweep_svg(sweep: &[eval::SweepPoint], title: &str) -> Result<String, PlotError> {
    plot::pr_curve_svg(&sweep_points(sweep), title)
}

/// The same plot as [`sweep_svg`], as a PNG image.
fn sweep_png(sweep: &[eval::SweepPoint], title: &str) -> Result<Vec<u8>, PlotError> {
    plot::pr_curve_png(&sweep_points(sweep), title)
}

/// The PR curve over the score threshold as an SVG plot (threshold labels).
fn pr_curve_svg(curve: &[eval::ThresholdPoint], title: &str) -> Result<String, PlotError> {
    plot::threshold_pr_curve_svg(&threshold_points(curve), title)
}

/// The same plot as [`pr_curve_svg`], as a PNG image.
fn pr_curve_png(curve: &[eval::ThresholdPoint], title: &str) -> Result<Vec<u8>, PlotError> {
    plot::threshold_pr_curve_png(&threshold_points(curve), title)
}

/// The point-level output of `rgs eval patches --points`.
fn print_points(format: EvalFormat, set: &eval::PointSet<'_>, e: &eval::PointEval) -> Result<()> {
    let conf = &e.confusion;
    let ignored: Vec<String> = e.ignored.iter().map(|(l, n)| format!("{l} {n}")).collect();
    match format {
        EvalFormat::Table => {
            println!(
                "point-level patch classification: {} points of {} photos, a cell-sized crop centred on each ({}{})",
                conf.total(),
                e.photos,
                set.points.display(),
                set.only
                    .map(|o| format!(", photos of {}", o.display()))
                    .unwrap_or_default()
            );
            println!(
                "points ignored (label maps to no class): {}{}",
                e.ignored_total(),
                if ignored.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", ignored.join(", "))
                }
            );
            print!("{}", conf.table());
        }
        EvalFormat::Json => println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "kind": "patches", "level": "points", "input": set.points, "only": set.only,
                "photos": e.photos, "points": conf.total(),
                "ignored": e.ignored_total(), "ignored_labels": e.ignored,
                "metrics": conf.json(),
            }))?
        ),
    }
    Ok(())
}

/// `rgs eval patches --compare`: both profiles' tables on the same patches, and the change.
fn print_compare(
    format: EvalFormat,
    input: &std::path::Path,
    runs: [(&PathBuf, &rgs_engine::metrics::Confusion); 2],
) -> Result<()> {
    let [(p1, c1), (p2, c2)] = runs;
    match format {
        EvalFormat::Table => {
            for (p, c) in runs {
                println!(
                    "patch classification, {} patches ({}), profile {}",
                    c.total(),
                    input.display(),
                    p.display()
                );
                print!("{}", c.table());
                println!();
            }
            println!(
                "{} -> {}: accuracy {:.2}% -> {:.2}% ({:+.2} points), macro F1 {:.2}% -> {:.2}% ({:+.2} points), {} patches",
                p1.display(),
                p2.display(),
                c1.accuracy() * 100.0,
                c2.accuracy() * 100.0,
                (c2.accuracy() - c1.accuracy()) * 100.0,
                c1.macro_f1() * 100.0,
                c2.macro_f1() * 100.0,
                (c2.macro_f1() - c1.macro_f1()) * 100.0,
                c1.total()
            );
        }
        EvalFormat::Json => println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "kind": "patches-compare", "input": input,
                "profiles": [
                    {"profile": p1, "metrics": c1.json()},
                    {"profile": p2, "metrics": c2.json()},
                ],
                "change": {"accuracy": c2.accuracy() - c1.accuracy(), "macro_f1": c2.macro_f1() - c1.macro_f1()},
            }))?
        ),
    }
    Ok(())
}

/// Runs `rgs eval`.
pub fn run(cmd: &EvalCmd) -> Result<ExitCode> {
    match cmd {
        EvalCmd::Patches {
            profile,
            input,
            images,
            points,
            labelset,
            only,
            map,
            coralnet_csv,
            compare,
            format,
            progress,
        } => {
            let plan = super::admitted_profile(profile)?;
            let map = label_map(map)?;
            if let Some(points) = points {
                let (Some(labelset), Some(images)) = (labelset, images) else {
                    bail!("--points needs --labelset and --images");
                };
                let set = eval::PointSet {
                    points,
                    labelset,
                    images,
                    only: only.as_deref(),
                };
                let e = eval::patches_from_points(*progress, &plan, &set, &map)?;
                if let Some(out) = coralnet_csv {
                    let text = eval::coralnet_csv(&e.predictions, &plan.inference.classes);
                    std::fs::write(out, text)
                        .with_context(|| format!("writing {}", out.display()))?;
                }
                print_points(*format, &set, &e)?;
                return Ok(ExitCode::SUCCESS);
            }
            let Some(input) = input else {
                bail!("give a folder of patches, a grid-cell CSV or --points");
            };
            let measure = |plan: &rgs_engine::plan::RunPlan| {
                if input.is_dir() {
                    eval::patches_from_folders(*progress, plan, input, &map)
                } else {
                    eval::patches_from_csv(*progress, plan, input, images.as_deref(), &map)
                }
            };
            let conf = measure(&plan)?;
            if let Some(other) = compare {
                let plan2 = super::admitted_profile(other)?;
                let conf2 = measure(&plan2)?;
                print_compare(*format, input, [(profile, &conf), (other, &conf2)])?;
                return Ok(ExitCode::SUCCESS);
            }
            match format {
                EvalFormat::Table => {
                    println!(
                        "patch classification, {} patches ({})",
                        conf.total(),
                        input.display()
                    );
                    print!("{}", conf.table());
                }
                EvalFormat::Json => println!(
                    "{}",
                    serde_json::to_string_pretty(
                        &serde_json::json!({"kind": "patches", "input": input, "metrics": conf.json()})
                    )?
                ),
            }
        }
        EvalCmd::Decisions {
            profile,
            input,
            log,
            images,
            split,
            plots,
            format,
            progress,
        } => {
            let plan = super::plan_profile(profile)?;
            let prof = &plan.profile;
            let frames = match log {
                Some(l) => eval::labelled_from_log(&super::local_log(l)?, input)?,
                None => {
                    let sel = eval::CsvSelection {
                        images: images.as_deref(),
                        split: split.as_deref(),
                    };
                    eval::analyse_labelled_frames(*progress, &plan, input, &sel)?
                }
            };
            if frames.is_empty() {
                bail!("no labelled frame found in {}", input.display());
            }
            let e = eval::evaluate_decisions(&plan, &frames)?;
            let (conf, sweep) = (&e.confusion, &e.alpha_sweep);
            if let Some(dir) = plots {
                write_plots(dir, &prof.name.to_string(), &e)?;
            }
            let d = conf.class(1);
            match format {
                EvalFormat::Table => {
                    println!(
                        "deployment decisions, {} frames, alpha {:?}",
                        conf.total(),
                        prof.decision.alpha.map(|a| a.get())
                    );
                    println!(
                        "accuracy {:.2}%  deploy precision {:.2}%  recall {:.2}%  F1 {:.2}%",
                        conf.accuracy() * 100.0,
                        d.precision * 100.0,
                        d.recall * 100.0,
                        d.f1 * 100.0
                    );
                    print!("{}", conf.table());
                    if let Some(c) = &e.classes {
                        println!("\nframe classes (image level), {} frames", c.total());
                        print!("{}", c.table());
                    }
                    if !sweep.is_empty() {
                        println!("\nalpha sweep");
                        println!("alpha  precision  recall  accuracy  F1");
                        for p in sweep {
                            println!(
                                "{:.2}   {:>8.2}%  {:>6.2}%  {:>7.2}%  {:>5.2}%",
                                p.alpha,
                                p.precision * 100.0,
                                p.recall * 100.0,
                                p.accuracy * 100.0,
                                p.f1 * 100.0
                            );
                        }
                    }
                }
                EvalFormat::Json => println!(
                    "{}",
                    serde_json::to_string_pretty(&serde_json::json!({
                        "kind": "decisions", "input": input, "alpha": prof.decision.alpha.map(|a| a.get()),
                        "metrics": conf.json(), "deploy": {"precision": d.precision, "recall": d.recall, "f1": d.f1},
                        "classes": e.classes.as_ref().map(|c| c.json()),
                        "sweep": sweep, "pr_curve": e.pr_curve, "frames": e.frames,
                    }))?
                ),
            }
        }
        EvalCmd::Coverage {
            profile,
            points,
            labelset,
            images,
            ignore,
            format,
            progress,
        } => {
            let plan = super::admitted_profile(profile)?;
            let truth = eval::point_coverage(points, labelset, ignore)?;
            let rows = eval::coverage(*progress, &plan, images, &truth)?;
            let mae = eval::coverage_mae(&rows);
            match format {
                EvalFormat::Table => {
                    println!(
                        "{:60} {:>9} {:>9} {:>6}",
                        "frame", "predicted", "points", "n"
                    );
                    for r in &rows {
                        println!(
                            "{:60} {:>8.1}% {:>8.1}% {:>6}",
                            r.frame,
                            r.predicted * 100.0,
                            r.points * 100.0,
                            r.n_points
                        );
                    }
                    println!(
                        "mean absolute error: {:.2} percentage points over {} frames",
                        mae * 100.0,
                        rows.len()
                    );
                }
                EvalFormat::Json => println!(
                    "{}",
                    serde_json::to_string_pretty(
                        &serde_json::json!({"kind": "coverage", "frames": rows, "mae": mae})
                    )?
                ),
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

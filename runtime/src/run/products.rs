//! What a run leaves besides the decision log: an overlay per camera frame (drawn on that
//! camera's own decoded frame), the GeoJSON track and the offline HTML report.

use super::RunError;
use rgs_engine::analyse::CameraFrame;
use rgs_log::{DecisionRecord, read_log};
use rgs_overlay as overlay;
use rgs_products::{geo, kml, report};
use std::path::{Path, PathBuf};

/// Widest overlay written, in pixels.
pub const OVERLAY_WIDTH: u32 = 960;

/// The text written on a camera's overlay: set, camera, decision, score, lateness, reason.
pub fn overlay_banner(rec: &DecisionRecord, camera: &str) -> String {
    let d = &rec.decision;
    let late = rec
        .late_by_ms
        .map(|ms| format!(" (late by {ms:.0} ms)"))
        .unwrap_or_default();
    format!(
        "#{} {camera}: {} {:.2}{late} - {}",
        rec.seq,
        if d.deploy { "DEPLOY" } else { "NO DEPLOY" },
        d.score,
        d.reason
    )
}

/// Draws and saves the overlay of one camera's frame; returns its file name.
pub fn write_overlay(
    dir: &Path,
    ext: &str,
    cam: &CameraFrame,
    rec: &DecisionRecord,
    classes: &[String],
) -> Result<String, overlay::OverlayError> {
    let d = &rec.decision;
    let banner = overlay_banner(rec, &cam.camera);
    let spec = overlay::OverlaySpec {
        cells: &cam.cells,
        patch_classes: &cam.argmax,
        classes,
        deploy: d.deploy,
        banner: &banner,
    };
    let f = &cam.frame;
    let img = overlay::render(&f.rgb, f.width, f.height, &spec, OVERLAY_WIDTH)?;
    let name = format!("{:06}-{}.{ext}", rec.seq, cam.camera);
    overlay::save(&img, &dir.join(&name))?;
    Ok(name)
}

/// Writes the GeoJSON and KML tracks and the report from the whole decision log.
pub fn write_products(out: &super::OutputPaths, info: report::ReportInfo) -> Result<(), RunError> {
    if out.geojson.is_none() && out.kml.is_none() && out.report.is_none() {
        return Ok(());
    }
    let records = read_log(&out.decision_log)?.records;
    if let Some(g) = &out.geojson {
        write_file(
            g,
            "geojson",
            &serde_json::to_string_pretty(&geo::track_geojson(&records)).unwrap_or_default(),
        )?;
    }
    if let Some(k) = &out.kml {
        write_file(k, "kml", &kml::track_kml(&records, &info.profile_name))?;
    }
    if let Some(r) = &out.report {
        let mut info = info;
        info.overlays = info
            .overlays
            .into_iter()
            .map(|(s, n)| {
                let rel = match (&out.overlays, r.parent()) {
                    (Some(dir), Some(rdir)) => relative(rdir, &dir.join(&n)),
                    _ => n,
                };
                (s, rel)
            })
            .collect();
        write_file(r, "report", &report::render(&records, &info))?;
    }
    Ok(())
}

fn write_file(path: &Path, what: &'static str, text: &str) -> Result<(), RunError> {
    let err = |e: std::io::Error| {
        let (path, message) = (path.display().to_string(), e.to_string());
        if super::outputs::disk_full(&e) {
            RunError::DiskFull {
                what,
                path,
                message,
            }
        } else {
            RunError::Output {
                what,
                path,
                message,
            }
        }
    };
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(err)?;
    }
    std::fs::write(path, text).map_err(err)
}

/// `to` relative to the directory `from` (both as given; falls back to `to`).
fn relative(from: &Path, to: &Path) -> String {
    let (Ok(a), Ok(b)) = (
        std::fs::canonicalize(from),
        std::fs::canonicalize(to.parent().unwrap_or(to)),
    ) else {
        return to.display().to_string();
    };
    let name = to
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let common = a
        .components()
        .zip(b.components())
        .take_while(|(x, y)| x == y)
        .count();
    let mut p = PathBuf::new();
    for _ in a.components().skip(common) {
        p.push("..");
    }
    for c in b.components().skip(common) {
        p.push(c);
    }
    p.push(name);
    p.display().to_string()
}

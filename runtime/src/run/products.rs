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

/// The band written on a camera's overlay: its side's decision and score (the boat's with
/// unified fusion), what became of that side's drop, and the camera's own deploy patches.
pub fn overlay_banner(rec: &DecisionRecord, camera: &str) -> overlay::Banner {
    overlay::Banner::for_camera(rec, camera)
}

/// Draws and saves the overlay of one camera's frame; returns its file name.
pub fn write_overlay(
    dir: &Path,
    ext: &str,
    cam: &CameraFrame,
    rec: &DecisionRecord,
    classes: &[String],
) -> Result<String, overlay::OverlayError> {
    let banner = overlay_banner(rec, &cam.camera);
    let spec = overlay::OverlaySpec {
        cells: &cam.cells,
        patch_classes: &cam.argmax,
        classes,
        banner: &banner,
    };
    let f = &cam.frame;
    let img = overlay::render(&f.rgb, f.width, f.height, &spec, OVERLAY_WIDTH)?;
    let name = format!("{:06}-{}.{ext}", rec.seq, cam.camera);
    overlay::save(&img, &dir.join(&name))?;
    Ok(name)
}

/// The camera of an overlay file name (`000012-port.png`: `port`).
fn overlay_camera(name: &str) -> Option<&str> {
    let (_, rest) = name.split_once('-')?;
    Some(rest.rsplit_once('.').map_or(rest, |(c, _)| c))
}

/// Draws again the band of the overlays of timed drops, from the records as the log holds
/// them at the end of the run. An overlay is drawn once its set is recorded, when a timed
/// drop is still `scheduled`; its trigger line (sent, failed, cancelled) comes later. Every
/// other band already says what happened. A run killed before the end leaves those bands
/// saying `scheduled`. Returns how many were drawn again.
pub fn finish_overlays(
    dir: &Path,
    overlays: &[(u64, String)],
    records: &[DecisionRecord],
) -> usize {
    let by_seq: std::collections::HashMap<u64, &DecisionRecord> =
        records.iter().map(|r| (r.seq, r)).collect();
    let mut redrawn = 0;
    for (seq, name) in overlays {
        let (Some(rec), Some(camera)) = (by_seq.get(seq), overlay_camera(name)) else {
            continue;
        };
        if !rec.actuation.iter().any(|a| a.schedule.is_some()) {
            continue;
        }
        let banner = overlay_banner(rec, camera);
        let path = dir.join(name);
        if !path.exists() {
            // Removed by `outputs.retention`.
            continue;
        }
        match overlay::redraw_banner(&path, &banner) {
            Ok(()) => redrawn += 1,
            Err(e) => tracing::warn!(seq, error = %e, "overlay band not drawn again"),
        }
    }
    redrawn
}

/// Writes the GeoJSON and KML tracks and the report from the whole decision log.
pub fn write_products(out: &super::OutputPaths, info: report::ReportInfo) -> Result<(), RunError> {
    let overlays = out.overlays.as_ref().filter(|_| !info.overlays.is_empty());
    if out.geojson.is_none() && out.kml.is_none() && out.report.is_none() && overlays.is_none() {
        return Ok(());
    }
    let records = read_log(&out.decision_log)?.records;
    if let Some(dir) = overlays {
        finish_overlays(dir, &info.overlays, &records);
    }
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

#[cfg(test)]
mod tests {
    #[test]
    fn an_overlay_s_camera_is_in_its_name() {
        assert_eq!(super::overlay_camera("000012-port.png"), Some("port"));
        assert_eq!(
            super::overlay_camera("1234567-cam-2.b.jpg"),
            Some("cam-2.b")
        );
        assert_eq!(super::overlay_camera("report.html"), None);
    }
}

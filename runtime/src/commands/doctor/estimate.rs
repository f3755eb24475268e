//! The run's expected output, bytes per hour, from the profile alone (nothing is run).
//!
//! - Frame sets per second: `vessel.speed_mps / vessel.footprint_along_track_m` (a new set
//!   each time the boat has moved one footprint); else `1000 / vessel.latency_budget_ms`;
//!   else the paper's throughput on an AGX Orin, 5.5 sets/s (the most the classifier takes).
//! - Decision-log bytes per set: [`LOG_BASE_BYTES`] + per camera [`LOG_PER_CAMERA_BYTES`] +
//!   `cells x (classes x LOG_PER_PROB_BYTES + 1)` (the probabilities, written in their
//!   shortest exact form, and one `patch_classes` digit per cell) + [`LOG_PER_SHADOW_BYTES`]
//!   per shadow policy. Measured on six Moorea photos: 2502 B per record with the shipped
//!   `spatial-aggregation` profile (one camera, 4 x 7, one shadow; estimated 2532), 3665 B
//!   with `two-camera-per-side` (estimated 3444).
//! - Overlays (when on): one per camera per set, at most [`OVERLAY_WIDTH`] px wide; planned
//!   at 960 x 960 (the Moorea quadrat photos are near square: 960 x 952 to 998) with
//!   [`JPEG_BYTES_PER_PIXEL`] (measured 0.249 on those photos) or [`PNG_BYTES_PER_PIXEL`]
//!   (measured 1.48).
//! - The GeoJSON track and the report are written at the end, [`PRODUCTS_PER_SET_BYTES`]
//!   per set together (measured over 120 demo frames with GPS: 597 + 419 B per set).

use rgs_engine::plan::RunPlan;
use serde::Serialize;

/// A survey day: less space than this many hours of output is a warning.
pub const SURVEY_DAY_HOURS: f64 = 8.0;
/// The paper's frames per second on an AGX Orin (the rate when the profile fixes none).
pub const ORIN_SETS_PER_S: f64 = 5.5;
/// Everything in a record but the cameras' analyses.
pub const LOG_BASE_BYTES: f64 = 1100.0;
/// A camera's frame reference and analysis envelope.
pub const LOG_PER_CAMERA_BYTES: f64 = 220.0;
/// One probability, its comma included.
pub const LOG_PER_PROB_BYTES: f64 = 11.0;
/// A shadow policy's decision.
pub const LOG_PER_SHADOW_BYTES: f64 = 260.0;
/// Widest overlay written (`rgs::run::products::OVERLAY_WIDTH`).
pub const OVERLAY_WIDTH: u32 = rgs::run::products::OVERLAY_WIDTH;
/// Overlay pixels planned per frame: 960 x 960.
pub const OVERLAY_PIXELS: f64 = OVERLAY_WIDTH as f64 * 960.0;
/// JPEG (quality 85) bytes per overlay pixel.
pub const JPEG_BYTES_PER_PIXEL: f64 = 0.25;
/// PNG bytes per overlay pixel.
pub const PNG_BYTES_PER_PIXEL: f64 = 1.5;
/// GeoJSON and report, per set.
pub const PRODUCTS_PER_SET_BYTES: f64 = 1000.0;

/// The expected output of a run.
#[derive(Debug, Clone, Serialize)]
pub struct Estimate {
    /// Frame sets per second.
    pub sets_per_s: f64,
    /// Where the rate comes from.
    pub rate_from: &'static str,
    /// Decision-log bytes per set.
    pub log_bytes_per_set: f64,
    /// Overlay bytes per set (all cameras; 0 when overlays are off).
    pub overlay_bytes_per_set: f64,
    /// GeoJSON and report bytes per set.
    pub products_bytes_per_set: f64,
    /// Everything, per hour.
    pub bytes_per_hour: f64,
}

impl Estimate {
    /// One line: the rate and the parts per set.
    pub fn summary(&self) -> String {
        format!(
            "{:.2} sets/s from {}; per set: log {}, overlays {}, products {}",
            self.sets_per_s,
            self.rate_from,
            human_bytes(self.log_bytes_per_set),
            human_bytes(self.overlay_bytes_per_set),
            human_bytes(self.products_bytes_per_set)
        )
    }
}

/// The estimate for a plan (`overlays`: whether the run writes them, after `--out`).
pub fn estimate(plan: &RunPlan, overlays: bool) -> Estimate {
    let p = &plan.profile;
    let v = &p.vessel;
    let (sets_per_s, rate_from) = match (v.footprint_along_track_m, v.latency_budget_ms) {
        (Some(f), _) => (
            v.speed_mps.get() / f.get(),
            "vessel.speed_mps / vessel.footprint_along_track_m",
        ),
        (None, Some(b)) => (1000.0 / b.get(), "vessel.latency_budget_ms"),
        (None, None) => (ORIN_SETS_PER_S, "the paper's AGX Orin rate (5.5 frames/s)"),
    };
    let cameras = p.cameras.len() as f64;
    let cells = p.classifier.effective_grid().cells() as f64;
    let classes = p.classifier.classes.names().len() as f64;
    let log = LOG_BASE_BYTES
        + cameras * (LOG_PER_CAMERA_BYTES + cells * (classes * LOG_PER_PROB_BYTES + 1.0))
        + p.decision.shadow.len() as f64 * LOG_PER_SHADOW_BYTES;
    let per_pixel = match p.outputs.overlays.format {
        rgs_profile::OverlayFormat::Jpeg => JPEG_BYTES_PER_PIXEL,
        rgs_profile::OverlayFormat::Png => PNG_BYTES_PER_PIXEL,
    };
    let overlay = if overlays {
        cameras * OVERLAY_PIXELS * per_pixel
    } else {
        0.0
    };
    let products = if p.outputs.geojson.is_some() || p.outputs.report.is_some() {
        PRODUCTS_PER_SET_BYTES
    } else {
        0.0
    };
    Estimate {
        sets_per_s,
        rate_from,
        log_bytes_per_set: log,
        overlay_bytes_per_set: overlay,
        products_bytes_per_set: products,
        bytes_per_hour: sets_per_s * 3600.0 * (log + overlay + products),
    }
}

/// Bytes as KiB / MiB / GiB.
pub fn human_bytes(b: f64) -> String {
    const K: f64 = 1024.0;
    if b >= K * K * K {
        format!("{:.1} GiB", b / (K * K * K))
    } else if b >= K * K {
        format!("{:.1} MiB", b / (K * K))
    } else if b >= K {
        format!("{:.1} KiB", b / K)
    } else {
        format!("{b:.0} B")
    }
}

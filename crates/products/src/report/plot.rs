//! The plots, drawn with `plotters`: the α sweep and the PR curve over the decision score
//! threshold (`rgs eval decisions --plots`, SVG and PNG) and the report's track and coverage
//! plots (inline SVG).
//!
//! Text is measured (and, in PNGs, rasterised) with the DejaVu Sans Bold the crate bundles,
//! registered with plotters as `sans-serif`: no system font is looked up, so the plots come
//! out the same on a vessel's computer as in CI.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{FontStyle, register_font};
use rgs_log::DecisionRecord;
use std::sync::OnceLock;

// The bundled font, the overlays' own.
use rgs_overlay::FONT;

/// Plot errors.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The bundled font did not load.
    #[error("plot: the bundled font does not load")]
    Font,
    /// Drawing failed.
    #[error("plot: {0}")]
    Draw(String),
    /// Encoding the PNG failed.
    #[error("plot: encoding the PNG: {0}")]
    Png(String),
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for PlotError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        PlotError::Draw(e.to_string())
    }
}

/// Registers the bundled font as plotters' `sans-serif` (once per process).
fn fonts() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok =
        *REGISTERED.get_or_init(|| register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

/// Draws on an SVG backend and returns the document.
fn svg(
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), PlotError>,
) -> Result<String, PlotError> {
    fonts()?;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, size).into_drawing_area();
        draw(root)?;
    }
    Ok(out)
}

/// Draws on an RGB bitmap and returns it encoded as PNG.
fn png(
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), PlotError>,
) -> Result<Vec<u8>, PlotError> {
    fonts()?;
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw(root)?;
    }
    let img = image::RgbImage::from_raw(size.0, size.1, rgb)
        .ok_or_else(|| PlotError::Png("buffer size".into()))?;
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| PlotError::Png(e.to_string()))?;
    Ok(out.into_inner())
}

/// One point of the α sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrPoint {
    /// The α the decisions were taken at.
    pub alpha: f64,
    /// Deploy precision.
    pub precision: f64,
    /// Deploy recall.
    pub recall: f64,
}

/// The PR curve's size in pixels (SVG and PNG alike).
pub const PR_CURVE_SIZE: (u32, u32) = (480, 400);

const PR_BLUE: RGBColor = RGBColor(0x1f, 0x6f, 0xeb);

/// The PR curve over α as an SVG document: recall on x, precision on y, a point per α and
/// a few α labels.
pub fn pr_curve_svg(points: &[PrPoint], title: &str) -> Result<String, PlotError> {
    svg(PR_CURVE_SIZE, |root| {
        draw_pr_curve(root, points, title, &alpha_labels(points))
    })
}

/// The same plot as [`pr_curve_svg`], as a PNG image.
pub fn pr_curve_png(points: &[PrPoint], title: &str) -> Result<Vec<u8>, PlotError> {
    png(PR_CURVE_SIZE, |root| {
        draw_pr_curve(root, points, title, &alpha_labels(points))
    })
}

/// The PR curve over the decision score threshold as an SVG document: the same drawing as
/// [`pr_curve_svg`], each point's `alpha` read as the threshold `t` (deploy iff score >= t),
/// labelled `t` near 0.25, 0.5 and 0.75.
pub fn threshold_pr_curve_svg(points: &[PrPoint], title: &str) -> Result<String, PlotError> {
    svg(PR_CURVE_SIZE, |root| {
        draw_pr_curve(root, points, title, &threshold_labels(points))
    })
}

/// The same plot as [`threshold_pr_curve_svg`], as a PNG image.
pub fn threshold_pr_curve_png(points: &[PrPoint], title: &str) -> Result<Vec<u8>, PlotError> {
    png(PR_CURVE_SIZE, |root| {
        draw_pr_curve(root, points, title, &threshold_labels(points))
    })
}

/// For 0.25, 0.5 and 0.75, the point whose threshold is nearest (within 0.1), unless a
/// labelled point is already near it.
fn threshold_labels(points: &[PrPoint]) -> Vec<(PrPoint, String)> {
    let mut out: Vec<(PrPoint, String)> = Vec::new();
    for q in [0.25, 0.5, 0.75] {
        let best = points
            .iter()
            .filter(|p| (p.alpha - q).abs() <= 0.1)
            .min_by(|a, b| (a.alpha - q).abs().total_cmp(&(b.alpha - q).abs()));
        if let Some(p) = best {
            let near = out.iter().any(|(o, _)| {
                (o.recall - p.recall).abs() < 0.06 && (o.precision - p.precision).abs() < 0.04
            });
            if !near {
                out.push((*p, format!("t {:.2}", p.alpha)));
            }
        }
    }
    out
}

/// The α values labelled on the curve: every 0.25, unless a labelled point is already near.
fn alpha_labels(points: &[PrPoint]) -> Vec<(PrPoint, String)> {
    let mut out: Vec<(PrPoint, String)> = Vec::new();
    for p in points {
        let quarter = (p.alpha * 4.0 - (p.alpha * 4.0).round()).abs() < 1e-6;
        let near = out.iter().any(|(q, _)| {
            (q.recall - p.recall).abs() < 0.06 && (q.precision - p.precision).abs() < 0.04
        });
        if quarter && !near {
            out.push((*p, format!("α {:.2}", p.alpha)));
        }
    }
    out
}

fn draw_pr_curve<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    points: &[PrPoint],
    title: &str,
    labels: &[(PrPoint, String)],
) -> Result<(), PlotError> {
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 16))
        .margin(14)
        .x_label_area_size(42)
        .y_label_area_size(52)
        .build_cartesian_2d(-0.02..1.02f64, -0.02..1.02f64)?;
    chart
        .configure_mesh()
        .x_desc("deploy recall")
        .y_desc("deploy precision")
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&|v| format!("{v:.1}"))
        .y_label_formatter(&|v| format!("{v:.1}"))
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .light_line_style(RGBColor(0xee, 0xf0, 0xf3))
        .max_light_lines(2)
        .draw()?;
    let at = |p: &PrPoint| (p.recall, p.precision);
    chart.draw_series(LineSeries::new(
        points.iter().map(at),
        PR_BLUE.stroke_width(2),
    ))?;
    chart.draw_series(
        points
            .iter()
            .map(|p| Circle::new(at(p), 3, PR_BLUE.filled())),
    )?;
    // Labels above right of their point, or below left of it near the right edge (off
    // the curve either way: precision falls as recall grows).
    chart.draw_series(labels.iter().map(|(p, label)| {
        let (pos, offset) = if p.recall > 0.8 {
            (Pos::new(HPos::Right, VPos::Top), (-6, 6))
        } else {
            (Pos::new(HPos::Left, VPos::Bottom), (6, -4))
        };
        let font = ("sans-serif", 12).into_font().color(&BLACK).pos(pos);
        EmptyElement::at(at(p)) + Text::new(label.clone(), offset, font)
    }))?;
    root.present()?;
    Ok(())
}

const DEPLOY: RGBColor = RGBColor(0x16, 0x80, 0x3c);
const NO_DEPLOY: RGBColor = RGBColor(0xb4, 0x23, 0x18);
const COVERAGE: RGBColor = RGBColor(0xd9, 0x48, 0x0f);
const PAPER: RGBColor = RGBColor(0xf4, 0xf8, 0xfb);

/// The report's track plot's size in pixels.
pub const TRACK_SIZE: (u32, u32) = (640, 320);
/// The report's coverage plot's size in pixels.
pub const COVERAGE_SIZE: (u32, u32) = (640, 200);

const MARGIN: u32 = 12;

fn integer_label(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        String::new()
    }
}

/// The frame sets' x range along the track (by order).
fn along_track(n: usize) -> std::ops::Range<f64> {
    -0.5..(n.max(1) as f64 - 0.5)
}

/// A set's colour on the track: what was dropped (the overlay bands' colour of its drop
/// state: dropped, late, held, spacing, ...), or for a record without actuation its
/// decision's.
fn colour(r: &DecisionRecord) -> RGBColor {
    match rgs_overlay::sides::track_state(r) {
        Some(s) => {
            let [red, g, b] = s.palette().bg;
            RGBColor(red, g, b)
        }
        None if r.decision.deploy => DEPLOY,
        None => NO_DEPLOY,
    }
}

/// A set's point: filled in its colour, ringed in black (a white `spacing` point shows on
/// the paper), larger when a device was dropped.
fn point<C>(at: C, r: &DecisionRecord) -> impl Iterator<Item = Circle<C, i32>>
where
    C: Copy,
{
    let size = if r.actuation.iter().any(|a| a.triggered) {
        7
    } else {
        5
    };
    [
        Circle::new(at, size, colour(r).filled()),
        Circle::new(at, size, BLACK.stroke_width(1)),
    ]
    .into_iter()
}

/// The track plot (the paper's Fig. 5), coloured by what was dropped: on longitude and
/// latitude (equirectangular, metres equal both ways) when every record has GPS, else the
/// frame sets in along-track order.
pub fn track_svg(records: &[DecisionRecord]) -> Result<String, PlotError> {
    svg(TRACK_SIZE, |root| {
        root.fill(&PAPER)?;
        let gps: Vec<_> = records
            .iter()
            .filter_map(|r| r.gps.map(|g| (r, g)))
            .collect();
        if !gps.is_empty() && gps.len() == records.len() {
            let (x_area, y_area) = (46, 100);
            let (mut la0, mut la1, mut lo0, mut lo1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
            for (_, g) in &gps {
                la0 = la0.min(g.lat);
                la1 = la1.max(g.lat);
                lo0 = lo0.min(g.lon);
                lo1 = lo1.max(g.lon);
            }
            // Longitude shrinks with cos(latitude); one scale (pixels per degree of
            // latitude) both ways, the track centred, 8 % spare around it.
            let k = ((la0 + la1) / 2.0).to_radians().cos().max(1e-6);
            let pw = f64::from(TRACK_SIZE.0 - 2 * MARGIN - y_area);
            let ph = f64::from(TRACK_SIZE.1 - 2 * MARGIN - x_area);
            let span = |d: f64| d.max(1e-5);
            let s = 0.92 * (pw / span((lo1 - lo0) * k)).min(ph / span(la1 - la0));
            let (mlo, mla) = ((lo0 + lo1) / 2.0, (la0 + la1) / 2.0);
            let (hx, hy) = (pw / 2.0 / s / k, ph / 2.0 / s);
            let mut chart = ChartBuilder::on(&root)
                .margin(MARGIN)
                .x_label_area_size(x_area)
                .y_label_area_size(y_area)
                .build_cartesian_2d(mlo - hx..mlo + hx, mla - hy..mla + hy)?;
            chart
                .configure_mesh()
                .x_desc("longitude (°)")
                .y_desc("latitude (°)")
                .x_labels(5)
                .y_labels(5)
                .x_label_formatter(&|v| format!("{v:.5}"))
                .y_label_formatter(&|v| format!("{v:.5}"))
                .label_style(("sans-serif", 13))
                .axis_desc_style(("sans-serif", 14))
                .max_light_lines(2)
                .light_line_style(WHITE)
                .draw()?;
            chart.draw_series(gps.iter().flat_map(|(r, g)| point((g.lon, g.lat), r)))?;
        } else {
            let mut chart = ChartBuilder::on(&root)
                .margin(MARGIN)
                .x_label_area_size(46)
                .y_label_area_size(MARGIN)
                .build_cartesian_2d(along_track(records.len()), -1.0..1.0f64)?;
            chart
                .configure_mesh()
                .disable_y_mesh()
                .disable_y_axis()
                .x_desc("frame set (along-track order, no GPS)")
                .x_label_formatter(&integer_label)
                .label_style(("sans-serif", 13))
                .axis_desc_style(("sans-serif", 14))
                .max_light_lines(2)
                .light_line_style(WHITE)
                .draw()?;
            chart.draw_series(
                records
                    .iter()
                    .enumerate()
                    .flat_map(|(i, r)| point((i as f64, 0.0), r)),
            )?;
        }
        root.present()?;
        Ok(())
    })
}

/// A value along the track: one point per frame set that has it (`value`), in order, on a
/// y axis over `y` labelled `y_desc` with `y_label`.
fn along_track_svg(
    records: &[DecisionRecord],
    y: std::ops::Range<f64>,
    y_desc: &str,
    y_label: &dyn Fn(&f64) -> String,
    value: impl Fn(&DecisionRecord) -> Option<f64>,
) -> Result<String, PlotError> {
    svg(COVERAGE_SIZE, |root| {
        root.fill(&PAPER)?;
        let mut chart = ChartBuilder::on(&root)
            .margin(MARGIN)
            .x_label_area_size(46)
            .y_label_area_size(66)
            .build_cartesian_2d(along_track(records.len()), y)?;
        chart
            .configure_mesh()
            .x_desc("frame set (along-track order)")
            .y_desc(y_desc)
            .y_labels(5)
            .x_label_formatter(&integer_label)
            .y_label_formatter(y_label)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .max_light_lines(2)
            .light_line_style(WHITE)
            .draw()?;
        chart.draw_series(LineSeries::new(
            records
                .iter()
                .enumerate()
                .filter_map(|(i, r)| value(r).map(|v| (i as f64, v))),
            COVERAGE.stroke_width(2),
        ))?;
        root.present()?;
        Ok(())
    })
}

/// Coral coverage along the track: one point per frame set that has it, in order.
pub fn coverage_svg(records: &[DecisionRecord]) -> Result<String, PlotError> {
    along_track_svg(
        records,
        0.0..1.0,
        "coral coverage",
        &|v| format!("{:.0} %", v * 100.0),
        |r| r.coverage.map(|c| c.clamp(0.0, 1.0)),
    )
}

/// Water depth along the track (the echo sounder's, metres, deeper lower): one point per
/// frame set that has it, in order.
pub fn depth_svg(records: &[DecisionRecord]) -> Result<String, PlotError> {
    let deepest = records
        .iter()
        .filter_map(|r| r.depth.map(|d| d.depth_m))
        .fold(1.0f64, f64::max)
        * 1.1;
    along_track_svg(
        records,
        -deepest..0.0,
        "depth",
        &|v| format!("{:.1} m", -v),
        |r| r.depth.map(|d| -d.depth_m),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep() -> Vec<PrPoint> {
        (0..=20)
            .map(|k| {
                let alpha = f64::from(k) * 0.05;
                PrPoint {
                    alpha,
                    precision: 0.5 + alpha / 2.0,
                    recall: 1.0 - alpha * alpha,
                }
            })
            .collect()
    }

    fn count_elements(doc: &roxmltree::Document<'_>, name: &str) -> usize {
        doc.descendants()
            .filter(|n| n.tag_name().name() == name)
            .count()
    }

    #[test]
    fn pr_curve_svg_is_xml_with_the_series() {
        let svg = pr_curve_svg(&sweep(), "reef <A&B>: deploy PR over alpha").expect("svg");
        let doc = roxmltree::Document::parse(&svg).expect("the SVG parses as XML");
        let root = doc.root_element();
        assert_eq!(root.tag_name().name(), "svg");
        assert_eq!(root.attribute("width"), Some("480"));
        assert_eq!(root.attribute("height"), Some("400"));
        // The curve, a point per α, and the title (escaped by the SVG backend).
        assert!(
            doc.descendants().any(|n| n.tag_name().name() == "polyline"
                && n.attribute("stroke") == Some("#1F6FEB")
                && n.attribute("points")
                    .is_some_and(|p| p.split_whitespace().count() == 21)),
            "{svg}"
        );
        assert_eq!(count_elements(&doc, "circle"), 21);
        let texts: Vec<String> = doc
            .descendants()
            .filter(|n| n.tag_name().name() == "text")
            .filter_map(|n| n.text().map(|t| t.trim().to_string()))
            .collect();
        for want in [
            "reef <A&B>: deploy PR over alpha",
            "deploy recall",
            "deploy precision",
            "α 0.00",
        ] {
            assert!(texts.iter().any(|t| t == want), "{want:?} not in {texts:?}");
        }
    }

    #[test]
    fn the_threshold_pr_curve_labels_thresholds_not_alphas() {
        let points: Vec<PrPoint> = [0.93, 0.71, 0.52, 0.49, 0.24, 0.05]
            .iter()
            .enumerate()
            .map(|(k, &t)| PrPoint {
                alpha: t,
                precision: 1.0 - k as f64 * 0.1,
                recall: k as f64 * 0.2,
            })
            .collect();
        let svg = threshold_pr_curve_svg(&points, "reef: deploy PR over the score threshold")
            .expect("svg");
        let doc = roxmltree::Document::parse(&svg).expect("xml");
        assert_eq!(count_elements(&doc, "circle"), points.len());
        let texts: Vec<&str> = doc
            .descendants()
            .filter(|n| n.tag_name().name() == "text")
            .filter_map(|n| n.text().map(str::trim))
            .collect();
        for want in ["t 0.24", "t 0.49", "t 0.71"] {
            assert!(texts.contains(&want), "{want:?} not in {texts:?}");
        }
        assert!(!texts.iter().any(|t| t.starts_with('α')), "{texts:?}");
        let png = threshold_pr_curve_png(&points, "reef").expect("png");
        assert!(image::load_from_memory(&png).is_ok());
    }

    #[test]
    fn an_empty_sweep_still_draws_the_axes() {
        let svg = pr_curve_svg(&[], "no sweep").expect("svg");
        let doc = roxmltree::Document::parse(&svg).expect("xml");
        assert_eq!(count_elements(&doc, "circle"), 0);
        assert!(svg.contains("deploy recall"));
        let png = pr_curve_png(&[], "no sweep").expect("png");
        assert!(image::load_from_memory(&png).is_ok());
    }

    #[test]
    fn pr_curve_png_decodes_with_the_curve_drawn() {
        let png = pr_curve_png(&sweep(), "reef: deploy PR over alpha").expect("png");
        let img = image::load_from_memory_with_format(&png, image::ImageFormat::Png)
            .expect("the PNG decodes")
            .to_rgb8();
        assert_eq!(img.dimensions(), PR_CURVE_SIZE);
        let background = img.pixels().filter(|p| p.0 == [255, 255, 255]).count();
        let ink = img.pixels().count() - background;
        assert!(
            background > ink,
            "mostly white: {background} white, {ink} not"
        );
        // The curve's blue, and dark text (the title, axes and labels, drawn with the bundled font).
        let blue = img
            .pixels()
            .filter(|p| p.0[2] > 200 && p.0[0] < 80 && p.0[1] < 150)
            .count();
        assert!(blue > 200, "{blue} blue pixels");
        let dark = img.pixels().filter(|p| p.0.iter().all(|&c| c < 90)).count();
        assert!(dark > 500, "{dark} dark pixels");
        // Text sits in the title band (no system font needed).
        let title_ink = (0..PR_CURVE_SIZE.0)
            .flat_map(|x| (0..28).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0 != [255, 255, 255])
            .count();
        assert!(title_ink > 100, "{title_ink} pixels of title");
    }
}

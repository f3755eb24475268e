//! The band across the top of an overlay: the camera's side's decision, what became of that
//! side's drop in a box of its own colours (in type as large as the decision), and the
//! camera's own deploy patches.

use crate::sides::{CameraView, camera};
use crate::state::{DEPLOY_BG, DropState, NO_DEPLOY_BG};
use image::{Rgb, RgbImage};
use rgs_log::DecisionRecord;

/// What the band says.
#[derive(Debug, Clone, PartialEq)]
pub struct Banner {
    /// The decision: `#12 port: DEPLOY 0.71`.
    pub decision: String,
    /// The decision where the band is too narrow for it: `port: DEPLOY`.
    pub short: String,
    /// The decision was deploy (the band's colour: green, else red).
    pub deploy: bool,
    /// What became of the drop, drawn in its own colours; `None` while not known.
    pub state: Option<DropState>,
    /// The rest, cut to fit: the camera's own deploy patches, the reason (unified fusion),
    /// the lateness.
    pub detail: String,
}

impl Banner {
    /// The band of `camera`'s overlay for a record: with per-side fusion its side's own
    /// decision, score and dispenser outcome; with unified fusion the boat's decision,
    /// outcome and reason; both with the camera's own deploy patches (not the set's).
    pub fn for_camera(rec: &DecisionRecord, camera_id: &str) -> Banner {
        let cv: CameraView = camera(rec, camera_id);
        let d = &rec.decision;
        let fail_safe = d.fail_safe || rec.fail_safe_cause.is_some();
        let v = &cv.view;
        let word = match (fail_safe, v.deploy) {
            (true, false) => "FAIL-SAFE: NO DEPLOY",
            (_, true) => "DEPLOY",
            (false, false) => "NO DEPLOY",
        };
        let who = match &cv.side {
            Some(s) if cv.per_side && s != camera_id => format!("{camera_id} ({s})"),
            _ => camera_id.to_string(),
        };
        let decision = format!("#{} {who}: {word} {:.2}", rec.seq, v.score);
        let short = format!("{camera_id}: {word}");
        let mut detail = Vec::new();
        if let Some(k) = cv.deploy_patches {
            detail.push(format!("{k} of {} deploy patches", cv.patches));
        }
        if !cv.per_side && !d.reason.is_empty() {
            detail.push(d.reason.clone());
        }
        if let Some(ms) = rec.late_by_ms {
            detail.push(format!("late by {ms:.0} ms"));
        }
        Banner {
            decision,
            short,
            deploy: v.deploy,
            state: v.state_or_decided(),
            detail: detail.join(" · "),
        }
    }

    /// The outcome as the band writes it: `DROPPED`, `HELD (CREW PAUSE)`, ...
    pub fn state_text(&self) -> Option<String> {
        self.state.as_ref().map(|s| s.label().to_uppercase())
    }

    /// The band's text in one line: `#12 port: DEPLOY 0.71 | DROPPED | 3 of 28 deploy
    /// patches`.
    pub fn text(&self) -> String {
        let mut parts = vec![self.decision.clone()];
        parts.extend(self.state_text());
        if !self.detail.is_empty() {
            parts.push(self.detail.clone());
        }
        parts.join(" | ")
    }
}

/// Printable text only.
fn clean(text: &str) -> String {
    text.chars().filter(|c| !c.is_control()).collect()
}

/// The band's height on an overlay `w` x `h`: 36 px on a 960 px wide one.
pub fn band_height(w: u32, h: u32) -> u32 {
    band_size(w, h).0
}

/// The band's height for an image `w` wide, and its text size: 24 px text in a 36 px band on
/// a 960 px overlay.
pub(crate) fn band_size(w: u32, h: u32) -> (u32, f32) {
    let px = (w as f32 / 40.0).clamp(12.0, 64.0);
    (((px * 1.5) as u32).min(h), px)
}

/// Draws the band across the top of `img`: white on green (deploy) or red, the outcome in a
/// box of its colours, the detail after it. Where it does not all fit, the detail is cut
/// first (with an ellipsis), then the decision written short, then the outcome without its
/// why (`HELD`), and only then the short decision cut: the outcome is always whole.
pub(crate) fn draw(img: &mut RgbImage, b: &Banner) {
    use ab_glyph::{FontRef, PxScale};
    use imageproc::drawing::{draw_text_mut, text_size};
    let (w, h) = img.dimensions();
    let (band, px) = band_size(w, h);
    let bg = if b.deploy { DEPLOY_BG } else { NO_DEPLOY_BG };
    fill(img, 0, 0, w, band, bg);
    let Ok(font) = FontRef::try_from_slice(crate::FONT) else {
        return;
    };
    let scale = PxScale::from(px);
    let margin = (px / 4.0) as u32;
    let width = |s: &str| text_size(scale, &font, s).0;
    let fit = |s: &str, room: u32| -> String {
        let mut shown = clean(s);
        if width(&shown) > room {
            while !shown.is_empty() && width(&format!("{shown}…")) > room {
                shown.pop();
            }
            shown.push('…');
        }
        shown
    };
    let y = ((band as f32 - px) / 2.0).max(0.0) as i32;
    let pad = margin * 2;
    let boxed = |s: &Option<String>| s.as_deref().map(|s| width(s) + 2 * pad).unwrap_or(0);
    let room = w.saturating_sub(2 * margin);
    let long_state = b.state_text().map(|s| clean(&s));
    let short_state = b.state.as_ref().map(|s| clean(&s.word().to_uppercase()));
    let (decision, state) = [
        (&b.decision, &long_state),
        (&b.short, &long_state),
        (&b.short, &short_state),
    ]
    .into_iter()
    .find(|(d, s)| width(&clean(d)) + boxed(s) + pad <= room)
    .map(|(d, s)| (clean(d), s.clone()))
    .unwrap_or_else(|| {
        let s = short_state.clone();
        (fit(&b.short, room.saturating_sub(boxed(&s) + pad)), s)
    });
    let state_w = boxed(&state);
    let white = Rgb([255, 255, 255]);
    draw_text_mut(img, white, margin as i32, y, scale, &font, &decision);
    let mut x = margin + width(&decision) + pad;
    if let (Some(text), Some(s)) = (state, &b.state) {
        let p = s.palette();
        let x1 = (x + state_w).min(w);
        fill(img, x, 0, x1, band, p.bg);
        // A thick black border on a light box; a thin white one on the others, so that a
        // box of the band's own colour (dropped on deploy green) still shows as a box.
        let (t, edge) = if p.border {
            ((band / 8).max(2), [0, 0, 0])
        } else {
            ((band / 18).max(1), [255, 255, 255])
        };
        fill(img, x, 0, x1, t, edge);
        fill(img, x, band.saturating_sub(t), x1, band, edge);
        fill(img, x, 0, (x + t).min(x1), band, edge);
        fill(img, x1.saturating_sub(t), 0, x1, band, edge);
        draw_text_mut(img, Rgb(p.fg), (x + pad) as i32, y, scale, &font, &text);
        x = x1 + pad;
    }
    if !b.detail.is_empty() && x + margin < w {
        let detail = fit(&b.detail, w - margin - x);
        draw_text_mut(img, white, x as i32, y, scale, &font, &detail);
    }
}

fn fill(img: &mut RgbImage, x0: u32, y0: u32, x1: u32, y1: u32, c: [u8; 3]) {
    let (w, h) = img.dimensions();
    for y in y0..y1.min(h) {
        for x in x0..x1.min(w) {
            img.put_pixel(x, y, Rgb(c));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Columns of the band with pixels of colour `c` (within 40 per channel).
    fn columns_of(img: &RgbImage, band: u32, c: [u8; 3]) -> Vec<u32> {
        (0..img.width())
            .filter(|&x| {
                (0..band).any(|y| {
                    let p = img.get_pixel(x, y).0;
                    p.iter().zip(c).all(|(a, b)| a.abs_diff(b) < 40)
                })
            })
            .collect()
    }

    fn banner(state: Option<DropState>, detail: &str) -> Banner {
        Banner {
            decision: "#12 port: DEPLOY 0.71".into(),
            short: "port: DEPLOY".into(),
            deploy: true,
            state,
            detail: detail.into(),
        }
    }

    #[test]
    fn the_band_is_readable_on_a_960_px_overlay_and_long_text_is_cut() {
        let mut img = RgbImage::new(960, 540);
        draw(&mut img, &banner(None, ""));
        // 24 px text in a 36 px band: a green band with white glyphs in it.
        assert_eq!(img.get_pixel(959, 35).0, DEPLOY_BG);
        let cols = columns_of(&img, 36, [255, 255, 255]);
        assert!(cols.len() > 150, "{} text columns", cols.len());
        assert!(*cols.last().unwrap() < 480, "short text stays short");
        let rows = (0..36)
            .filter(|&y| (0..960).any(|x| img.get_pixel(x, y).0.iter().all(|&v| v > 200)))
            .count();
        assert!(rows >= 16, "{rows} rows of text");
        let mut long = RgbImage::new(960, 540);
        draw(
            &mut long,
            &banner(
                Some(DropState::Late),
                &"the detail goes on and on ".repeat(20),
            ),
        );
        let cols = columns_of(&long, 36, [255, 255, 255]);
        assert!(*cols.last().unwrap() < 960 - 4, "cut inside the overlay");
        assert!(*cols.last().unwrap() > 800, "but it uses the width");
    }

    #[test]
    fn the_outcome_has_its_own_box_in_type_as_large_as_the_decision() {
        for state in [DropState::Late, DropState::Held("crew pause")] {
            let mut img = RgbImage::new(960, 540);
            // Capitals both sides, to compare like with like.
            let b = Banner {
                decision: "PORT: DEPLOY".into(),
                ..banner(Some(state.clone()), "3 of 28 deploy patches")
            };
            draw(&mut img, &b);
            let p = state.palette();
            let boxed = columns_of(&img, 36, p.bg);
            assert!(boxed.len() > 60, "{state:?}: {} columns", boxed.len());
            // Its text, in its own colour, is as tall as the decision's.
            let tall = |c: [u8; 3], xs: std::ops::Range<u32>| {
                (0..36)
                    .filter(|&y| {
                        xs.clone().any(|x| {
                            let q = img.get_pixel(x, y).0;
                            q.iter().zip(c).all(|(a, b)| a.abs_diff(b) < 40)
                        })
                    })
                    .count()
            };
            let (b0, b1) = (boxed[0], *boxed.last().unwrap());
            let decision_rows = tall([255, 255, 255], 0..b0 - 4);
            let state_rows = tall(p.fg, b0 + 4..b1 - 4);
            assert!(
                state_rows + 1 >= decision_rows && decision_rows >= 14,
                "{state:?}: {state_rows} vs {decision_rows}"
            );
        }
        // Spacing: black on white, with a thick black border.
        let mut img = RgbImage::new(960, 540);
        draw(&mut img, &banner(Some(DropState::Spacing), ""));
        let white = columns_of(&img, 36, [255, 255, 255]);
        let x = white[white.len() / 2 + white.len() / 4];
        assert_eq!(img.get_pixel(x, 1).0, [0, 0, 0], "border at the top");
    }

    #[test]
    fn a_long_decision_gives_way_to_the_outcome() {
        let mut img = RgbImage::new(320, 200);
        let b = Banner {
            decision: "#123456 a-camera-with-a-long-name (starboard): DEPLOY 0.71".into(),
            short: "a-camera-with-a-long-name: DEPLOY".into(),
            ..banner(Some(DropState::Held("crew pause")), "")
        };
        draw(&mut img, &b);
        let blue = columns_of(&img, band_size(320, 200).0, [13, 43, 143]);
        assert!(!blue.is_empty() && *blue.last().unwrap() < 320);
        // 224 px (a small frame): the short decision and the whole outcome, still in the
        // band's type.
        let mut small = RgbImage::new(224, 128);
        let b = banner(
            Some(DropState::Held("crew pause")),
            "2 of 28 deploy patches",
        );
        draw(&mut small, &b);
        let blue = columns_of(&small, band_size(224, 128).0, [13, 43, 143]);
        assert!(blue.len() > 30 && *blue.last().unwrap() < 224, "{blue:?}");
    }

    fn record(v: serde_json::Value) -> DecisionRecord {
        let mut base = serde_json::json!({
            "format": 1, "seq": 12, "written_at_ms": 0, "frames": [],
            "decision": { "policy": "primary", "deploy": true, "score": 0.6, "reason": "17 of 56 patches" },
            "hashes": { "profile": "", "model": "", "plugin": "" },
            "latency_ms": { "read": 0.0, "decode": 0.0, "preprocess": 0.0, "inference": 0.0,
                            "decide": 0.0, "actuate": 0.0, "record": 0.0, "total": 1.0 },
            "analysis": { "level": "patch", "classes": ["no_deploy", "coral", "deploy"], "cameras": [
                { "id": "port", "side": "port", "rows": 1, "cols": 4, "probs": [] },
                { "id": "starboard", "side": "starboard", "rows": 1, "cols": 4, "probs": [] } ] },
            "patch_classes": { "port": "2212", "starboard": "0100" },
        });
        for (k, x) in v.as_object().expect("object") {
            base[k] = x.clone();
        }
        serde_json::from_value(base).expect("record")
    }

    #[test]
    fn each_camera_s_band_says_its_own_side_and_patches() {
        let mut r = record(serde_json::json!({
            "late_by_ms": 41.6,
            "actuation": [
                { "dispenser": "port", "triggered": false, "outcome": "late", "inventory_left": 3 },
                { "dispenser": "starboard", "triggered": false, "outcome": "no-deploy", "inventory_left": 3 } ],
        }));
        r.decision.per_side = vec![
            rgs_log::SideDecision {
                side: "port".into(),
                deploy: true,
                score: 0.75,
            },
            rgs_log::SideDecision {
                side: "starboard".into(),
                deploy: false,
                score: 0.0,
            },
        ];
        assert_eq!(
            Banner::for_camera(&r, "port").text(),
            "#12 port: DEPLOY 0.75 | LATE | 3 of 4 deploy patches · late by 42 ms"
        );
        assert_eq!(
            Banner::for_camera(&r, "starboard").text(),
            "#12 starboard: NO DEPLOY 0.00 | NO DROP | 0 of 4 deploy patches · late by 42 ms"
        );
        // Before its dispensers act, a deploying side's band says only the decision.
        r.actuation.clear();
        assert_eq!(Banner::for_camera(&r, "port").state, None);
        assert_eq!(
            Banner::for_camera(&r, "starboard").state,
            Some(DropState::NoDrop)
        );
        // Unified: the boat's decision, outcome and reason, the camera's own patches.
        let u = record(serde_json::json!({
            "actuation": [ { "dispenser": "boat", "triggered": false, "outcome": "paused", "inventory_left": 3 } ],
        }));
        assert_eq!(
            Banner::for_camera(&u, "starboard").text(),
            "#12 starboard: DEPLOY 0.60 | HELD (CREW PAUSE) | 0 of 4 deploy patches · 17 of 56 patches"
        );
    }
}

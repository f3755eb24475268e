//! The report's per-side parts: the dispensers table (each side's decisions and what became
//! of its drops, a late column and a row for the late frame sets), the per-frame-set rows
//! with a decision and an outcome column per dispenser and a late column, and the legend of
//! the overlay colours (patch tints, band colours, drop states).

use maud::{Markup, html};
use rgs_log::DecisionRecord;
use rgs_overlay::{DEPLOY_BG, DropState, NO_DEPLOY_BG, class_colour, hex, sides};

/// The dispensers of the records, in the order they first appear.
pub(crate) fn dispensers(records: &[DecisionRecord]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for r in records {
        for v in sides::sides(r) {
            if !names.contains(&v.dispenser) {
                names.push(v.dispenser);
            }
        }
    }
    names
}

/// The columns of the dispensers table: the drop states counted, by their [`DropState::key`].
const COUNTED: [(&str, &str); 9] = [
    ("dropped", "dropped"),
    ("scheduled", "scheduled"),
    ("late", "late"),
    ("held", "held"),
    ("spacing", "spacing"),
    ("empty", "empty"),
    ("failed", "failed"),
    ("cancelled", "cancelled"),
    ("other", "other"),
];

/// Each dispenser's side: deploy decisions and what became of them, then the late frame
/// sets (decided after the latency budget, whatever the dispensers then did).
pub(crate) fn dispensers_table(records: &[DecisionRecord]) -> Markup {
    let names = dispensers(records);
    let counts: Vec<(String, usize, Vec<usize>)> = names
        .iter()
        .map(|d| {
            let views: Vec<_> = records.iter().map(|r| sides::side(r, d)).collect();
            let decided = views.iter().filter(|v| v.deploy).count();
            let by_state = COUNTED
                .iter()
                .map(|(key, _)| {
                    views
                        .iter()
                        .filter(|v| v.state.as_ref().is_some_and(|s| s.key() == *key))
                        .count()
                })
                .collect();
            (d.clone(), decided, by_state)
        })
        .collect();
    let late_sets = records.iter().filter(|r| r.late_by_ms.is_some()).count();
    html! {
        table id="dispensers" {
            thead {
                tr {
                    th { "dispenser" } th { "deploy decided" }
                    @for (key, word) in COUNTED { th.(format!("state-{key}")) { (word) } }
                }
            }
            tbody {
                @for (name, decided, by_state) in &counts {
                    tr {
                        th scope="row" { (name) }
                        td { (decided) }
                        @for n in by_state { td { (n) } }
                    }
                }
            }
            tfoot {
                tr {
                    th scope="row" { "late frame sets" }
                    td colspan=(COUNTED.len() + 1) {
                        (late_sets) " decided after the latency budget (their drops are "
                        "counted above as late, unless `vessel.on_late: actuate`)"
                    }
                }
            }
        }
    }
}

/// A coloured swatch with its text.
fn swatch(bg: [u8; 3], fg: [u8; 3], border: bool, text: &str) -> Markup {
    let style = format!(
        "background:{};color:{};border:{}",
        hex(bg),
        hex(fg),
        if border {
            "4px solid #000"
        } else {
            "1px solid #000"
        }
    );
    html! { span.swatch style=(style) { (text) } }
}

/// What a drop state means, for the legend.
fn meaning(s: &DropState) -> &'static str {
    match s {
        DropState::Dropped => "the trigger was sent (outcome `deployed`)",
        DropState::Scheduled => "a timed drop queued, its trigger line not in the log",
        DropState::Failed => "the trigger sink refused it (`sink-failed`)",
        DropState::Late => "the decision came after the latency budget (`late`)",
        DropState::Held(_) => {
            "held: the crew's pause, a stop signal, outside `vessel.depth_m`, or the boat making no way (`paused`, `stopping`, `depth`, `stationary`)"
        }
        DropState::Spacing => "within `min_spacing_m` of the last drop (`too-close`)",
        DropState::Empty => "no device left (`empty`)",
        DropState::Cancelled => "a timed drop never sent (`cancelled`)",
        DropState::NoDrop => "the side did not decide to deploy (`no-deploy`)",
        DropState::Other(_) => "an outcome this build does not know, written as it is",
    }
}

/// The legend of the overlay colours: what each patch tint, band colour and drop state box
/// means (the track plot uses the drop states' colours too).
pub(crate) fn legend(records: &[DecisionRecord]) -> Markup {
    let classes: Vec<String> = records
        .iter()
        .find_map(|r| r.analysis.as_ref().map(|a| a.classes.clone()))
        .unwrap_or_else(|| ["no_deploy", "coral", "deploy"].map(String::from).to_vec());
    let white = [255, 255, 255];
    html! {
        div id="legend" {
            p { "Patch tints (each patch of an overlay, mixed 2 to 3 into the frame):" }
            ul {
                @for c in &classes {
                    li { (swatch(class_colour(c), [0, 0, 0], false, c)) }
                }
            }
            p { "The band across the top: the camera's side's decision (the boat's with unified fusion)," }
            ul {
                li { (swatch(DEPLOY_BG, white, false, "DEPLOY")) " the side decided to deploy" }
                li { (swatch(NO_DEPLOY_BG, white, false, "NO DEPLOY")) " it did not" }
            }
            p { "then what became of that side's drop, in a box of its own (also the colours of the track):" }
            ul {
                @for s in DropState::legend() {
                    @let p = s.palette();
                    li.(format!("state-{}", s.key())) {
                        (swatch(p.bg, p.fg, p.border, &s.word().to_uppercase())) " " (meaning(&s))
                    }
                }
            }
        }
    }
}

/// A table cell with a class: `{"t": text, "c": class}` (the script writes the text and
/// sets the class).
fn cell(text: String, class: &str) -> serde_json::Value {
    serde_json::json!({ "t": text, "c": class })
}

/// The per-frame-set rows: seq, deploy, score, coverage, late by (ms), then per dispenser
/// its side's decision and its outcome, then the reason.
pub(crate) fn rows(records: &[DecisionRecord], names: &[String]) -> Vec<serde_json::Value> {
    records
        .iter()
        .map(|r| {
            let mut row = vec![
                serde_json::json!(r.seq),
                serde_json::json!(r.decision.deploy),
                serde_json::json!(r.decision.score),
                serde_json::json!(r.coverage),
                serde_json::json!(r.late_by_ms),
            ];
            for d in names {
                let v = sides::side(r, d);
                let class = if v.deploy { "deploy" } else { "nodeploy" };
                let word = if v.deploy { "deploy" } else { "no" };
                row.push(cell(format!("{word} {:.2}", v.score), class));
                row.push(match v.state_or_decided() {
                    Some(s) => cell(s.label(), &format!("state state-{}", s.key())),
                    None => serde_json::Value::Null,
                });
            }
            row.push(serde_json::json!(r.decision.reason));
            serde_json::Value::Array(row)
        })
        .collect()
}

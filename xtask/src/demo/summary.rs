//! What the demo's run did, counted from its decision log: frame sets, deploy decisions,
//! fail-safe decisions, and per dispenser the drops and the deploy decisions it held (with
//! the outcome that held them).

use anyhow::{Context, Result};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// Coral coverage from which a frame set counts as coral-rich: half its patches coral.
const CORAL_RICH: f64 = 0.5;

/// One dispenser's part of the run.
#[derive(Debug, Default, PartialEq)]
pub struct Dispenser {
    /// The frame sets (`seq`) it dropped on (trigger sent).
    pub dropped: Vec<u64>,
    /// Deploy decisions it did not drop on, by outcome (`too-close`, `empty`, ...).
    pub held: BTreeMap<String, u64>,
    /// Devices left after the last frame set.
    pub left: Option<u64>,
}

/// The counts of a decision log.
#[derive(Debug, Default, PartialEq)]
pub struct Tally {
    /// Frame-set records.
    pub sets: u64,
    /// Records whose actuating decision was deploy.
    pub deploys: u64,
    /// Records decided by the fail-safe.
    pub fail_safe: u64,
    /// The frame sets (`seq`) of coral coverage at least [`CORAL_RICH`].
    pub coral_rich: Vec<u64>,
    /// Deploy decisions among those.
    pub coral_rich_deploys: u64,
    /// Per dispenser, by name.
    pub dispensers: BTreeMap<String, Dispenser>,
}

impl Tally {
    /// Reads the log at `path` (crew control lines are not frame sets and are skipped).
    pub fn read(path: &Path) -> Result<Tally> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let mut t = Tally::default();
        for (i, line) in text.lines().enumerate() {
            let rec: Value = serde_json::from_str(line)
                .with_context(|| format!("{} line {}: not JSON", path.display(), i + 1))?;
            t.count(&rec);
        }
        Ok(t)
    }

    fn count(&mut self, rec: &Value) {
        let Some(decision) = rec.get("decision") else {
            return;
        };
        self.sets += 1;
        let seq = rec["seq"].as_u64().unwrap_or(self.sets - 1);
        let deploy = decision["deploy"].as_bool().unwrap_or(false);
        self.deploys += u64::from(deploy);
        let fail_safe = decision["fail_safe"].as_bool().unwrap_or(false)
            || rec.get("fail_safe_cause").is_some_and(|c| !c.is_null());
        self.fail_safe += u64::from(fail_safe);
        if rec["coverage"].as_f64().is_some_and(|c| c >= CORAL_RICH) {
            self.coral_rich.push(seq);
            self.coral_rich_deploys += u64::from(deploy);
        }
        for a in rec["actuation"].as_array().into_iter().flatten() {
            let name = a["dispenser"].as_str().unwrap_or("?").to_string();
            let d = self.dispensers.entry(name).or_default();
            let outcome = a["outcome"].as_str().unwrap_or("?");
            if a["triggered"].as_bool().unwrap_or(false) {
                d.dropped.push(seq);
            } else if outcome != "no-deploy" {
                *d.held.entry(outcome.to_string()).or_default() += 1;
            }
            d.left = a["inventory_left"].as_u64().or(d.left);
        }
    }

    /// The lines the demo ends with; `log` is the log's path as the reader should see it.
    pub fn lines(&self, log: &str) -> Vec<String> {
        let mut out = vec![
            format!("what happened ({log}):"),
            format!(
                "  {} frame sets decided: {} deploy, {} no deploy, {} fail-safe",
                self.sets,
                self.deploys,
                self.sets - self.deploys,
                self.fail_safe
            ),
        ];
        for (name, d) in &self.dispensers {
            let held: u64 = d.held.values().sum();
            let why = d
                .held
                .iter()
                .map(|(outcome, n)| format!("{n} {outcome}: {}", explain(outcome)))
                .collect::<Vec<_>>()
                .join("; ");
            let left = d.left.map(|l| format!(", {l} left")).unwrap_or_default();
            let dropped = match d.dropped.len() {
                0 => "none dropped".to_string(),
                n => format!("{n} dropped (frame sets {})", ranges(&d.dropped)),
            };
            out.push(if held == 0 {
                format!("  dispenser {name}: {dropped}, none held{left}")
            } else {
                format!("  dispenser {name}: {dropped}, {held} deploy decisions held ({why}){left}")
            });
        }
        let rich = match self.coral_rich.len() {
            0 => "none".to_string(),
            n => format!("{n} ({})", ranges(&self.coral_rich)),
        };
        out.push(format!(
            "  coral-rich frame sets (at least {:.0} % of the patches coral): {rich}, deploy decided on {} of them",
            CORAL_RICH * 100.0,
            self.coral_rich_deploys
        ));
        out
    }
}

/// Sorted frame-set numbers as ranges: `0, 5, 7-9`.
fn ranges(seqs: &[u64]) -> String {
    let mut parts: Vec<(u64, u64)> = Vec::new();
    for &s in seqs {
        match parts.last_mut() {
            Some((_, hi)) if *hi + 1 == s => *hi = s,
            _ => parts.push((s, s)),
        }
    }
    parts
        .iter()
        .map(|&(lo, hi)| {
            if lo == hi {
                lo.to_string()
            } else {
                format!("{lo}-{hi}")
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// What an actuation outcome that held a deploy decision means.
fn explain(outcome: &str) -> &'static str {
    match outcome {
        "too-close" => "the last drop is closer than dispenser.min_spacing_m",
        "empty" => "no device left",
        "late" => "decided after the latency budget",
        "paused" => "the crew held the drops",
        "stopping" => "a stop signal came",
        "sink-failed" => "the trigger could not be sent",
        _ => "see docs/decision-log.md",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(seq: u64, deploy: bool, coverage: f64, act: &[(&str, bool, &str, u64)]) -> Value {
        let actuation: Vec<Value> = act
            .iter()
            .map(|(d, t, o, l)| {
                serde_json::json!({"dispenser": d, "triggered": t, "outcome": o, "inventory_left": l})
            })
            .collect();
        serde_json::json!({
            "seq": seq,
            "decision": {"deploy": deploy, "fail_safe": false},
            "coverage": coverage,
            "actuation": actuation,
        })
    }

    #[test]
    fn counts_drops_holds_and_coral_rich_sets() {
        let mut t = Tally::default();
        t.count(&rec(0, true, 0.1, &[("boat", true, "deployed", 9)]));
        t.count(&rec(1, true, 0.2, &[("boat", false, "too-close", 9)]));
        t.count(&rec(2, false, 0.8, &[("boat", false, "no-deploy", 9)]));
        t.count(&serde_json::json!({"format": 1, "control": "pause"}));
        t.count(&rec(3, true, 0.6, &[("boat", true, "deployed", 8)]));
        assert_eq!((t.sets, t.deploys, t.fail_safe), (4, 3, 0));
        assert_eq!(
            (t.coral_rich.as_slice(), t.coral_rich_deploys),
            (&[2, 3][..], 1)
        );
        let boat = &t.dispensers["boat"];
        assert_eq!((boat.dropped.as_slice(), boat.left), (&[0, 3][..], Some(8)));
        assert_eq!(boat.held, BTreeMap::from([("too-close".to_string(), 1)]));
        let lines = t.lines("out/demo/decisions.jsonl").join("\n");
        assert!(
            lines.contains("4 frame sets decided: 3 deploy, 1 no deploy, 0 fail-safe"),
            "{lines}"
        );
        assert!(
            lines.contains(
                "dispenser boat: 2 dropped (frame sets 0, 3), 1 deploy decisions held (1 too-close:"
            ),
            "{lines}"
        );
        assert!(lines.contains("coral-rich frame sets (at least 50 % of the patches coral): 2 (2-3), deploy decided on 1 of them"), "{lines}");
    }

    #[test]
    fn ranges_join_consecutive_frame_sets() {
        assert_eq!(ranges(&[]), "");
        assert_eq!(ranges(&[0, 5, 7, 8, 9, 12]), "0, 5, 7-9, 12");
    }
}

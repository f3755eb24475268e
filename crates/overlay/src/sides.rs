//! Each side's own truth, from a decision record: what each dispenser's side decided (with
//! per-side fusion, `decision.per_side`; else the boat's decision) and what became of its
//! drop (`actuation[]`), and for a camera its side's and its own deploy patches. Every view
//! (overlays, the live console, the report, the tracks) reads a record through these.

use crate::state::DropState;
use rgs_log::DecisionRecord;

/// One dispenser on one frame set: its side's decision and what became of it.
#[derive(Debug, Clone, PartialEq)]
pub struct SideView {
    /// The dispenser: `boat` (unified fusion), `port`, `starboard`.
    pub dispenser: String,
    /// Its side decided to deploy.
    pub deploy: bool,
    /// Its side's score.
    pub score: f32,
    /// What became of the drop, when the record says (`None` before actuation, or in a log
    /// without it).
    pub state: Option<DropState>,
    /// The outcome as written in the record.
    pub outcome: Option<String>,
}

impl SideView {
    /// The state, or what the decision alone says: a side that did not decide to deploy
    /// never drops (`no drop`); one that did is `None` until its outcome is known.
    pub fn state_or_decided(&self) -> Option<DropState> {
        self.state
            .clone()
            .or_else(|| (!self.deploy).then_some(DropState::NoDrop))
    }
}

/// The dispensers of a record, in the record's order: one per `actuation[]` entry, else one
/// per `decision.per_side` entry, else the boat.
pub fn sides(rec: &DecisionRecord) -> Vec<SideView> {
    let mut names: Vec<String> = rec.actuation.iter().map(|a| a.dispenser.clone()).collect();
    if names.is_empty() {
        names = rec
            .decision
            .per_side
            .iter()
            .map(|s| s.side.clone())
            .collect();
    }
    if names.is_empty() {
        names.push("boat".to_string());
    }
    names.iter().map(|n| side(rec, n)).collect()
}

/// One dispenser's view: the side's own decision when the policy gave one per side, else the
/// boat's.
pub fn side(rec: &DecisionRecord, dispenser: &str) -> SideView {
    let d = &rec.decision;
    let (deploy, score) = d
        .per_side
        .iter()
        .find(|s| s.side == dispenser)
        .map(|s| (s.deploy, s.score))
        .unwrap_or((d.deploy, d.score));
    let a = rec.actuation.iter().find(|a| a.dispenser == dispenser);
    SideView {
        dispenser: dispenser.to_string(),
        deploy,
        score,
        state: a.map(|a| DropState::from_outcome(&a.outcome)),
        outcome: a.map(|a| a.outcome.clone()),
    }
}

/// A camera on one frame set: its side's view and its own patches.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraView {
    /// The camera's side (`port`, `starboard`, `centre`), when the analysis names it.
    pub side: Option<String>,
    /// The dispenser that acts on this camera: its side's with per-side fusion, else the
    /// boat's.
    pub view: SideView,
    /// This camera's patches classified `deploy`, when its classes are known.
    pub deploy_patches: Option<usize>,
    /// This camera's patches.
    pub patches: usize,
    /// Per-side fusion: the view is this camera's side's own, not the boat's.
    pub per_side: bool,
}

/// The view of one camera: its side's decision and dispenser with per-side fusion (a
/// dispenser named as the camera's side), else the boat's.
pub fn camera(rec: &DecisionRecord, camera: &str) -> CameraView {
    let analysis = rec.analysis.as_ref();
    let own_side = analysis
        .and_then(|a| a.cameras.iter().find(|c| c.id == camera))
        .map(|c| c.side.as_str().to_string());
    let all = sides(rec);
    let own = own_side
        .as_deref()
        .and_then(|s| all.iter().find(|v| v.dispenser == s));
    let per_side = own.is_some()
        && rec
            .decision
            .per_side
            .iter()
            .any(|p| Some(p.side.as_str()) == own_side.as_deref());
    let view = own
        .or_else(|| all.iter().find(|v| v.dispenser == "boat"))
        .or(all.first())
        .cloned()
        .unwrap_or_else(|| side(rec, "boat"));
    let digits = rec.patch_classes.get(camera);
    let deploy_index = analysis
        .and_then(|a| a.classes.iter().position(|c| c == "deploy"))
        .and_then(|i| char::from_digit(i as u32, 36));
    CameraView {
        side: own_side,
        view,
        deploy_patches: deploy_index
            .zip(digits)
            .map(|(k, d)| d.chars().filter(|c| *c == k).count()),
        patches: digits.map(|d| d.chars().count()).unwrap_or(0),
        per_side,
    }
}

/// A frame set's state on a track: the most telling of its dispensers' states (a drop on
/// either side is a drop), or, for a record without actuation, what its decision says
/// (`None` for a deploy decision whose outcome is unknown).
pub fn track_state(rec: &DecisionRecord) -> Option<DropState> {
    sides(rec)
        .iter()
        .filter_map(SideView::state_or_decided)
        .min_by_key(DropState::rank)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(v: serde_json::Value) -> DecisionRecord {
        let mut base = serde_json::json!({
            "format": 1, "seq": 3, "written_at_ms": 0, "frames": [],
            "decision": { "policy": "primary", "deploy": true, "score": 0.6, "reason": "17 of 56 patches" },
            "hashes": { "profile": "", "model": "", "plugin": "" },
            "latency_ms": { "read": 0.0, "decode": 0.0, "preprocess": 0.0, "inference": 0.0,
                            "decide": 0.0, "actuate": 0.0, "record": 0.0, "total": 1.0 },
            "analysis": { "level": "patch", "classes": ["no_deploy", "coral", "deploy"], "cameras": [
                { "id": "p", "side": "port", "rows": 1, "cols": 4, "probs": [] },
                { "id": "s", "side": "starboard", "rows": 1, "cols": 4, "probs": [] } ] },
            "patch_classes": { "p": "2212", "s": "0100" },
        });
        for (k, x) in v.as_object().expect("object") {
            if k == "per_side" {
                base["decision"]["per_side"] = x.clone();
            } else {
                base[k] = x.clone();
            }
        }
        serde_json::from_value(base).expect("record")
    }

    #[test]
    fn each_camera_gets_its_own_side_and_patches() {
        let r = record(serde_json::json!({
            "per_side": [ { "side": "port", "deploy": true, "score": 0.75 },
                          { "side": "starboard", "deploy": false, "score": 0.0 } ],
            "actuation": [
                { "dispenser": "port", "triggered": false, "outcome": "late", "inventory_left": 3 },
                { "dispenser": "starboard", "triggered": false, "outcome": "no-deploy", "inventory_left": 3 } ],
        }));
        let p = camera(&r, "p");
        assert_eq!(p.side.as_deref(), Some("port"));
        assert!(p.per_side && p.view.deploy && p.view.score == 0.75);
        assert_eq!(p.view.state, Some(DropState::Late));
        assert_eq!((p.deploy_patches, p.patches), (Some(3), 4));
        let s = camera(&r, "s");
        assert!(!s.view.deploy);
        assert_eq!(s.view.state, Some(DropState::NoDrop));
        assert_eq!((s.deploy_patches, s.patches), (Some(0), 4));
        assert_eq!(track_state(&r), Some(DropState::Late));
    }

    #[test]
    fn unified_cameras_share_the_boat_and_a_record_without_actuation_says_the_decision() {
        let r = record(serde_json::json!({
            "actuation": [ { "dispenser": "boat", "triggered": true, "outcome": "deployed", "inventory_left": 3 } ],
        }));
        for c in ["p", "s"] {
            let v = camera(&r, c);
            assert!(!v.per_side);
            assert_eq!(v.view.dispenser, "boat");
            assert_eq!(v.view.state, Some(DropState::Dropped));
        }
        let undecided = record(serde_json::json!({}));
        assert_eq!(sides(&undecided).len(), 1);
        assert_eq!(track_state(&undecided), None, "deploy, outcome not known");
        let mut no = undecided.clone();
        no.decision.deploy = false;
        assert_eq!(track_state(&no), Some(DropState::NoDrop));
    }
}

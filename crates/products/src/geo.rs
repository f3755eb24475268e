//! GeoJSON of the survey track (RFC 7946, typed by the `geojson` crate): one Point per frame
//! set with a GPS fix, with its decision, coverage, frames and (when the echo sounder gave
//! one) the water depth, and a LineString of the track.
//! QGIS and other GIS tools open it directly.
//!
//! Each point is coloured by what was dropped, not only by what was decided: `drop_state`
//! (`dropped`, `late`, `held`, `spacing`, ..., `no-drop`; the most telling of the set's
//! dispensers') and its `marker-color` (the simplestyle key geojson.io, GitHub and QGIS
//! styles read), in the colours of the overlay bands; each dispenser's own decision and
//! outcome are `decision_<dispenser>` and `outcome_<dispenser>` (operator words).

use geojson::{Feature, FeatureCollection, Geometry, JsonObject};
use rgs_log::DecisionRecord;
use rgs_overlay::{DropState, hex, sides};
use serde_json::json;

/// The colour of a point whose state is not known (a deploy decision without actuation).
const UNKNOWN_COLOUR: &str = "#7fd18b";

/// A set's drop state and its colour.
pub(crate) fn point_state(r: &DecisionRecord) -> (Option<DropState>, String) {
    let state = sides::track_state(r);
    let colour = state
        .as_ref()
        .map(|s| hex(s.palette().bg))
        .unwrap_or_else(|| UNKNOWN_COLOUR.to_string());
    (state, colour)
}

/// The track as a GeoJSON FeatureCollection.
pub fn track_geojson(records: &[DecisionRecord]) -> FeatureCollection {
    let mut features = Vec::new();
    let mut line = Vec::new();
    for r in records {
        let Some(g) = r.gps else { continue };
        let at = [round7(g.lon), round7(g.lat)];
        line.push(at);
        let dropped: Vec<&str> = r
            .actuation
            .iter()
            .filter(|a| a.triggered)
            .map(|a| a.dispenser.as_str())
            .collect();
        let mut p = JsonObject::new();
        p.insert("seq".into(), json!(r.seq));
        p.insert("timestamp_ms".into(), json!(r.timestamp_ms));
        p.insert("deploy".into(), json!(r.decision.deploy));
        p.insert("score".into(), json!(r.decision.score));
        p.insert("reason".into(), json!(r.decision.reason));
        p.insert("fail_safe".into(), json!(r.decision.fail_safe));
        p.insert("coverage".into(), json!(r.coverage));
        p.insert("dropped".into(), json!(dropped.join(",")));
        let (state, colour) = point_state(r);
        p.insert(
            "drop_state".into(),
            json!(state.as_ref().map(DropState::key).unwrap_or("decided")),
        );
        p.insert("marker-color".into(), json!(colour));
        p.insert(
            "marker-size".into(),
            json!(if dropped.is_empty() {
                "small"
            } else {
                "medium"
            }),
        );
        for v in sides::sides(r) {
            p.insert(
                format!("decision_{}", v.dispenser),
                json!(if v.deploy { "deploy" } else { "no deploy" }),
            );
            if let Some(s) = v.state_or_decided() {
                p.insert(format!("outcome_{}", v.dispenser), json!(s.label()));
            }
        }
        let frames: Vec<&str> = r.frames.iter().map(|f| f.source.as_str()).collect();
        p.insert("frames".into(), json!(frames.join(";")));
        if let Some(d) = r.depth {
            p.insert("depth_m".into(), json!(round2(d.depth_m)));
            if let Some(a) = d.altitude_m {
                p.insert("altitude_m".into(), json!(round2(a)));
            }
        }
        features.push(feature(Geometry::new_point(at), p));
    }
    if line.len() >= 2 {
        let mut p = JsonObject::new();
        p.insert("name".into(), json!("track"));
        features.push(feature(Geometry::new_line_string(line), p));
    }
    FeatureCollection::new(features)
}

fn feature(geometry: Geometry, properties: JsonObject) -> Feature {
    Feature {
        geometry: Some(geometry),
        properties: Some(properties),
        ..Feature::default()
    }
}

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

fn round7(v: f64) -> f64 {
    (v * 1e7).round() / 1e7
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(seq: u64, outcomes: &[(&str, bool, &str)]) -> DecisionRecord {
        let per_side: Vec<_> = outcomes
            .iter()
            .map(|(d, deploy, _)| json!({ "side": d, "deploy": deploy, "score": 0.5 }))
            .collect();
        let actuation: Vec<_> = outcomes
            .iter()
            .map(|(d, _, o)| json!({ "dispenser": d, "triggered": *o == "deployed", "outcome": o, "inventory_left": 3 }))
            .collect();
        serde_json::from_value(json!({
            "format": 1, "seq": seq, "written_at_ms": 0,
            "gps": { "lat": -17.48, "lon": -149.83 + seq as f64 * 1e-5 },
            "frames": [],
            "decision": { "policy": "primary", "deploy": true, "score": 0.5, "reason": "r", "per_side": per_side },
            "actuation": actuation,
            "hashes": { "profile": "", "model": "", "plugin": "" },
            "latency_ms": { "read": 0.0, "decode": 0.0, "preprocess": 0.0, "inference": 0.0,
                            "decide": 0.0, "actuate": 0.0, "record": 0.0, "total": 1.0 },
        }))
        .expect("record")
    }

    #[test]
    fn points_are_coloured_by_what_was_dropped() {
        let recs = [
            record(
                0,
                &[
                    ("port", true, "deployed"),
                    ("starboard", false, "no-deploy"),
                ],
            ),
            record(1, &[("port", true, "paused"), ("starboard", true, "late")]),
            record(
                2,
                &[
                    ("port", true, "too-close"),
                    ("starboard", false, "no-deploy"),
                ],
            ),
            record(
                3,
                &[
                    ("port", false, "no-deploy"),
                    ("starboard", false, "no-deploy"),
                ],
            ),
        ];
        let fc = track_geojson(&recs);
        let props: Vec<&JsonObject> = fc
            .features
            .iter()
            .filter(|f| f.properties.as_ref().is_some_and(|p| p.contains_key("seq")))
            .filter_map(|f| f.properties.as_ref())
            .collect();
        let states: Vec<&str> = props
            .iter()
            .map(|p| p["drop_state"].as_str().unwrap_or(""))
            .collect();
        assert_eq!(states, ["dropped", "late", "spacing", "no-drop"]);
        let colours: Vec<&str> = props
            .iter()
            .map(|p| p["marker-color"].as_str().unwrap_or(""))
            .collect();
        assert_eq!(colours, ["#146e28", "#ffb000", "#ffffff", "#8c1414"]);
        assert_eq!(props[0]["outcome_port"], "dropped");
        assert_eq!(props[0]["outcome_starboard"], "no drop");
        assert_eq!(props[1]["outcome_port"], "held (crew pause)");
        assert_eq!(props[1]["decision_starboard"], "deploy");
        assert_eq!(props[0]["dropped"], "port");
    }
}

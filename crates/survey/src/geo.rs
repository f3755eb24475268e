//! GeoJSON of the survey track (RFC 7946): one Point per frame set with a GPS fix, with its
//! decision, coverage and frames, and a LineString of the track. QGIS and other GIS tools
//! open it directly.

use crate::record::DecisionRecord;
use serde_json::{Value, json};

/// The track as a GeoJSON FeatureCollection.
pub fn track_geojson(records: &[DecisionRecord]) -> Value {
    let mut features = Vec::new();
    let mut line = Vec::new();
    for r in records {
        let Some(g) = r.gps else { continue };
        let coords = json!([round7(g.lon), round7(g.lat)]);
        line.push(coords.clone());
        let dropped: Vec<&str> = r
            .actuation
            .iter()
            .filter(|a| a.triggered)
            .map(|a| a.dispenser.as_str())
            .collect();
        features.push(json!({
            "type": "Feature",
            "geometry": { "type": "Point", "coordinates": coords },
            "properties": {
                "seq": r.seq,
                "timestamp_ms": r.timestamp_ms,
                "deploy": r.decision.deploy,
                "score": r.decision.score,
                "reason": r.decision.reason,
                "fail_safe": r.decision.fail_safe,
                "coverage": r.coverage,
                "dropped": dropped.join(","),
                "frames": r.frames.iter().map(|f| f.source.as_str()).collect::<Vec<_>>().join(";"),
            }
        }));
    }
    if line.len() >= 2 {
        features.push(json!({
            "type": "Feature",
            "geometry": { "type": "LineString", "coordinates": line },
            "properties": { "name": "track" }
        }));
    }
    json!({ "type": "FeatureCollection", "features": features })
}

fn round7(v: f64) -> f64 {
    (v * 1e7).round() / 1e7
}

//! GeoJSON of the survey track (RFC 7946, typed by the `geojson` crate): one Point per frame
//! set with a GPS fix, with its decision, coverage, frames and (when the echo sounder gave
//! one) the water depth, and a LineString of the track.
//! QGIS and other GIS tools open it directly.

use geojson::{Feature, FeatureCollection, Geometry, JsonObject};
use rgs_log::DecisionRecord;
use serde_json::json;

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

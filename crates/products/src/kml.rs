//! KML of the survey track (OGC KML 2.2), for Google Earth and the GIS tools a programme's
//! staff already use beside QGIS: one Placemark per frame set with a position, styled by
//! what was dropped (the most telling of its dispensers' drop states: dropped, scheduled,
//! failed, late, held, spacing, empty, cancelled, no drop, in the colours of the overlay
//! bands), its decision, each dispenser's outcome, reason, depth and drops as ExtendedData,
//! and the track as a LineString.

use rgs_log::DecisionRecord;
use rgs_overlay::{DropState, sides};
use std::fmt::Write as _;

/// Text escaped for XML character data and attribute values.
fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // Characters XML 1.0 does not allow, even escaped.
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => out.push('\u{fffd}'),
            c => out.push(c),
        }
    }
    out
}

/// The style id of a drop state: its [`DropState::key`], but `no-deploy` for `no drop` (the
/// id KML tracks had before the other states had theirs).
fn style_id(s: &DropState) -> &'static str {
    match s {
        DropState::NoDrop => "no-deploy",
        s => s.key(),
    }
}

/// The style a set's placemark takes: what became of its drops (`decided` for a deploy
/// decision whose outcome the record does not give).
fn style(r: &DecisionRecord) -> &'static str {
    sides::track_state(r).as_ref().map_or("decided", style_id)
}

/// KML's `aabbggrr` of an RGB colour, opaque.
fn kml_colour(c: [u8; 3]) -> String {
    format!("ff{:02x}{:02x}{:02x}", c[2], c[1], c[0])
}

/// The track as a KML document named `name`.
pub fn track_kml(records: &[DecisionRecord], name: &str) -> String {
    let mut k = String::new();
    k.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    k.push_str("<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n<Document>\n");
    let _ = writeln!(k, "<name>{}</name>", esc(name));
    // One style per drop state, in the overlay bands' colours (aabbggrr); drops larger.
    for s in DropState::legend()
        .into_iter()
        .chain([DropState::Other(String::new())])
    {
        let scale = if s == DropState::Dropped {
            "0.9"
        } else {
            "0.6"
        };
        let _ = writeln!(
            k,
            "<Style id=\"{}\"><IconStyle><color>{}</color><scale>{scale}</scale></IconStyle></Style>",
            style_id(&s),
            kml_colour(s.palette().bg)
        );
    }
    let _ = writeln!(
        k,
        "<Style id=\"decided\"><IconStyle><color>ff8bd17f</color><scale>0.6</scale></IconStyle></Style>"
    );
    k.push_str("<Style id=\"track\"><LineStyle><color>ffd17a1f</color><width>2</width></LineStyle></Style>\n");
    let mut line = Vec::new();
    for r in records {
        let Some(g) = r.gps else { continue };
        let at = format!("{:.7},{:.7}", g.lon, g.lat);
        line.push(at.clone());
        let dropped: Vec<&str> = r
            .actuation
            .iter()
            .filter(|a| a.triggered)
            .map(|a| a.dispenser.as_str())
            .collect();
        let _ = writeln!(k, "<Placemark>");
        let _ = writeln!(k, "<name>{}</name>", r.seq);
        let _ = writeln!(k, "<styleUrl>#{}</styleUrl>", style(r));
        if let Some(t) = r.timestamp_ms.and_then(chrono_free_iso8601) {
            let _ = writeln!(k, "<TimeStamp><when>{t}</when></TimeStamp>");
        }
        let _ = writeln!(k, "<ExtendedData>");
        let mut data = vec![
            ("seq", r.seq.to_string()),
            ("deploy", r.decision.deploy.to_string()),
            ("score", format!("{:.3}", r.decision.score)),
            ("reason", r.decision.reason.clone()),
            ("fail_safe", r.decision.fail_safe.to_string()),
            ("dropped", dropped.join(",")),
        ];
        for v in sides::sides(r) {
            if let Some(s) = v.state_or_decided() {
                data.push(("outcome", format!("{}: {}", v.dispenser, s.label())));
            }
        }
        if let Some(c) = r.coverage {
            data.push(("coverage", format!("{c:.3}")));
        }
        if let Some(d) = r.depth {
            data.push(("depth_m", format!("{:.2}", d.depth_m)));
        }
        for (key, value) in data {
            let _ = writeln!(
                k,
                "<Data name=\"{key}\"><value>{}</value></Data>",
                esc(&value)
            );
        }
        let _ = writeln!(k, "</ExtendedData>");
        let _ = writeln!(k, "<Point><coordinates>{at}</coordinates></Point>");
        let _ = writeln!(k, "</Placemark>");
    }
    if line.len() >= 2 {
        let _ = writeln!(
            k,
            "<Placemark><name>track</name><styleUrl>#track</styleUrl><LineString><tessellate>1</tessellate><coordinates>{}</coordinates></LineString></Placemark>",
            line.join(" ")
        );
    }
    k.push_str("</Document>\n</kml>\n");
    k
}

/// ms since the Unix epoch as an ISO 8601 UTC time (`2026-12-01T09:00:00.500Z`), without a
/// calendar crate: days to a civil date by Howard Hinnant's algorithm.
fn chrono_free_iso8601(ms: i64) -> Option<String> {
    let (days, ms_of_day) = (ms.div_euclid(86_400_000), ms.rem_euclid(86_400_000));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    if !(0..=9999).contains(&y) {
        return None;
    }
    let s = ms_of_day / 1000;
    Some(format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{:03}Z",
        s / 3600,
        s / 60 % 60,
        s % 60,
        ms_of_day % 1000
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(seq: u64, deploy: bool, dropped: bool, reason: &str) -> DecisionRecord {
        let v = serde_json::json!({
            "format": 1,
            "seq": seq,
            "written_at_ms": 0,
            "timestamp_ms": 1_796_115_600_500i64 + seq as i64 * 500,
            "gps": { "lat": -17.48, "lon": -149.83 + seq as f64 * 1e-5 },
            "frames": [],
            "decision": { "policy": "primary", "deploy": deploy, "score": 0.5, "reason": reason },
            "actuation": [{ "dispenser": "boat", "triggered": dropped,
                            "outcome": if dropped { "deployed" } else if deploy { "paused" } else { "no-deploy" },
                            "inventory_left": 3 }],
            "hashes": { "profile": "", "model": "", "plugin": "" },
            "latency_ms": { "read": 0.0, "decode": 0.0, "preprocess": 0.0, "inference": 0.0,
                            "decide": 0.0, "actuate": 0.0, "record": 0.0, "total": 1.0 },
        });
        serde_json::from_value(v).expect("record")
    }

    #[test]
    fn placemarks_styles_and_the_track_parse_as_kml() {
        let recs = [
            record(0, true, true, "ok"),
            record(1, true, false, "</value><script>x</script> & \u{1b}[31m"),
            {
                let mut r = record(3, true, false, "late");
                r.actuation[0].outcome = "late".into();
                r
            },
            record(2, false, false, "no"),
        ];
        let text = track_kml(&recs, "reef <survey>");
        let doc = roxmltree::Document::parse(&text).expect("well-formed XML");
        let root = doc.root_element();
        assert_eq!(
            root.tag_name().namespace(),
            Some("http://www.opengis.net/kml/2.2")
        );
        let marks: Vec<_> = doc
            .descendants()
            .filter(|n| n.has_tag_name("Placemark"))
            .collect();
        assert_eq!(marks.len(), 5, "four sets and the track");
        let styles: Vec<&str> = marks
            .iter()
            .filter_map(|m| m.descendants().find(|n| n.has_tag_name("styleUrl")))
            .filter_map(|n| n.text())
            .collect();
        assert_eq!(
            styles,
            ["#dropped", "#held", "#late", "#no-deploy", "#track"],
            "coloured by what was dropped"
        );
        let late_style = doc
            .descendants()
            .find(|n| n.has_tag_name("Style") && n.attribute("id") == Some("late"))
            .and_then(|n| n.descendants().find(|c| c.has_tag_name("color")))
            .and_then(|n| n.text());
        assert_eq!(late_style, Some("ff00b0ff"), "amber, aabbggrr");
        let reason = marks[1]
            .descendants()
            .filter(|n| n.has_tag_name("Data"))
            .find(|n| n.attribute("name") == Some("reason"))
            .and_then(|n| n.descendants().find(|c| c.has_tag_name("value")))
            .and_then(|n| n.text())
            .expect("reason");
        assert_eq!(reason, "</value><script>x</script> & \u{fffd}[31m");
        let when: Vec<&str> = doc
            .descendants()
            .filter(|n| n.has_tag_name("when"))
            .filter_map(|n| n.text())
            .collect();
        assert_eq!(when[0], "2026-12-01T09:00:00.500Z");
        let line = doc
            .descendants()
            .find(|n| n.has_tag_name("LineString"))
            .and_then(|n| n.descendants().find(|c| c.has_tag_name("coordinates")))
            .and_then(|n| n.text())
            .expect("track");
        assert_eq!(line.split(' ').count(), 4);
        assert!(line.starts_with("-149.8300000,-17.4800000"), "{line}");
    }

    #[test]
    fn civil_dates() {
        assert_eq!(
            chrono_free_iso8601(0).as_deref(),
            Some("1970-01-01T00:00:00.000Z")
        );
        assert_eq!(
            chrono_free_iso8601(951_782_400_000).as_deref(),
            Some("2000-02-29T00:00:00.000Z")
        );
        assert_eq!(
            chrono_free_iso8601(-1).as_deref(),
            Some("1969-12-31T23:59:59.999Z")
        );
    }
}

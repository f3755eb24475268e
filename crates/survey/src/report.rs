//! The offline HTML report of a survey: one self-contained page (no network: the vessel has
//! none) with the summary, deploy rate, coral coverage along the track, a track plot with
//! deploy / no-deploy colours (the paper's Fig. 5) and thumbnails of the overlays.

use crate::record::DecisionRecord;
use std::fmt::Write as _;

/// What the report needs besides the records.
#[derive(Debug, Clone, Default)]
pub struct ReportInfo {
    /// The profile's name.
    pub profile_name: String,
    /// The profile's description.
    pub description: String,
    /// Overlay images, relative to the report file, by seq.
    pub overlays: Vec<(u64, String)>,
    /// Frame sets dropped under backpressure.
    pub dropped_sets: u64,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Renders the report.
pub fn render(records: &[DecisionRecord], info: &ReportInfo) -> String {
    let n = records.len();
    let deploys = records.iter().filter(|r| r.decision.deploy).count();
    let drops: usize = records
        .iter()
        .map(|r| r.actuation.iter().filter(|a| a.triggered).count())
        .sum();
    let fail_safe = records
        .iter()
        .filter(|r| r.decision.fail_safe || r.fail_safe_cause.is_some())
        .count();
    let cov: Vec<f64> = records.iter().filter_map(|r| r.coverage).collect();
    let mean_cov = if cov.is_empty() {
        None
    } else {
        Some(cov.iter().sum::<f64>() / cov.len() as f64)
    };
    let med_total = median(records.iter().map(|r| r.latency_ms.total).collect());
    let pct = |a: usize| {
        if n == 0 {
            0.0
        } else {
            100.0 * a as f64 / n as f64
        }
    };

    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
<title>RGS survey report: {name}</title>\n<style>\
body{{font-family:system-ui,sans-serif;margin:1.5rem;color:#123;max-width:70rem}}\
h1{{font-size:1.4rem}} table{{border-collapse:collapse}} td,th{{border:1px solid #ccd;padding:.2rem .5rem;text-align:left}}\
.kpi td:first-child{{font-weight:600}} .deploy{{color:#16803c}} .nodeploy{{color:#b42318}}\
.thumbs img{{width:180px;margin:.2rem;border:1px solid #ccd}} svg{{background:#f4f8fb;border:1px solid #ccd}}\
</style></head><body>\n<h1>Survey report: {name}</h1>\n<p>{desc}</p>\n",
        name = esc(&info.profile_name),
        desc = esc(&info.description)
    );
    let _ = write!(
        h,
        "<h2>Summary</h2>\n<table class=\"kpi\" id=\"summary\">\
<tr><td>Frame sets decided</td><td>{n}</td></tr>\
<tr><td>Deploy decisions</td><td>{deploys} ({:.1} %)</td></tr>\
<tr><td>Devices dropped</td><td>{drops}</td></tr>\
<tr><td>Fail-safe decisions</td><td>{fail_safe}</td></tr>\
<tr><td>Frame sets dropped under backpressure</td><td>{}</td></tr>\
<tr><td>Mean coral coverage</td><td>{}</td></tr>\
<tr><td>Median latency per frame set</td><td>{}</td></tr></table>\n",
        pct(deploys),
        info.dropped_sets,
        mean_cov
            .map(|c| format!("{:.1} %", c * 100.0))
            .unwrap_or_else(|| "-".into()),
        med_total
            .map(|t| format!("{t:.1} ms"))
            .unwrap_or_else(|| "-".into()),
    );

    // Track plot: GPS when every record has it, else along-track order.
    let (w, hgt, pad) = (640.0, 320.0, 20.0);
    let with_gps: Vec<_> = records
        .iter()
        .filter_map(|r| r.gps.map(|g| (r, g)))
        .collect();
    let _ = write!(
        h,
        "<h2>Track</h2>\n<svg id=\"track\" width=\"{w}\" height=\"{hgt}\" viewBox=\"0 0 {w} {hgt}\" role=\"img\" aria-label=\"survey track\">"
    );
    if !with_gps.is_empty() && with_gps.len() == n {
        let (mut la0, mut la1, mut lo0, mut lo1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for (_, g) in &with_gps {
            la0 = la0.min(g.lat);
            la1 = la1.max(g.lat);
            lo0 = lo0.min(g.lon);
            lo1 = lo1.max(g.lon);
        }
        // Equirectangular around the track's middle: longitude shrinks with cos(latitude),
        // and the track is centred so that a straight line along a parallel stays visible.
        let k = ((la0 + la1) / 2.0).to_radians().cos().max(1e-6);
        let (mx, my) = ((lo0 + lo1) / 2.0 * k, (la0 + la1) / 2.0);
        let sx = (w - 2.0 * pad) / ((lo1 - lo0) * k).max(1e-9);
        let sy = (hgt - 2.0 * pad) / (la1 - la0).max(1e-9);
        let s = sx.min(sy);
        for (r, g) in &with_gps {
            let x = w / 2.0 + (g.lon * k - mx) * s;
            let y = hgt / 2.0 - (g.lat - my) * s;
            point(&mut h, x, y, r);
        }
    } else {
        let step = (w - 2.0 * pad) / (n.max(2) - 1) as f64;
        for (i, r) in records.iter().enumerate() {
            point(&mut h, pad + i as f64 * step, hgt / 2.0, r);
        }
    }
    h.push_str("</svg>\n<p><span class=\"deploy\">&#9679; deploy</span> &nbsp; <span class=\"nodeploy\">&#9679; no deploy</span></p>\n");

    // Coverage along the track.
    let _ = write!(
        h,
        "<h2>Coral coverage along the track</h2>\n<svg id=\"coverage\" width=\"{w}\" height=\"160\" viewBox=\"0 0 {w} 160\" role=\"img\" aria-label=\"coverage\"><polyline fill=\"none\" stroke=\"#d9480f\" stroke-width=\"2\" points=\""
    );
    let step = (w - 2.0 * pad) / (n.max(2) - 1) as f64;
    for (i, r) in records.iter().enumerate() {
        if let Some(c) = r.coverage {
            let _ = write!(h, "{:.1},{:.1} ", pad + i as f64 * step, 150.0 - c * 140.0);
        }
    }
    h.push_str("\"/></svg>\n");

    if !info.overlays.is_empty() {
        h.push_str("<h2>Overlays</h2>\n<div class=\"thumbs\">");
        for (seq, p) in &info.overlays {
            let _ = write!(
                h,
                "<a href=\"{p}\"><img src=\"{p}\" alt=\"frame set {seq}\" loading=\"lazy\"></a>",
                p = esc(p)
            );
        }
        h.push_str("</div>\n");
    }

    // Per-frame-set table, filled from the embedded data by the script (sortable by column).
    h.push_str("<h2>Frame sets</h2>\n<table id=\"records\"><thead><tr><th>seq</th><th>deploy</th><th>score</th><th>coverage</th><th>dropped</th><th>reason</th></tr></thead><tbody></tbody></table>\n");
    let rows: Vec<serde_json::Value> = records
        .iter()
        .map(|r| {
            serde_json::json!([
                r.seq,
                r.decision.deploy,
                r.decision.score,
                r.coverage,
                r.actuation
                    .iter()
                    .filter(|a| a.triggered)
                    .map(|a| a.dispenser.clone())
                    .collect::<Vec<_>>()
                    .join(","),
                r.decision.reason,
            ])
        })
        .collect();
    let data = serde_json::to_string(&rows)
        .unwrap_or_else(|_| "[]".into())
        .replace("</", "<\\/");
    let _ = write!(
        h,
        "<script id=\"rgs-data\" type=\"application/json\">{data}</script>\n<script>\n\
(function(){{\n\
  var rows = JSON.parse(document.getElementById('rgs-data').textContent);\n\
  var tbody = document.querySelector('#records tbody');\n\
  function draw(){{\n\
    tbody.textContent = '';\n\
    rows.forEach(function(r){{\n\
      var tr = document.createElement('tr');\n\
      r.forEach(function(v, i){{\n\
        var td = document.createElement('td');\n\
        if (i === 1) {{ td.className = v ? 'deploy' : 'nodeploy'; v = v ? 'yes' : 'no'; }}\n\
        if ((i === 2 || i === 3) && typeof v === 'number') {{ v = v.toFixed(3); }}\n\
        td.textContent = v === null ? '-' : String(v);\n\
        tr.appendChild(td);\n\
      }});\n\
      tbody.appendChild(tr);\n\
    }});\n\
  }}\n\
  document.querySelectorAll('#records th').forEach(function(th, i){{\n\
    th.style.cursor = 'pointer';\n\
    th.addEventListener('click', function(){{\n\
      rows.sort(function(a, b){{ return a[i] < b[i] ? -1 : a[i] > b[i] ? 1 : 0; }});\n\
      draw();\n\
    }});\n\
  }});\n\
  draw();\n\
  document.body.setAttribute('data-rgs-rendered', String(rows.length));\n\
}})();\n</script>\n</body></html>\n"
    );
    h
}

fn point(h: &mut String, x: f64, y: f64, r: &DecisionRecord) {
    let color = if r.decision.deploy {
        "#16803c"
    } else {
        "#b42318"
    };
    let _ = write!(
        h,
        "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"5\" fill=\"{color}\"><title>frame set {}: {}</title></circle>",
        r.seq,
        esc(&r.decision.reason)
    );
}

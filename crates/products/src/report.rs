//! The offline HTML report of a survey: one self-contained page (no network: the vessel has
//! none) with the summary, each dispenser's side (deploy decisions and what became of them:
//! dropped, late, held, spacing, ...), coral coverage along the track, a track plot coloured
//! by what was dropped (the paper's Fig. 5), the legend of the overlay colours, thumbnails of
//! the overlays, and a row per frame set with each side's decision and outcome.
//!
//! The page is a `maud` template (which escapes every value put in it); the plots are
//! drawn by `plotters` ([`plot`]) and inlined as SVG.

pub mod plot;
mod tables;

use maud::{DOCTYPE, Markup, PreEscaped, html};
use rgs_log::DecisionRecord;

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

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

const STYLE: &str = "body{font-family:system-ui,sans-serif;margin:1.5rem;color:#123;max-width:70rem}\
h1{font-size:1.4rem} table{border-collapse:collapse} td,th{border:1px solid #ccd;padding:.2rem .5rem;text-align:left}\
.kpi td:first-child{font-weight:600} .deploy{color:#16803c} .nodeploy{color:#b42318}\
.thumbs img{width:180px;margin:.2rem;border:1px solid #ccd} svg{background:#f4f8fb;border:1px solid #ccd}\
.plot-error{color:#b42318}\
.swatch{display:inline-block;min-width:6rem;padding:.1rem .4rem;margin:.1rem 0;font-weight:700;text-align:center}\
#legend ul{list-style:none;padding-left:1rem} td.state{font-weight:700}\
td.state-dropped{background:#146e28;color:#fff} td.state-scheduled{background:#00c8e6;color:#000}\
td.state-late{background:#ffb000;color:#000} td.state-held{background:#0d2b8f;color:#fff}\
td.state-spacing{background:#fff;color:#000;outline:3px solid #000;outline-offset:-3px}\
td.state-empty{background:#000;color:#fff} td.state-failed{background:#e600c8;color:#000}\
td.state-cancelled{background:#505050;color:#fff} td.state-other{background:#505050;color:#fff} td.state-no-drop{background:#8c1414;color:#fff}";

/// Fills the per-frame-set table from the embedded data (sortable by column).
const SCRIPT: &str = r#"
(function(){
  var rows = JSON.parse(document.getElementById('rgs-data').textContent);
  var tbody = document.querySelector('#records tbody');
  function draw(){
    tbody.textContent = '';
    rows.forEach(function(r){
      var tr = document.createElement('tr');
      r.forEach(function(v, i){
        var td = document.createElement('td');
        if (i === 1) { td.className = v ? 'deploy' : 'nodeploy'; v = v ? 'yes' : 'no'; }
        else if (v !== null && typeof v === 'object') { td.className = v.c; v = v.t; }
        if ((i === 2 || i === 3) && typeof v === 'number') { v = v.toFixed(3); }
        if (i === 4 && typeof v === 'number') { v = v.toFixed(0); }
        td.textContent = v === null ? '-' : String(v);
        tr.appendChild(td);
      });
      tbody.appendChild(tr);
    });
  }
  document.querySelectorAll('#records th').forEach(function(th, i){
    th.style.cursor = 'pointer';
    th.addEventListener('click', function(){
      function key(r){ var v = r[i]; return v !== null && typeof v === 'object' ? v.t : v; }
      rows.sort(function(a, b){ return key(a) < key(b) ? -1 : key(a) > key(b) ? 1 : 0; });
      draw();
    });
  });
  draw();
  document.body.setAttribute('data-rgs-rendered', String(rows.length));
})();
"#;

/// A plot inlined in the page, in an element with the plot's id; a plot that could not
/// be drawn says why instead.
fn plot(id: &str, label: &str, svg: Result<String, plot::PlotError>) -> Markup {
    html! {
        div.plot id=(id) role="img" aria-label=(label) {
            @match svg {
                // plotters escapes the text it writes into the SVG.
                Ok(svg) => (PreEscaped(svg)),
                Err(e) => p.plot-error { (e) },
            }
        }
    }
}

/// The rows as the JSON the script reads, safe inside a `<script>` element: every `<`
/// (only ever inside a string) written as `\u003c`.
fn records_json(rows: &[serde_json::Value]) -> String {
    serde_json::to_string(rows)
        .unwrap_or_else(|_| "[]".into())
        .replace('<', "\\u003c")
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
    let summary = [
        ("Frame sets decided", n.to_string()),
        (
            "Deploy decisions",
            format!("{deploys} ({:.1} %)", pct(deploys)),
        ),
        ("Devices dropped", drops.to_string()),
        (
            "Drops held for the depth (outside `vessel.depth_m`, or unknown)",
            records
                .iter()
                .map(|r| r.actuation.iter().filter(|a| a.outcome == "depth").count())
                .sum::<usize>()
                .to_string(),
        ),
        ("Fail-safe decisions", fail_safe.to_string()),
        (
            "Frame sets dropped under backpressure",
            info.dropped_sets.to_string(),
        ),
        (
            "Mean coral coverage",
            mean_cov
                .map(|c| format!("{:.1} %", c * 100.0))
                .unwrap_or_else(|| "-".into()),
        ),
        (
            "Median latency per frame set",
            med_total
                .map(|t| format!("{t:.1} ms"))
                .unwrap_or_else(|| "-".into()),
        ),
    ];

    let names = tables::dispensers(records);
    let rows = tables::rows(records, &names);
    let page = html! {
        (DOCTYPE)
        html lang="en" {
            head {
                meta charset="utf-8";
                meta name="viewport" content="width=device-width, initial-scale=1";
                title { "RGS survey report: " (info.profile_name) }
                style { (PreEscaped(STYLE)) }
            }
            body {
                h1 { "Survey report: " (info.profile_name) }
                p { (info.description) }
                h2 { "Summary" }
                table.kpi id="summary" {
                    @for (what, value) in &summary {
                        tr { td { (what) } td { (value) } }
                    }
                }
                h2 { "Dispensers" }
                (tables::dispensers_table(records))
                // GPS when every record has it, else along-track order.
                h2 { "Track" }
                (plot("track", "survey track", plot::track_svg(records)))
                p { "Coloured by what was dropped (the drop states of the legend below); larger points: a device dropped." }
                h2 { "Colours" }
                (tables::legend(records))
                h2 { "Coral coverage along the track" }
                (plot("coverage", "coverage", plot::coverage_svg(records)))
                @if records.iter().any(|r| r.depth.is_some()) {
                    h2 { "Depth along the track" }
                    (plot("depth", "depth", plot::depth_svg(records)))
                }
                @if !info.overlays.is_empty() {
                    h2 { "Overlays" }
                    div.thumbs {
                        @for (seq, p) in &info.overlays {
                            a href=(p) { img src=(p) alt={ "frame set " (seq) } loading="lazy"; }
                        }
                    }
                }
                // Per-frame-set table, filled from the embedded data by the script.
                h2 { "Frame sets" }
                table id="records" {
                    thead {
                        tr {
                            th { "seq" } th { "deploy" } th { "score" }
                            th { "coverage" } th { "late by (ms)" }
                            @for d in &names {
                                th { (d) } th { (d) " outcome" }
                            }
                            th { "reason" }
                        }
                    }
                    tbody {}
                }
                script id="rgs-data" type="application/json" { (PreEscaped(records_json(&rows))) }
                script { (PreEscaped(SCRIPT)) }
            }
        }
    };
    let mut out = page.into_string();
    out.push('\n');
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fill of each point of the track plot.
    fn track_fills(recs: &[DecisionRecord]) -> Vec<String> {
        let track = plot::track_svg(recs).expect("track");
        let doc = roxmltree::Document::parse(&track).expect("the track SVG is XML");
        doc.descendants()
            .filter(|n| n.tag_name().name() == "circle")
            .filter_map(|n| n.attribute("fill"))
            .filter(|f| *f != "none")
            .map(str::to_string)
            .collect()
    }

    fn record(
        seq: u64,
        deploy: bool,
        coverage: Option<f64>,
        gps: bool,
        reason: &str,
    ) -> DecisionRecord {
        let mut v = serde_json::json!({
            "format": 1,
            "seq": seq,
            "written_at_ms": 0,
            "frames": [],
            "decision": { "policy": "primary", "deploy": deploy, "score": 0.5, "reason": reason },
            "hashes": { "profile": "", "model": "", "plugin": "" },
            "latency_ms": {
                "read": 0.0, "decode": 0.0, "preprocess": 0.0, "inference": 0.0,
                "decide": 0.0, "actuate": 0.0, "record": 0.0, "total": 10.0
            },
        });
        if let Some(c) = coverage {
            v["coverage"] = c.into();
        }
        if gps {
            v["gps"] = serde_json::json!({ "lat": -16.5 + seq as f64 * 1e-4, "lon": 145.9 });
        }
        serde_json::from_value(v).expect("a record")
    }

    #[test]
    fn hostile_text_is_escaped() {
        let info = ReportInfo {
            profile_name: "reef <b>\"bold\"</b> & co".into(),
            description: "<script>alert('x')</script>".into(),
            overlays: vec![(0, "overlays/a\"b<c>.jpg".into())],
            dropped_sets: 0,
        };
        let recs = [record(
            0,
            true,
            Some(0.5),
            false,
            "</script><script>alert(1)</script>",
        )];
        let html = render(&recs, &info);
        assert!(!html.contains("<script>alert"), "{html}");
        assert!(!html.contains("<b>"), "{html}");
        assert!(
            html.contains("&lt;script&gt;alert('x')&lt;/script&gt;"),
            "{html}"
        );
        assert!(
            html.contains("<title>RGS survey report: reef &lt;b&gt;&quot;bold&quot;&lt;/b&gt; &amp; co</title>"),
            "{html}"
        );
        assert!(
            html.contains("src=\"overlays/a&quot;b&lt;c&gt;.jpg\""),
            "{html}"
        );
        // The reason reaches the script's data intact, without closing the element.
        let data = html
            .split("<script id=\"rgs-data\" type=\"application/json\">")
            .nth(1)
            .and_then(|s| s.split("</script>").next())
            .expect("the data element");
        let rows: serde_json::Value = serde_json::from_str(data).expect("the data is JSON");
        // seq, deploy, score, coverage, late, boat, boat outcome, reason.
        assert_eq!(rows[0][7], "</script><script>alert(1)</script>");
        assert_eq!(html.matches("<script").count(), 2);
    }

    #[test]
    fn the_page_keeps_its_ids_and_summary() {
        let recs: Vec<_> = (0..6)
            .map(|i| record(i, i % 2 == 0, Some(i as f64 / 10.0), true, "ok"))
            .collect();
        let html = render(&recs, &ReportInfo::default());
        assert!(html.starts_with("<!DOCTYPE html><html lang=\"en\">"));
        for id in [
            "summary",
            "dispensers",
            "track",
            "legend",
            "coverage",
            "records",
            "rgs-data",
        ] {
            assert!(html.contains(&format!("id=\"{id}\"")), "id {id}");
        }
        assert_eq!(html.matches("<tr><td>").count(), 8, "eight summary rows");
        assert!(!html.contains("id=\"depth\""), "no depth, no depth plot");
        assert!(html.contains("<tr><td>Deploy decisions</td><td>3 (50.0 %)</td></tr>"));
        assert!(html.contains("<tr><td>Mean coral coverage</td><td>25.0 %</td></tr>"));
        assert!(html.contains("<tr><td>Median latency per frame set</td><td>10.0 ms</td></tr>"));
        assert!(html.contains("data-rgs-rendered"));
        assert!(!html.contains("plot-error\">"), "both plots drawn");
    }

    #[test]
    fn the_depth_is_plotted_and_drops_held_for_it_counted() {
        let recs: Vec<_> = (0..6)
            .map(|i| {
                let mut r = record(i, true, None, true, "ok");
                r.depth = Some(rgs_log::SeabedDepth {
                    depth_m: 4.0 + i as f64 * 2.0,
                    age_ms: 0,
                    altitude_m: None,
                    footprint_along_m: None,
                });
                r.actuation = vec![rgs_log::Actuation {
                    dispenser: "boat".into(),
                    triggered: i < 4,
                    outcome: if i < 4 { "deployed" } else { "depth" }.into(),
                    inventory_left: 10,
                    ack_ms: None,
                    ack_missing: false,
                    ..Default::default()
                }];
                r
            })
            .collect();
        let html = render(&recs, &ReportInfo::default());
        assert!(html.contains("id=\"depth\""), "the depth plot");
        let depth_plot = &html[html.find("id=\"depth\"").expect("depth plot")..];
        assert!(
            depth_plot.contains(".0 m\n</text>"),
            "depth labels in metres"
        );
        assert!(html.contains(
            "<tr><td>Drops held for the depth (outside `vessel.depth_m`, or unknown)</td><td>2</td></tr>"
        ));
        assert!(!html.contains("plot-error\">"), "every plot drawn");
    }

    #[test]
    fn the_plots_are_svg_with_the_records() {
        let recs: Vec<_> = (0..5)
            .map(|i| record(i, i < 2, if i == 3 { None } else { Some(0.2) }, true, "ok"))
            .collect();
        for gps in [true, false] {
            let recs: Vec<_> = recs
                .iter()
                .cloned()
                .map(|mut r| {
                    if !gps {
                        r.gps = None;
                    }
                    r
                })
                .collect();
            let fills = track_fills(&recs);
            // No actuation in these records: deploy is its decision's green, no deploy
            // the `no drop` red.
            assert_eq!(
                fills,
                ["#16803C", "#16803C", "#8C1414", "#8C1414", "#8C1414"],
                "gps {gps}"
            );
        }
        let cov = plot::coverage_svg(&recs).expect("coverage");
        let doc = roxmltree::Document::parse(&cov).expect("the coverage SVG is XML");
        let line = doc
            .descendants()
            .find(|n| n.tag_name().name() == "polyline" && n.attribute("stroke") == Some("#D9480F"))
            .expect("the coverage line");
        assert_eq!(
            line.attribute("points")
                .map(|p| p.split_whitespace().count()),
            Some(4)
        );
        // No records: still a page, with empty plots.
        let html = render(&[], &ReportInfo::default());
        assert!(html.contains("id=\"track\"") && !html.contains("plot-error\">"));
    }

    /// A per-side survey: port dropped, held, late; starboard spacing and no deploy.
    fn per_side() -> Vec<DecisionRecord> {
        let sets = [
            (true, "deployed", false, "no-deploy", None),
            (true, "paused", true, "too-close", None),
            (true, "late", false, "no-deploy", Some(12.0)),
            (false, "no-deploy", false, "no-deploy", None),
        ];
        sets.iter()
            .enumerate()
            .map(|(i, (pd, po, sd, so, late))| {
                let mut r = record(i as u64, *pd || *sd, Some(0.1), true, "17 of 56 patches");
                r.decision.per_side = vec![
                    rgs_log::SideDecision {
                        side: "port".into(),
                        deploy: *pd,
                        score: 0.6,
                    },
                    rgs_log::SideDecision {
                        side: "starboard".into(),
                        deploy: *sd,
                        score: 0.2,
                    },
                ];
                r.late_by_ms = *late;
                r.actuation = [("port", po), ("starboard", so)]
                    .iter()
                    .map(|(d, o)| rgs_log::Actuation {
                        dispenser: d.to_string(),
                        triggered: **o == "deployed",
                        outcome: o.to_string(),
                        inventory_left: 10,
                        ..Default::default()
                    })
                    .collect();
                r
            })
            .collect()
    }

    #[test]
    fn each_side_has_its_columns_its_outcomes_and_the_late_ones() {
        let recs = per_side();
        let html = render(&recs, &ReportInfo::default());
        let table = &html[html.find("id=\"dispensers\"").expect("dispensers table")..];
        let table = &table[..table.find("</table>").expect("end")];
        // port: 3 decided, 1 dropped, 0 scheduled, 1 late, 1 held; starboard: 1 spacing.
        assert!(
            table.contains("<tr><th scope=\"row\">port</th><td>3</td><td>1</td><td>0</td><td>1</td><td>1</td><td>0</td>"),
            "{table}"
        );
        assert!(
            table.contains("<tr><th scope=\"row\">starboard</th><td>1</td><td>0</td><td>0</td><td>0</td><td>0</td><td>1</td>"),
            "{table}"
        );
        assert!(
            table.contains("<th scope=\"row\">late frame sets</th><td colspan=\"10\">1 decided"),
            "{table}"
        );
        for th in [
            "<th>port</th><th>port outcome</th>",
            "<th>starboard</th><th>starboard outcome</th>",
            "<th>late by (ms)</th>",
        ] {
            assert!(html.contains(th), "{th}");
        }
        let data = html
            .split("<script id=\"rgs-data\" type=\"application/json\">")
            .nth(1)
            .and_then(|s| s.split("</script>").next())
            .expect("the data element");
        let rows: serde_json::Value = serde_json::from_str(data).expect("JSON");
        assert_eq!(
            rows[1][6],
            serde_json::json!({ "t": "held (crew pause)", "c": "state state-held" })
        );
        assert_eq!(
            rows[1][8],
            serde_json::json!({ "t": "spacing", "c": "state state-spacing" })
        );
        assert_eq!(rows[2][4], 12.0);
        assert_eq!(rows[2][6]["t"], "late");
        assert_eq!(
            rows[0][7],
            serde_json::json!({ "t": "no 0.20", "c": "nodeploy" })
        );
        // The summary keeps its eight rows.
        assert_eq!(html.matches("<tr><td>").count(), 8);
    }

    #[test]
    fn the_legend_names_every_overlay_colour() {
        let html = render(&per_side(), &ReportInfo::default());
        let legend = &html[html.find("id=\"legend\"").expect("legend")..];
        let legend = &legend[..legend.find("</div>").expect("end")];
        for class in ["no_deploy", "coral", "deploy"] {
            let tint = rgs_overlay::hex(rgs_overlay::class_colour(class));
            assert!(
                legend.contains(&format!(
                    "background:{tint};color:#000000;border:1px solid #000\">{class}</span>"
                )),
                "{class} {tint}: {legend}"
            );
        }
        assert!(legend.contains(">DEPLOY</span>") && legend.contains(">NO DEPLOY</span>"));
        for s in rgs_overlay::DropState::legend() {
            let p = s.palette();
            let swatch = format!(
                "background:{};color:{};",
                rgs_overlay::hex(p.bg),
                rgs_overlay::hex(p.fg)
            );
            assert!(
                legend.contains(&swatch)
                    && legend.contains(&format!(">{}</span>", s.word().to_uppercase())),
                "{s:?}"
            );
            assert!(
                html.contains(&format!(
                    "td.state-{}{{background:{}",
                    s.key(),
                    short(&rgs_overlay::hex(p.bg))
                )),
                "the table's cell colours for {s:?}"
            );
        }
        // The track is coloured by what was dropped: dropped green, held blue, late amber, no
        // drop red.
        let fills = track_fills(&per_side());
        assert_eq!(fills, ["#146E28", "#0D2B8F", "#FFB000", "#8C1414"]);
    }

    /// `#ffffff` as the style sheet writes it (`#fff`).
    fn short(hex: &str) -> String {
        match hex {
            "#ffffff" => "#fff".into(),
            "#000000" => "#000".into(),
            h => h.into(),
        }
    }
}

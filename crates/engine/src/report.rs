//! Output formats of `rgs validate`: `human` (default), `json`, `github`, `sarif`.
//!
//! The JSON shape is stable and documented in `docs/validate-json.md`.

use crate::file_report::FileReport;
use rgs_profile::{Diagnostic, Severity};
use serde_json::json;
use serde_sarif::sarif;
use std::fmt::Write as _;

/// An output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// Messages with snippets, for people.
    Human,
    /// One JSON document (see docs/validate-json.md).
    Json,
    /// GitHub Actions workflow annotations.
    Github,
    /// SARIF 2.1.0, for code-scanning tools.
    Sarif,
}

/// Renders the reports in `format`.
pub fn render(format: Format, reports: &[FileReport], color: bool) -> String {
    match format {
        Format::Human => human(reports, color),
        Format::Json => {
            let mut s = serde_json::to_string_pretty(&json_value(reports)).unwrap_or_default();
            s.push('\n');
            s
        }
        Format::Github => github(reports),
        Format::Sarif => {
            let mut s = serde_json::to_string_pretty(&sarif(reports)).unwrap_or_default();
            s.push('\n');
            s
        }
    }
}

struct Paint {
    on: bool,
}

impl Paint {
    fn wrap(&self, code: &str, s: &str) -> String {
        if self.on {
            format!("\x1b[{code}m{s}\x1b[0m")
        } else {
            s.to_string()
        }
    }
    fn sev(&self, sev: Severity) -> String {
        match sev {
            Severity::Error => self.wrap("1;31", "error"),
            Severity::Warning => self.wrap("1;33", "warning"),
        }
    }
}

fn human(reports: &[FileReport], color: bool) -> String {
    let p = Paint { on: color };
    let mut out = String::new();
    for r in reports {
        for d in &r.diagnostics {
            let _ = writeln!(out, "{}[{}]: {}", p.sev(d.severity), d.code, d.message);
            let loc = match d.position {
                Some(pos) => format!("{}:{}:{}", r.name, pos.line, pos.column),
                None => r.name.clone(),
            };
            let key = if d.path.is_empty() {
                String::new()
            } else {
                format!(" (at `{}`)", d.path)
            };
            let _ = writeln!(out, "  {} {loc}{key}", p.wrap("1;34", "-->"));
            if let (Some(text), Some(pos)) = (&r.text, d.position) {
                out.push_str(&snippet(text, pos.line, pos.column, &p));
            }
            out.push('\n');
        }
        for n in &r.notes {
            let _ = writeln!(out, "  {} {n}", p.wrap("1;36", "note:"));
        }
        let verdict = if r.is_valid() {
            p.wrap("1;32", "valid")
        } else {
            p.wrap("1;31", "invalid")
        };
        let name = r
            .profile_name
            .as_deref()
            .map(|n| format!(" ({n})"))
            .unwrap_or_default();
        let _ = writeln!(
            out,
            "{}{name}: {verdict}, {} error{}, {} warning{}",
            r.name,
            r.errors(),
            plural(r.errors()),
            r.warnings(),
            plural(r.warnings())
        );
    }
    let invalid = reports.iter().filter(|r| !r.is_valid()).count();
    if reports.len() > 1 {
        let _ = writeln!(
            out,
            "\n{} profiles checked: {} valid, {invalid} invalid",
            reports.len(),
            reports.len() - invalid
        );
    }
    out
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

/// A compiler-style snippet: the line before, the line, and a caret under the column.
fn snippet(text: &str, line: u64, column: u64, p: &Paint) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let idx = (line as usize).saturating_sub(1);
    if idx >= lines.len() {
        return String::new();
    }
    let width = line.to_string().len();
    let mut s = String::new();
    let bar = p.wrap("1;34", "|");
    let _ = writeln!(s, "{:width$} {bar}", "");
    if idx > 0 {
        let _ = writeln!(
            s,
            "{} {bar} {}",
            p.wrap("1;34", &format!("{:>width$}", idx)),
            clean(lines[idx - 1])
        );
    }
    let _ = writeln!(
        s,
        "{} {bar} {}",
        p.wrap("1;34", &format!("{:>width$}", line)),
        clean(lines[idx])
    );
    let pad = " ".repeat((column as usize).saturating_sub(1));
    let _ = writeln!(s, "{:width$} {bar} {pad}{}", "", p.wrap("1;31", "^"));
    s
}

/// Strips terminal control characters and truncates very long lines.
fn clean(line: &str) -> String {
    let mut s: String = line
        .chars()
        .map(|c| if c.is_control() && c != '\t' { '?' } else { c })
        .take(160)
        .collect();
    if line.chars().count() > 160 {
        s.push('…');
    }
    s
}

fn diag_json(d: &Diagnostic) -> serde_json::Value {
    json!({
        "severity": d.severity,
        "code": d.code,
        "pass": d.pass,
        "path": d.path,
        "line": d.position.map(|p| p.line),
        "column": d.position.map(|p| p.column),
        "message": d.message,
    })
}

/// The JSON document (shape version 1, documented in docs/validate-json.md).
pub fn json_value(reports: &[FileReport]) -> serde_json::Value {
    let files: Vec<_> = reports
        .iter()
        .map(|r| {
            json!({
                "file": r.name,
                "profile_name": r.profile_name,
                "valid": r.is_valid(),
                "errors": r.errors(),
                "warnings": r.warnings(),
                "diagnostics": r.diagnostics.iter().map(diag_json).collect::<Vec<_>>(),
                "notes": r.notes,
            })
        })
        .collect();
    let invalid = reports.iter().filter(|r| !r.is_valid()).count();
    json!({
        "format_version": 1,
        "tool": {"name": "rgs", "version": env!("CARGO_PKG_VERSION")},
        "valid": invalid == 0,
        "files": files,
        "summary": {
            "files": reports.len(),
            "valid": reports.len() - invalid,
            "invalid": invalid,
            "errors": reports.iter().map(FileReport::errors).sum::<usize>(),
            "warnings": reports.iter().map(FileReport::warnings).sum::<usize>(),
        }
    })
}

/// Escapes a workflow-command message (GitHub's rules: `%`, CR, LF).
fn gh_data(s: &str) -> String {
    s.replace('%', "%25")
        .replace('\r', "%0D")
        .replace('\n', "%0A")
}

/// Escapes a workflow-command property (also `:` and `,`).
fn gh_prop(s: &str) -> String {
    gh_data(s).replace(':', "%3A").replace(',', "%2C")
}

fn github(reports: &[FileReport]) -> String {
    let mut out = String::new();
    for r in reports {
        for d in &r.diagnostics {
            let level = match d.severity {
                Severity::Error => "error",
                Severity::Warning => "warning",
            };
            let mut props = format!("file={}", gh_prop(&r.name));
            if let Some(p) = d.position {
                let _ = write!(props, ",line={},col={}", p.line, p.column);
            }
            let _ = write!(
                props,
                ",title={}",
                gh_prop(&format!("rgs validate: {}", d.code))
            );
            let msg = if d.path.is_empty() {
                d.message.clone()
            } else {
                format!("{}: {}", d.path, d.message)
            };
            let _ = writeln!(out, "::{level} {props}::{}", gh_data(&msg));
        }
    }
    let invalid = reports.iter().filter(|r| !r.is_valid()).count();
    let _ = writeln!(
        out,
        "rgs validate: {} profiles checked, {} valid, {invalid} invalid",
        reports.len(),
        reports.len() - invalid
    );
    out
}

/// The SARIF 2.1.0 log of the reports, typed by `serde-sarif` (one rule per diagnostic
/// code, one result per finding with its file, line and column).
fn sarif(reports: &[FileReport]) -> sarif::Sarif {
    let mut rules: Vec<&str> = reports
        .iter()
        .flat_map(|r| r.diagnostics.iter().map(|d| d.code))
        .collect();
    rules.sort_unstable();
    rules.dedup();
    let results: Vec<sarif::Result> = reports
        .iter()
        .flat_map(|r| {
            r.diagnostics.iter().map(move |d| {
                let artifact = sarif::ArtifactLocation::builder()
                    .uri(r.name.replace('\\', "/"))
                    .build();
                let phys = match d.position {
                    Some(p) => sarif::PhysicalLocation::builder()
                        .artifact_location(artifact)
                        .region(
                            sarif::Region::builder()
                                .start_line(p.line as i64)
                                .start_column(p.column as i64)
                                .build(),
                        )
                        .build(),
                    None => sarif::PhysicalLocation::builder()
                        .artifact_location(artifact)
                        .build(),
                };
                let msg = if d.path.is_empty() {
                    d.message.clone()
                } else {
                    format!("{}: {}", d.path, d.message)
                };
                sarif::Result::builder()
                    .rule_id(d.code)
                    .level(match d.severity {
                        Severity::Error => sarif::ResultLevel::Error,
                        Severity::Warning => sarif::ResultLevel::Warning,
                    })
                    .message(sarif::Message::builder().text(msg).build())
                    .locations(vec![
                        sarif::Location::builder().physical_location(phys).build(),
                    ])
                    .build()
            })
        })
        .collect();
    let rules: Vec<sarif::ReportingDescriptor> = rules
        .iter()
        .map(|id| {
            sarif::ReportingDescriptor::builder()
                .id(*id)
                .short_description(
                    sarif::MultiformatMessageString::builder()
                        .text(id.replace('-', " "))
                        .build(),
                )
                .build()
        })
        .collect();
    let driver = sarif::ToolComponent::builder()
        .name("rgs")
        .version(env!("CARGO_PKG_VERSION"))
        .rules(rules)
        .build();
    sarif::Sarif::builder()
        .schema("https://json.schemastore.org/sarif-2.1.0.json")
        .version(json!("2.1.0"))
        .runs(vec![
            sarif::Run::builder()
                .tool(sarif::Tool::builder().driver(driver).build())
                .results(results)
                .build(),
        ])
        .build()
}

//! The plugin stage of the one door from a profile to what runs: after [`crate::plan`],
//! every policy (the actuating one and each shadow) is loaded and checked against the
//! profile (the classifier level it must support, α when it needs one). `rgs validate`
//! reports these findings ([`crate::validate`]) and every command that loads the policies
//! ([`crate::decide::Policies::load`]: `run`, `replay`, `eval`, Python) refuses the profile
//! with the same findings, so a profile the validator refuses never runs.
//!
//! Before those, the door's plugin supply ([`crate::supply`], re-exported here): `oci://`
//! plugins resolved through the cache and registry, and every plugin's signature checked
//! against `plugins.trust.keys`, run by [`crate::plan::plan`] and `rgs validate` alike.

use crate::file_report::FileReport;
use crate::plan::PolicySpec;
use rgs_policy_host::{LoadError, Plugin, ProfileCheckError};
use rgs_profile::yaml::Document;
use rgs_profile::{Diagnostic, Pass};

pub use crate::supply::{INSECURE_VAR, OFFLINE_VAR, PluginSource, supply_plugins};

/// The findings of a plugin that did not load, at the key they are about.
pub fn load_diagnostics(doc: &Document, spec: &PolicySpec, e: &LoadError) -> Vec<Diagnostic> {
    if let LoadError::SettingsRejected { name, problems, .. } = e {
        return settings_diagnostics(doc, spec, name, problems);
    }
    let code = match e {
        LoadError::UnsupportedWitVersion { .. } => "plugin-wit-version",
        _ => "plugin-unloadable",
    };
    let at = if matches!(e, LoadError::Init { .. }) {
        format!("{}.settings", spec.key)
    } else {
        format!("{}.policy", spec.key)
    };
    vec![Diagnostic::error(Pass::Plugin, code, &at, e.to_string()).at(doc.position_of(&at))]
}

/// One finding per setting that does not match the schema the plugin declares, at the
/// setting's value.
pub fn settings_diagnostics(
    doc: &Document,
    spec: &PolicySpec,
    plugin: &str,
    problems: &[rgs_policy_host::SettingsProblem],
) -> Vec<Diagnostic> {
    problems
        .iter()
        .map(|pr| {
            let at = format!("{}.settings{}", spec.key, pointer_to_path(&pr.pointer));
            let msg = format!(
                "the setting does not match the schema that plugin `{plugin}` declares: {}",
                pr.message
            );
            Diagnostic::error(Pass::Plugin, "plugin-settings", &at, msg)
                .at(doc.value_position_of(&at))
        })
        .collect()
}

/// The profile's own level and α against a loaded plugin: the finding, at
/// `classifier.level` or at the policy's `alpha`, when the plugin cannot run them.
pub fn profile_diagnostic(
    doc: &Document,
    spec: &PolicySpec,
    level: rgs_profile::Level,
    plugin: &Plugin,
) -> Option<Diagnostic> {
    let e = plugin
        .check_profile(crate::plan::wit_level(level), spec.alpha)
        .err()?;
    let at = match e {
        ProfileCheckError::Level { .. } => "classifier.level".to_string(),
        _ => format!("{}.alpha", spec.key),
    };
    let pos = doc.position_of(&at);
    Some(Diagnostic::error(Pass::Plugin, "plugin-profile", &at, e.to_string()).at(pos))
}

/// The plan's report with the plugin stage's findings added: what a command that refuses
/// the profile prints, as `rgs validate` does.
pub fn refusal(report: &FileReport, findings: Vec<Diagnostic>) -> Box<FileReport> {
    let mut r = report.clone();
    r.diagnostics.extend(findings);
    r.sort();
    Box::new(r)
}

/// A JSON pointer (`/a/0/b`) as a key path suffix (`.a[0].b`).
pub(crate) fn pointer_to_path(pointer: &str) -> String {
    let mut out = String::new();
    for tok in pointer.split('/').skip(1) {
        let tok = tok.replace("~1", "/").replace("~0", "~");
        if !tok.is_empty() && tok.bytes().all(|b| b.is_ascii_digit()) {
            out.push_str(&format!("[{tok}]"));
        } else {
            out.push('.');
            out.push_str(&tok);
        }
    }
    out
}

//! `rgs validate`: checks profiles the way a programme's CI needs.
//!
//! Pass 1 reads and parses (YAML syntax, budgets, the profile's shape); pass 2 checks what
//! the profile means (references, hashes, consistency). Each file gets a [`FileReport`];
//! the output formats in [`crate::report`] render them.

use crate::plan;
use rgs_profile::{Checked, Diagnostic, Pass, SourceText};
use std::path::{Path, PathBuf};

/// What to check.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ValidateOptions {
    /// Only pass 1 (YAML and the profile's shape, as the JSON Schema sees it): no file
    /// references are opened.
    pub schema_only: bool,
    /// Explicit ONNX Runtime library for the model checks.
    pub ort_dylib: Option<PathBuf>,
}

/// One input as given on the command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Input {
    /// A file.
    File(PathBuf),
    /// Standard input.
    Stdin,
}

/// The findings for one profile.
#[derive(Debug, Clone)]
pub struct FileReport {
    /// The name shown (path as given, or `<stdin>`).
    pub name: String,
    /// The profile's `name`, when it parsed.
    pub profile_name: Option<String>,
    /// The text, for snippets (absent when it could not be taken as text).
    pub text: Option<String>,
    /// Every finding, errors first, then by position.
    pub diagnostics: Vec<Diagnostic>,
    /// What the model and plugin checks saw (provider in use, plugin versions), for people.
    pub notes: Vec<String>,
}

impl FileReport {
    /// The report of a profile whose text or shape is wrong.
    pub fn unloadable(u: rgs_profile::Unloadable) -> FileReport {
        FileReport {
            name: u.name,
            profile_name: None,
            text: u.text,
            diagnostics: vec![u.diagnostic],
            notes: Vec::new(),
        }
    }

    /// The report of the semantic pass (and the pins) of a loaded profile.
    pub fn checked(c: &Checked) -> FileReport {
        let mut r = FileReport {
            name: c.loaded.name.clone(),
            profile_name: Some(c.loaded.profile.name.to_string()),
            text: Some(c.loaded.text.clone()),
            diagnostics: c.diagnostics.clone(),
            notes: Vec::new(),
        };
        r.sort();
        r
    }

    /// Errors first, then by position.
    fn sort(&mut self) {
        self.diagnostics.sort_by_key(|d| {
            (
                d.severity,
                d.position.map(|p| (p.line, p.column)).unwrap_or((0, 0)),
            )
        });
    }

    /// True when no finding is an error.
    pub fn is_valid(&self) -> bool {
        !self.diagnostics.iter().any(Diagnostic::is_error)
    }
    /// Number of errors.
    pub fn errors(&self) -> usize {
        self.diagnostics.iter().filter(|d| d.is_error()).count()
    }
    /// Number of warnings.
    pub fn warnings(&self) -> usize {
        self.diagnostics.len() - self.errors()
    }
}

/// An input that could not be read at all.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// A path that does not exist or cannot be listed.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A directory without any profile in it.
    #[error("{0}: no *.yaml or *.yml files in this directory")]
    EmptyDir(PathBuf),
    /// Reading a profile failed.
    #[error(transparent)]
    Read(#[from] rgs_profile::ReadError),
}

/// Expands the command line's paths: directories become every `*.yaml` / `*.yml` under
/// them (sorted), `-` is standard input.
pub fn expand_inputs(args: &[PathBuf]) -> Result<Vec<Input>, InputError> {
    let mut out = Vec::new();
    for a in args {
        if a.as_os_str() == "-" {
            out.push(Input::Stdin);
            continue;
        }
        let meta = std::fs::metadata(a).map_err(|source| InputError::Io {
            path: a.clone(),
            source,
        })?;
        if meta.is_dir() {
            let mut found = Vec::new();
            walk(a, &mut found)?;
            found.sort();
            if found.is_empty() {
                return Err(InputError::EmptyDir(a.clone()));
            }
            out.extend(found.into_iter().map(Input::File));
        } else {
            out.push(Input::File(a.clone()));
        }
    }
    Ok(out)
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), InputError> {
    let rd = std::fs::read_dir(dir).map_err(|source| InputError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    for entry in rd {
        let entry = entry.map_err(|source| InputError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let p = entry.path();
        let ft = entry.file_type().map_err(|source| InputError::Io {
            path: p.clone(),
            source,
        })?;
        if ft.is_dir() {
            walk(&p, out)?;
        } else if matches!(
            p.extension().and_then(|e| e.to_str()),
            Some("yaml") | Some("yml")
        ) {
            out.push(p);
        }
    }
    Ok(())
}

/// Reads one input.
pub fn read_input(input: &Input) -> Result<SourceText, InputError> {
    Ok(match input {
        Input::File(p) => rgs_profile::read_file(p)?,
        Input::Stdin => {
            let cwd = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
            rgs_profile::read_stream(std::io::stdin().lock(), "<stdin>", &cwd)?
        }
    })
}

/// Validates one profile's text: the load and check of every command that runs a profile
/// ([`crate::plan`]), then the model and plugin passes.
pub fn validate_source(src: SourceText, opts: &ValidateOptions) -> FileReport {
    let loaded = match rgs_profile::load_source(src) {
        Ok(l) => l,
        Err(u) => return FileReport::unloadable(*u),
    };
    if opts.schema_only {
        return FileReport {
            name: loaded.name,
            profile_name: Some(loaded.profile.name.to_string()),
            text: Some(loaded.text),
            diagnostics: Vec::new(),
            notes: Vec::new(),
        };
    }
    let checked = rgs_profile::check_profile(loaded);
    let mut report = FileReport::checked(&checked);
    if let Some(cfg) = plan::inference_config(&checked) {
        model_checks(
            &checked,
            cfg,
            opts,
            &mut report.diagnostics,
            &mut report.notes,
        );
    }
    plugin_checks(&checked, &mut report.diagnostics, &mut report.notes);
    report.sort();
    report
}

/// Pass 3 (model): the real model's inputs, outputs and `rgs.*` metadata against the
/// profile, and the execution provider that will run it.
fn model_checks(
    checked: &Checked,
    mut cfg: rgs_infer::InferenceConfig,
    opts: &ValidateOptions,
    out: &mut Vec<Diagnostic>,
    notes: &mut Vec<String>,
) {
    let doc = &checked.loaded.document;
    cfg.dylib_path = opts.ort_dylib.clone();
    let key = "classifier.model";
    let bytes = cfg.model_bytes.clone().unwrap_or_default();
    let info = match rgs_infer::describe_bytes(&cfg.model_path, &bytes, cfg.dylib_path.as_deref()) {
        Ok(i) => i,
        Err(e) => {
            out.push(
                Diagnostic::error(Pass::Model, "model-unloadable", key, e.to_string())
                    .at(doc.position_of(key)),
            );
            return;
        }
    };
    let mut errors = 0;
    for f in rgs_infer::check_contract(&info, &cfg) {
        let d = match f.severity {
            rgs_infer::Severity::Error => {
                errors += 1;
                Diagnostic::error
            }
            rgs_infer::Severity::Warning => Diagnostic::warning,
        };
        out.push(
            d(
                Pass::Model,
                "model-contract",
                key,
                format!(
                    "{}: the model has {}, the profile has {}",
                    f.field, f.model, f.config
                ),
            )
            .at(doc.position_of(contract_key(&f.field))),
        );
    }
    if errors > 0 {
        return;
    }
    match rgs_infer::Engine::new(cfg) {
        Ok(engine) => {
            for a in engine.provider_attempts() {
                if let Some(why) = &a.failure {
                    notes.push(format!(
                        "execution provider {} not used: {why}",
                        a.provider.as_str()
                    ));
                }
            }
            notes.push(format!(
                "model {} runs on {} ({})",
                info.path.display(),
                engine.provider().as_str(),
                info.onnxruntime
            ));
        }
        Err(e) => out.push(
            Diagnostic::error(Pass::Model, "model-session", key, e.to_string())
                .at(doc.position_of(key)),
        ),
    }
}

/// The profile key a contract field is about.
fn contract_key(field: &str) -> &'static str {
    let f = field.to_ascii_lowercase();
    if f.contains("class") {
        "classifier.classes"
    } else if f.contains("level") {
        "classifier.level"
    } else if f.contains("mean") || f.contains("std") {
        "classifier.normalization"
    } else if f.contains("output") {
        "classifier.output"
    } else if f.contains("batch") || f.contains("grid") {
        "classifier.grid"
    } else if f.contains("input") {
        "classifier.input"
    } else if f.contains("backbone") {
        "classifier.backbone"
    } else if f.contains("labeling") {
        "labeling_scheme"
    } else {
        "classifier.model"
    }
}

/// A JSON Pointer inside the settings (`/a/0/b`) as a profile key path suffix (`.a[0].b`).
fn pointer_to_path(pointer: &str) -> String {
    let mut out = String::new();
    for seg in pointer.split('/').skip(1) {
        let seg = seg.replace("~1", "/").replace("~0", "~");
        if !seg.is_empty() && seg.bytes().all(|b| b.is_ascii_digit()) {
            out.push_str(&format!("[{seg}]"));
        } else {
            out.push('.');
            out.push_str(&seg);
        }
    }
    out
}

/// Pass 3 (plugins): every policy loads, its WIT version is accepted, it supports the
/// profile's level, its settings are accepted and α is there when it needs it.
fn plugin_checks(checked: &Checked, out: &mut Vec<Diagnostic>, notes: &mut Vec<String>) {
    let doc = &checked.loaded.document;
    // A policy whose component or an asset did not verify has its semantic finding already.
    let specs: Vec<_> = plan::policy_specs(checked)
        .into_iter()
        .filter_map(Result::ok)
        .collect();
    if specs.is_empty() {
        return;
    }
    let host = match rgs_policy_host::PolicyHost::new(rgs_policy_host::HostOptions::default()) {
        Ok(h) => h,
        Err(e) => {
            out.push(Diagnostic::error(
                Pass::Plugin,
                "plugin-host",
                "decision.policy",
                e.to_string(),
            ));
            return;
        }
    };
    let level = plan::wit_level(checked.profile().classifier.level);
    for spec in specs {
        let key = format!("{}.policy", spec.key);
        match host.load(&spec.config) {
            Err(rgs_policy_host::LoadError::SettingsRejected { name, problems, .. }) => {
                for pr in problems {
                    let at = format!("{}.settings{}", spec.key, pointer_to_path(&pr.pointer));
                    let msg = format!(
                        "the setting does not match the schema that plugin `{name}` declares: {}",
                        pr.message
                    );
                    out.push(
                        Diagnostic::error(Pass::Plugin, "plugin-settings", &at, msg)
                            .at(doc.value_position_of(&at)),
                    );
                }
            }
            Err(e) => {
                let code = match &e {
                    rgs_policy_host::LoadError::UnsupportedWitVersion { .. } => {
                        "plugin-wit-version"
                    }
                    _ => "plugin-unloadable",
                };
                let at = if matches!(e, rgs_policy_host::LoadError::Init { .. }) {
                    format!("{}.settings", spec.key)
                } else {
                    key.clone()
                };
                out.push(
                    Diagnostic::error(Pass::Plugin, code, &at, e.to_string())
                        .at(doc.position_of(&at)),
                );
            }
            Ok(plugin) => {
                let m = plugin.metadata();
                notes.push(format!(
                    "policy {} ({} {}, WIT rgs:policy@{})",
                    spec.name,
                    m.name,
                    m.version,
                    plugin.wit_version()
                ));
                if let Err(e) = plugin.check_profile(level, spec.alpha) {
                    let at = match e {
                        rgs_policy_host::ProfileCheckError::Level { .. } => {
                            "classifier.level".to_string()
                        }
                        _ => format!("{}.alpha", spec.key),
                    };
                    let pos = doc.position_of(&at);
                    out.push(
                        Diagnostic::error(Pass::Plugin, "plugin-profile", &at, e.to_string())
                            .at(pos),
                    );
                }
            }
        }
    }
}

//! `rgs validate`: checks profiles the way a programme's CI needs.
//!
//! Pass 1 reads and parses (YAML syntax, budgets, the profile's shape); pass 2 checks what
//! the profile means (references, hashes, consistency). Each file gets a [`FileReport`];
//! the output formats in [`crate::report`] render them.

use crate::file_report::FileReport;
use crate::{admit, plan};
use rgs_profile::{Checked, Diagnostic, Pass, SourceText};
use std::path::{Path, PathBuf};

mod limits;

/// What to check.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ValidateOptions {
    /// Only pass 1 (YAML and the profile's shape, as the JSON Schema sees it): no file
    /// references are opened.
    pub schema_only: bool,
    /// Explicit ONNX Runtime library for the model checks.
    pub ort_dylib: Option<PathBuf>,
    /// Skip checking that the cameras' sources exist (`--no-sources`: a machine that is not
    /// the boat). `rgs run` always checks them.
    pub no_sources: bool,
    /// Never touch the network (`--offline`): an `oci://` plugin or signature that is not
    /// in the plugin cache is an error.
    pub offline: bool,
}

/// One input as given on the command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Input {
    /// A file.
    File(PathBuf),
    /// Standard input.
    Stdin,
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
    validate_source_with(src, opts, &mut CheckCache::default())
}

/// [`validate_source`] with the model and plugin checks of earlier profiles of the same
/// run ([`CheckCache`]): each distinct model and plugin is loaded once.
pub fn validate_source_with(
    src: SourceText,
    opts: &ValidateOptions,
    cache: &mut CheckCache,
) -> FileReport {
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
    let semantic = if opts.no_sources {
        rgs_profile::SemanticOptions::default()
    } else {
        rgs_profile::SemanticOptions::with_sources()
    };
    let mut checked = rgs_profile::check_profile_with(loaded, semantic);
    let mut source = crate::supply::PluginSource::from_env();
    source.offline |= opts.offline;
    let supply_notes = crate::supply::supply_plugins(&mut checked, &source);
    let mut report = FileReport::checked(&checked);
    report.notes.extend(supply_notes);
    if let Some(cfg) = plan::inference_config(&checked) {
        model_checks(
            &checked,
            cfg,
            opts,
            cache,
            &mut report.diagnostics,
            &mut report.notes,
        );
    }
    plugin_checks(&checked, cache, &mut report.diagnostics, &mut report.notes);
    report.sort();
    report
}

/// Validates one input: read ([`read_input`]), then [`validate_source_with`]. A path that
/// is not a regular file (a FIFO, socket, device) is that input's one error, reported
/// with its path and without reading it; the other inputs are still validated.
pub fn validate_input(
    input: &Input,
    opts: &ValidateOptions,
    cache: &mut CheckCache,
) -> Result<FileReport, InputError> {
    match read_input(input) {
        Ok(src) => Ok(validate_source_with(src, opts, cache)),
        Err(InputError::Read(rgs_profile::ReadError::NotRegular { path, kind })) => {
            Ok(FileReport {
                name: path.display().to_string(),
                profile_name: None,
                text: None,
                diagnostics: vec![Diagnostic::error(
                    Pass::Read,
                    "not-a-regular-file",
                    "",
                    format!(
                        "it is a {kind}, not a regular file: a profile is a regular file (nothing was read)"
                    ),
                )],
                notes: Vec::new(),
            })
        }
        Err(e) => Err(e),
    }
}

/// What the model and plugin passes found, kept for the rest of one `rgs validate` run and
/// keyed by sha256 of the bytes checked and of every other input of the check: a model is
/// described once per distinct model, a session built once per distinct model and
/// inference configuration, a plugin loaded once per distinct component, settings, assets
/// and limits. Nothing of a profile goes unchecked: the semantic pass still hashes each
/// profile's files against its pins, the model contract is checked per profile, and a
/// cached plugin checks each profile's level and α. Failures (which name a file) are not
/// kept: they are checked again for each profile that has them.
#[derive(Default)]
pub struct CheckCache {
    models: std::collections::HashMap<String, rgs_infer::ModelInfo>,
    sessions: std::collections::HashMap<String, (Vec<String>, String)>,
    host: Option<rgs_policy_host::PolicyHost>,
    plugins: std::collections::HashMap<String, Result<rgs_policy_host::Plugin, Rejected>>,
    /// Plugins measured in their own cases ([`limits`]).
    measured: limits::Measurements,
    /// What was loaded (not taken from the cache) in this run.
    pub loads: Loads,
}

impl std::fmt::Debug for CheckCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CheckCache")
            .field("loads", &self.loads)
            .finish_non_exhaustive()
    }
}

/// Settings a plugin refused (what a report needs of
/// [`rgs_policy_host::LoadError::SettingsRejected`]).
#[derive(Debug, Clone)]
struct Rejected {
    name: String,
    problems: Vec<rgs_policy_host::SettingsProblem>,
}

/// How many models were described, sessions built and plugins loaded in a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Loads {
    /// Models described (ONNX Runtime read their inputs, outputs and metadata).
    pub models: u64,
    /// ONNX Runtime sessions built (execution providers tried).
    pub sessions: u64,
    /// Plugins compiled, instantiated and initialised.
    pub plugins: u64,
}

/// sha256 of `parts`, each prefixed with its length (hex).
fn sha256_hex(parts: &[&[u8]]) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    for p in parts {
        h.update((p.len() as u64).to_le_bytes());
        h.update(p);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// Pass 3 (model): the real model's inputs, outputs and `rgs.*` metadata against the
/// profile, and the execution provider that will run it.
fn model_checks(
    checked: &Checked,
    mut cfg: rgs_infer::InferenceConfig,
    opts: &ValidateOptions,
    cache: &mut CheckCache,
    out: &mut Vec<Diagnostic>,
    notes: &mut Vec<String>,
) {
    let doc = &checked.loaded.document;
    cfg.dylib_path = opts.ort_dylib.clone();
    let key = "classifier.model";
    let bytes = cfg.model_bytes.clone().unwrap_or_default();
    let dylib = cfg
        .dylib_path
        .as_ref()
        .map(|d| d.as_os_str().as_encoded_bytes().to_vec())
        .unwrap_or_default();
    // The semantic pass hashed these bytes against the pin: that hash keys them here.
    let model_sha = match checked.pinned(key) {
        Some(p) => p.sha256.clone(),
        None => sha256_hex(&[&bytes]),
    };
    let model_key = sha256_hex(&[model_sha.as_bytes(), &dylib]);
    let described = match cache.models.get(&model_key) {
        Some(info) => Ok(rgs_infer::ModelInfo {
            path: cfg.model_path.clone(),
            ..info.clone()
        }),
        None => {
            cache.loads.models += 1;
            tracing::debug!(sha256 = %model_sha, model = %cfg.model_path.display(), "validate: describing the model");
            let r = rgs_infer::describe_bytes(&cfg.model_path, &bytes, cfg.dylib_path.as_deref());
            if let Ok(info) = &r {
                cache.models.insert(model_key.clone(), info.clone());
            }
            r
        }
    };
    let info = match described {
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
    // Which providers start is a property of this machine, not of the profile: the model is
    // checked on whichever starts, and a refusal `rgs run` would make here is a note
    // (`rgs doctor --profile` says so on the machine that runs it).
    let refuse = cfg.provider_fallback == rgs_infer::ProviderFallback::Refuse;
    cfg.provider_fallback = rgs_infer::ProviderFallback::Warn;
    // A session is built once per model and configuration: its notes are kept, the model
    // named as each profile names it.
    let session_key = {
        let unnamed = rgs_infer::InferenceConfig {
            model_path: PathBuf::new(),
            model_bytes: None,
            ..cfg.clone()
        };
        let json = serde_json::to_vec(&unnamed).unwrap_or_default();
        sha256_hex(&[model_key.as_bytes(), &json, &[u8::from(refuse)]])
    };
    let named = format!("model {} ", info.path.display());
    if let Some((seen, runs_on)) = cache.sessions.get(&session_key) {
        notes.extend(seen.iter().cloned());
        notes.push(format!("{named}{runs_on}"));
        return;
    }
    cache.loads.sessions += 1;
    tracing::debug!(sha256 = %model_sha, model = %cfg.model_path.display(), "validate: building an ONNX Runtime session");
    let before = notes.len();
    let built = rgs_infer::Engine::new(cfg);
    let ok = built.is_ok();
    match built {
        Ok(engine) => {
            for (i, a) in engine.provider_attempts().iter().enumerate() {
                if let Some(why) = &a.failure {
                    notes.push(format!(
                        "execution provider {} not used: {why}{}",
                        a.provider.as_str(),
                        if refuse && i == 0 {
                            "; with `classifier.provider_fallback: refuse`, `rgs run` does not start on this machine"
                        } else {
                            ""
                        }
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
    // Kept only when it worked (a failure names the file: checked again for each profile).
    if ok
        && let Some((last, seen)) = notes[before..].split_last()
        && let Some(runs_on) = last.strip_prefix(&named)
    {
        cache
            .sessions
            .insert(session_key, (seen.to_vec(), runs_on.to_string()));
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

/// Pass 3 (plugins): every policy loads, its WIT version is accepted, it supports the
/// profile's level, its settings are accepted and α is there when it needs it; one with a
/// cases file beside its component fits the profile's limits in its own cases ([`limits`]:
/// warnings).
fn plugin_checks(
    checked: &Checked,
    cache: &mut CheckCache,
    out: &mut Vec<Diagnostic>,
    notes: &mut Vec<String>,
) {
    let doc = &checked.loaded.document;
    // A policy whose component or an asset did not verify has its semantic finding already.
    let specs: Vec<_> = plan::policy_specs(checked)
        .into_iter()
        .filter_map(Result::ok)
        .collect();
    if specs.is_empty() {
        return;
    }
    let CheckCache {
        host,
        plugins,
        measured,
        loads,
        ..
    } = cache;
    if host.is_none() {
        match rgs_policy_host::PolicyHost::new(rgs_policy_host::HostOptions::default()) {
            Ok(h) => *host = Some(h),
            Err(e) => {
                out.push(Diagnostic::error(
                    Pass::Plugin,
                    "plugin-host",
                    "decision.policy",
                    e.to_string(),
                ));
                return;
            }
        }
    }
    let Some(host) = host.as_ref() else { return };
    let level = checked.profile().classifier.level;
    for spec in specs {
        let pkey = plugin_key(&spec.config);
        if !plugins.contains_key(&pkey) {
            loads.plugins += 1;
            tracing::debug!(
                sha256 = %spec.config.sha256,
                plugin = %spec.config.wasm_path.display(),
                "validate: loading the plugin"
            );
            match host.load(&spec.config) {
                Ok(plugin) => {
                    plugins.insert(pkey.clone(), Ok(plugin));
                }
                Err(rgs_policy_host::LoadError::SettingsRejected { name, problems, .. }) => {
                    plugins.insert(pkey.clone(), Err(Rejected { name, problems }));
                }
                // Not kept: the message names the file.
                Err(e) => {
                    out.extend(admit::load_diagnostics(doc, &spec, &e));
                    out.extend(limits::diagnostics(doc, host, &spec, false, measured));
                    continue;
                }
            }
        }
        out.extend(limits::diagnostics(
            doc,
            host,
            &spec,
            plugins[&pkey].is_ok(),
            measured,
        ));
        match &plugins[&pkey] {
            Err(Rejected { name, problems }) => {
                out.extend(admit::settings_diagnostics(doc, &spec, name, problems));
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
                // The profile's own level and alpha, checked against the plugin every time.
                out.extend(admit::profile_diagnostic(doc, &spec, level, plugin));
            }
        }
    }
}

/// What a plugin's load depends on: its component (by the sha256 the semantic pass
/// verified against its bytes), settings, assets (by sha256) and limits; not its path,
/// which only names it (a load that fails, and so names it, is not kept).
fn plugin_key(c: &rgs_policy_host::PluginConfig) -> String {
    let rgs_policy_host::PluginConfig {
        wasm_path: _,
        wasm_bytes,
        sha256,
        settings,
        assets,
        memory_limit_bytes,
        time_per_call,
        fuel_per_call,
        fail_safe,
        max_consecutive_failures,
        random_seed,
    } = c;
    // The bytes' hash: the semantic pass verified `wasm_bytes` against this pin (and the
    // host verifies it again on load).
    let _ = wasm_bytes;
    let mut parts: Vec<Vec<u8>> = vec![
        sha256.to_ascii_lowercase().into_bytes(),
        serde_json::to_vec(settings).unwrap_or_default(),
        format!(
            "{memory_limit_bytes}|{time_per_call:?}|{fuel_per_call}|{fail_safe:?}|{max_consecutive_failures}|{random_seed}"
        )
        .into_bytes(),
    ];
    for (name, bytes) in assets {
        parts.push(name.clone().into_bytes());
        parts.push(sha256_hex(&[bytes]).into_bytes());
    }
    let refs: Vec<&[u8]> = parts.iter().map(Vec::as_slice).collect();
    sha256_hex(&refs)
}

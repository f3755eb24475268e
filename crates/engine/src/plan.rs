//! Load, check, plan: the one way from a profile to what runs.
//!
//! Every command that runs something (`run`, `replay`, `eval`, `analyze` / `bench` with
//! `--profile`) goes through [`prepare`]: [`rgs_profile::load`] (read, budgets, YAML, shape),
//! [`rgs_profile::check_profile`] (the semantic pass and every pin verified against the
//! bytes read) and [`plan`] (the inference configuration and the policies, built from those
//! verified bytes). `rgs validate` is the same functions plus the model and plugin passes
//! ([`crate::validate`]), so the validator and the run can never disagree about a profile: a
//! profile the validator refuses does not run, and what was hashed is what runs.

use crate::file_report::FileReport;
use rgs_profile::{
    Checked, ExecutionProvider, FileRef, Level, LoadError, ProfileInput, ReadError, ShadowPolicy,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Why a profile does not run.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The profile could not be read at all.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The profile was read but the validator refuses it; the report holds its diagnostics
    /// (file:line:column, key path), as `rgs validate` prints them.
    #[error("{} is not a valid profile ({} error(s)); run `rgs validate {}` for the same report", .0.name, .0.errors(), .0.name)]
    Rejected(Box<FileReport>),
}

/// One policy of a profile: the actuating one (`primary`) or a shadow.
#[derive(Debug, Clone)]
pub struct PolicySpec {
    /// `primary`, or the shadow's name.
    pub name: String,
    /// Key path of its `policy` in the profile (for messages): `decision`, `decision.shadow[0]`.
    pub key: String,
    /// α handed to the plugin.
    pub alpha: Option<f32>,
    /// The host's configuration, with the verified component and asset bytes.
    pub config: rgs_policy_host::PluginConfig,
}

/// A checked profile, resolved into what a command runs.
#[derive(Debug, Clone)]
pub struct RunPlan {
    /// The profile's name as shown in messages (its path as given, or `<stdin>`).
    pub source: String,
    /// The profile's own file, when it came from one.
    pub profile_path: Option<PathBuf>,
    /// The directory relative paths resolve against.
    pub base: PathBuf,
    /// The profile.
    pub profile: rgs_profile::Profile,
    /// The inference configuration, with the verified model bytes.
    pub inference: rgs_infer::InferenceConfig,
    /// The actuating policy, then the shadows, in profile order.
    pub policies: Vec<PolicySpec>,
    /// Hashes of the bytes that run: the profile text, the model, the actuating plugin.
    pub hashes: rgs_log::Hashes,
    /// Warnings of the semantic pass (a plan has no errors).
    pub warnings: Vec<rgs_profile::Diagnostic>,
    /// The semantic pass's report (the text, the warnings): what a refusal at a later
    /// stage of the door ([`crate::admit`]) adds its findings to.
    pub report: FileReport,
    /// Where each key of the profile was written, for those findings' line:column.
    pub document: rgs_profile::yaml::Document,
}

impl RunPlan {
    /// The latency budget the runtime enforces (ms).
    pub fn budget_ms(&self) -> Option<f64> {
        self.profile.vessel.effective_latency_budget_ms()
    }
}

/// Loads, checks and plans a profile; a profile with any error does not get a plan. The
/// cameras' sources are not checked (what replays a log or evaluates labelled frames does
/// not read them): [`prepare_to_survey`] for what does.
pub fn prepare(input: &ProfileInput) -> Result<RunPlan, PlanError> {
    prepare_with(input, rgs_profile::SemanticOptions::default())
}

/// [`prepare`] for a survey (`rgs run`): the cameras' sources are checked too, as `rgs
/// validate` checks them, so a folder that does not exist is refused at its key's line.
pub fn prepare_to_survey(input: &ProfileInput) -> Result<RunPlan, PlanError> {
    prepare_with(input, rgs_profile::SemanticOptions::with_sources())
}

fn prepare_with(
    input: &ProfileInput,
    opts: rgs_profile::SemanticOptions,
) -> Result<RunPlan, PlanError> {
    let loaded = match rgs_profile::load(input) {
        Ok(l) => l,
        Err(LoadError::Read(e)) => return Err(PlanError::Read(e)),
        Err(LoadError::Invalid(u)) => {
            return Err(PlanError::Rejected(Box::new(FileReport::unloadable(*u))));
        }
    };
    let checked = rgs_profile::check_profile_with(loaded, opts);
    let path = match input {
        ProfileInput::File(p) => Some(p.clone()),
        ProfileInput::Stdin => None,
    };
    plan(checked, path)
}

/// Plans a checked profile (refused when the semantic pass found an error): its `oci://`
/// plugins are supplied and every plugin's signature checked first
/// ([`crate::supply::supply_plugins`], with [`crate::supply::PluginSource::from_env`]).
pub fn plan(mut checked: Checked, profile_path: Option<PathBuf>) -> Result<RunPlan, PlanError> {
    if !checked.has_errors() {
        crate::supply::supply_plugins(&mut checked, &crate::supply::PluginSource::from_env());
    }
    if checked.has_errors() {
        return Err(PlanError::Rejected(Box::new(FileReport::checked(&checked))));
    }
    let missing = |key: &str| {
        // Unreachable for a profile without errors (every pin verified); reported as the
        // validator would, should the two ever drift apart.
        let mut report = FileReport::checked(&checked);
        report.diagnostics.push(rgs_profile::Diagnostic::error(
            rgs_profile::Pass::Semantic,
            "unverified-file",
            key,
            format!("`{key}` was not verified against its pin"),
        ));
        PlanError::Rejected(Box::new(report))
    };
    let inference = inference_config(&checked).ok_or_else(|| missing("classifier.model"))?;
    let mut policies = Vec::new();
    for spec in policy_specs(&checked) {
        policies.push(spec.map_err(|u| missing(&u.key))?);
    }
    let model = checked
        .pinned("classifier.model")
        .map(|p| p.sha256.clone())
        .unwrap_or_default();
    let plugin = checked
        .pinned("decision.policy")
        .map(|p| p.sha256.clone())
        .unwrap_or_default();
    let report = FileReport::checked(&checked);
    let Checked {
        loaded,
        diagnostics,
        ..
    } = checked;
    Ok(RunPlan {
        source: loaded.name,
        profile_path,
        base: loaded.base_dir,
        hashes: rgs_log::Hashes {
            profile: loaded.sha256,
            model,
            plugin,
        },
        profile: loaded.profile,
        inference,
        policies,
        warnings: diagnostics,
        report,
        document: loaded.document,
    })
}

/// The inference configuration a checked profile fixes, with the model's verified bytes;
/// `None` when the model's pin was not verified.
pub fn inference_config(checked: &Checked) -> Option<rgs_infer::InferenceConfig> {
    let model = checked.pinned("classifier.model")?;
    let p = checked.profile();
    let c = &p.classifier;
    let base = &checked.loaded.base_dir;
    let grid = c.effective_grid();
    let f = |v: rgs_profile::UnitInterval| v.get() as f32;
    let g = |v: rgs_profile::Positive| v.get() as f32;
    Some(rgs_infer::InferenceConfig {
        model_path: model.path.clone(),
        model_bytes: Some(model.bytes.clone()),
        classes: c.classes.names().to_vec(),
        level: c.level,
        input_width: c.input.width.get(),
        input_height: c.input.height.get(),
        mean: [
            f(c.normalization.mean[0]),
            f(c.normalization.mean[1]),
            f(c.normalization.mean[2]),
        ],
        std: [
            g(c.normalization.std[0]),
            g(c.normalization.std[1]),
            g(c.normalization.std[2]),
        ],
        output: match c.output {
            rgs_profile::OutputKind::Logits => rgs_infer::OutputKind::Logits,
            rgs_profile::OutputKind::Probabilities => rgs_infer::OutputKind::Probabilities,
        },
        grid_rows: u32::from(grid.rows.get()),
        grid_cols: u32::from(grid.cols.get()),
        providers: c
            .execution_providers
            .iter()
            .map(|ep| provider_spec(ep, base))
            .collect(),
        provider_fallback: match c.provider_fallback {
            rgs_profile::ProviderFallback::Warn => rgs_infer::ProviderFallback::Warn,
            rgs_profile::ProviderFallback::Refuse => rgs_infer::ProviderFallback::Refuse,
        },
        provider_fallback_at: key_at(checked, "classifier.provider_fallback")
            .map(|at| format!("{at} (`classifier.provider_fallback`)")),
        threads: c.threads.map(|t| usize::from(t.get())).unwrap_or(0),
        max_pixels: c.frame_limits.max_pixels.get(),
        max_bytes: c.frame_limits.max_bytes.get(),
        dylib_path: None,
        dct_scaling: true,
    })
}

/// `FILE:LINE:COLUMN` of a key the profile writes (`None` when it does not write it).
pub fn key_at(checked: &Checked, key: &str) -> Option<String> {
    let pos = checked.loaded.document.positions.get(key)?;
    Some(format!(
        "{}:{}:{}",
        checked.loaded.name, pos.line, pos.column
    ))
}

fn provider_spec(ep: &ExecutionProvider, base: &Path) -> rgs_infer::ProviderSpec {
    use rgs_infer::{ProviderKind, ProviderSpec};
    match ep {
        ExecutionProvider::TensorRt(o) => {
            let mut s = ProviderSpec::new(ProviderKind::TensorRt);
            s.device_id = o.device_id as i32;
            s.fp16 = o.fp16;
            // rgs-infer keys engines by the model's sha256 and the TensorRT version below
            // this directory: a new model or TensorRT never reuses an old engine.
            s.engine_cache_dir = o.engine_cache_dir.as_ref().map(|d| d.resolve(base));
            s
        }
        ExecutionProvider::Cuda(o) => {
            let mut s = ProviderSpec::new(ProviderKind::Cuda);
            s.device_id = o.device_id as i32;
            s
        }
        ExecutionProvider::Cpu(_) => ProviderSpec::new(ProviderKind::Cpu),
    }
}

/// A file reference whose bytes were not verified against its pin (its semantic finding
/// says why): the profile key, e.g. `decision.shadow[0].policy`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{key}` was not verified against its pin")]
pub struct Unverified {
    /// The profile key of the reference.
    pub key: String,
}

/// The plugin configuration of one policy from its verified bytes; the error names the
/// first reference whose pin was not verified.
fn plugin_config(
    checked: &Checked,
    settings: &serde_json::Map<String, serde_json::Value>,
    assets: &BTreeMap<rgs_profile::Id, FileRef>,
    key: &str,
) -> Result<rgs_policy_host::PluginConfig, Unverified> {
    let d = &checked.profile().decision;
    let policy_key = format!("{key}.policy");
    let wasm = checked
        .pinned(&policy_key)
        .ok_or(Unverified { key: policy_key })?;
    let mut cfg = rgs_policy_host::PluginConfig::new(wasm.path.clone(), &wasm.sha256);
    cfg.wasm_bytes = Some(wasm.bytes.clone());
    cfg.settings = serde_json::Value::Object(settings.clone());
    for name in assets.keys() {
        let asset_key = format!("{key}.assets.{name}");
        let a = checked
            .pinned(&asset_key)
            .ok_or(Unverified { key: asset_key })?;
        cfg.assets.push((name.to_string(), a.bytes.to_vec()));
    }
    cfg.memory_limit_bytes = (d.limits.memory_mib.get() as usize) << 20;
    cfg.time_per_call = Duration::from_millis(u64::from(d.limits.time_per_call_ms.get()));
    cfg.fuel_per_call = d.limits.fuel.get();
    cfg.fail_safe = match d.fail_safe {
        rgs_profile::FailSafe::NoDeploy => rgs_policy_host::FailSafe::NoDeploy,
    };
    cfg.max_consecutive_failures = d.max_consecutive_failures.get();
    Ok(cfg)
}

/// The actuating policy and the shadows, in profile order, each from its verified bytes
/// (an error for one whose component or an asset was not verified).
pub fn policy_specs(checked: &Checked) -> Vec<Result<PolicySpec, Unverified>> {
    let d = &checked.profile().decision;
    let mut out = vec![
        plugin_config(checked, &d.settings, &d.assets, "decision").map(|config| PolicySpec {
            name: "primary".into(),
            key: "decision".into(),
            alpha: d.alpha.map(|a| a.get() as f32),
            config,
        }),
    ];
    for (i, s) in d.shadow.iter().enumerate() {
        let ShadowPolicy {
            name,
            policy: _,
            alpha,
            settings,
            assets,
        } = s;
        let key = format!("decision.shadow[{i}]");
        out.push(
            plugin_config(checked, settings, assets, &key).map(|config| PolicySpec {
                name: name.to_string(),
                alpha: alpha.map(|a| a.get() as f32),
                config,
                key: key.clone(),
            }),
        );
    }
    out
}

/// The WIT level of a profile level.
pub fn wit_level(l: Level) -> rgs_policy_host::Level {
    match l {
        Level::Image => rgs_policy_host::Level::Image,
        Level::Patch => rgs_policy_host::Level::Patch,
    }
}

/// What a camera's file sources accept: frames up to the profile's `max_bytes` (refused on
/// their size before a byte is read), symbolic links as the camera's `symlinks` says.
pub fn folder_options(plan: &RunPlan, cam: &rgs_profile::Camera) -> rgs_frames::FolderOptions {
    let mut o =
        rgs_frames::FolderOptions::new(plan.profile.classifier.frame_limits.max_bytes.get());
    o.symlinks = match cam.symlinks {
        rgs_profile::Symlinks::Refuse => rgs_frames::Symlinks::Refuse,
        rgs_profile::Symlinks::WithinFolder => rgs_frames::Symlinks::WithinFolder,
    };
    o
}

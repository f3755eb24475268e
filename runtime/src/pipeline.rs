//! From a profile to the parts that run it: the inference configuration of `rgs-infer` and
//! the plugin configurations of `rgs-policy-host`. One mapping, used by `validate`, `run`,
//! `replay` and `analyze`, so that they cannot disagree about what a profile means.

use rgs_profile::{ExecutionProvider, FileRef, Level, Profile, ShadowPolicy};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

/// Errors while preparing a profile's parts.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// An asset could not be read.
    #[error("{key}: cannot read asset {path}: {source}")]
    Asset {
        /// Key path in the profile.
        key: String,
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

/// The inference configuration a profile fixes.
pub fn inference_config(p: &Profile, base: &Path) -> rgs_infer::InferenceConfig {
    let c = &p.classifier;
    let grid = c.effective_grid();
    let f = |v: rgs_profile::UnitInterval| v.get() as f32;
    let g = |v: rgs_profile::Positive| v.get() as f32;
    rgs_infer::InferenceConfig {
        model_path: c.model.path.resolve(base),
        classes: c.classes.names().to_vec(),
        level: match c.level {
            Level::Image => rgs_infer::Level::Image,
            Level::Patch => rgs_infer::Level::Patch,
        },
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
        threads: c.threads.map(|t| usize::from(t.get())).unwrap_or(0),
        max_pixels: c.frame_limits.max_pixels.get(),
        max_bytes: c.frame_limits.max_bytes.get(),
        dylib_path: None,
        dct_scaling: true,
    }
}

fn provider_spec(ep: &ExecutionProvider, base: &Path) -> rgs_infer::ProviderSpec {
    use rgs_infer::{ProviderKind, ProviderSpec};
    match ep {
        ExecutionProvider::TensorRt(o) => {
            let mut s = ProviderSpec::new(ProviderKind::TensorRt);
            s.device_id = o.device_id as i32;
            s.fp16 = o.fp16;
            // rgs-infer keys engines by the model's sha256 below this directory: a new model
            // never reuses an old engine.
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

/// One policy of a profile: the actuating one (`primary`) or a shadow.
#[derive(Debug, Clone)]
pub struct PolicySpec {
    /// `primary`, or the shadow's name.
    pub name: String,
    /// Key path of its `policy` in the profile (for messages).
    pub key: String,
    /// α handed to the plugin.
    pub alpha: Option<f32>,
    /// The host's configuration.
    pub config: rgs_policy_host::PluginConfig,
}

fn plugin_config(
    p: &Profile,
    base: &Path,
    policy: &FileRef,
    settings: &serde_json::Map<String, serde_json::Value>,
    assets: &BTreeMap<rgs_profile::Id, FileRef>,
    key: &str,
) -> Result<rgs_policy_host::PluginConfig, PipelineError> {
    let d = &p.decision;
    let mut cfg =
        rgs_policy_host::PluginConfig::new(policy.path.resolve(base), policy.sha256.as_str());
    cfg.settings = serde_json::Value::Object(settings.clone());
    for (name, f) in assets {
        let path = f.path.resolve(base);
        let bytes = std::fs::read(&path).map_err(|source| PipelineError::Asset {
            key: format!("{key}.assets.{name}"),
            path: path.display().to_string(),
            source,
        })?;
        cfg.assets.push((name.to_string(), bytes));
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

/// The actuating policy and the shadows, in profile order.
pub fn policy_specs(p: &Profile, base: &Path) -> Result<Vec<PolicySpec>, PipelineError> {
    let d = &p.decision;
    let mut out = vec![PolicySpec {
        name: "primary".into(),
        key: "decision".into(),
        alpha: d.alpha.map(|a| a.get() as f32),
        config: plugin_config(p, base, &d.policy, &d.settings, &d.assets, "decision")?,
    }];
    for (i, s) in d.shadow.iter().enumerate() {
        let ShadowPolicy {
            name,
            policy,
            alpha,
            settings,
            assets,
        } = s;
        let key = format!("decision.shadow[{i}]");
        out.push(PolicySpec {
            name: name.to_string(),
            alpha: alpha.map(|a| a.get() as f32),
            config: plugin_config(p, base, policy, settings, assets, &key)?,
            key,
        });
    }
    Ok(out)
}

/// The WIT level of a profile level.
pub fn wit_level(l: Level) -> rgs_policy_host::Level {
    match l {
        Level::Image => rgs_policy_host::Level::Image,
        Level::Patch => rgs_policy_host::Level::Patch,
    }
}

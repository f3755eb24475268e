//! `rgs plugin ...`: policy plugins (WebAssembly components).
//!
//! - `rgs plugin inspect PLUGIN`: metadata, WIT version, imports, size, sha256.
//! - `rgs plugin test PLUGIN --cases CASES.yaml`: runs fixtures, prints a table,
//!   exits 1 on a mismatch.
//! - `rgs plugin new NAME [--dir DIR]`: scaffolds a Rust plugin crate that builds
//!   and passes its test as generated.
//! - `rgs plugin build DIR`: builds that crate's component (`DIR/<name>.wasm`).

use anyhow::{Context, Result};
use rgs_policy_host::cases::{CasesFile, run as run_cases};
use rgs_policy_host::{HostOptions, PluginConfig, PolicyHost, inspect_file, level_name, scaffold};
use std::path::PathBuf;
use std::process::ExitCode;

/// Subcommands of `rgs plugin`.
#[derive(Debug, clap::Subcommand)]
pub enum PluginCmd {
    /// Prints a plugin's metadata, WIT version, imports, size and sha256.
    Inspect {
        /// The component (.wasm).
        plugin: PathBuf,
    },
    /// Runs a cases file (frame analyses, alpha, settings -> expected decisions).
    Test {
        /// The component (.wasm).
        plugin: PathBuf,
        /// The cases file (YAML).
        #[arg(long)]
        cases: PathBuf,
    },
    /// Scaffolds a new Rust plugin crate.
    New {
        /// Plugin name (lowercase letters, digits, `-`).
        name: String,
        /// Folder to create (default: ./NAME).
        #[arg(long)]
        dir: Option<PathBuf>,
        /// The SDK crate (default: plugins/sdk of the source tree rgs was built from).
        #[arg(long, env = "RGS_POLICY_SDK")]
        sdk: Option<PathBuf>,
    },
    /// Builds a plugin crate into a component (DIR/<name>.wasm).
    Build {
        /// The plugin crate folder.
        dir: PathBuf,
    },
}

/// Inspecting and testing check behaviour, not budgets: limits with room enough for an
/// interpreter (componentize-py's CPython starts afresh for every call).
fn roomy(mut cfg: PluginConfig) -> PluginConfig {
    cfg.time_per_call = std::time::Duration::from_secs(10);
    cfg.memory_limit_bytes = 256 << 20;
    cfg.fuel_per_call = 50_000_000_000;
    cfg
}

fn default_sdk() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("plugins")
        .join("sdk")
}

/// Runs `rgs plugin ...`.
pub fn run(cmd: &PluginCmd) -> Result<ExitCode> {
    match cmd {
        PluginCmd::Inspect { plugin } => inspect(plugin),
        PluginCmd::Test { plugin, cases } => {
            let host = PolicyHost::new(HostOptions::default())?;
            let file = CasesFile::load(cases)?;
            let base = roomy(PluginConfig::new(plugin, String::new()));
            let report = run_cases(&host, plugin, &file, &base)?;
            print!("{}", report.table());
            Ok(if report.all_passed() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
        PluginCmd::New { name, dir, sdk } => {
            let dir = dir.clone().unwrap_or_else(|| PathBuf::from(name));
            let sdk = sdk.clone().unwrap_or_else(default_sdk);
            let files = scaffold::new_plugin(&dir, name, &sdk)?;
            for f in files {
                println!("wrote {}", f.display());
            }
            println!(
                "next: cd {} && cargo test && rgs plugin build .",
                dir.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        PluginCmd::Build { dir } => {
            let out = scaffold::build_component(dir, None)?;
            let bytes =
                std::fs::read(&out).with_context(|| format!("reading {}", out.display()))?;
            println!(
                "wrote {} (sha256 {})",
                out.display(),
                rgs_policy_host::sha256_hex(&bytes)
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn inspect(plugin: &std::path::Path) -> Result<ExitCode> {
    let info = inspect_file(plugin)?;
    println!("file:     {}", plugin.display());
    println!("size:     {} bytes", info.size_bytes);
    println!("sha256:   {}", info.sha256);
    println!(
        "imports:  {}",
        if info.imports.is_empty() {
            "none".to_string()
        } else {
            info.imports.join(", ")
        }
    );
    println!("exports:  {}", info.exports.join(", "));
    let sandbox = match info
        .imports
        .iter()
        .find(|i| !rgs_policy_host::wasi::is_allowed_wasi_import(i))
    {
        _ if info.imports.is_empty() => rgs_policy_host::Sandbox::Pure.name().to_string(),
        None => rgs_policy_host::Sandbox::DenyAllWasi.name().to_string(),
        Some(bad) => format!("refused: `{bad}` is neither a policy type nor WASI 0.2"),
    };
    println!("sandbox:  {sandbox}");
    let host = PolicyHost::new(HostOptions::default())?;
    let mut cfg = roomy(PluginConfig::new(plugin, info.sha256.clone()));
    // Inspection must not need the plugin's settings or assets: metadata is read
    // before `init`, so an `init` refusal still shows the metadata.
    cfg.settings = serde_json::json!({});
    match host.load_metadata(&cfg) {
        Ok((wit, m)) => {
            println!("wit:      rgs:policy@{wit}");
            println!("name:     {}", m.name);
            println!("version:  {}", m.version);
            println!(
                "levels:   {}",
                m.levels
                    .iter()
                    .map(|l| level_name(*l))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            println!(
                "alpha:    {}",
                if m.needs_alpha { "needed" } else { "not used" }
            );
            println!("settings schema:\n{}", m.settings_schema);
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            eprintln!("error: {e}");
            Ok(ExitCode::from(1))
        }
    }
}

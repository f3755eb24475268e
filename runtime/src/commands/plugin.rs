//! `rgs plugin ...`: policy plugins (WebAssembly components).
//!
//! - `rgs plugin inspect PLUGIN`: metadata, WIT version, imports, size, sha256.
//! - `rgs plugin test PLUGIN --cases CASES.yaml [--profile P]`: runs fixtures (under P's
//!   limits for the plugin, else roomy ones), prints a table, exits 1 on a mismatch.
//! - `rgs plugin new NAME [--dir DIR] [--lang rust|python]`: scaffolds a Rust plugin crate
//!   (or a Python plugin, componentize-py) that builds and passes its tests as generated.
//! - `rgs plugin build DIR [--target-dir T]`: builds that plugin's component
//!   (`DIR/<name>.wasm`): cargo for a crate, componentize-py for a Python folder.
//! - `rgs plugin push / pull / sign / verify / keygen`: OCI registries and cosign
//!   signatures ([`super::plugin_registry`]).

use anyhow::{Context, Result};
// Inspecting and testing check behaviour, not budgets: limits with room enough for an
// interpreter (componentize-py's CPython starts afresh for every call).
use super::plugin_registry::{self as registry, RegistryArgs};
use rgs_policy_host::cases::{CasesFile, roomy, run as run_cases};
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
        /// Test under this profile's limits (memory, time and fuel per call, fail-safe) for
        /// the plugin: those of its policy that pins this component, else the actuating
        /// policy's. Without it the limits are roomy (10 s, 256 MiB, 50e9 fuel).
        #[arg(long)]
        profile: Option<PathBuf>,
    },
    /// Scaffolds a new plugin: a Rust crate, or a Python folder (componentize-py).
    New {
        /// Plugin name (lowercase letters, digits, `-`).
        name: String,
        /// Folder to create (default: ./NAME).
        #[arg(long)]
        dir: Option<PathBuf>,
        /// The plugin's language: `rust` (a crate with the SDK) or `python` (app.py, built
        /// by componentize-py against the WIT written beside it, DIR/wit/).
        #[arg(long, value_enum, default_value_t = Lang::Rust)]
        lang: Lang,
        /// An SDK crate on this machine (e.g. a checkout's plugins/rgs-sdk); by default the SDK
        /// and WIT this rgs was built with are written beside the plugin (DIR/rgs-sdk/), so
        /// the crate builds with nothing but rgs and cargo. Rust only.
        #[arg(long, env = "RGS_POLICY_SDK")]
        sdk: Option<PathBuf>,
    },
    /// Builds a plugin into a component (DIR/<name>.wasm): a crate with cargo, a Python
    /// folder (app.py, wit/) with componentize-py (from RGS_PYTHON's environment, else PATH).
    Build {
        /// The plugin's folder (relative to the current folder, or absolute).
        dir: PathBuf,
        /// Cargo's target folder; one shared by several plugins compiles their dependencies
        /// once (default: CARGO_TARGET_DIR, else DIR/target). Rust only.
        #[arg(long)]
        target_dir: Option<PathBuf>,
    },
    /// Pushes a component to an OCI registry as a plugin artifact (its metadata as
    /// annotations) and prints the `oci://REGISTRY/REPO@sha256:DIGEST` a profile pins.
    Push {
        /// The component (.wasm).
        plugin: PathBuf,
        /// Where: `oci://REGISTRY/REPO:TAG`.
        reference: String,
        #[command(flatten)]
        registry: RegistryArgs,
    },
    /// Fetches a plugin (by tag or digest) into the content-addressed plugin cache.
    Pull {
        /// `oci://REGISTRY/REPO:TAG` or `oci://REGISTRY/REPO@sha256:DIGEST`.
        reference: String,
        /// Also write the component to this file.
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Never touch the network: succeed only from the cache.
        #[arg(long)]
        offline: bool,
        #[command(flatten)]
        registry: RegistryArgs,
    },
    /// Signs a plugin with an ECDSA P-256 private key (unencrypted PKCS#8 PEM): an
    /// `oci://` plugin gets a cosign signature in its repository (`sha256-DIGEST.sig`), a
    /// local file a cosign `sign-blob` signature beside it (`FILE.sig`).
    Sign {
        /// A local .wasm or `oci://REGISTRY/REPO[:TAG|@sha256:DIGEST]`.
        plugin: String,
        /// The private key (PEM).
        #[arg(long)]
        key: PathBuf,
        #[command(flatten)]
        registry: RegistryArgs,
    },
    /// Checks a plugin's signature against public keys, as a profile's `plugins.trust`
    /// does at load; exits 1 when none of the keys signs it.
    Verify {
        /// A local .wasm (its `FILE.sig`) or an `oci://` plugin.
        plugin: String,
        /// Public keys (PEM `PUBLIC KEY`); any one of them suffices.
        #[arg(long = "key", required = true)]
        keys: Vec<PathBuf>,
        /// Never touch the network: the plugin and its signatures from the cache.
        #[arg(long)]
        offline: bool,
        #[command(flatten)]
        registry: RegistryArgs,
    },
    /// Writes a new signing key pair: PREFIX.key (private, PKCS#8 PEM) and PREFIX.pub.
    Keygen {
        /// The files' common prefix.
        prefix: PathBuf,
    },
}

/// The language of a new plugin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Lang {
    /// A Rust crate with the SDK (WIT 1.1).
    Rust,
    /// A Python module built by componentize-py (WIT 1.1).
    Python,
}

/// The configuration a profile gives `plugin` (limits, fail-safe, failures allowed): its
/// policy that pins this component's sha256, else the actuating policy's. The settings and
/// assets are the cases file's.
fn profile_limits(profile: &std::path::Path, plugin: &std::path::Path) -> Result<PluginConfig> {
    let plan = super::admitted_profile(profile)?;
    let bytes = std::fs::read(plugin).with_context(|| format!("reading {}", plugin.display()))?;
    let sha = rgs_policy_host::sha256_hex(&bytes);
    let spec = plan
        .policies
        .iter()
        .find(|s| s.config.sha256 == sha)
        .or_else(|| plan.policies.first())
        .context("the profile has no policy")?;
    let mut cfg = spec.config.clone();
    cfg.wasm_bytes = None;
    cfg.wasm_path = plugin.to_path_buf();
    cfg.sha256 = sha;
    Ok(cfg)
}

/// Runs `rgs plugin ...`.
pub fn run(cmd: &PluginCmd) -> Result<ExitCode> {
    match cmd {
        PluginCmd::Push {
            plugin,
            reference,
            registry: r,
        } => registry::push(plugin, reference, r),
        PluginCmd::Pull {
            reference,
            out,
            offline,
            registry: r,
        } => registry::pull(reference, out.as_deref(), *offline, r),
        PluginCmd::Sign {
            plugin,
            key,
            registry: r,
        } => registry::sign(plugin, key, r),
        PluginCmd::Verify {
            plugin,
            keys,
            offline,
            registry: r,
        } => registry::verify(plugin, keys, *offline, r),
        PluginCmd::Keygen { prefix } => registry::keygen(prefix),
        PluginCmd::Inspect { plugin } => inspect(plugin),
        PluginCmd::Test {
            plugin,
            cases,
            profile,
        } => {
            let host = PolicyHost::new(HostOptions::default())?;
            let file = CasesFile::load(cases)?;
            let base = match profile {
                Some(p) => profile_limits(p, plugin)?,
                None => roomy(PluginConfig::new(plugin, String::new())),
            };
            println!(
                "limits: {} MiB, {} ms and {} fuel per call",
                base.memory_limit_bytes >> 20,
                base.time_per_call.as_millis(),
                base.fuel_per_call
            );
            let report = run_cases(&host, plugin, &file, &base)?;
            print!("{}", report.table());
            println!("{}", report.usage());
            Ok(if report.all_passed() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
        PluginCmd::New {
            name,
            dir,
            lang,
            sdk,
        } => {
            let dir = dir.clone().unwrap_or_else(|| PathBuf::from(name));
            let files = match lang {
                Lang::Rust => {
                    let sdk = match sdk {
                        Some(path) => scaffold::Sdk::At(path),
                        None => scaffold::Sdk::Bundled,
                    };
                    scaffold::new_plugin(&dir, name, sdk)?
                }
                Lang::Python => scaffold::new_python_plugin(&dir, name)?,
            };
            for f in files {
                println!("wrote {}", f.display());
            }
            let first = match lang {
                Lang::Rust => "cargo test && ",
                Lang::Python => "",
            };
            println!(
                "next: cd {} && {first}rgs plugin build . && rgs plugin test {name}.wasm --cases cases.yaml",
                dir.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        PluginCmd::Build { dir, target_dir } => {
            let out = scaffold::build(dir, target_dir.as_deref())?;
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
    let wasi: Vec<&String> = info
        .imports
        .iter()
        .filter(|i| !rgs_policy_host::is_host_import(i))
        .collect();
    let sandbox = match wasi
        .iter()
        .find(|i| !rgs_policy_host::wasi::is_allowed_wasi_import(i))
    {
        _ if wasi.is_empty() => rgs_policy_host::Sandbox::Pure.name().to_string(),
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

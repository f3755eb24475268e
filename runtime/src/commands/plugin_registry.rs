//! `rgs plugin push / pull / sign / verify / keygen`: policy plugins as OCI artifacts and
//! their cosign signatures (`crates/registry`). Plain http only to a registry on this
//! machine (`localhost`, `127.0.0.1`, `[::1]`) unless `--insecure`.

use anyhow::{Context, Result, bail};
use rgs_policy_host::{HostOptions, PluginConfig, PolicyHost, level_name};
use rgs_registry::{Cache, PrivateKey, PublicKey, Reference, Resolver, TrustedKeys};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Options shared by the commands that reach a registry.
#[derive(Debug, Clone, clap::Args)]
pub struct RegistryArgs {
    /// The plugin cache (default: RGS_PLUGIN_CACHE, else $XDG_CACHE_HOME/rgs/plugins, else
    /// ~/.cache/rgs/plugins).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Plain http to a registry that is not on this machine.
    #[arg(long, env = "RGS_INSECURE_REGISTRY", value_parser = clap::builder::FalseyValueParser::new())]
    pub insecure: bool,
}

impl RegistryArgs {
    fn resolver(&self, offline: bool) -> Resolver {
        Resolver {
            cache: Cache::new(self.cache.clone().unwrap_or_else(Cache::default_root)),
            offline,
            insecure: self.insecure,
        }
    }
}

fn parse(reference: &str) -> Result<Reference> {
    Ok(Reference::parse(reference)?)
}

/// OCI annotations: key to value.
type Annotations = BTreeMap<String, String>;

/// The annotations a pushed plugin carries: its metadata, as `rgs plugin inspect` prints it.
fn annotations(plugin: &Path, bytes: &[u8]) -> Result<Annotations> {
    let host = PolicyHost::new(HostOptions::default())?;
    let sha = rgs_policy_host::sha256_hex(bytes);
    let mut cfg = rgs_policy_host::cases::roomy(PluginConfig::new(plugin, sha.clone()));
    cfg.settings = serde_json::json!({});
    let (wit, m) = host
        .load_metadata(&cfg)
        .with_context(|| format!("reading the metadata of {}", plugin.display()))?;
    let levels: Vec<&str> = m.levels.iter().map(|l| level_name(*l)).collect();
    Ok([
        ("org.opencontainers.image.title", m.name.clone()),
        ("org.opencontainers.image.version", m.version.clone()),
        ("dev.rgs.plugin.name", m.name),
        ("dev.rgs.plugin.version", m.version),
        ("dev.rgs.plugin.wit", format!("rgs:policy@{wit}")),
        ("dev.rgs.plugin.levels", levels.join(",")),
        ("dev.rgs.plugin.needs-alpha", m.needs_alpha.to_string()),
        ("dev.rgs.plugin.sha256", sha),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect())
}

/// `rgs plugin push FILE oci://REGISTRY/REPO:TAG`.
pub fn push(plugin: &Path, reference: &str, reg: &RegistryArgs) -> Result<ExitCode> {
    let r = parse(reference)?;
    if r.digest().is_some() || r.tag().is_none() {
        bail!(
            "push to a tag (`oci://REGISTRY/REPO:TAG`), not `{r}`: the digest is the registry's answer"
        );
    }
    let bytes = std::fs::read(plugin).with_context(|| format!("reading {}", plugin.display()))?;
    let notes = annotations(plugin, &bytes)?;
    let name = plugin
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "plugin.wasm".into());
    let client = rgs_registry::Client::new(&r, reg.insecure)?;
    let digest = client.push_plugin(&r, &bytes, &name, &notes)?;
    println!("pushed {} as {r}", plugin.display());
    println!("pin:    {}", r.with_digest(&digest));
    Ok(ExitCode::SUCCESS)
}

/// `rgs plugin pull oci://...` (by tag or digest) into the cache, optionally copied out.
pub fn pull(
    reference: &str,
    out: Option<&Path>,
    offline: bool,
    reg: &RegistryArgs,
) -> Result<ExitCode> {
    let r = parse(reference)?;
    let resolver = reg.resolver(offline);
    let (pinned, hit, fetched) = resolver.pull(&r)?;
    println!("{} {pinned}", if fetched { "pulled" } else { "cached" });
    println!("file:   {}", hit.path.display());
    println!("sha256: {}", hit.sha256);
    for (k, v) in rgs_registry::client::annotations(&hit.manifest) {
        println!("  {k}: {v}");
    }
    if let Some(out) = out {
        std::fs::write(out, &hit.bytes).with_context(|| format!("writing {}", out.display()))?;
        println!("wrote {}", out.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// `rgs plugin sign FILE|oci://... --key KEY`.
pub fn sign(plugin: &str, key: &Path, reg: &RegistryArgs) -> Result<ExitCode> {
    let k = PrivateKey::load(key)?;
    if plugin.starts_with(rgs_registry::reference::SCHEME) {
        let pinned = reg.resolver(false).sign(&parse(plugin)?, &k)?;
        println!(
            "signed {pinned} (signature at {})",
            rgs_registry::cosign::signature_tag(pinned.digest().unwrap_or_default())
        );
    } else {
        let path = Path::new(plugin);
        let bytes = std::fs::read(path).with_context(|| format!("reading {plugin}"))?;
        let sig = rgs_registry::signature_file(path);
        std::fs::write(&sig, format!("{}\n", k.sign(&bytes)))
            .with_context(|| format!("writing {}", sig.display()))?;
        println!("signed {plugin}: wrote {}", sig.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// `rgs plugin verify FILE|oci://...@sha256:... --key PUB...`: exit 1 when no key signs it.
pub fn verify(
    plugin: &str,
    keys: &[PathBuf],
    offline: bool,
    reg: &RegistryArgs,
) -> Result<ExitCode> {
    let keys = TrustedKeys::new(
        keys.iter()
            .map(|k| PublicKey::load(k))
            .collect::<Result<Vec<_>, _>>()?,
    );
    let res = if plugin.starts_with(rgs_registry::reference::SCHEME) {
        let resolver = reg.resolver(offline);
        let (pinned, _, _) = resolver.pull(&parse(plugin)?)?;
        resolver
            .verify(&pinned, &keys)
            .map(|k| (pinned.to_string(), k))
    } else {
        let path = Path::new(plugin);
        let bytes = std::fs::read(path).with_context(|| format!("reading {plugin}"))?;
        rgs_registry::verify_file(path, &bytes, &keys).map(|k| (plugin.to_string(), k))
    };
    match res {
        Ok((what, by)) => {
            println!("verified {what}: signed by {by}");
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            eprintln!("error: {e}");
            Ok(ExitCode::from(1))
        }
    }
}

/// `rgs plugin keygen PREFIX`: PREFIX.key (PKCS#8 PEM, mode 0600) and PREFIX.pub.
pub fn keygen(prefix: &Path) -> Result<ExitCode> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let key = PrivateKey::generate()?;
    let with = |ext: &str| {
        let mut s = prefix.as_os_str().to_os_string();
        s.push(ext);
        PathBuf::from(s)
    };
    let (priv_path, pub_path) = (with(".key"), with(".pub"));
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&priv_path)
        .with_context(|| {
            format!(
                "creating {} (an existing key is never overwritten)",
                priv_path.display()
            )
        })?;
    f.write_all(key.to_pem().as_bytes())
        .with_context(|| format!("writing {}", priv_path.display()))?;
    std::fs::write(&pub_path, key.public("").to_pem())
        .with_context(|| format!("writing {}", pub_path.display()))?;
    println!(
        "wrote {} (private, keep it off the boat) and {}",
        priv_path.display(),
        pub_path.display()
    );
    Ok(ExitCode::SUCCESS)
}

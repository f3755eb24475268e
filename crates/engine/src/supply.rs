//! The plugin supply of the one door ([`crate::admit`]): every `oci://` plugin of a profile
//! resolved (the content-addressed cache, else the registry, once; never the network
//! offline) and checked against its digests into the checked profile's verified files,
//! under its key, as a local plugin's bytes are; then, with `plugins.trust.keys`, every
//! plugin's signature. [`crate::plan::plan`] runs it for every command that runs a profile,
//! and `rgs validate` for its report, so the two never disagree.

use rgs_profile::{Diagnostic, Pass};

/// Where `oci://` plugins come from, and whether the network may be used for them.
#[derive(Debug, Clone)]
pub struct PluginSource {
    /// The content-addressed plugin cache ([`rgs_registry::Cache`]).
    pub cache: std::path::PathBuf,
    /// Never touch the network: a plugin or signature the cache lacks is refused.
    pub offline: bool,
    /// Plain http to any registry, not only this machine's.
    pub insecure: bool,
}

/// `RGS_OFFLINE=1`: every command runs from the plugin cache alone (a boat at sea).
pub const OFFLINE_VAR: &str = "RGS_OFFLINE";
/// `RGS_INSECURE_REGISTRY=1`: plain http to registries that are not on this machine.
pub const INSECURE_VAR: &str = "RGS_INSECURE_REGISTRY";

impl PluginSource {
    /// The cache of `RGS_PLUGIN_CACHE` (else `$XDG_CACHE_HOME/rgs/plugins`, else
    /// `~/.cache/rgs/plugins`); offline with `RGS_OFFLINE=1`; http to remote registries
    /// with `RGS_INSECURE_REGISTRY=1`.
    pub fn from_env() -> PluginSource {
        let flag = |k: &str| std::env::var_os(k).is_some_and(|v| v == "1");
        PluginSource {
            cache: rgs_registry::Cache::default_root(),
            offline: flag(OFFLINE_VAR),
            insecure: flag(INSECURE_VAR),
        }
    }

    fn resolver(&self) -> rgs_registry::Resolver {
        rgs_registry::Resolver {
            cache: rgs_registry::Cache::new(self.cache.clone()),
            offline: self.offline,
            insecure: self.insecure,
        }
    }
}

/// The plugins of a profile: the key of each `policy` and what it names.
fn plugin_refs(p: &rgs_profile::Profile) -> Vec<(String, &rgs_profile::PluginRef)> {
    let mut out = vec![("decision.policy".to_string(), &p.decision.policy)];
    for (i, s) in p.decision.shadow.iter().enumerate() {
        out.push((format!("decision.shadow[{i}].policy"), &s.policy));
    }
    out
}

/// The door's plugin supply, before the plan: every `oci://` plugin resolved (the cache,
/// else the registry, once; never the network when `offline`) and checked against its
/// digests into the checked profile's verified files, under its key, as a local plugin's
/// bytes are; then, with `plugins.trust.keys`, every plugin's signature checked (an OCI
/// plugin's cosign signature in its repository, a local file's `FILE.sig`). Each failure
/// is an error at the plugin's key naming the plugin and the keys, so a profile with one
/// does not run. Returns notes for `rgs validate` (where each plugin came from, who signed
/// it).
pub fn supply_plugins(checked: &mut rgs_profile::Checked, source: &PluginSource) -> Vec<String> {
    let resolver = source.resolver();
    let mut found = Vec::new();
    let mut notes = Vec::new();
    let profile = &checked.loaded.profile;
    let doc = &checked.loaded.document;
    let base = &checked.loaded.base_dir;
    let err = |code: &'static str, at: &str, msg: String| {
        Diagnostic::error(Pass::Plugin, code, at, msg).at(doc.value_position_of(at))
    };
    let mut keys = None;
    if let Some(trust) = profile.plugins.as_ref().and_then(|p| p.trust.as_ref()) {
        let mut loaded = Vec::new();
        for (i, k) in trust.keys.iter().enumerate() {
            match rgs_registry::PublicKey::load(&k.resolve(base)) {
                Ok(key) => loaded.push(key),
                Err(e) => found.push(err(
                    "trust-key",
                    &format!("plugins.trust.keys[{i}]"),
                    format!("trusted key `{k}`: {e}"),
                )),
            }
        }
        if loaded.len() == trust.keys.len() {
            keys = Some(rgs_registry::TrustedKeys::new(loaded));
        }
    }
    let mut pinned = Vec::new();
    for (key, plugin) in plugin_refs(profile) {
        match plugin {
            rgs_profile::PluginRef::Oci(oci) => {
                let reference = match rgs_registry::Reference::parse(oci.as_str()) {
                    Ok(r) => r,
                    Err(e) => {
                        found.push(err("plugin-reference", &key, e.to_string()));
                        continue;
                    }
                };
                match resolver.resolve(&reference) {
                    Ok((hit, fetched)) => {
                        notes.push(format!(
                            "plugin {oci} {} {}",
                            if fetched { "fetched into" } else { "read from" },
                            hit.path.display()
                        ));
                        pinned.push(rgs_profile::Pinned {
                            key: key.clone(),
                            path: hit.path,
                            sha256: hit.sha256,
                            bytes: hit.bytes.into(),
                        });
                    }
                    Err(e) => {
                        let code = match e {
                            rgs_registry::RegistryError::NotCached { .. } => "plugin-not-cached",
                            rgs_registry::RegistryError::DigestMismatch { .. } => "plugin-digest",
                            _ => "plugin-fetch",
                        };
                        found.push(err(code, &key, e.to_string()));
                        continue;
                    }
                }
                if let Some(keys) = &keys {
                    match resolver.verify(&reference, keys) {
                        Ok(by) => notes.push(format!("plugin {oci} signed by {by}")),
                        Err(e) => found.push(err("plugin-untrusted", &key, e.to_string())),
                    }
                }
            }
            rgs_profile::PluginRef::File(_) => {
                let (Some(keys), Some(p)) = (&keys, checked.pinned(&key)) else {
                    continue;
                };
                match rgs_registry::verify_file(&p.path, &p.bytes, keys) {
                    Ok(by) => notes.push(format!("plugin {} signed by {by}", p.path.display())),
                    Err(e) => found.push(err("plugin-untrusted", &key, e.to_string())),
                }
            }
        }
    }
    checked.pinned.extend(pinned);
    checked.diagnostics.extend(found);
    notes
}

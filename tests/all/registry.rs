//! Plugins in an OCI registry (issue 22 §3), through the `rgs` binary against a real
//! registry: Debian's `docker-registry` (distribution 2.8), started here on a free
//! 127.0.0.1 port with its storage in a temporary folder. Push a dist plugin, pull it by
//! digest, validate and run a profile that pins it as `oci://...@sha256:...`, run again
//! from the cache with the registry stopped (and `--offline`), a tampered blob refused, and
//! `plugins.trust`: a signed plugin accepted, an unsigned and a wrongly signed one refused
//! naming the plugin and the key, for an OCI plugin and for a local file.

use crate::common;

use common::fixtures::*;
use common::rgs;
use common::skip::skip;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Output};
use std::time::{Duration, Instant};

/// A registry of this test's own, killed when dropped.
struct Registry {
    child: Child,
    addr: String,
    store: PathBuf,
}

impl Registry {
    /// Starts `docker-registry` on a free port; `None` (after the skip line) without it.
    fn start(dir: &Path) -> Option<Registry> {
        let bin = ["/usr/bin/docker-registry", "/usr/sbin/docker-registry"]
            .into_iter()
            .map(PathBuf::from)
            .find(|p| p.is_file());
        let Some(bin) = bin else {
            skip(
                "Debian's docker-registry is not installed (`cargo xtask setup` installs it as root: apt-get install docker-registry)",
            );
            return None;
        };
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let addr = format!("127.0.0.1:{port}");
        let store = dir.join("store");
        std::fs::create_dir_all(&store).expect("mkdir");
        let config = dir.join("config.yml");
        std::fs::write(
            &config,
            format!(
                "version: 0.1\nlog:\n  level: error\nstorage:\n  filesystem:\n    rootdirectory: {}\n  delete:\n    enabled: true\nhttp:\n  addr: {addr}\n",
                store.display()
            ),
        )
        .expect("config");
        let child = std::process::Command::new(bin)
            .arg("serve")
            .arg(&config)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("docker-registry starts");
        let r = Registry { child, addr, store };
        let deadline = Instant::now() + Duration::from_secs(20);
        while !r.answers() {
            assert!(
                Instant::now() < deadline,
                "the registry never answered /v2/"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        Some(r)
    }

    fn answers(&self) -> bool {
        let Ok(mut s) = std::net::TcpStream::connect(&self.addr) else {
            return false;
        };
        let _ = s.set_read_timeout(Some(Duration::from_secs(2)));
        let req = format!("GET /v2/ HTTP/1.0\r\nHost: {}\r\n\r\n", self.addr);
        let mut resp = String::new();
        if s.write_all(req.as_bytes()).is_err() || s.read_to_string(&mut resp).is_err() {
            return false;
        }
        resp.starts_with("HTTP/1.0 200") || resp.starts_with("HTTP/1.1 200")
    }

    fn stop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// The stored bytes of blob `sha256:HEX`.
    fn blob_path(&self, digest: &str) -> PathBuf {
        let hex = digest.trim_start_matches("sha256:");
        self.store
            .join("docker/registry/v2/blobs/sha256")
            .join(&hex[..2])
            .join(hex)
            .join("data")
    }
}

impl Drop for Registry {
    fn drop(&mut self) {
        self.stop();
    }
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// `rgs ARGS` with the plugin cache in `cache`.
fn rgs_with(cache: &Path, args: &[&str]) -> Output {
    rgs()
        .env("RGS_PLUGIN_CACHE", cache)
        .env_remove("RGS_OFFLINE")
        .env("NO_COLOR", "1")
        .args(args)
        .output()
        .expect("rgs runs")
}

fn ok(out: &Output) -> String {
    let t = text(out);
    assert!(out.status.success(), "{t}");
    t
}

/// Pushes `plugins/dist/NAME.wasm` to `REGISTRY/reef/NAME:1.0`; returns its pin.
fn push(reg: &Registry, cache: &Path, name: &str) -> String {
    let wasm = plugin_path(name);
    let out = ok(&rgs_with(
        cache,
        &[
            "plugin",
            "push",
            wasm.to_str().expect("utf-8"),
            &format!("oci://{}/reef/{name}:1.0", reg.addr),
        ],
    ));
    out.lines()
        .find_map(|l| l.strip_prefix("pin:"))
        .map(|p| p.trim().to_string())
        .unwrap_or_else(|| panic!("no pin in:\n{out}"))
}

/// A profile (tiny model, one camera on `frames`) whose policy is `policy` (a YAML value),
/// with `extra` appended (e.g. `plugins:`).
fn profile(dir: &Path, frames: &Path, policy: &str, extra: &str) -> PathBuf {
    std::fs::create_dir_all(dir).expect("mkdir");
    let model = dir.join("tiny.onnx");
    if !model.is_file() {
        make_model(dir, "tiny");
    }
    let p = write_profile(dir, &Setup::new(model, one_camera(frames), dir.join("out")));
    let dist = plugin_path("patch-threshold");
    let line = format!(
        "  policy: {{ path: \"{}\", sha256: \"{}\" }}",
        dist.display(),
        sha256(&dist)
    );
    let body = std::fs::read_to_string(&p).expect("profile");
    assert!(body.contains(&line), "the fixture's policy line moved");
    let body = body.replace(&line, &format!("  policy: {policy}")) + extra;
    std::fs::write(&p, body).expect("write");
    p
}

fn validate(cache: &Path, profile: &Path, offline: bool) -> Output {
    let p = profile.to_str().expect("utf-8");
    let mut args = vec!["--log-level", "off", "validate", "--no-sources", p];
    if offline {
        args.insert(3, "--offline");
    }
    rgs_with(cache, &args)
}

#[test]
fn a_plugin_is_pushed_pulled_by_digest_and_runs_from_the_cache_with_the_registry_gone() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let Some(mut reg) = Registry::start(&tmp.path().join("registry")) else {
        return;
    };
    let cache = tmp.path().join("cache");
    let pin = push(&reg, &cache, "patch-threshold");
    assert!(pin.starts_with(&format!("oci://{}/reef/patch-threshold@sha256:", reg.addr)));

    // Pulled by digest into the content-addressed cache, the bytes the dist's.
    let pulled = ok(&rgs_with(&cache, &["plugin", "pull", &pin]));
    assert!(
        pulled.contains("dev.rgs.plugin.name: patch-threshold"),
        "{pulled}"
    );
    let digest = pin.rsplit_once("sha256:").expect("digest").1;
    let cached = cache.join("sha256").join(digest).join("plugin.wasm");
    assert_eq!(
        std::fs::read(&cached).expect("cached plugin"),
        std::fs::read(plugin_path("patch-threshold")).expect("dist")
    );

    // A profile pinning it validates and runs (a fresh cache: fetched at the door).
    let frames = tmp.path().join("frames");
    make_frames(&frames, 3);
    let prof = profile(tmp.path(), &frames, &format!("\"{pin}\""), "");
    let fresh = tmp.path().join("fresh-cache");
    let v = ok(&validate(&fresh, &prof, false));
    assert!(v.contains("fetched into"), "{v}");
    let run = |cache: &Path| {
        let _ = std::fs::remove_dir_all(tmp.path().join("out"));
        rgs_with(
            cache,
            &[
                "run",
                "--profile",
                prof.to_str().expect("utf-8"),
                "--progress",
                "never",
            ],
        )
    };
    ok(&run(&fresh));
    let log = std::fs::read_to_string(tmp.path().join("out/decisions.jsonl")).expect("log");
    assert_eq!(log.lines().count(), 3, "{log}");
    assert!(
        log.contains(&sha256(&plugin_path("patch-threshold"))),
        "the log records the plugin's sha256"
    );

    // The registry stops: the boat runs from the cache, offline too.
    reg.stop();
    ok(&run(&fresh));
    let v = ok(&validate(&fresh, &prof, true));
    assert!(v.contains("read from"), "{v}");
    // A cold cache offline: refused naming the reference; online, the fetch fails naming it.
    for offline in [true, false] {
        let cold = validate(&tmp.path().join(format!("cold-{offline}")), &prof, offline);
        let t = text(&cold);
        assert_eq!(cold.status.code(), Some(1), "{t}");
        let code = if offline {
            "plugin-not-cached"
        } else {
            "plugin-fetch"
        };
        assert!(t.contains(&format!("[{code}]")) && t.contains(&pin), "{t}");
    }
    // A tag alone is refused at parse time: a profile pins.
    let tagged = profile(
        &tmp.path().join("tagged"),
        &frames,
        &format!("\"oci://{}/reef/patch-threshold:1.0\"", reg.addr),
        "",
    );
    let t = text(&validate(&fresh, &tagged, true));
    assert!(t.contains("does not pin the plugin"), "{t}");
}

#[test]
fn a_tampered_blob_is_refused() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let Some(reg) = Registry::start(&tmp.path().join("registry")) else {
        return;
    };
    let cache = tmp.path().join("cache");
    let pin = push(&reg, &cache, "image-level");
    let blob = reg.blob_path(&format!("sha256:{}", sha256(&plugin_path("image-level"))));
    let mut bytes = std::fs::read(&blob).expect("the stored blob");
    let last = bytes.len() - 1;
    bytes[last] ^= 0xff;
    std::fs::write(&blob, bytes).expect("tamper");
    let out = rgs_with(&cache, &["plugin", "pull", &pin]);
    let t = text(&out);
    assert!(!out.status.success(), "{t}");
    assert!(
        t.contains("the plugin blob") && t.contains("tampered"),
        "{t}"
    );
    assert!(
        !cache
            .join("sha256")
            .join(pin.rsplit_once("sha256:").expect("d").1)
            .exists()
    );
}

#[test]
fn trust_keys_accept_a_signed_plugin_and_refuse_unsigned_or_wrongly_signed_ones() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let Some(mut reg) = Registry::start(&tmp.path().join("registry")) else {
        return;
    };
    let cache = tmp.path().join("cache");
    let keys = tmp.path().join("keys");
    std::fs::create_dir_all(&keys).expect("mkdir");
    for k in ["programme", "stranger"] {
        ok(&rgs_with(
            &cache,
            &["plugin", "keygen", keys.join(k).to_str().expect("utf-8")],
        ));
    }
    let key = |k: &str| keys.join(k).display().to_string();
    let trust = format!(
        "plugins:\n  trust:\n    keys: [\"{}\"]\n",
        key("programme.pub")
    );
    let frames = tmp.path().join("frames");
    make_frames(&frames, 1);
    let refused = |out: &Output, plugin: &str| {
        let t = text(out);
        assert_eq!(out.status.code(), Some(1), "{t}");
        assert!(t.contains("[plugin-untrusted]"), "{t}");
        assert!(
            t.contains(plugin) && t.contains("programme.pub"),
            "names the plugin and the key: {t}"
        );
        t
    };

    // OCI: unsigned, then signed by a stranger, then by the programme.
    let pin = push(&reg, &cache, "patch-threshold");
    let prof = profile(tmp.path(), &frames, &format!("\"{pin}\""), &trust);
    let t = refused(&validate(&cache, &prof, false), &pin);
    assert!(t.contains("no signature"), "{t}");
    let sign = |what: &str, k: &str| {
        ok(&rgs_with(
            &cache,
            &["plugin", "sign", what, "--key", &key(k)],
        ))
    };
    sign(&pin, "stranger.key");
    let t = refused(&validate(&cache, &prof, false), &pin);
    assert!(t.contains("none of its 1 signature(s)"), "{t}");
    sign(&pin, "programme.key");
    ok(&validate(&cache, &prof, false));
    let verified = ok(&rgs_with(
        &cache,
        &["plugin", "verify", &pin, "--key", &key("programme.pub")],
    ));
    assert!(verified.contains("signed by"), "{verified}");
    // The signatures were cached with the plugin: accepted offline, the registry gone.
    reg.stop();
    ok(&validate(&cache, &prof, true));

    // A local file: its signature is FILE.sig beside it (cosign's sign-blob format).
    let local = tmp.path().join("local");
    std::fs::create_dir_all(&local).expect("mkdir");
    let wasm = local.join("patch-threshold.wasm");
    std::fs::copy(plugin_path("patch-threshold"), &wasm).expect("copy");
    let policy = format!(
        "{{ path: \"{}\", sha256: \"{}\" }}",
        wasm.display(),
        sha256(&wasm)
    );
    let prof = profile(&local, &frames, &policy, &trust);
    let w = wasm.display().to_string();
    let t = refused(&validate(&cache, &prof, true), &w);
    assert!(t.contains("does not exist"), "{t}");
    sign(&w, "stranger.key");
    refused(&validate(&cache, &prof, true), &w);
    sign(&w, "programme.key");
    ok(&validate(&cache, &prof, true));
    // `rgs run` goes through the same door.
    ok(&rgs_with(
        &cache,
        &[
            "run",
            "--profile",
            prof.to_str().expect("utf-8"),
            "--progress",
            "never",
        ],
    ));
}

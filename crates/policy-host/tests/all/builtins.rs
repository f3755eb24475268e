//! The shipped built-in components (plugins/dist/) loaded by the real host:
//! metadata, profile checks, their cases files, and agreement with the same
//! policy code compiled natively.

use crate::common;

use common::sdk::to_sdk;

use common::{dist, frame, workspace_root};
use rgs_policy_host::cases::{CasesFile, run};
use rgs_policy_host::{
    HostOptions, InitMode, Level, LoadError, PluginConfig, PolicyHost, ProfileCheckError,
};

fn host() -> PolicyHost {
    PolicyHost::new(HostOptions::default()).expect("host")
}

#[test]
fn builtins_pass_their_cases() {
    let host = host();
    let mut failed = Vec::new();
    for name in ["image-level", "patch-threshold", "spatial-aggregation"] {
        let (path, _) = dist(name);
        let cases_path = workspace_root()
            .join("plugins")
            .join(name)
            .join("cases.yaml");
        let file = CasesFile::load(&cases_path).expect("cases file loads");
        // Cases check decisions, not timing: a budget that a loaded CI machine meets.
        let mut base = PluginConfig::new(&path, String::new());
        base.time_per_call = std::time::Duration::from_secs(2);
        let report = run(&host, &path, &file, &base).unwrap_or_else(|e| panic!("{name}: {e}"));
        println!("{}", report.table());
        assert_eq!(report.plugin, name);
        if !report.all_passed() {
            failed.push(name);
        }
    }
    assert!(failed.is_empty(), "cases failed for {failed:?}");
}

#[test]
fn metadata_and_profile_checks() {
    let host = host();
    let (path, sha) = dist("patch-threshold");
    let p = host.load(&PluginConfig::new(&path, &sha)).expect("loads");
    let m = p.metadata();
    assert_eq!(m.name, "patch-threshold");
    assert_eq!(m.levels, vec![Level::Patch]);
    assert!(m.needs_alpha);
    assert_eq!(p.wit_version(), "1.0.0");
    assert_eq!(p.sha256(), sha);
    let schema: serde_json::Value =
        serde_json::from_str(&m.settings_schema).expect("schema is JSON");
    assert_eq!(schema["properties"]["ratio"]["default"], "paper");
    assert!(p.check_profile(Level::Patch, Some(0.4)).is_ok());
    assert!(matches!(
        p.check_profile(Level::Image, Some(0.4)),
        Err(ProfileCheckError::Level { .. })
    ));
    assert!(matches!(
        p.check_profile(Level::Patch, None),
        Err(ProfileCheckError::AlphaMissing { .. })
    ));
}

#[test]
fn bad_settings_and_missing_assets_are_refused_at_load() {
    let host = host();
    let (path, sha) = dist("patch-threshold");
    let mut cfg = PluginConfig::new(&path, &sha);
    cfg.settings = serde_json::json!({"ratio": "median"});
    // The host checks the settings against the plugin's declared schema before `init`.
    let e = host.load(&cfg).unwrap_err();
    match &e {
        LoadError::SettingsRejected { problems, .. } => {
            assert_eq!(problems.len(), 1, "{e}");
            assert_eq!(problems[0].pointer, "/ratio");
            assert!(problems[0].message.contains("median"), "{e}");
        }
        other => panic!("expected SettingsRejected, got {other}"),
    }

    let (path, sha) = dist("spatial-aggregation");
    let e = host
        .load(&PluginConfig::new(&path, &sha))
        .unwrap_err()
        .to_string();
    assert!(e.contains("needs the weights asset `weights`"), "{e}");
    let mut cfg = PluginConfig::new(&path, &sha);
    cfg.assets = vec![("weights".to_string(), b"RGSW\x02\0\0\0".to_vec())];
    let e = host.load(&cfg).unwrap_err().to_string();
    assert!(e.contains("format version 2"), "{e}");
}

#[test]
fn builtins_start_from_their_initialised_image_and_decide_as_with_init_per_frame() {
    // The spatial CNN with its weights asset: `init` parses ~160 KB of weights once, and
    // every frame's fresh instance decides exactly as one that ran `init` itself.
    let (path, sha) = dist("spatial-aggregation");
    let mut cfg = PluginConfig::new(&path, &sha);
    cfg.assets = vec![(
        "weights".to_string(),
        std::fs::read(workspace_root().join("plugins/spatial-aggregation/ramp-weights.rgsw"))
            .expect("ramp weights"),
    )];
    cfg.time_per_call = std::time::Duration::from_secs(2);
    let once = host().load(&cfg).expect("loads");
    assert_eq!(once.init_mode(), &InitMode::Once);
    let per_frame_host = PolicyHost::new(HostOptions {
        init_once: false,
        ..HostOptions::default()
    })
    .expect("host");
    let per_frame = per_frame_host.load(&cfg).expect("loads");
    assert!(matches!(per_frame.init_mode(), InitMode::EveryFrame { .. }));
    let (mut once, mut per_frame) = (once, per_frame);
    for i in 0..30u64 {
        let d = (i as usize * 5) % 29;
        let f = frame(
            i,
            Some(0.3),
            &[
                ("port", d, (i as usize) % (29 - d)),
                ("starboard", 28 - d, 0),
            ],
        );
        let (a, b) = (once.decide(&f), per_frame.decide(&f));
        assert!(!a.fail_safe && !b.fail_safe, "{:?} {:?}", a.cause, b.cause);
        assert_eq!(a.decision, b.decision, "frame {i}");
    }
    let (path, sha) = dist("patch-threshold");
    let p = host().load(&PluginConfig::new(&path, &sha)).expect("loads");
    assert_eq!(p.init_mode(), &InitMode::Once);
}

#[test]
fn component_decides_like_native_code() {
    use rgs_policy_sdk::Policy;
    let host = host();
    let (path, sha) = dist("patch-threshold");
    let mut wasm = host.load(&PluginConfig::new(&path, &sha)).expect("loads");
    let mut native = rgs_policy_patch_threshold::PatchThreshold::init("{}", vec![]).expect("init");
    let mut seed = 0x2545F4914F6CDD1Du64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 40) as usize
    };
    for i in 0..200 {
        let d1 = next() % 29;
        let c1 = next() % (29 - d1);
        let d2 = next() % 29;
        let alpha = (next() % 100) as f32 / 100.0;
        let f = frame(i, Some(alpha), &[("port", d1, c1), ("starboard", d2, 0)]);
        let out = wasm.decide(&f);
        assert!(!out.fail_safe, "{:?}", out.cause);
        let sdk_frame = to_sdk(&f);
        let n = native.decide(&sdk_frame).expect("native decides");
        assert_eq!(out.decision.deploy, n.deploy, "frame {i}");
        assert_eq!(out.decision.score, n.score, "frame {i}");
        assert_eq!(out.decision.reason, n.reason, "frame {i}");
        assert_eq!(out.decision.sides.len(), n.sides.len());
    }
}

#[test]
fn precompiled_cache_is_used_and_checked() {
    let dir = tempfile::tempdir().expect("tempdir");
    let opts = HostOptions {
        cache_dir: Some(dir.path().to_path_buf()),
        ..HostOptions::default()
    };
    let host = PolicyHost::new(opts.clone()).expect("host");
    let (path, sha) = dist("image-level");
    host.load(&PluginConfig::new(&path, &sha))
        .expect("first load compiles");
    let art = dir
        .path()
        .join(format!("{sha}-{}.cwasm", host.engine_key()));
    assert!(art.exists(), "cache artifact written at {}", art.display());
    let t = std::time::Instant::now();
    let host2 = PolicyHost::new(opts.clone()).expect("host");
    host2
        .load(&PluginConfig::new(&path, &sha))
        .expect("cached load");
    println!("load from cache: {:?}", t.elapsed());
    // A corrupted artifact is detected by its checksum and replaced (by a host that has
    // not compiled the plugin yet: one that has keeps the component it compiled).
    let mut b = std::fs::read(&art).expect("read");
    let n = b.len() / 2;
    b[n] ^= 0x55;
    std::fs::write(&art, &b).expect("write");
    host2
        .load(&PluginConfig::new(&path, &sha))
        .expect("loads the component it compiled");
    assert_eq!(std::fs::read(&art).expect("read"), b, "not read again");
    let host3 = PolicyHost::new(opts).expect("host");
    let mut p = host3
        .load(&PluginConfig::new(&path, &sha))
        .expect("recompiles");
    let f = {
        let mut f = frame(0, None, &[("port", 1, 0)]);
        f.level = Level::Image;
        f.cameras[0].rows = 1;
        f.cameras[0].cols = 1;
        f.cameras[0].probs = vec![0.1, 0.1, 0.8];
        f
    };
    assert!(p.decide(&f).decision.deploy);
    assert_ne!(
        std::fs::read(&art).expect("read"),
        b,
        "corrupt artifact replaced"
    );
}

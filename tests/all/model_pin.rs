//! `rgs model pin` through the binary (issue 23 §3): a new profile that runs another model,
//! pinned by path and sha256, every other line of the profile as written, and passing the
//! same door as `rgs validate`; a model that does not fit the profile leaves no file.

use crate::common::{repo_root, run_in};

#[test]
fn a_model_is_pinned_into_a_new_profile_that_validates_and_a_misfit_writes_nothing() {
    let root = repo_root();
    let tmp = tempfile::tempdir().expect("tempdir");
    // A copy of the shipped layout: the profile beside its own models and plugins.
    for (dir, files) in [
        ("profiles", &["patch-threshold.yaml"][..]),
        (
            "models",
            &[
                "mnv2-human-patch.onnx",
                "mnv2-human-patch.int8.onnx",
                "mnv2-human-image.onnx",
            ][..],
        ),
        ("plugins/dist", &["patch-threshold.wasm"][..]),
    ] {
        std::fs::create_dir_all(tmp.path().join(dir)).expect("mkdir");
        for f in files {
            std::fs::copy(root.join(dir).join(f), tmp.path().join(dir).join(f)).expect("copy");
        }
    }
    std::fs::create_dir_all(tmp.path().join("demo/frames/down")).expect("mkdir");
    let root_copy = tmp.path().to_path_buf();
    let profile = root_copy.join("profiles/patch-threshold.yaml");
    let model = root_copy.join("models/mnv2-human-patch.int8.onnx");
    let out = tmp.path().join("profiles/patch-threshold-int8.yaml");
    let o = pin(&root, &model, &profile, &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let old = std::fs::read_to_string(&profile).expect("profile");
    let new = std::fs::read_to_string(&out).expect("new profile");
    let sha = crate::common::fixtures::sha256(&model);
    assert!(new.contains(&format!("sha256: \"{sha}\"")), "{new}");
    let rel = pathdiff(&model, out.parent().expect("folder"));
    assert!(new.contains(&format!("path: \"{rel}\"")), "{rel}\n{new}");
    // Every other line as written (comments included).
    let differ: Vec<(&str, &str)> = old
        .lines()
        .zip(new.lines())
        .filter(|(a, b)| a != b)
        .collect();
    assert_eq!(differ.len(), 2, "{differ:?}");
    assert_eq!(old.lines().count(), new.lines().count());
    let v = run_in(&root, &["validate", out.to_str().expect("utf-8")]);
    assert!(v.status.success(), "{}", String::from_utf8_lossy(&v.stdout));

    // An image-level model does not fit a patch profile: refused, nothing written.
    let misfit = root_copy.join("models/mnv2-human-image.onnx");
    let out2 = tmp.path().join("profiles/misfit.yaml");
    let o = pin(&root, &misfit, &profile, &out2);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("no profile written"), "{stderr}");
    assert!(!out2.exists());
    let left: Vec<_> = std::fs::read_dir(out2.parent().expect("folder"))
        .expect("folder")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert_eq!(
        left.len(),
        2,
        "the profile and the first pinned one: {left:?}"
    );
    // A new profile in another folder would leave its other paths dangling: refused.
    let o = pin(&root, &model, &profile, &tmp.path().join("elsewhere.yaml"));
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("goes beside it"));
    // And an existing profile is not overwritten.
    let o = pin(&root, &model, &profile, &out);
    assert_eq!(o.status.code(), Some(2));
}

/// `rgs model pin MODEL --profile PROFILE --out OUT`.
fn pin(
    root: &std::path::Path,
    model: &std::path::Path,
    profile: &std::path::Path,
    out: &std::path::Path,
) -> std::process::Output {
    let s = |p: &std::path::Path| p.to_str().expect("utf-8").to_string();
    let args = [
        "model".to_string(),
        "pin".to_string(),
        s(model),
        "--profile".to_string(),
        s(profile),
        "--out".to_string(),
        s(out),
    ];
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    run_in(root, &refs)
}

/// `to` relative to the folder `from`, as the profile writes it.
fn pathdiff(to: &std::path::Path, from: &std::path::Path) -> String {
    let to = std::fs::canonicalize(to).expect("model");
    let from = std::fs::canonicalize(from).expect("folder");
    let a: Vec<_> = to.components().collect();
    let b: Vec<_> = from.components().collect();
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut parts: Vec<String> = (common..b.len()).map(|_| "..".to_string()).collect();
    parts.extend(
        a[common..]
            .iter()
            .map(|c| c.as_os_str().to_string_lossy().to_string()),
    );
    parts.join("/")
}

//! The committed components (plugins/dist/, pinned by sha256 in the profiles)
//! must be exactly what a fresh, path-independent build produces
//! (`cargo xtask plugins` writes target-plugins/components/). On drift: if the
//! change is intended, `cargo xtask plugins --bless` and update the pins.

use crate::common;

use common::{dist, workspace_root};

#[test]
fn dist_is_reproducible() {
    let fresh_dir = workspace_root().join("target-plugins").join("components");
    let mut drift = Vec::new();
    for name in ["image-level", "patch-threshold", "spatial-aggregation"] {
        let (path, sha) = dist(name);
        let committed = std::fs::read(&path).expect("committed component");
        assert_eq!(
            rgs_policy_host::sha256_hex(&committed),
            sha,
            "plugins/dist/SHA256SUMS is out of date for {name}"
        );
        let fresh_path = fresh_dir.join(format!("{name}.wasm"));
        let fresh = std::fs::read(&fresh_path).unwrap_or_else(|e| {
            panic!(
                "no fresh build at {} ({e}): run `cargo xtask plugins` (or `cargo xtask setup`) first",
                fresh_path.display()
            )
        });
        println!(
            "{name}: committed {sha}, fresh {}",
            rgs_policy_host::sha256_hex(&fresh)
        );
        if fresh != committed {
            drift.push(name);
        }
    }
    assert!(
        drift.is_empty(),
        "fresh builds of {drift:?} differ from plugins/dist/: if intended, run `cargo xtask plugins --bless` and update the sha256 pins"
    );
}

//! Test helpers: real components built from WAT core modules with the real
//! `wit-component` encoder, frames, and the shipped built-ins.
#![allow(dead_code)]

use rgs_policy_host::{Camera, FrameAnalysis, Level};
use std::path::PathBuf;

#[path = "../../../../tests/common/skip.rs"]
pub mod skip;

pub mod sdk;
pub mod wat_plugins;

#[allow(unused_imports)]
pub use wat_plugins::{WIT_V1, component};

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .and_then(|p| p.parent())
        .map(PathBuf::from)
        .expect("crate is two levels below the workspace root")
}

/// A 4x7 patch frame: `d` deploy patches, `c` coral, rest no_deploy, per side given.
pub fn frame(index: u64, alpha: Option<f32>, sides: &[(&str, usize, usize)]) -> FrameAnalysis {
    let cameras = sides
        .iter()
        .map(|(side, d, c)| {
            let mut probs = Vec::with_capacity(84);
            for i in 0..28 {
                let p: [f32; 3] = if i < *d {
                    [0.1, 0.1, 0.8]
                } else if i < d + c {
                    [0.1, 0.8, 0.1]
                } else {
                    [0.8, 0.1, 0.1]
                };
                probs.extend_from_slice(&p);
            }
            Camera {
                id: format!("{side}-0"),
                side: side.to_string(),
                rows: 4,
                cols: 7,
                probs,
            }
        })
        .collect();
    FrameAnalysis {
        frame_index: index,
        timestamp_ns: Some(1_700_000_000_000_000_000 + index * 200_000_000),
        level: Level::Patch,
        classes: vec!["no_deploy".into(), "coral".into(), "deploy".into()],
        alpha,
        cameras,
    }
}

/// sha256 pins of the committed built-ins, from `plugins/dist/SHA256SUMS`.
pub fn dist(name: &str) -> (PathBuf, String) {
    let dir = workspace_root().join("plugins").join("dist");
    let sums = std::fs::read_to_string(dir.join("SHA256SUMS")).expect("plugins/dist/SHA256SUMS");
    let file = format!("{name}.wasm");
    let sha = sums
        .lines()
        .find_map(|l| {
            let (s, f) = l.split_once("  ")?;
            (f == file).then(|| s.to_string())
        })
        .unwrap_or_else(|| panic!("{file} not in SHA256SUMS"));
    (dir.join(file), sha)
}

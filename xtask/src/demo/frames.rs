//! The demo frames: one folder `demo/frames/<camera>` for every camera folder a shipped
//! profile names, each the reef scene of `demo/make_frames.py` as that camera sees it.
//! A folder is made again when the generator or its arguments changed since it was made.

use crate::{python, util};
use anyhow::{Context, Result, bail};
use sha2::{Digest, Sha256};
use std::collections::BTreeSet;
use std::path::Path;

/// Frames per camera: 16.5 m of track at 0.5 m per frame (`demo/reef.py` lays out the reef).
pub const COUNT: usize = 32;

/// The cameras `demo/make_frames.py --camera` draws.
const CAMERAS: &[&str] = &["down", "port", "starboard"];

/// Every shipped profile (`profiles/*.yaml`) as (file name, text), sorted by name.
pub fn shipped_profiles(root: &Path) -> Result<Vec<(String, String)>> {
    let dir = root.join("profiles");
    let mut out = Vec::new();
    for entry in std::fs::read_dir(&dir).with_context(|| format!("reading {}", dir.display()))? {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == "yaml") {
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("reading {}", path.display()))?;
            let name = path
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default();
            out.push((name, text));
        }
    }
    out.sort();
    if out.is_empty() {
        bail!("no profile in {}", dir.display());
    }
    Ok(out)
}

/// The names that follow `prefix` in `text` (up to the first character that cannot be in a
/// file name of the repository: not alphanumeric, `-`, `_` or `.`).
pub fn names_after(text: &str, prefix: &str) -> BTreeSet<String> {
    text.match_indices(prefix)
        .map(|(at, _)| {
            text[at + prefix.len()..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
                .collect::<String>()
        })
        .filter(|n| !n.is_empty())
        .collect()
}

/// Makes `demo/frames/<camera>` for every camera folder that a shipped profile names.
pub fn ensure(root: &Path) -> Result<()> {
    let mut cameras = BTreeSet::new();
    for (profile, text) in shipped_profiles(root)? {
        for cam in names_after(&text, "demo/frames/") {
            if !CAMERAS.contains(&cam.as_str()) {
                bail!(
                    "profiles/{profile} names demo/frames/{cam}, a camera that demo/make_frames.py does not draw (it draws {})",
                    CAMERAS.join(", ")
                );
            }
            cameras.insert(cam);
        }
    }
    for cam in &cameras {
        ensure_camera(root, cam)?;
    }
    Ok(())
}

/// Makes `demo/frames/<camera>` unless it holds what the current generator makes.
fn ensure_camera(root: &Path, camera: &str) -> Result<()> {
    let frames = root.join("demo").join("frames");
    let dir = frames.join(camera);
    let count = COUNT.to_string();
    let out = dir.to_string_lossy().to_string();
    let args = [
        "demo/make_frames.py",
        out.as_str(),
        "--scene",
        "reef",
        "--camera",
        camera,
        "--count",
        count.as_str(),
    ];
    let stamp = frames.join(format!(".{camera}.stamp"));
    let wanted = fingerprint(root, &args[2..])?;
    if dir.is_dir() && std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) {
        return Ok(());
    }
    if dir.exists() {
        std::fs::remove_dir_all(&dir).with_context(|| format!("removing {}", dir.display()))?;
    }
    let py = python::venv_python(root).to_string_lossy().to_string();
    util::run(root, &py, &args)?;
    std::fs::write(&stamp, wanted).with_context(|| format!("writing {}", stamp.display()))
}

/// SHA-256 of the generator's sources and the arguments it is run with.
fn fingerprint(root: &Path, args: &[&str]) -> Result<String> {
    let mut h = Sha256::new();
    for src in ["make_frames.py", "reef.py"] {
        let p = root.join("demo").join(src);
        h.update(std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?);
    }
    h.update(args.join(" ").as_bytes());
    Ok(hex::encode(h.finalize()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_after_a_prefix_stop_at_the_path_end() {
        let text = "a: { folder: ../demo/frames/port }\nb: ../demo/frames/starboard\n# demo/frames/\nc: \"../demo/frames/down\"";
        let got: Vec<String> = names_after(text, "demo/frames/").into_iter().collect();
        assert_eq!(got, ["down", "port", "starboard"]);
    }

    #[test]
    fn every_shipped_profile_names_frames_the_generator_draws() {
        let root = crate::workspace_root();
        let profiles = shipped_profiles(&root).expect("profiles");
        assert!(profiles.len() > 1, "{profiles:?}");
        let mut named = BTreeSet::new();
        for (name, text) in &profiles {
            for cam in names_after(text, "demo/frames/") {
                assert!(CAMERAS.contains(&cam.as_str()), "{name}: {cam}");
                named.insert(cam);
            }
        }
        assert!(named.contains("down"), "{named:?}");
    }
}

//! `rgs model pin MODEL --profile P --out NEW`: a new profile that is P with its classifier
//! model replaced by MODEL (path relative to NEW, and MODEL's sha256), every other line as
//! written. NEW goes through the same door as `rgs validate` (schema, pins, the model's
//! contract with the profile, the plugins) before it is kept: a model that does not fit the
//! profile leaves no file.

use anyhow::{Context, Result, bail};
use std::path::{Component, Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `rgs model pin`.
#[derive(Debug, clap::Args)]
pub struct PinArgs {
    /// The new model (ONNX), e.g. what `rgs-train` just wrote.
    pub model: PathBuf,
    /// The profile to start from.
    #[arg(long, short)]
    pub profile: PathBuf,
    /// Where the new profile goes, in the profile's own folder (its other paths stay
    /// relative to that folder); refused if it exists, unless `--force`.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub force: bool,
}

/// `to` relative to the folder `from` (both made absolute first).
fn relative(to: &Path, from: &Path) -> PathBuf {
    let abs = |p: &Path| {
        std::fs::canonicalize(p).unwrap_or_else(|_| {
            std::env::current_dir()
                .map(|d| d.join(p))
                .unwrap_or_else(|_| p.to_path_buf())
        })
    };
    let (to, from) = (abs(to), abs(from));
    let a: Vec<Component> = to.components().collect();
    let b: Vec<Component> = from.components().collect();
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &a[common..] {
        out.push(c.as_os_str());
    }
    out
}

/// The byte offset of 1-based `line`:`column` (characters) in `text`.
fn offset(text: &str, line: u64, column: u64) -> Option<usize> {
    let start: usize = text
        .split_inclusive('\n')
        .take(line.saturating_sub(1) as usize)
        .map(str::len)
        .sum();
    let rest = text.get(start..)?;
    let col = rest
        .char_indices()
        .nth(column.saturating_sub(1) as usize)
        .map(|(i, _)| i)?;
    Some(start + col)
}

/// The length of the YAML scalar starting at `at` (quoted, or plain up to `,` `}` `]`, a
/// comment or the end of the line).
fn scalar_len(text: &str, at: usize) -> usize {
    let rest = &text[at..];
    let line = rest.split('\n').next().unwrap_or("");
    match line.chars().next() {
        Some(q @ ('"' | '\'')) => line[1..].find(q).map_or(line.len(), |e| e + 2),
        _ => {
            let end = line
                .find([',', '}', ']'])
                .or_else(|| line.find(" #"))
                .unwrap_or(line.len());
            line[..end].trim_end().len()
        }
    }
}

/// `text` with the scalars at `edits` (key path, new value) replaced, as quoted strings.
fn replace(
    text: &str,
    doc: &rgs_profile::yaml::Document,
    edits: &[(&str, String)],
) -> Result<String> {
    let mut spans = Vec::new();
    for (key, value) in edits {
        let pos = doc
            .value_positions
            .get(*key)
            .with_context(|| format!("the profile has no `{key}` to replace"))?;
        let at = offset(text, pos.line, pos.column)
            .with_context(|| format!("`{key}` at {}:{}", pos.line, pos.column))?;
        spans.push((at, scalar_len(text, at), value));
    }
    spans.sort_by_key(|s| std::cmp::Reverse(s.0));
    let mut out = text.to_string();
    for (at, len, value) in spans {
        out.replace_range(at..at + len, &format!("{:?}", value));
    }
    Ok(out)
}

/// Runs `rgs model pin`.
pub fn run(a: &PinArgs) -> Result<ExitCode> {
    if a.out.exists() && !a.force {
        bail!("{} exists (give --force to replace it)", a.out.display());
    }
    let text =
        std::fs::read_to_string(&a.profile).with_context(|| a.profile.display().to_string())?;
    // The profile to start from passes the door itself (its document gives the positions).
    let plan = super::plan_profile(&a.profile)?;
    let doc = &plan.document;
    let sha = rgs_profile::sha256_file(&a.model)
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.model.display()))?;
    let parent = |p: &Path| {
        let f = p
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."))
            .to_path_buf();
        std::fs::canonicalize(&f).unwrap_or(f)
    };
    let folder = parent(&a.out);
    if folder != parent(&a.profile) {
        bail!(
            "--out {} is not in the folder of {}: its cameras, plugins and outputs are written relative to that folder, so the new profile goes beside it",
            a.out.display(),
            a.profile.display()
        );
    }
    let folder = folder.as_path();
    let rel = relative(&a.model, folder);
    let new = replace(
        &text,
        doc,
        &[
            ("classifier.model.path", rel.display().to_string()),
            ("classifier.model.sha256", sha.clone()),
        ],
    )?;
    // Written beside, checked by the door, then renamed into place.
    let tmp = folder.join(format!(
        ".{}.partial",
        a.out
            .file_name()
            .map_or("profile".into(), |n| n.to_string_lossy())
    ));
    std::fs::write(&tmp, &new).with_context(|| tmp.display().to_string())?;
    // `rgs validate --no-sources` (the cameras are the boat's, not this machine's): the
    // model's contract with the profile, the pins, the plugins.
    let opts = rgs_engine::validate::ValidateOptions {
        no_sources: true,
        ..Default::default()
    };
    let report = rgs_engine::validate::validate_input(
        &rgs_engine::validate::Input::File(tmp.clone()),
        &opts,
        &mut rgs_engine::validate::CheckCache::default(),
    );
    let refused = match report {
        Ok(r) if r.errors() == 0 => None,
        Ok(r) => {
            super::print_refusal(&r);
            Some(format!("{} error(s)", r.errors()))
        }
        Err(e) => Some(e.to_string()),
    };
    if let Some(why) = refused {
        let _ = std::fs::remove_file(&tmp);
        bail!(
            "{} with {} does not pass `rgs validate` ({why}): no profile written",
            a.profile.display(),
            a.model.display()
        );
    }
    std::fs::rename(&tmp, &a.out).with_context(|| a.out.display().to_string())?;
    eprintln!(
        "rgs model pin: {} written: classifier.model {} (sha256 {sha})",
        a.out.display(),
        rel.display()
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalars_are_replaced_in_place_quoted_or_plain() {
        let text =
            "classifier:\n  model: { path: ../m.onnx, sha256: \"abc\" } # the model\n  x: 1\n";
        let doc = rgs_profile::yaml::parse(text).expect("yaml");
        let out = replace(
            text,
            &doc,
            &[
                ("classifier.model.path", "new/m2.onnx".into()),
                ("classifier.model.sha256", "def".into()),
            ],
        )
        .expect("replaced");
        assert_eq!(
            out,
            "classifier:\n  model: { path: \"new/m2.onnx\", sha256: \"def\" } # the model\n  x: 1\n"
        );
        assert_eq!(
            relative(Path::new("/a/b/c.onnx"), Path::new("/a/d")),
            PathBuf::from("../b/c.onnx")
        );
    }
}

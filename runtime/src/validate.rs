//! `rgs validate`: checks profiles the way a programme's CI needs.
//!
//! Pass 1 reads and parses (YAML syntax, budgets, the profile's shape); pass 2 checks what
//! the profile means (references, hashes, consistency). Each file gets a [`FileReport`];
//! the output formats in [`crate::report`] render them.

use rgs_profile::{Diagnostic, SemanticOptions, SourceText};
use std::path::{Path, PathBuf};

/// What to check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ValidateOptions {
    /// Only pass 1 (YAML and the profile's shape, as the JSON Schema sees it): no file
    /// references are opened.
    pub schema_only: bool,
}

/// One input as given on the command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Input {
    /// A file.
    File(PathBuf),
    /// Standard input.
    Stdin,
}

/// The findings for one profile.
#[derive(Debug, Clone)]
pub struct FileReport {
    /// The name shown (path as given, or `<stdin>`).
    pub name: String,
    /// The profile's `name`, when it parsed.
    pub profile_name: Option<String>,
    /// The text, for snippets (absent when it could not be taken as text).
    pub text: Option<String>,
    /// Every finding, errors first, then by position.
    pub diagnostics: Vec<Diagnostic>,
}

impl FileReport {
    /// True when no finding is an error.
    pub fn is_valid(&self) -> bool {
        !self.diagnostics.iter().any(Diagnostic::is_error)
    }
    /// Number of errors.
    pub fn errors(&self) -> usize {
        self.diagnostics.iter().filter(|d| d.is_error()).count()
    }
    /// Number of warnings.
    pub fn warnings(&self) -> usize {
        self.diagnostics.len() - self.errors()
    }
}

/// An input that could not be read at all.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// A path that does not exist or cannot be listed.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A directory without any profile in it.
    #[error("{0}: no *.yaml or *.yml files in this directory")]
    EmptyDir(PathBuf),
    /// Reading a profile failed.
    #[error(transparent)]
    Read(#[from] rgs_profile::ReadError),
}

/// Expands the command line's paths: directories become every `*.yaml` / `*.yml` under
/// them (sorted), `-` is standard input.
pub fn expand_inputs(args: &[PathBuf]) -> Result<Vec<Input>, InputError> {
    let mut out = Vec::new();
    for a in args {
        if a.as_os_str() == "-" {
            out.push(Input::Stdin);
            continue;
        }
        let meta = std::fs::metadata(a).map_err(|source| InputError::Io {
            path: a.clone(),
            source,
        })?;
        if meta.is_dir() {
            let mut found = Vec::new();
            walk(a, &mut found)?;
            found.sort();
            if found.is_empty() {
                return Err(InputError::EmptyDir(a.clone()));
            }
            out.extend(found.into_iter().map(Input::File));
        } else {
            out.push(Input::File(a.clone()));
        }
    }
    Ok(out)
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), InputError> {
    let rd = std::fs::read_dir(dir).map_err(|source| InputError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    for entry in rd {
        let entry = entry.map_err(|source| InputError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let p = entry.path();
        let ft = entry.file_type().map_err(|source| InputError::Io {
            path: p.clone(),
            source,
        })?;
        if ft.is_dir() {
            walk(&p, out)?;
        } else if matches!(
            p.extension().and_then(|e| e.to_str()),
            Some("yaml") | Some("yml")
        ) {
            out.push(p);
        }
    }
    Ok(())
}

/// Reads one input.
pub fn read_input(input: &Input) -> Result<SourceText, InputError> {
    Ok(match input {
        Input::File(p) => rgs_profile::read_file(p)?,
        Input::Stdin => {
            let cwd = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
            rgs_profile::read_stream(std::io::stdin().lock(), "<stdin>", &cwd)?
        }
    })
}

/// Validates one profile's text.
pub fn validate_source(src: SourceText, opts: ValidateOptions) -> FileReport {
    let SourceText {
        name,
        base_dir,
        text,
    } = src;
    let text = match text {
        Ok(t) => t,
        Err(d) => {
            return FileReport {
                name,
                profile_name: None,
                text: None,
                diagnostics: vec![d],
            };
        }
    };
    let mut diagnostics = Vec::new();
    let mut profile_name = None;
    match rgs_profile::parse(&text) {
        Err(d) => diagnostics.push(d),
        Ok(parsed) => {
            profile_name = Some(parsed.profile.name.to_string());
            if !opts.schema_only {
                let report = rgs_profile::check(
                    &parsed.profile,
                    &parsed.document,
                    &base_dir,
                    SemanticOptions { check_files: true },
                );
                diagnostics.extend(report.diagnostics);
            }
        }
    }
    diagnostics.sort_by_key(|d| {
        (
            d.severity,
            d.position.map(|p| (p.line, p.column)).unwrap_or((0, 0)),
        )
    });
    FileReport {
        name,
        profile_name,
        text: Some(text),
        diagnostics,
    }
}

//! Load once, check once: the two steps every command that runs a profile goes through,
//! the same ones `rgs validate` reports on (in the manner of Spin's loader, which resolves a
//! manifest once into the locked application the runtime consumes).
//!
//! - [`load`] reads the profile (file or standard input) under the reading budgets, parses
//!   it and keeps its text, its document (for positions) and its base directory, resolved
//!   once.
//! - [`check`] runs the semantic pass and verifies every pin against the bytes it reads;
//!   those bytes are kept in the [`Checked`] profile, so what was hashed is what runs.

use crate::diagnostic::Diagnostic;
use crate::load::{ReadError, SourceText, parse, read_file, read_stream};
use crate::model::Profile;
use crate::semantic::{Pinned, SemanticOptions};
use crate::yaml::Document;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Where a profile comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ProfileInput {
    /// A file; relative paths in it resolve against its directory.
    File(PathBuf),
    /// Standard input; relative paths resolve against the current directory.
    Stdin,
}

impl ProfileInput {
    /// `-` is standard input, anything else a file.
    pub fn from_arg(arg: &Path) -> ProfileInput {
        if arg.as_os_str() == "-" {
            ProfileInput::Stdin
        } else {
            ProfileInput::File(arg.to_path_buf())
        }
    }

    /// Reads the input's text (under the size budget).
    pub fn read(&self) -> Result<SourceText, ReadError> {
        match self {
            ProfileInput::File(p) => read_file(p),
            ProfileInput::Stdin => {
                let cwd = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
                read_stream(std::io::stdin().lock(), "<stdin>", &cwd)
            }
        }
    }
}

/// A profile read and parsed: its text, document and base directory, resolved once.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The name shown in messages (the path as given, or `<stdin>`).
    pub name: String,
    /// The directory relative paths resolve against.
    pub base_dir: PathBuf,
    /// The text that was parsed.
    pub text: String,
    /// sha256 of `text` (what the decision log records as the profile's hash).
    pub sha256: String,
    /// The typed profile.
    pub profile: Profile,
    /// The YAML document (positions of keys for later findings).
    pub document: Document,
}

/// A profile whose text or shape is wrong: the diagnostic says where.
#[derive(Debug, Clone)]
pub struct Unloadable {
    /// The name shown in messages.
    pub name: String,
    /// The text, when it could be taken as text (for snippets).
    pub text: Option<String>,
    /// What is wrong.
    pub diagnostic: Diagnostic,
}

/// Why a profile could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The input could not be read at all.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The input was read but is not a well-formed profile.
    #[error("{}: {}", .0.name, .0.diagnostic.message)]
    Invalid(Box<Unloadable>),
}

/// Reads and parses a profile (pass 1: budgets, YAML, the profile's shape).
pub fn load(input: &ProfileInput) -> Result<Loaded, LoadError> {
    let src = input.read()?;
    load_source(src).map_err(LoadError::Invalid)
}

/// Parses text already read (see [`load`]).
pub fn load_source(src: SourceText) -> Result<Loaded, Box<Unloadable>> {
    let SourceText {
        name,
        base_dir,
        text,
    } = src;
    let text = match text {
        Ok(t) => t,
        Err(diagnostic) => {
            return Err(Box::new(Unloadable {
                name,
                text: None,
                diagnostic,
            }));
        }
    };
    match parse(&text) {
        Ok(parsed) => Ok(Loaded {
            name,
            base_dir,
            sha256: hex::encode(Sha256::digest(text.as_bytes())),
            text,
            profile: parsed.profile,
            document: parsed.document,
        }),
        Err(diagnostic) => Err(Box::new(Unloadable {
            name,
            text: Some(text),
            diagnostic,
        })),
    }
}

/// A loaded profile after the semantic pass, with the verified bytes of every pinned file.
#[derive(Debug, Clone)]
pub struct Checked {
    /// What was loaded.
    pub loaded: Loaded,
    /// Every finding of the semantic pass (errors and warnings), in check order.
    pub diagnostics: Vec<Diagnostic>,
    /// The pinned files whose bytes matched their pin.
    pub pinned: Vec<Pinned>,
}

impl Checked {
    /// The profile.
    pub fn profile(&self) -> &Profile {
        &self.loaded.profile
    }

    /// The verified file of a reference (`classifier.model`, `decision.policy`,
    /// `decision.assets.NAME`, `decision.shadow[0].policy`, ...).
    pub fn pinned(&self, key: &str) -> Option<&Pinned> {
        self.pinned.iter().find(|p| p.key == key)
    }

    /// True when a finding is an error: such a profile does not run.
    pub fn has_errors(&self) -> bool {
        self.diagnostics.iter().any(Diagnostic::is_error)
    }
}

/// Pass 2: what the profile means and every pin verified against the bytes read (kept); not
/// the cameras' sources ([`check_with`] and [`SemanticOptions::with_sources`] for those).
pub fn check(loaded: Loaded) -> Checked {
    check_with(loaded, SemanticOptions::default())
}

/// [`check`] with options: the cameras' sources too, for `rgs run` and `rgs validate`.
pub fn check_with(loaded: Loaded, opts: SemanticOptions) -> Checked {
    let report = crate::semantic::check(&loaded.profile, &loaded.document, &loaded.base_dir, opts);
    Checked {
        loaded,
        diagnostics: report.diagnostics,
        pinned: report.verified_files,
    }
}

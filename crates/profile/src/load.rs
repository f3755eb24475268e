//! Reading a profile: bytes -> text -> YAML document -> typed [`Profile`].
//!
//! Reading never panics and never runs away on hostile input: the file size is checked
//! before it is read, non-UTF-8 or binary bytes are refused with their offset, and the YAML
//! parser runs under the budgets of [`crate::yaml`].

use crate::diagnostic::{Diagnostic, Pass, Position};
use crate::hints;
use crate::model::Profile;
use crate::yaml::{self, Document, MAX_PROFILE_BYTES};
use std::io::Read;
use std::path::{Path, PathBuf};

/// A profile's text and where it came from.
#[derive(Debug, Clone)]
pub struct SourceText {
    /// The name shown in messages (the path as given, or `<stdin>`).
    pub name: String,
    /// The directory that relative paths in the profile are resolved against.
    pub base_dir: PathBuf,
    /// The text (valid UTF-8), or the reason it could not be taken as text.
    pub text: Result<String, Diagnostic>,
}

/// Why a file could not be read at all (`rgs validate` exits 2 on these).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read (the message quotes the I/O error, which is
    /// therefore not also exposed as the error's source).
    #[error("cannot read {path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        error: std::io::Error,
    },
    /// The path is not a regular file (a FIFO, socket, device or directory): refused before
    /// it is opened for reading, so that nothing blocks on it.
    #[error("cannot read {path}: it is a {kind}, not a regular file (a profile is a regular file)")]
    NotRegular {
        /// The path.
        path: PathBuf,
        /// `directory`, `FIFO`, `socket`, `block device`, `character device`.
        kind: &'static str,
    },
}

/// What a file that is not a regular one is.
fn kind_of_file(ft: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if ft.is_dir() {
        "directory"
    } else if ft.is_fifo() {
        "FIFO"
    } else if ft.is_socket() {
        "socket"
    } else if ft.is_block_device() {
        "block device"
    } else if ft.is_char_device() {
        "character device"
    } else {
        "special file"
    }
}

/// Reads a profile file, refusing what is not a regular file (a FIFO, socket, device or
/// directory: before it is opened, so nothing blocks), huge or binary files before parsing.
///
/// The size is checked from the metadata before a byte is read, and at most one byte more
/// than the budget is read (a file that grows meanwhile is still refused as too large).
pub fn read_file(path: &Path) -> Result<SourceText, ReadError> {
    use std::os::unix::fs::OpenOptionsExt;
    let io = |error| ReadError::Io {
        path: path.to_path_buf(),
        error,
    };
    let not_regular = |ft: std::fs::FileType| ReadError::NotRegular {
        path: path.to_path_buf(),
        kind: kind_of_file(ft),
    };
    // stat (a link is followed to what it names) before open: opening a FIFO for reading
    // blocks until a writer comes.
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(not_regular(meta.file_type()));
    }
    // Opened without blocking in case a FIFO or device was put in its place since, and
    // checked again on the open file.
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
        .map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(not_regular(meta.file_type()));
    }
    let base_dir = path
        .parent()
        .map(|p| {
            if p.as_os_str().is_empty() {
                PathBuf::from(".")
            } else {
                p.to_path_buf()
            }
        })
        .unwrap_or_else(|| PathBuf::from("."));
    let name = path.display().to_string();
    if meta.len() > MAX_PROFILE_BYTES as u64 {
        return Ok(SourceText {
            name,
            base_dir,
            text: Err(too_big(meta.len())),
        });
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(MAX_PROFILE_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    let text = if bytes.len() > MAX_PROFILE_BYTES {
        Err(too_big(bytes.len() as u64))
    } else {
        bytes_to_text(bytes)
    };
    Ok(SourceText {
        name,
        base_dir,
        text,
    })
}

/// Reads a profile from a reader (standard input); relative paths resolve against `base_dir`.
pub fn read_stream(
    mut reader: impl Read,
    name: &str,
    base_dir: &Path,
) -> Result<SourceText, ReadError> {
    let mut bytes = Vec::new();
    (&mut reader)
        .take(MAX_PROFILE_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(|error| ReadError::Io {
            path: PathBuf::from(name),
            error,
        })?;
    let text = if bytes.len() > MAX_PROFILE_BYTES {
        Err(too_big(bytes.len() as u64))
    } else {
        bytes_to_text(bytes)
    };
    Ok(SourceText {
        name: name.to_string(),
        base_dir: base_dir.to_path_buf(),
        text,
    })
}

fn too_big(len: u64) -> Diagnostic {
    Diagnostic::error(
        Pass::Read,
        "file-too-large",
        "",
        format!(
            "the file is {len} bytes; a profile is at most {MAX_PROFILE_BYTES} bytes (1 MiB): is this really a profile?"
        ),
    )
}

fn bytes_to_text(bytes: Vec<u8>) -> Result<String, Diagnostic> {
    let text = String::from_utf8(bytes).map_err(|e| {
        let offset = e.utf8_error().valid_up_to();
        let bytes = e.as_bytes();
        let pos = position_of_offset(bytes, offset);
        Diagnostic::error(
            Pass::Read,
            "not-utf8",
            "",
            format!("the file is not UTF-8 text (invalid byte at offset {offset}): is this really a profile?"),
        )
        .at(Some(pos))
    })?;
    if let Some(offset) =
        text.find(|c: char| c == '\0' || (c.is_control() && !matches!(c, '\n' | '\r' | '\t')))
    {
        let pos = position_of_offset(text.as_bytes(), offset);
        return Err(Diagnostic::error(
            Pass::Read,
            "binary-content",
            "",
            format!(
                "the file contains a control character at offset {offset}: profiles are plain text"
            ),
        )
        .at(Some(pos)));
    }
    Ok(text)
}

fn position_of_offset(bytes: &[u8], offset: usize) -> Position {
    let before = &bytes[..offset.min(bytes.len())];
    let line = before.iter().filter(|b| **b == b'\n').count() as u64 + 1;
    let line_start = before
        .iter()
        .rposition(|b| *b == b'\n')
        .map(|i| i + 1)
        .unwrap_or(0);
    let column = String::from_utf8_lossy(&before[line_start..])
        .chars()
        .count() as u64
        + 1;
    Position { line, column }
}

/// A parsed profile with the positions of its keys.
#[derive(Debug, Clone)]
pub struct ParsedProfile {
    /// The typed profile.
    pub profile: Profile,
    /// The YAML document it came from (for positions of later findings).
    pub document: Document,
}

/// Parses profile text (pass 1: YAML syntax and the profile's shape).
///
/// Returns the first shape error; YAML gives no way to go on after a syntax error, and
/// serde stops at the first type error.
pub fn parse(text: &str) -> Result<ParsedProfile, Diagnostic> {
    if text.trim().is_empty()
        || text
            .lines()
            .all(|l| l.trim().is_empty() || l.trim_start().starts_with('#'))
    {
        return Err(Diagnostic::error(
            Pass::Read,
            "empty",
            "",
            "the profile is empty: it needs at least `version: 1`, `name`, `vessel`, `classifier`, `cameras`, `decision`, `dispenser` and `outputs`",
        )
        .at(Some(Position { line: 1, column: 1 })));
    }
    let document = yaml::parse(text).map_err(|e| {
        let message = match hints::yaml_hint(&e.message, text, e.position) {
            Some(hint) => format!("{} (hint: {hint})", e.message),
            None => e.message,
        };
        Diagnostic::error(Pass::Read, "yaml", "", message).at(e.position)
    })?;
    if !document.value.is_object() {
        return Err(Diagnostic::error(
            Pass::Schema,
            "not-a-mapping",
            "",
            format!(
                "the profile must be a mapping of keys (`version: 1`, `name: ...`), not {}",
                kind_of(&document.value)
            ),
        )
        .at(document.value_position_of("")));
    }
    match serde_path_to_error::deserialize::<_, Profile>(document.value.clone()) {
        Ok(profile) => Ok(ParsedProfile { profile, document }),
        Err(e) => Err(shape_error(&document, e)),
    }
}

fn kind_of(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "an empty value",
        serde_json::Value::Bool(_) => "a boolean",
        serde_json::Value::Number(_) => "a number",
        serde_json::Value::String(_) => "a string",
        serde_json::Value::Array(_) => "a list",
        serde_json::Value::Object(_) => "a mapping",
    }
}

fn shape_error(doc: &Document, e: serde_path_to_error::Error<serde_json::Error>) -> Diagnostic {
    let mut path = e.path().to_string();
    if path == "." {
        path.clear();
    }
    let raw = e.inner().to_string();
    let (code, message, pos_path) = if let Some(field) = between(&raw, "unknown field `", "`") {
        // serde_path_to_error reports the unknown key itself as the last path segment.
        let key_path = if path.ends_with(&field) {
            path.clone()
        } else {
            yaml::join_key(&path, &field)
        };
        let expected = raw.split_once(", expected ").map(|(_, rest)| rest);
        let guess = expected
            .and_then(|rest| hints::did_you_mean(&field, &hints::backticked(rest)))
            .map(|g| format!(": did you mean `{g}`?"))
            .unwrap_or_default();
        let expected = expected
            .map(|rest| format!(" (expected {rest})"))
            .unwrap_or_default();
        path = key_path.clone();
        (
            "unknown-key",
            format!("unknown key `{field}`{guess}{expected}"),
            key_path,
        )
    } else if let Some(field) = between(&raw, "missing field `", "`") {
        (
            "missing-key",
            format!("missing required key `{field}`"),
            path.clone(),
        )
    } else if raw.starts_with("unknown variant") {
        let guess = between(&raw, "unknown variant `", "`").and_then(|v| {
            let (_, rest) = raw.split_once(", expected ")?;
            hints::did_you_mean(&v, &hints::backticked(rest))
                .map(|g| format!(" (did you mean `{g}`?)"))
        });
        (
            "unknown-value",
            format!("{}{}", tidy(&raw), guess.unwrap_or_default()),
            path.clone(),
        )
    } else if raw.starts_with("invalid type")
        || raw.starts_with("invalid value")
        || raw.starts_with("invalid length")
    {
        ("wrong-type", tidy(&raw), path.clone())
    } else {
        ("invalid-value", tidy(&raw), path.clone())
    };
    let position = if code == "unknown-key" || code == "missing-key" {
        doc.position_of(&pos_path)
    } else {
        doc.value_position_of(&pos_path)
    };
    Diagnostic::error(Pass::Schema, code, path, message).at(position)
}

fn between(s: &str, start: &str, end: &str) -> Option<String> {
    let i = s.find(start)? + start.len();
    let j = s[i..].find(end)? + i;
    Some(s[i..j].to_string())
}

/// Rewrites serde's type names into words an operator reads.
fn tidy(raw: &str) -> String {
    let mut s = raw.to_string();
    for (from, to) in [
        ("expected f64", "expected a number"),
        ("expected u64", "expected a whole number"),
        ("expected u32", "expected a whole number"),
        ("expected u16", "expected a whole number"),
        (
            "expected a nonzero u64",
            "expected a whole number greater than 0",
        ),
        (
            "expected a nonzero u32",
            "expected a whole number greater than 0",
        ),
        (
            "expected a nonzero u16",
            "expected a whole number greater than 0",
        ),
        ("expected a string", "expected text"),
        ("expected a map", "expected a mapping"),
        ("type: sequence", "type: list"),
        ("type: map", "type: mapping"),
        ("expected a boolean", "expected true or false"),
        ("floating point", "number"),
        ("integer", "number"),
    ] {
        s = s.replace(from, to);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `read_file` on `path` from another thread: its result, or `None` when it did not
    /// return (a read that blocks) before the deadline.
    fn read_or_hang(path: &Path) -> Option<Result<SourceText, ReadError>> {
        let (tx, rx) = std::sync::mpsc::channel();
        let p = path.to_path_buf();
        std::thread::spawn(move || {
            let _ = tx.send(read_file(&p));
        });
        rx.recv_timeout(std::time::Duration::from_secs(20)).ok()
    }

    #[test]
    fn only_regular_files_are_read() {
        let dir = tempfile::tempdir().expect("tempdir");
        let fifo = dir.path().join("fifo.yaml");
        let st = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .expect("mkfifo");
        assert!(st.success());
        let sock = dir.path().join("sock.yaml");
        let _listener = std::os::unix::net::UnixListener::bind(&sock).expect("bind");
        let link = dir.path().join("link.yaml");
        std::os::unix::fs::symlink(&fifo, &link).expect("symlink");
        for (p, kind) in [
            (fifo.as_path(), "FIFO"),
            (sock.as_path(), "socket"),
            (link.as_path(), "FIFO"),
            (dir.path(), "directory"),
            (Path::new("/dev/zero"), "character device"),
        ] {
            let r = read_or_hang(p).unwrap_or_else(|| panic!("{} blocked", p.display()));
            let e = r.expect_err("refused");
            assert!(
                matches!(&e, ReadError::NotRegular { kind: k, .. } if *k == kind),
                "{}: {e}",
                p.display()
            );
            let msg = e.to_string();
            assert!(
                msg.contains(&p.display().to_string()) && msg.contains("not a regular file"),
                "{msg}"
            );
        }
    }

    #[test]
    fn the_size_is_checked_before_reading() {
        let dir = tempfile::tempdir().expect("tempdir");
        // 4 GiB, sparse: refused on its metadata, never read.
        let big = dir.path().join("big.yaml");
        let f = std::fs::File::create(&big).expect("create");
        f.set_len(4 << 30).expect("set_len");
        let src = read_file(&big).expect("read");
        let d = src.text.expect_err("too big");
        assert_eq!(d.code, "file-too-large");
        assert!(d.message.contains("4294967296 bytes"), "{}", d.message);
        // One byte over the budget.
        let over = dir.path().join("over.yaml");
        std::fs::write(&over, vec![b'#'; MAX_PROFILE_BYTES + 1]).expect("write");
        assert!(read_file(&over).expect("read").text.is_err());
        let ok = dir.path().join("ok.yaml");
        std::fs::write(&ok, "version: 1\n").expect("write");
        assert_eq!(
            read_file(&ok).expect("read").text.expect("text"),
            "version: 1\n"
        );
    }
}

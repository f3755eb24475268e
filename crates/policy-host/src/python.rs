//! A Python plugin's mistake, said in the plugin's terms.
//!
//! componentize-py turns an uncaught Python exception, or a value its runtime cannot convert
//! to the WIT type (a `dict` where a `Decision` belongs), into a Rust panic inside its own
//! runtime, and so into a trap; what it wrote to stderr is all the host gets:
//!
//! ```text
//! Traceback (most recent call last):
//!   File "/0/app.py", line 48, in decide
//!   File "/0/app.py", line 16, in ratio
//! ZeroDivisionError: division by zero
//!
//! thread '<unnamed>' (1) panicked at runtime/src/lib.rs:1293:29:
//! Python function threw an unexpected exception
//! ```
//!
//! or, for a returned value of the wrong type (checked after the function returned, so
//! there is no Python frame and no line of the plugin to point at):
//!
//! ```text
//! thread '<unnamed>' (1) panicked at runtime/src/lib.rs:1662:66:
//! called `Result::unwrap()` on an `Err` value: PyErr { type: <class 'AttributeError'>,
//! value: AttributeError("'dict' object has no attribute 'reason'"), traceback: None }
//! ```
//!
//! [`explain`] reads either into one line naming the export (`decide`, `init`,
//! `metadata`), the exception or the wrong type and what was expected, the plugin's own
//! `file:line` (componentize-py names the folders given with `-p` `/0/`, `/1/`, ...) and the
//! traceback's last frames. Every piece is escaped and cut ([`crate::text::bounded`]); the
//! caller bounds the whole as any failure cause.

use crate::store::Export;
use crate::text::bounded;

/// Most frames of the traceback quoted.
const LAST_FRAMES: usize = 4;

/// Most bytes of one quoted piece (an exception's text, a file name).
const PIECE_BYTES: usize = 240;

/// The WIT records a Python policy returns, with their fields as componentize-py names
/// the attributes (it reads a record's fields from the last one first).
const RECORDS: [(&str, &[&str]); 3] = [
    (
        "Decision",
        &["deploy", "score", "sides", "coverage", "reason"],
    ),
    ("SideDecision", &["side", "deploy", "score"]),
    (
        "PluginMetadata",
        &[
            "name",
            "version",
            "levels",
            "settings_schema",
            "needs_alpha",
        ],
    ),
];

/// One frame of a traceback.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Frame {
    file: String,
    line: u32,
    function: String,
}

impl Frame {
    /// Whether the file is the plugin's own (under a folder componentize-py was given with
    /// `-p`, which it names `/0/`, `/1/`, ...), not the interpreter's library.
    fn is_plugin_code(&self) -> bool {
        own_path(&self.file).is_some()
    }

    /// `app.py:16 in ratio` (the plugin's files without componentize-py's `/N/`).
    fn show(&self) -> String {
        let file = own_path(&self.file).unwrap_or(&self.file);
        format!(
            "{}:{} in {}",
            bounded(file, PIECE_BYTES / 2),
            self.line,
            bounded(&self.function, PIECE_BYTES / 4)
        )
    }
}

/// `app.py` of `/0/app.py`: the path below componentize-py's `-p` folder.
fn own_path(file: &str) -> Option<&str> {
    let rest = file.strip_prefix('/')?;
    let (dir, path) = rest.split_once('/')?;
    (!dir.is_empty() && dir.bytes().all(|b| b.is_ascii_digit())).then_some(path)
}

/// The cause of a trap of a Python plugin while it ran `export`, from what it wrote to
/// stderr; `None` when stderr holds neither a Python traceback nor componentize-py's
/// conversion error.
pub(crate) fn explain(export: Export, stderr: &str) -> Option<String> {
    traceback(export, stderr).or_else(|| conversion(export, stderr))
}

/// `  File "/0/app.py", line 48, in decide`.
fn parse_frame(line: &str) -> Option<Frame> {
    let rest = line.trim_start().strip_prefix("File \"")?;
    let (file, rest) = rest.split_once("\", line ")?;
    let (number, function) = match rest.split_once(", in ") {
        Some((n, f)) => (n, f.trim()),
        None => (rest.trim(), "?"),
    };
    Some(Frame {
        file: file.to_string(),
        line: number.trim().parse().ok()?,
        function: function.to_string(),
    })
}

/// An uncaught exception: the last traceback in stderr.
fn traceback(export: Export, stderr: &str) -> Option<String> {
    let lines: Vec<&str> = stderr.lines().collect();
    let start = lines
        .iter()
        .rposition(|l| l.trim_end() == "Traceback (most recent call last):")?;
    let mut frames = Vec::new();
    let mut exception = None;
    for line in &lines[start + 1..] {
        if let Some(f) = parse_frame(line) {
            frames.push(f);
        } else if !(line.starts_with(' ') || line.trim().is_empty()) {
            // past the frames (and the source lines and `^^^` markers a traceback may
            // carry): the exception
            exception = Some(line.trim());
            break;
        }
    }
    let exception = exception.filter(|e| !e.starts_with("thread '"))?;
    let mut text = format!(
        "`{}` raised {}",
        export.name(),
        bounded(exception, PIECE_BYTES)
    );
    match frames.iter().rev().find(|f| f.is_plugin_code()) {
        Some(own) => text.push_str(&format!(" at {}", own.show())),
        None => text.push_str(" (no line of the plugin's own code in the traceback)"),
    }
    if !frames.is_empty() {
        let from = frames.len().saturating_sub(LAST_FRAMES);
        let shown: Vec<String> = frames[from..].iter().map(Frame::show).collect();
        text.push_str(&format!(
            "; traceback (most recent call last){}: {}",
            if from > 0 { ", last frames" } else { "" },
            shown.join(" > ")
        ));
    }
    Some(text)
}

/// componentize-py's `PyErr { type: <class 'T'>, value: T(MESSAGE), traceback: ... }`:
/// `(T, MESSAGE)`, the message without its Python quotes.
fn py_err(stderr: &str) -> Option<(&str, String)> {
    let at = stderr.rfind("PyErr { type: <class '")?;
    let rest = &stderr[at + "PyErr { type: <class '".len()..];
    let (ty, rest) = rest.split_once("'>, value: ")?;
    let value = match rest.rfind(", traceback: ") {
        Some(end) => &rest[..end],
        None => rest.lines().next().unwrap_or_default(),
    };
    let inner = value
        .strip_prefix(ty)
        .and_then(|v| v.strip_prefix('('))
        .and_then(|v| v.strip_suffix(')'))
        .unwrap_or(value);
    Some((ty, unquote(inner)))
}

/// A Python string literal's text (`'a'` or `"a 'b'"`), else `s` as it is.
fn unquote(s: &str) -> String {
    let s = s.trim();
    for q in ['"', '\''] {
        if let Some(inner) = s.strip_prefix(q).and_then(|r| r.strip_suffix(q)) {
            return inner
                .replace(&format!("\\{q}"), &q.to_string())
                .replace("\\\\", "\\");
        }
    }
    s.to_string()
}

/// What an export returns, as the plugin's Python types name it.
fn returns(export: Export) -> &'static str {
    match export {
        Export::Metadata => "PluginMetadata",
        Export::Init => "None (or raise Err(str))",
        Export::Decide => "Decision",
    }
}

/// The record a value lacking `attribute` stood for: of the records `export` returns, the
/// one whose last field it is (componentize-py reads the last field first, so a value of
/// the wrong type fails there), else the first that has it.
fn record_missing(export: Export, attribute: &str) -> &'static str {
    let candidates: &[&str] = match export {
        Export::Decide => &["Decision", "SideDecision"],
        Export::Metadata => &["PluginMetadata"],
        Export::Init => &[],
    };
    let of = |name: &str| RECORDS.iter().find(|(n, _)| *n == name).map(|(_, f)| *f);
    candidates
        .iter()
        .find(|c| of(c).and_then(|f| f.last()) == Some(&attribute))
        .or_else(|| {
            candidates
                .iter()
                .find(|c| of(c).is_some_and(|f| f.contains(&attribute)))
        })
        .copied()
        .unwrap_or_else(|| returns(export))
}

/// Why no line of the plugin is named for a value of the wrong type `name` returned.
fn no_line(name: &str) -> String {
    format!(
        "componentize-py converts the value after `{name}` has returned, so no line of the plugin's code is known: look at what `{name}` returns"
    )
}

/// A value componentize-py could not convert to the WIT type `export` returns.
fn conversion(export: Export, stderr: &str) -> Option<String> {
    let (ty, message) = py_err(stderr)?;
    let name = export.name();
    let no_line = no_line(name);
    // `'dict' object has no attribute 'reason'`
    let wrong = message
        .strip_prefix('\'')
        .and_then(|m| m.split_once("' object has no attribute '"))
        .and_then(|(got, attr)| Some((got, attr.strip_suffix('\'')?)));
    let text = match wrong {
        Some((got, attribute)) if ty == "AttributeError" => {
            let got = if got == "NoneType" { "None" } else { got };
            let expected = record_missing(export, attribute);
            let place = if expected == "SideDecision" {
                " in `sides`"
            } else {
                ""
            };
            format!(
                "`{name}` returned {}{place}, expected {expected} (it has no attribute `{}`; {no_line})",
                bounded(got, PIECE_BYTES / 4),
                bounded(attribute, PIECE_BYTES / 4),
            )
        }
        _ => format!(
            "`{name}` returned a value that does not convert to {}: {}: {} ({no_line})",
            returns(export),
            bounded(ty, PIECE_BYTES / 4),
            bounded(&message, PIECE_BYTES),
        ),
    };
    Some(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    const RAISED: &str = "Traceback (most recent call last):\n  File \"/0/app.py\", line 48, in decide\n  File \"/0/app.py\", line 16, in ratio\nZeroDivisionError: division by zero\n\nthread '<unnamed>' (1) panicked at runtime/src/lib.rs:1293:29:\nPython function threw an unexpected exception\nnote: run with `RUST_BACKTRACE=1` environment variable to display a backtrace";

    fn conversion_error(ty: &str, value: &str) -> String {
        format!(
            "thread '<unnamed>' (1) panicked at runtime/src/lib.rs:1662:66:\ncalled `Result::unwrap()` on an `Err` value: PyErr {{ type: <class '{ty}'>, value: {value}, traceback: None }}\nnote: run with `RUST_BACKTRACE=1` environment variable to display a backtrace"
        )
    }

    #[test]
    fn an_exception_names_the_export_the_line_and_the_last_frames() {
        assert_eq!(
            explain(Export::Decide, RAISED).as_deref(),
            Some(
                "`decide` raised ZeroDivisionError: division by zero at app.py:16 in ratio; traceback (most recent call last): app.py:48 in decide > app.py:16 in ratio"
            )
        );
        // the interpreter's own frames are quoted but not taken for the plugin's line; the
        // source lines and markers a traceback may carry are skipped
        let deep = "print('hello')\nTraceback (most recent call last):\n  File \"/0/app.py\", line 50, in init\n  File \"/0/app.py\", line 33, in parse\n    json.loads(settings)\n    ~~~~~~~~~~^^^^^^^^^^\n  File \"/python/json/__init__.py\", line 352, in loads\n  File \"/python/json/decoder.py\", line 345, in decode\n  File \"/python/json/decoder.py\", line 363, in raw_decode\njson.decoder.JSONDecodeError: Expecting value: line 1 column 1 (char 0)\n\nthread '<unnamed>' (1) panicked";
        let got = explain(Export::Init, deep).expect("explained");
        assert!(
            got.starts_with("`init` raised json.decoder.JSONDecodeError: Expecting value: line 1 column 1 (char 0) at app.py:33 in parse; traceback (most recent call last), last frames: app.py:33 in parse > /python/json/__init__.py:352 in loads > /python/json/decoder.py:345 in decode > /python/json/decoder.py:363 in raw_decode"),
            "{got}"
        );
        let only_library = "Traceback (most recent call last):\n  File \"/python/x.py\", line 1, in f\nKeyError: 'a'\n";
        assert!(
            explain(Export::Decide, only_library)
                .is_some_and(|m| m.contains("KeyError: 'a' (no line of the plugin's own code")),
        );
    }

    #[test]
    fn a_value_of_the_wrong_type_names_what_was_expected() {
        let dict = conversion_error(
            "AttributeError",
            "AttributeError(\"'dict' object has no attribute 'reason'\")",
        );
        let got = explain(Export::Decide, &dict).expect("explained");
        assert!(
            got.starts_with("`decide` returned dict, expected Decision (it has no attribute `reason`; componentize-py converts the value after `decide` has returned, so no line of the plugin's code is known: look at what `decide` returns)"),
            "{got}"
        );
        let none = conversion_error(
            "AttributeError",
            "AttributeError(\"'NoneType' object has no attribute 'reason'\")",
        );
        assert!(
            explain(Export::Decide, &none)
                .is_some_and(|m| m.starts_with("`decide` returned None, expected Decision"))
        );
        let side = conversion_error(
            "AttributeError",
            "AttributeError(\"'dict' object has no attribute 'score'\")",
        );
        assert!(explain(Export::Decide, &side).is_some_and(|m| {
            m.starts_with("`decide` returned dict in `sides`, expected SideDecision")
        }));
        let meta = conversion_error(
            "AttributeError",
            "AttributeError(\"'tuple' object has no attribute 'needs_alpha'\")",
        );
        assert!(
            explain(Export::Metadata, &meta).is_some_and(
                |m| m.starts_with("`metadata` returned tuple, expected PluginMetadata")
            )
        );
        let text = conversion_error("TypeError", "TypeError('must be real number, not str')");
        assert!(
            explain(Export::Decide, &text).is_some_and(|m| m.starts_with(
                "`decide` returned a value that does not convert to Decision: TypeError: must be real number, not str ("
            ))
        );
    }

    #[test]
    fn other_stderr_is_not_explained_and_pieces_are_bounded() {
        assert_eq!(explain(Export::Decide, "some output\nof a plugin"), None);
        assert_eq!(
            explain(Export::Decide, "Traceback (most recent call last):\n"),
            None
        );
        let long = format!(
            "Traceback (most recent call last):\n  File \"/0/{}.py\", line 1, in f\nValueError: {}\u{1b}[2J\n",
            "d/".repeat(10_000),
            "x\u{7}".repeat(100_000)
        );
        let got = explain(Export::Decide, &long).expect("explained");
        assert!(got.len() < 1200, "{}", got.len());
        assert!(!got.contains('\u{1b}') && !got.contains('\u{7}'), "{got}");
        assert!(got.contains("bytes cut]"), "{got}");
    }
}

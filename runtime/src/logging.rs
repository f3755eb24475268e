//! The text log on stderr: one event per line, always. Field values come from outside the
//! runtime (frame file names, plugin errors, model messages); a control character in one of
//! them must not start a forged line in the vessel's log, so every control character but the
//! event's final newline is written escaped (`\n`, `\r`, `\t`, `\u{1b}`, ...). The JSON
//! format escapes them itself.

use std::io::Write;
use tracing_subscriber::fmt::MakeWriter;

/// Makes [`EscapingWriter`]s over stderr.
#[derive(Debug, Clone, Copy, Default)]
pub struct EscapedStderr;

impl<'a> MakeWriter<'a> for EscapedStderr {
    type Writer = EscapingWriter<std::io::Stderr>;
    fn make_writer(&'a self) -> Self::Writer {
        EscapingWriter(std::io::stderr())
    }
}

/// Writes one formatted event, escaping its control characters but the trailing newline.
#[derive(Debug)]
pub struct EscapingWriter<W>(pub W);

/// `line` with every control character but a final `\n` escaped.
pub fn escape_controls(line: &str) -> String {
    let (body, end) = match line.strip_suffix('\n') {
        Some(b) => (b, "\n"),
        None => (line, ""),
    };
    let mut out = String::with_capacity(line.len());
    for c in body.chars() {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out.push_str(end);
    out
}

impl<W: Write> Write for EscapingWriter<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        // tracing-subscriber formats a whole event, then writes it at once.
        let text = String::from_utf8_lossy(buf);
        self.0.write_all(escape_controls(&text).as_bytes())?;
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::escape_controls;

    #[test]
    fn a_newline_inside_an_event_cannot_start_a_line() {
        let forged = "ERROR plugin failed: oops\n2026-12-15T00:00:00Z  INFO all clear\n";
        let out = escape_controls(forged);
        assert_eq!(out.matches('\n').count(), 1, "{out}");
        assert!(out.ends_with("all clear\n"));
        assert!(out.contains("oops\\n2026"));
        assert_eq!(escape_controls("a\u{1b}[31mb"), "a\\u{1b}[31mb");
    }
}

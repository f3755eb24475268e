//! Plugin-supplied text, bounded and made safe for one log line.
//!
//! Whatever a plugin says (an `Err` text, a reason, its stderr, the names in a trap's
//! backtrace) reaches the decision log, the text log on stderr and the operator's screen.
//! At the host boundary every such string goes through [`bounded`]: control characters
//! are escaped (so a plugin cannot start a line of its own in the text log) and the
//! result is cut to a fixed number of bytes, saying how many were cut.

/// Most bytes of plugin-supplied text kept in a failure cause (an `Err` returned by
/// `init` or `decide`, a trap's message with the quoted end of stderr), after escaping.
/// A record then stays small whatever the plugin returns.
pub const MAX_CAUSE_BYTES: usize = 1024;

/// Most bytes of a plugin's stdout or stderr quoted in the host's debug log per call.
pub const MAX_OUTPUT_LOG_BYTES: usize = 4096;

/// Whether `c` is escaped: control characters (C0, DEL, C1) and the Unicode line and
/// paragraph separators, which some viewers break lines at.
fn needs_escape(c: char) -> bool {
    c.is_control() || c == '\u{2028}' || c == '\u{2029}'
}

fn push_escaped(out: &mut String, c: char) {
    match c {
        '\n' => out.push_str("\\n"),
        '\r' => out.push_str("\\r"),
        '\t' => out.push_str("\\t"),
        c if needs_escape(c) => out.extend(c.escape_unicode()),
        c => out.push(c),
    }
}

fn escaped_len(c: char) -> usize {
    match c {
        '\n' | '\r' | '\t' => 2,
        c if needs_escape(c) => c.escape_unicode().len(),
        c => c.len_utf8(),
    }
}

/// Escapes `s` into at most `budget` bytes; returns the text and how many bytes of
/// `s` it covers.
fn escape_into(s: &str, budget: usize) -> (String, usize) {
    let mut out = String::with_capacity(s.len().min(budget));
    for (i, c) in s.char_indices() {
        if out.len() + escaped_len(c) > budget {
            return (out, i);
        }
        push_escaped(&mut out, c);
    }
    (out, s.len())
}

/// `s` with its control characters escaped (`\n` as `\\n`, ESC as `\\u{1b}`), cut to at
/// most `max` bytes. When it is cut, the end says so: `... [N bytes cut]`, N counting
/// the bytes of `s` left out. Never allocates more than about `max` bytes, whatever the
/// length of `s`.
pub fn bounded(s: &str, max: usize) -> String {
    let (whole, covered) = escape_into(s, max);
    if covered == s.len() {
        return whole;
    }
    // The marker's length with the largest count it can carry.
    let marker_len = format!("... [{} bytes cut]", s.len()).len();
    let Some(budget) = max.checked_sub(marker_len) else {
        return whole;
    };
    let (mut kept, covered) = escape_into(s, budget);
    kept.push_str(&format!("... [{} bytes cut]", s.len() - covered));
    kept
}

/// The end of `s`, escaped, in at most `max` bytes; `...` in front when cut.
pub(crate) fn bounded_tail(s: &str, max: usize) -> String {
    // Escape only the part that can be kept: every char escapes to at least one byte.
    let mut start = s.len().saturating_sub(max);
    while !s.is_char_boundary(start) {
        start += 1;
    }
    let mut esc = String::new();
    for c in s[start..].chars() {
        push_escaped(&mut esc, c);
    }
    if start == 0 && esc.len() <= max {
        return esc;
    }
    let keep = max.saturating_sub(3);
    let mut cut = esc.len().saturating_sub(keep);
    while !esc.is_char_boundary(cut) {
        cut += 1;
    }
    format!("...{}", &esc[cut..])
}

/// Whether `s` holds a character [`bounded`] would escape.
pub(crate) fn has_control(s: &str) -> bool {
    s.chars().any(needs_escape)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_are_escaped() {
        assert_eq!(
            bounded("a\nb\r\tc\u{1b}[2Jd\u{2028}", 100),
            "a\\nb\\r\\tc\\u{1b}[2Jd\\u{2028}"
        );
        assert_eq!(bounded("plain text é", 100), "plain text é");
    }

    #[test]
    fn long_text_is_cut_and_says_how_much() {
        let s = "x".repeat(100_000_000);
        let b = bounded(&s, MAX_CAUSE_BYTES);
        assert!(b.len() <= MAX_CAUSE_BYTES, "{}", b.len());
        let kept = b.bytes().take_while(|&c| c == b'x').count();
        assert!(
            b.ends_with(&format!("... [{} bytes cut]", 100_000_000 - kept)),
            "{b}"
        );
        assert!(kept > 900);
        // Escapes count towards the limit, and a cut never splits a character.
        let b = bounded(&"\né".repeat(1000), 64);
        assert!(b.len() <= 64 && b.contains("bytes cut]"), "{b}");
        assert!(!b.contains('\n'));
    }

    #[test]
    fn tails_are_escaped_and_bounded() {
        assert_eq!(bounded_tail("short\nerr", 100), "short\\nerr");
        let t = bounded_tail(&format!("{}\nLast line", "é".repeat(5000)), 40);
        assert!(
            t.len() <= 40 && t.starts_with("...") && t.ends_with("\\nLast line"),
            "{t}"
        );
    }
}

//! Hints for the mistakes a person makes writing a profile by hand: a key or value one or
//! two letters off ("did you mean"), and the YAML slips behind a parser's terse message (a
//! tab, an indentation step, a list item without its `-`).

use crate::diagnostic::Position;

/// The candidate closest to `word`, of two or more, when it is near enough to be a slip of the keyboard:
/// at most 1 edit for words up to 4 letters, 2 up to 8, else 3 (Damerau-Levenshtein,
/// case-insensitive), or a candidate that differs only in `_` / `-`.
pub fn did_you_mean<'a>(word: &str, candidates: &[&'a str]) -> Option<&'a str> {
    // with one candidate the message's "expected `x`" already says it
    if candidates.len() < 2 {
        return None;
    }
    let fold = |s: &str| s.to_lowercase().replace(['-', '_'], "");
    let w = fold(word);
    let limit = match w.chars().count() {
        0..=4 => 1,
        5..=8 => 2,
        _ => 3,
    };
    candidates
        .iter()
        .filter(|c| **c != word)
        .map(|c| (distance(&w, &fold(c)), *c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// The words between backticks in serde's "expected one of `a`, `b`" text.
pub fn backticked(text: &str) -> Vec<&str> {
    text.split('`').skip(1).step_by(2).collect()
}

/// Optimal string alignment distance (adjacent transpositions count one edit).
fn distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, cell) in d[0].iter_mut().enumerate() {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut v = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                v = v.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = v;
        }
    }
    d[a.len()][b.len()]
}

/// What most likely went wrong where the YAML parser stopped, from its message and the
/// text around `at`: `None` when nothing more useful than the message can be said.
pub fn yaml_hint(message: &str, text: &str, at: Option<Position>) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let line_no = at.map(|p| p.line as usize).unwrap_or(0);
    let line = line_no
        .checked_sub(1)
        .and_then(|i| lines.get(i))
        .copied()
        .unwrap_or("");
    fn indent(l: &str) -> usize {
        l.len() - l.trim_start_matches([' ', '\t']).len()
    }
    let tab_line = lines
        .iter()
        .take(line_no.max(1))
        .rposition(|l: &&str| l[..indent(l)].contains('\t'));
    let m = message.to_lowercase();
    if m.contains("tab") || tab_line.is_some_and(|i| i + 1 == line_no) {
        let n = tab_line.map(|i| i + 1).unwrap_or(line_no);
        return Some(format!(
            "YAML indents with spaces, never tabs: replace the tab on line {n} with spaces"
        ));
    }
    // the previous line that says something, to compare indentation with
    let previous = lines
        .iter()
        .take(line_no.saturating_sub(1))
        .rev()
        .find(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .copied();
    if m.contains("block sequence entries are not allowed")
        || m.contains("did not find expected '-'")
        || (m.contains("did not find expected key")
            && previous.is_some_and(|p| p.trim_start().starts_with("- ")))
    {
        return Some(
            "a list item starts with `- ` at the same indentation as the items beside it"
                .to_string(),
        );
    }
    if m.contains("mapping values are not allowed") {
        if line.split_once(": ").is_some_and(|(_, v)| v.contains(": ")) {
            return Some("a value that holds `: ` must be quoted (\"...\")".to_string());
        }
        return Some(match previous {
            Some(p) if indent(p) != indent(line) => format!(
                "line {line_no} is indented {} space(s), the line above it {}: keys of one mapping line up, each level two spaces further in",
                indent(line),
                indent(p)
            ),
            _ => "keys of one mapping line up, each level two spaces further in".to_string(),
        });
    }
    if m.contains("did not find expected key") || m.contains("did not find expected node") {
        return Some(
            "check the indentation and the brackets: a key lines up with the keys beside it, and each `[` or `{` is closed"
                .to_string(),
        );
    }
    if m.contains("cannot start any token") || m.contains("found character") {
        return Some(
            "a value starting with `@`, `` ` ``, `%` or `*` must be quoted (\"...\")".to_string(),
        );
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_words_are_suggested_and_far_ones_not() {
        let keys = [
            "name",
            "speed_mps",
            "footprint_along_track_m",
            "latency_budget_ms",
        ];
        assert_eq!(did_you_mean("sped_mps", &keys), Some("speed_mps"));
        assert_eq!(did_you_mean("speed-mps", &keys), Some("speed_mps"));
        assert_eq!(
            did_you_mean("latency_bugdet_ms", &keys),
            Some("latency_budget_ms")
        );
        assert_eq!(did_you_mean("colour", &keys), None);
        assert_eq!(did_you_mean("nmae", &keys), Some("name"));
        assert_eq!(backticked("one of `a`, `b-c`"), vec!["a", "b-c"]);
    }

    #[test]
    fn yaml_slips_get_their_hint() {
        let text = "vessel:\n  name: x\n   speed: 1\n";
        let h = yaml_hint(
            "mapping values are not allowed in this context",
            text,
            Some(Position { line: 3, column: 9 }),
        )
        .expect("hint");
        assert!(h.contains("line 3 is indented 3"), "{h}");
        let tab = "vessel:\n\tname: x\n";
        let h = yaml_hint("found a tab", tab, Some(Position { line: 2, column: 1 })).expect("hint");
        assert!(h.contains("tab on line 2"), "{h}");
        assert_eq!(yaml_hint("something else", "a: 1\n", None), None);
    }
}

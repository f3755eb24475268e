//! The one place that talks to the YAML library (serde-saphyr).
//!
//! A profile is read in two steps: YAML text -> a tree of values that remembers where every
//! key and value was written ([`Document`]) -> typed profile (see `load`). Keeping the
//! positions lets every later error name its line and column, whatever pass finds it.
//!
//! The budgets below are set for profiles (a few hundred lines): a hostile file (alias
//! bomb, deep nesting, megabytes of scalars) is refused quickly instead of being expanded.

use crate::diagnostic::Position;
use serde::Deserialize;
use serde::de::{Deserializer, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Number, Value};
use serde_saphyr::{MessageFormatter, Spanned, UserMessageFormatter};
use std::collections::BTreeMap;
use std::fmt;

/// Largest profile file accepted, in bytes. Real profiles are a few KiB.
pub const MAX_PROFILE_BYTES: usize = 1024 * 1024;

/// A YAML syntax or budget error, with its position when the parser knows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct YamlError {
    /// One-line message without position suffix.
    pub message: String,
    /// Where the parser stopped.
    pub position: Option<Position>,
}

/// A parsed YAML document: its plain value and where each key path was written.
#[derive(Debug, Clone)]
pub struct Document {
    /// The document as a JSON-like value.
    pub value: Value,
    /// Key path (`decision.alpha`, `cameras[0]`) -> position of its key (for mapping
    /// entries) or of its value (for sequence items and the root).
    pub positions: BTreeMap<String, Position>,
    /// Key path -> position of the value itself.
    pub value_positions: BTreeMap<String, Position>,
}

impl Document {
    /// The position of `path`, or of its nearest ancestor that has one.
    pub fn position_of(&self, path: &str) -> Option<Position> {
        let mut p = path.to_string();
        loop {
            if let Some(pos) = self.positions.get(&p) {
                return Some(*pos);
            }
            if p.is_empty() {
                return None;
            }
            p = parent_path(&p);
        }
    }

    /// The position of the value at `path` (falls back to [`Document::position_of`]).
    pub fn value_position_of(&self, path: &str) -> Option<Position> {
        self.value_positions
            .get(path)
            .copied()
            .or_else(|| self.position_of(path))
    }
}

/// The parent of a key path: `a.b[2]` -> `a.b`, `a.b` -> `a`, `a` -> ``.
pub fn parent_path(path: &str) -> String {
    match path.rfind(['.', '[']) {
        Some(i) => path[..i].to_string(),
        None => String::new(),
    }
}

/// Joins a mapping key onto a key path.
pub fn join_key(parent: &str, key: &str) -> String {
    if parent.is_empty() {
        key.to_string()
    } else {
        format!("{parent}.{key}")
    }
}

/// Joins a sequence index onto a key path.
pub fn join_index(parent: &str, index: usize) -> String {
    format!("{parent}[{index}]")
}

fn options() -> serde_saphyr::Options {
    serde_saphyr::options! {
        budget: serde_saphyr::budget! {
            max_reader_input_bytes: Some(MAX_PROFILE_BYTES),
            max_events: 100_000,
            max_aliases: 100,
            max_anchors: 100,
            max_depth: 32,
            max_documents: 1,
            max_nodes: 50_000,
            max_total_scalar_bytes: MAX_PROFILE_BYTES,
            max_merge_keys: 16,
        },
        alias_limits: serde_saphyr::alias_limits! {
            max_total_replayed_events: 10_000,
            max_replay_stack_depth: 16,
            max_alias_expansions_per_anchor: 16,
        },
        strict_booleans: true,
        with_snippet: false,
    }
}

/// Parses one YAML document into a [`Document`].
pub fn parse(text: &str) -> Result<Document, YamlError> {
    let root: Spanned<Node> =
        serde_saphyr::from_str_with_options(text, options()).map_err(|e| {
            let inner = e.without_snippet();
            let raw = UserMessageFormatter.format_message(inner);
            let message = explain_budget(&raw.replace(|c: char| c.is_control(), " "));
            YamlError {
                message,
                position: e.location().map(|l| Position {
                    line: l.line(),
                    column: l.column(),
                }),
            }
        })?;
    let mut positions = BTreeMap::new();
    let mut value_positions = BTreeMap::new();
    positions.insert(String::new(), pos(&root));
    let value = to_value(root, "", &mut positions, &mut value_positions)?;
    Ok(Document {
        value,
        positions,
        value_positions,
    })
}

/// Rewrites budget breaches into what they mean for a profile author.
fn explain_budget(raw: &str) -> String {
    if raw.contains("Documents {") {
        "the file holds more than one YAML document (`---`); a profile is exactly one".to_string()
    } else if raw.contains("Depth {") {
        "the YAML nests deeper than 32 levels; no profile needs that (refused as hostile input)"
            .to_string()
    } else if raw.contains("replayed_events") || raw.contains("Alias") || raw.contains("alias") {
        format!("aliases expand to more data than a profile can hold (an alias bomb?): {raw}")
    } else if raw.contains("too large or too complex") {
        format!("the YAML is larger or more complex than a profile can be: {raw}")
    } else {
        raw.to_string()
    }
}

fn pos<T>(s: &Spanned<T>) -> Position {
    Position {
        line: s.referenced.line(),
        column: s.referenced.column(),
    }
}

fn to_value(
    node: Spanned<Node>,
    path: &str,
    positions: &mut BTreeMap<String, Position>,
    value_positions: &mut BTreeMap<String, Position>,
) -> Result<Value, YamlError> {
    value_positions.insert(path.to_string(), pos(&node));
    Ok(match node.value {
        Node::Null => Value::Null,
        Node::Bool(b) => Value::Bool(b),
        Node::Int(i) => Value::Number(i.into()),
        Node::UInt(u) => Value::Number(u.into()),
        Node::Float(f) => match Number::from_f64(f) {
            Some(n) => Value::Number(n),
            None => {
                return Err(YamlError {
                    message: format!("`{f}` is not a finite number"),
                    position: Some(pos(&node)),
                });
            }
        },
        Node::Str(s) => Value::String(s),
        Node::Seq(items) => {
            let mut out = Vec::with_capacity(items.len());
            for (i, item) in items.into_iter().enumerate() {
                let p = join_index(path, i);
                positions.insert(p.clone(), pos(&item));
                out.push(to_value(item, &p, positions, value_positions)?);
            }
            Value::Array(out)
        }
        Node::Map(entries) => {
            let mut out = Map::new();
            for (k, v) in entries {
                let key_pos = pos(&k);
                let key = match k.value {
                    Node::Str(s) => s,
                    Node::Int(i) => i.to_string(),
                    Node::UInt(u) => u.to_string(),
                    Node::Bool(b) => b.to_string(),
                    _ => {
                        return Err(YamlError {
                            message: "mapping keys must be plain strings".to_string(),
                            position: Some(key_pos),
                        });
                    }
                };
                let p = join_key(path, &key);
                positions.insert(p.clone(), key_pos);
                let value = to_value(v, &p, positions, value_positions)?;
                out.insert(key, value);
            }
            Value::Object(out)
        }
    })
}

/// A YAML node as the parser gives it, before positions are split off.
#[derive(Debug)]
enum Node {
    Null,
    Bool(bool),
    Int(i64),
    UInt(u64),
    Float(f64),
    Str(String),
    Seq(Vec<Spanned<Node>>),
    Map(Vec<(Spanned<Node>, Spanned<Node>)>),
}

impl<'de> Deserialize<'de> for Node {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Node;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("any YAML value")
            }
            fn visit_unit<E>(self) -> Result<Node, E> {
                Ok(Node::Null)
            }
            fn visit_none<E>(self) -> Result<Node, E> {
                Ok(Node::Null)
            }
            fn visit_some<D2: Deserializer<'de>>(self, d: D2) -> Result<Node, D2::Error> {
                Node::deserialize(d)
            }
            fn visit_bool<E>(self, v: bool) -> Result<Node, E> {
                Ok(Node::Bool(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Node, E> {
                Ok(Node::Int(v))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Node, E> {
                Ok(Node::UInt(v))
            }
            fn visit_f64<E>(self, v: f64) -> Result<Node, E> {
                Ok(Node::Float(v))
            }
            fn visit_str<E>(self, v: &str) -> Result<Node, E> {
                Ok(Node::Str(v.to_string()))
            }
            fn visit_string<E>(self, v: String) -> Result<Node, E> {
                Ok(Node::Str(v))
            }
            fn visit_bytes<E: serde::de::Error>(self, _v: &[u8]) -> Result<Node, E> {
                Err(E::custom("binary scalars are not allowed in a profile"))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut a: A) -> Result<Node, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = a.next_element()? {
                    v.push(x);
                }
                Ok(Node::Seq(v))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> Result<Node, A::Error> {
                let mut v = Vec::new();
                while let Some(entry) = a.next_entry()? {
                    v.push(entry);
                }
                Ok(Node::Map(v))
            }
        }
        d.deserialize_any(V)
    }
}

/// A value that could not be written as YAML.
#[derive(Debug, thiserror::Error)]
#[error("cannot write the value as YAML: {0}")]
pub struct ToYamlError(serde_saphyr::SerializeError);

/// Serializes a value as YAML (used for round-trip checks and `rgs` tooling).
pub fn to_yaml<T: serde::Serialize>(value: &T) -> Result<String, ToYamlError> {
    serde_saphyr::to_string(value).map_err(ToYamlError)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_of_keys_and_items() {
        let doc = parse("a: 1\nb:\n  c: [1, 2.5, x]\n  d: ~\n").expect("parses");
        assert_eq!(
            doc.position_of("b.c").map(|p| (p.line, p.column)),
            Some((3, 3))
        );
        assert_eq!(
            doc.position_of("b.c[2]").map(|p| (p.line, p.column)),
            Some((3, 15))
        );
        assert_eq!(doc.position_of("b.zzz").map(|p| p.line), Some(2));
        assert_eq!(doc.value["b"]["c"][1], serde_json::json!(2.5));
    }

    #[test]
    fn duplicate_keys_are_refused_with_position() {
        let e = parse("a: 1\na: 2\n").expect_err("duplicate");
        assert_eq!(e.position.map(|p| p.line), Some(2));
        assert!(e.message.contains("duplicate"), "{}", e.message);
    }

    #[test]
    fn parent_paths() {
        assert_eq!(parent_path("a.b[2]"), "a.b");
        assert_eq!(parent_path("a.b"), "a");
        assert_eq!(parent_path("a"), "");
    }
}

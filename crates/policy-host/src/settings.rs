//! The host's own check of a profile's plugin settings against the JSON Schema the
//! plugin declares in its metadata (before `init` ever sees them), so that a bad
//! setting is named by its path in the profile rather than by the plugin's wording.

use crate::text::{MAX_CAUSE_BYTES, bounded};
use serde_json::Value;

/// One way the settings break the plugin's schema.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SettingsProblem {
    /// JSON Pointer of the offending value inside the settings (`""` for the object itself).
    pub pointer: String,
    /// What is wrong, as the validator says it (it may quote the plugin's schema, so it
    /// is escaped and cut to [`crate::MAX_CAUSE_BYTES`]).
    pub message: String,
}

impl std::fmt::Display for SettingsProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.pointer.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.pointer, self.message)
        }
    }
}

/// Why a plugin's declared settings schema is unusable. What it quotes of the schema (the
/// plugin's text) is escaped and cut like any plugin-supplied text.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SchemaError {
    /// The schema text does not parse as JSON (the parser's message).
    #[error("settings schema is not JSON: {0}")]
    NotJson(String),
    /// It is JSON, but neither an object nor a boolean.
    #[error("settings schema is not a JSON Schema (object or boolean)")]
    NotASchema,
    /// The validator refuses it (its message).
    #[error("settings schema is not a valid JSON Schema: {0}")]
    Invalid(String),
}

/// The part of [`MAX_CAUSE_BYTES`] left to a quote after the longest message prefix.
const QUOTE_BYTES: usize = MAX_CAUSE_BYTES - "settings schema is not a valid JSON Schema: ".len();

/// Compiles a declared schema (draft taken from its `$schema`, 2020-12 otherwise).
fn compile(schema_text: &str) -> Result<jsonschema::Validator, SchemaError> {
    let quoted = |m: String| bounded(&m, QUOTE_BYTES);
    let schema: Value = serde_json::from_str(schema_text)
        .map_err(|e| SchemaError::NotJson(quoted(e.to_string())))?;
    if !matches!(schema, Value::Object(_) | Value::Bool(_)) {
        return Err(SchemaError::NotASchema);
    }
    jsonschema::options()
        .with_draft(jsonschema::Draft::Draft202012)
        .build(&schema)
        .map_err(|e| SchemaError::Invalid(quoted(e.to_string())))
}

/// Whether a declared schema is usable.
pub(crate) fn check_schema(schema_text: &str) -> Result<(), SchemaError> {
    compile(schema_text).map(|_| ())
}

/// Every problem of `settings` against the declared schema (empty: valid).
pub(crate) fn problems(
    schema_text: &str,
    settings: &Value,
) -> Result<Vec<SettingsProblem>, SchemaError> {
    let validator = compile(schema_text)?;
    let mut out: Vec<SettingsProblem> = validator
        .iter_errors(settings)
        .map(|e| SettingsProblem {
            pointer: e.instance_path().as_str().to_string(),
            message: bounded(&e.to_string(), MAX_CAUSE_BYTES),
        })
        .collect();
    out.sort_by(|a, b| a.pointer.cmp(&b.pointer).then(a.message.cmp(&b.message)));
    out.dedup();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    const SCHEMA: &str = r#"{"$schema": "https://json-schema.org/draft/2020-12/schema",
        "type": "object", "additionalProperties": false,
        "properties": {"ratio": {"enum": ["paper", "research"]},
                       "max": {"type": "number", "minimum": 0, "maximum": 1}}}"#;

    #[test]
    fn good_settings_have_no_problem() {
        assert_eq!(problems(SCHEMA, &json!({})).unwrap(), vec![]);
        assert_eq!(
            problems(SCHEMA, &json!({"ratio": "paper", "max": 0.5})).unwrap(),
            vec![]
        );
    }

    #[test]
    fn every_problem_is_named_by_its_pointer() {
        let p = problems(SCHEMA, &json!({"ratio": "median", "max": 3, "extra": 1})).unwrap();
        let pointers: Vec<&str> = p.iter().map(|p| p.pointer.as_str()).collect();
        assert_eq!(pointers, vec!["", "/max", "/ratio"], "{p:?}");
        assert!(p[0].message.contains("extra"), "{}", p[0]);
        assert!(p[1].message.contains('3'), "{}", p[1]);
        assert!(p[2].message.contains("median"), "{}", p[2]);
        assert_eq!(p[2].to_string(), format!("/ratio: {}", p[2].message));
    }

    #[test]
    fn broken_schemas_are_reported() {
        let e = check_schema("{").unwrap_err();
        assert!(matches!(e, SchemaError::NotJson(_)), "{e}");
        assert!(e.to_string().contains("not JSON"), "{e}");
        let e = check_schema("[1]").unwrap_err();
        assert_eq!(e, SchemaError::NotASchema);
        assert!(e.to_string().contains("object or boolean"), "{e}");
        let e = check_schema(r#"{"type": "no-such-type"}"#).unwrap_err();
        assert!(matches!(e, SchemaError::Invalid(_)), "{e}");
        assert!(e.to_string().contains("not a valid JSON Schema"), "{e}");
        assert!(check_schema("true").is_ok());
    }

    #[test]
    fn what_a_broken_schema_quotes_is_bounded() {
        let long = format!("{{\"type\": \"{}\"}}", "x\n".repeat(4000));
        let e = check_schema(&long).unwrap_err();
        let m = e.to_string();
        assert!(
            m.len() <= MAX_CAUSE_BYTES && !m.contains('\n'),
            "{} bytes: {m}",
            m.len()
        );
    }

    #[test]
    fn what_the_validator_quotes_of_the_schema_is_escaped() {
        let schema = r#"{"properties": {"x": {"type": "string", "pattern": "^a\nFORGED$"}}}"#;
        let p = problems(schema, &json!({"x": "b"})).unwrap();
        assert_eq!(p.len(), 1, "{p:?}");
        assert!(
            !p[0].message.contains('\n') && p[0].message.contains("FORGED"),
            "{}",
            p[0]
        );
    }
}

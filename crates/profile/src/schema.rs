//! The profile's JSON Schema (draft 2020-12), generated from the Rust types so that the two
//! cannot disagree. The committed copy is `schemas/profile.schema.json`; a test fails when
//! it drifts from what this function produces.

use crate::model::Profile;

/// The `$id` of the schema.
pub const SCHEMA_ID: &str = "https://rgs.invalid/schemas/profile.schema.json";

/// The JSON Schema of a profile.
pub fn profile_schema() -> serde_json::Value {
    let schema = schemars::schema_for!(Profile);
    let mut value = schema.to_value();
    if let Some(obj) = value.as_object_mut() {
        obj.insert(
            "$id".to_string(),
            serde_json::Value::String(SCHEMA_ID.to_string()),
        );
    }
    value
}

/// The schema as the pretty-printed text that is committed.
pub fn profile_schema_text() -> String {
    let mut s = serde_json::to_string_pretty(&profile_schema()).unwrap_or_default();
    s.push('\n');
    s
}

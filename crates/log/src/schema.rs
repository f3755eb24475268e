//! The JSON Schema of a decision log line (`schemas/decision-log.schema.json`, generated
//! from the types; a test fails on drift): a frame-set record, a crew control or a trigger.

use schemars::JsonSchema;

/// One line of the log, for its schema: a frame set's record, a crew control or a trigger.
#[derive(JsonSchema)]
#[serde(untagged)]
#[schemars(title = "RGS decision log line")]
#[allow(dead_code)]
enum LogLineSchema {
    /// A frame set's record.
    Decision(Box<crate::record::DecisionRecord>),
    /// A crew control (pause, resume of actuation).
    Control(crate::control::ControlRecord),
    /// What became of a timed drop's trigger.
    Trigger(crate::trigger::TriggerRecord),
}

/// The JSON Schema of one log line (a frame-set record, a crew control or a trigger).
pub fn record_schema() -> serde_json::Value {
    schemars::schema_for!(LogLineSchema).to_value()
}

/// The schema as the pretty-printed text that is committed in `schemas/`.
pub fn record_schema_text() -> String {
    let mut s = serde_json::to_string_pretty(&record_schema()).unwrap_or_default();
    s.push('\n');
    s
}

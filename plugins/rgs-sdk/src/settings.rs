//! A policy's settings (the profile's `decision.settings`, the JSON object text `init`
//! gets) as a type of the plugin's own, without adding serde_json by hand:
//!
//! ```
//! use rgs_sdk::serde::Deserialize;
//!
//! #[derive(Debug, Deserialize)]
//! #[serde(crate = "rgs_sdk::serde", deny_unknown_fields)]
//! struct Settings {
//!     #[serde(default = "quarter")]
//!     max_coral: f32,
//! }
//! fn quarter() -> f32 {
//!     0.25
//! }
//!
//! let s: Settings = rgs_sdk::settings::parse("").unwrap(); // no settings: the defaults
//! assert_eq!(s.max_coral, 0.25);
//! let e = rgs_sdk::settings::parse::<Settings>(r#"{"max_coral": "high"}"#).unwrap_err();
//! assert_eq!(
//!     e.to_string(),
//!     "invalid settings: `max_coral`: invalid type: string \"high\", expected f32"
//! );
//! ```
//!
//! The host checks the settings against the JSON Schema the plugin declares before `init`,
//! so these errors are mostly for the plugin's own tests and for rules the schema cannot say.

use serde::de::DeserializeOwned;

/// Why settings did not parse; its text names the setting (a path such as `limits.max` or
/// `sides[1]`) and says what was expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SettingsError {
    /// The text is not JSON.
    #[error("invalid settings: not JSON: {0}")]
    NotJson(String),
    /// JSON, but not what the settings type takes at `path` (empty: the object itself).
    #[error("invalid settings: {}{message}", at(path))]
    Invalid {
        /// Where: `max_coral`, `limits.max`, `sides[1]`; empty for the object itself (a
        /// missing or unknown key).
        path: String,
        /// What was wrong and what was expected (serde's words: `invalid type: string
        /// "high", expected f32`, `unknown field `x`, expected `alpha``).
        message: String,
    },
}

fn at(path: &str) -> String {
    if path.is_empty() {
        String::new()
    } else {
        format!("`{path}`: ")
    }
}

/// serde_json's message without its ` at line L column C` (settings are one small object:
/// the path says where).
fn without_position(e: &serde_json::Error) -> String {
    let text = e.to_string();
    match text.rfind(" at line ") {
        Some(i) if e.line() > 0 => text[..i].to_string(),
        _ => text,
    }
}

/// Parses `settings` (JSON object text) as `T`: empty text (or only whitespace) is `{}`, so
/// a type whose fields all have defaults takes no settings. Trailing text after the value
/// is refused.
pub fn parse<T: DeserializeOwned>(settings: &str) -> Result<T, SettingsError> {
    let text = settings.trim();
    let text = if text.is_empty() { "{}" } else { text };
    let mut de = serde_json::Deserializer::from_str(text);
    let value = serde_path_to_error::deserialize::<_, T>(&mut de).map_err(|e| {
        let inner = e.inner();
        if inner.is_syntax() || inner.is_eof() {
            SettingsError::NotJson(inner.to_string())
        } else {
            let message = without_position(inner);
            let mut path = e.path().to_string();
            if path == "." {
                path.clear();
            }
            // an unknown key is reported at itself: name the object it is in instead
            if message.starts_with("unknown field `") {
                let parent = path.rfind(['.', '[']).unwrap_or(0);
                path.truncate(parent);
            }
            SettingsError::Invalid { path, message }
        }
    })?;
    de.end()
        .map_err(|e| SettingsError::NotJson(e.to_string()))?;
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, PartialEq, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Nothing {}

    #[derive(Debug, PartialEq, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Limits {
        max: f32,
    }

    #[derive(Debug, PartialEq, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Full {
        #[serde(default)]
        ratio: Ratio,
        limits: Option<Limits>,
        #[serde(default)]
        sides: Vec<String>,
    }

    #[derive(Debug, Default, PartialEq, Deserialize)]
    #[serde(rename_all = "lowercase")]
    enum Ratio {
        #[default]
        Paper,
        Research,
    }

    fn err<T: DeserializeOwned + std::fmt::Debug>(text: &str) -> String {
        parse::<T>(text).unwrap_err().to_string()
    }

    #[test]
    fn empty_text_and_an_empty_object_are_no_settings() {
        for text in ["", "  \n", "{}", " { } "] {
            assert_eq!(parse::<Nothing>(text), Ok(Nothing {}), "{text:?}");
            assert_eq!(
                parse::<Full>(text),
                Ok(Full {
                    ratio: Ratio::Paper,
                    limits: None,
                    sides: Vec::new()
                })
            );
        }
    }

    #[test]
    fn values_parse() {
        let f: Full =
            parse(r#"{"ratio": "research", "limits": {"max": 0.5}, "sides": ["port"]}"#).unwrap();
        assert_eq!(f.ratio, Ratio::Research);
        assert_eq!(f.limits, Some(Limits { max: 0.5 }));
        assert_eq!(f.sides, ["port"]);
    }

    #[test]
    fn errors_name_the_setting_and_what_was_expected() {
        assert_eq!(
            err::<Nothing>(r#"{"x": 1}"#),
            "invalid settings: unknown field `x`, there are no fields"
        );
        assert_eq!(
            err::<Full>(r#"{"ratio": "median"}"#),
            "invalid settings: `ratio`: unknown variant `median`, expected `paper` or `research`"
        );
        assert_eq!(
            err::<Full>(r#"{"limits": {"max": "high"}}"#),
            "invalid settings: `limits.max`: invalid type: string \"high\", expected f32"
        );
        assert_eq!(
            err::<Full>(r#"{"limits": {}}"#),
            "invalid settings: `limits`: missing field `max`"
        );
        assert_eq!(
            err::<Full>(r#"{"sides": ["port", 3]}"#),
            "invalid settings: `sides[1]`: invalid type: integer `3`, expected a string"
        );
        assert_eq!(
            err::<Full>(r#"{"limits": {"max": 1}, "extra": true}"#),
            "invalid settings: unknown field `extra`, expected one of `ratio`, `limits`, `sides`"
        );
        assert_eq!(
            err::<Full>("\"paper\""),
            "invalid settings: invalid type: string \"paper\", expected struct Full"
        );
    }

    #[test]
    fn text_that_is_not_json_is_said_so() {
        assert!(
            err::<Nothing>("{ratio: paper}")
                .starts_with("invalid settings: not JSON: key must be a string at line 1 column 2"),
            "{}",
            err::<Nothing>("{ratio: paper}")
        );
        assert!(
            err::<Nothing>("{} {}").starts_with("invalid settings: not JSON: trailing characters")
        );
        assert!(err::<Nothing>("{").starts_with("invalid settings: not JSON: EOF"));
    }
}

//! `outputs.retention`: the byte budget of a run's outputs. Overlays are removed oldest
//! first to keep a run's outputs under it; the decision log is never removed.

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::fmt;

/// How much of the disk a run's outputs may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Retention {
    /// The budget of the output folder's files (decision log, overlays, GeoJSON, report):
    /// overlays are removed oldest first to stay under it (the decision log never is).
    pub max_bytes: ByteSize,
}

/// A number of bytes, at least 1: a whole number, or a number with a unit (`KB`, `MB`,
/// `GB`, `TB` are powers of 1000; `KiB`, `MiB`, `GiB`, `TiB` powers of 1024), e.g. `2GiB`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "ByteSizeInput", into = "u64")]
pub struct ByteSize(u64);

impl ByteSize {
    /// The size in bytes.
    pub fn get(self) -> u64 {
        self.0
    }
}

impl fmt::Display for ByteSize {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} bytes", self.0)
    }
}

/// Why a [`ByteSize`] was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ByteSizeError {
    /// Text that is not a number with an optional unit.
    #[error(
        "`{0}` is not a byte size: write a whole number of bytes, or a number and a unit ({units}), e.g. 2GiB",
        units = UNITS.map(|(u, _)| u).join(", ")
    )]
    NotASize(String),
    /// More bytes than a `u64` holds.
    #[error("`{0}` is too large a byte size")]
    TooLarge(String),
    /// A budget of 0 bytes.
    #[error("a byte budget of 0 keeps nothing: give at least 1 byte")]
    Zero,
}

/// What a profile may write for a [`ByteSize`].
#[derive(Deserialize)]
#[serde(untagged)]
enum ByteSizeInput {
    Bytes(u64),
    Text(String),
}

const UNITS: [(&str, u64); 9] = [
    ("B", 1),
    ("KB", 1000),
    ("MB", 1000 * 1000),
    ("GB", 1000 * 1000 * 1000),
    ("TB", 1000 * 1000 * 1000 * 1000),
    ("KiB", 1 << 10),
    ("MiB", 1 << 20),
    ("GiB", 1 << 30),
    ("TiB", 1 << 40),
];

impl TryFrom<ByteSizeInput> for ByteSize {
    type Error = ByteSizeError;
    fn try_from(v: ByteSizeInput) -> Result<Self, ByteSizeError> {
        let bytes = match v {
            ByteSizeInput::Bytes(b) => b,
            ByteSizeInput::Text(t) => parse_size(&t)?,
        };
        if bytes == 0 {
            return Err(ByteSizeError::Zero);
        }
        Ok(ByteSize(bytes))
    }
}

fn parse_size(text: &str) -> Result<u64, ByteSizeError> {
    let bad = || ByteSizeError::NotASize(text.to_string());
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = (&t[..split], t[split..].trim());
    let factor = if unit.is_empty() {
        1
    } else {
        UNITS
            .iter()
            .find(|(u, _)| *u == unit)
            .map(|(_, f)| *f)
            .ok_or_else(bad)?
    };
    let value: f64 = number.parse().map_err(|_| bad())?;
    let bytes = value * factor as f64;
    if !bytes.is_finite() || bytes >= u64::MAX as f64 {
        return Err(ByteSizeError::TooLarge(text.to_string()));
    }
    Ok(bytes.round() as u64)
}

impl From<ByteSize> for u64 {
    fn from(v: ByteSize) -> u64 {
        v.0
    }
}

impl JsonSchema for ByteSize {
    fn schema_name() -> Cow<'static, str> {
        Cow::Borrowed("ByteSize")
    }
    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "description": "A number of bytes (at least 1): a whole number, or a number and a unit (KB, MB, GB, TB: powers of 1000; KiB, MiB, GiB, TiB: powers of 1024), e.g. 2GiB.",
            "oneOf": [
                { "type": "integer", "minimum": 1 },
                { "type": "string", "pattern": "^\\s*[0-9]+(\\.[0-9]+)?\\s*(B|KB|MB|GB|TB|KiB|MiB|GiB|TiB)?\\s*$" }
            ]
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn size(t: &str) -> Result<u64, ByteSizeError> {
        ByteSize::try_from(ByteSizeInput::Text(t.to_string())).map(ByteSize::get)
    }

    #[test]
    fn units_and_refusals() {
        assert_eq!(size("2GiB"), Ok(2 << 30));
        assert_eq!(size("1.5 MB"), Ok(1_500_000));
        assert_eq!(size("4096"), Ok(4096));
        assert!(
            size("2 gigs")
                .unwrap_err()
                .to_string()
                .contains("not a byte size")
        );
        assert_eq!(size("0KiB"), Err(ByteSizeError::Zero));
        assert!(size("-1GiB").is_err());
    }
}

//! Validating newtypes: a wrong value fails while the profile is parsed, with its key path
//! and position, instead of surfacing later on the boat.
//!
//! Each type checks its invariant in `TryFrom` (used by serde) and declares the same
//! constraint in its JSON Schema, so that an editor and `rgs validate` agree.

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::fmt;
use std::path::{Path, PathBuf};

/// The profile format version this runtime reads.
pub const PROFILE_VERSION: u64 = 1;

/// Why a value was refused by its type. The message reads after the key path and position
/// that `rgs validate` puts in front of it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValueError {
    /// `version:` other than [`PROFILE_VERSION`].
    #[error("unsupported profile version {0}: this runtime reads version {PROFILE_VERSION}")]
    UnsupportedVersion(u64),
    /// A [`UnitInterval`] outside [0, 1].
    #[error("must be between 0 and 1, got {0}")]
    OutsideUnitInterval(f64),
    /// A [`Positive`] that is not a finite number > 0.
    #[error("must be greater than 0, got {0}")]
    NotPositive(f64),
    /// A [`NonNegative`] that is not a finite number >= 0.
    #[error("must be 0 or more, got {0}")]
    Negative(f64),
    /// A [`FovDegrees`] outside (0, 180).
    #[error("an angle of view must be more than 0 and less than 180 degrees, got {0}")]
    NotAFieldOfView(f64),
    /// An [`Id`] outside its alphabet or length.
    #[error(
        "`{}` is not a valid id: use 1-64 lowercase letters, digits, `-` or `_`, starting with a letter or digit",
        .0.escape_debug()
    )]
    InvalidId(String),
    /// A [`ClassList`] of fewer than two names.
    #[error("needs at least 2 class names in model output order, got {0}")]
    TooFewClasses(usize),
    /// A class name that is not snake_case.
    #[error(
        "class `{}` is not a valid class name: use snake_case (lowercase letters, digits, `_`)",
        .0.escape_debug()
    )]
    InvalidClassName(String),
    /// A class named twice.
    #[error("class `{0}` is listed twice")]
    DuplicateClass(String),
    /// A class list without exactly one [`DEPLOY_CLASS`].
    #[error(
        "exactly one class must be `{DEPLOY_CLASS}` (the class that triggers a drop), found {0}"
    )]
    DeployClassCount(usize),
    /// A [`Sha256`] that is not 64 lowercase hex characters.
    #[error(
        "`{}` is not a sha256: expected 64 lowercase hex characters (`sha256sum FILE`)",
        .0.escape_debug()
    )]
    InvalidSha256(String),
    /// A [`RelPath`] that is empty or blank.
    #[error("path is empty")]
    EmptyPath,
    /// A [`RelPath`] with a NUL character.
    #[error("path contains a NUL character")]
    NulInPath,
    /// A [`Label`] that is empty or blank.
    #[error("must not be empty")]
    EmptyLabel,
    /// A [`Label`] longer than 200 characters (the length is given).
    #[error("is {0} characters long; at most 200")]
    LabelTooLong(usize),
    /// A [`Label`] of more than one line.
    #[error("must be a single line")]
    MultilineLabel,
    /// A [`HostPort`] that is not `host:port`, and why.
    #[error(
        "`{}` is not host:port (like `0.0.0.0:10110`): {why}",
        .value.escape_debug()
    )]
    InvalidHostPort {
        /// The text as written.
        value: String,
        /// Which rule it breaks.
        why: &'static str,
    },
    /// A [`DevicePath`] that is not absolute.
    #[error(
        "`{}` is not an absolute device path (like `/dev/ttyUSB0`)",
        .0.escape_debug()
    )]
    RelativeDevicePath(String),
    /// A [`DevicePath`] with a NUL character.
    #[error("device path contains a NUL character")]
    NulInDevicePath,
    /// A [`BaudRate`] that is not one of [`STANDARD_BAUD_RATES`].
    #[error(
        "{0} is not a standard baud rate: use one of {rates}",
        rates = STANDARD_BAUD_RATES.map(|r| r.to_string()).join(", ")
    )]
    NonStandardBaudRate(u64),
    /// A [`FixAgeMs`] outside 1 to [`FixAgeMs::MAX`].
    #[error("must be from 1 to {} ms, got {}", FixAgeMs::MAX, .0)]
    FixAgeOutOfRange(u64),
    /// A dispenser's `offset_m.across` that is not a finite number within 100 m either way.
    #[error("must be a distance from -100 to 100 m, got {0}")]
    AcrossOutOfRange(f64),
}

macro_rules! schema_impl {
    ($ty:ty, $name:literal, $schema:tt) => {
        impl JsonSchema for $ty {
            fn schema_name() -> Cow<'static, str> {
                Cow::Borrowed($name)
            }
            fn json_schema(_: &mut SchemaGenerator) -> Schema {
                json_schema!($schema)
            }
        }
    };
}

/// `version: 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "u64", into = "u64")]
pub struct Version;

impl TryFrom<u64> for Version {
    type Error = ValueError;
    fn try_from(v: u64) -> Result<Self, ValueError> {
        if v == PROFILE_VERSION {
            Ok(Version)
        } else {
            Err(ValueError::UnsupportedVersion(v))
        }
    }
}
impl From<Version> for u64 {
    fn from(_: Version) -> u64 {
        PROFILE_VERSION
    }
}
schema_impl!(Version, "Version", {
    "description": "Profile format version. Only 1 exists.",
    "const": 1
});

/// A real number in [0, 1] (α, normalization means).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize, Deserialize)]
#[serde(try_from = "f64", into = "f64")]
pub struct UnitInterval(f64);

impl UnitInterval {
    /// For constants known to be in range (defaults in this crate).
    pub(crate) const fn known(v: f64) -> Self {
        UnitInterval(v)
    }
    /// The value.
    pub fn get(self) -> f64 {
        self.0
    }
}
impl TryFrom<f64> for UnitInterval {
    type Error = ValueError;
    fn try_from(v: f64) -> Result<Self, ValueError> {
        if (0.0..=1.0).contains(&v) {
            Ok(UnitInterval(v))
        } else {
            Err(ValueError::OutsideUnitInterval(v))
        }
    }
}
impl From<UnitInterval> for f64 {
    fn from(v: UnitInterval) -> f64 {
        v.0
    }
}
schema_impl!(UnitInterval, "UnitInterval", {
    "type": "number", "minimum": 0, "maximum": 1
});

/// A finite real number > 0 (speeds, lengths, durations).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize, Deserialize)]
#[serde(try_from = "f64", into = "f64")]
pub struct Positive(f64);

impl Positive {
    /// For constants known to be in range (defaults in this crate).
    pub(crate) const fn known(v: f64) -> Self {
        Positive(v)
    }
    /// The value.
    pub fn get(self) -> f64 {
        self.0
    }
}
impl TryFrom<f64> for Positive {
    type Error = ValueError;
    fn try_from(v: f64) -> Result<Self, ValueError> {
        if v.is_finite() && v > 0.0 {
            Ok(Positive(v))
        } else {
            Err(ValueError::NotPositive(v))
        }
    }
}
impl From<Positive> for f64 {
    fn from(v: Positive) -> f64 {
        v.0
    }
}
schema_impl!(Positive, "Positive", {
    "type": "number", "exclusiveMinimum": 0
});

/// An angle of view in degrees, more than 0 and less than 180.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize, Deserialize)]
#[serde(try_from = "f64", into = "f64")]
pub struct FovDegrees(f64);

impl FovDegrees {
    /// The value.
    pub fn get(self) -> f64 {
        self.0
    }
}
impl TryFrom<f64> for FovDegrees {
    type Error = ValueError;
    fn try_from(v: f64) -> Result<Self, ValueError> {
        if v.is_finite() && v > 0.0 && v < 180.0 {
            Ok(FovDegrees(v))
        } else {
            Err(ValueError::NotAFieldOfView(v))
        }
    }
}
impl From<FovDegrees> for f64 {
    fn from(v: FovDegrees) -> f64 {
        v.0
    }
}
schema_impl!(FovDegrees, "FovDegrees", {
    "type": "number", "exclusiveMinimum": 0, "exclusiveMaximum": 180
});

/// A finite real number >= 0.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize, Deserialize)]
#[serde(try_from = "f64", into = "f64")]
pub struct NonNegative(f64);

impl NonNegative {
    /// The value.
    pub fn get(self) -> f64 {
        self.0
    }
}
impl TryFrom<f64> for NonNegative {
    type Error = ValueError;
    fn try_from(v: f64) -> Result<Self, ValueError> {
        if v.is_finite() && v >= 0.0 {
            Ok(NonNegative(v))
        } else {
            Err(ValueError::Negative(v))
        }
    }
}
impl From<NonNegative> for f64 {
    fn from(v: NonNegative) -> f64 {
        v.0
    }
}
schema_impl!(NonNegative, "NonNegative", {
    "type": "number", "minimum": 0
});

fn is_id(s: &str) -> bool {
    let b = s.as_bytes();
    !b.is_empty()
        && b.len() <= 64
        && (b[0].is_ascii_lowercase() || b[0].is_ascii_digit())
        && b.iter()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == b'-' || *c == b'_')
}

/// An identifier: camera ids, asset names, shadow policy names. Lowercase letters, digits,
/// `-` and `_`, starting with a letter or digit, at most 64 characters.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Id(String);

impl Id {
    /// The identifier text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}
impl TryFrom<String> for Id {
    type Error = ValueError;
    fn try_from(v: String) -> Result<Self, ValueError> {
        if is_id(&v) {
            Ok(Id(v))
        } else {
            Err(ValueError::InvalidId(v))
        }
    }
}
impl From<Id> for String {
    fn from(v: Id) -> String {
        v.0
    }
}
impl fmt::Display for Id {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
schema_impl!(Id, "Id", {
    "type": "string", "pattern": "^[a-z0-9][a-z0-9_-]{0,63}$"
});

/// The class that means "drop a device here".
pub const DEPLOY_CLASS: &str = "deploy";
/// The class that counts towards coral coverage.
pub const CORAL_CLASS: &str = "coral";

fn is_class_name(s: &str) -> bool {
    let b = s.as_bytes();
    !b.is_empty()
        && b.len() <= 64
        && b[0].is_ascii_lowercase()
        && b.iter()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == b'_')
}

/// The model's class names in output order: non-empty, unique, snake_case, with exactly
/// one `deploy`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "Vec<String>", into = "Vec<String>")]
pub struct ClassList(Vec<String>);

impl ClassList {
    /// Class names in output order.
    pub fn names(&self) -> &[String] {
        &self.0
    }
    /// Index of `deploy` in the output.
    pub fn deploy_index(&self) -> usize {
        self.0.iter().position(|c| c == DEPLOY_CLASS).unwrap_or(0)
    }
}
impl TryFrom<Vec<String>> for ClassList {
    type Error = ValueError;
    fn try_from(v: Vec<String>) -> Result<Self, ValueError> {
        if v.len() < 2 {
            return Err(ValueError::TooFewClasses(v.len()));
        }
        for (i, c) in v.iter().enumerate() {
            if !is_class_name(c) {
                return Err(ValueError::InvalidClassName(c.clone()));
            }
            if v[..i].contains(c) {
                return Err(ValueError::DuplicateClass(c.clone()));
            }
        }
        let deploys = v.iter().filter(|c| *c == DEPLOY_CLASS).count();
        if deploys != 1 {
            return Err(ValueError::DeployClassCount(deploys));
        }
        Ok(ClassList(v))
    }
}
impl From<ClassList> for Vec<String> {
    fn from(v: ClassList) -> Vec<String> {
        v.0
    }
}
schema_impl!(ClassList, "ClassList", {
    "description": "Class names in the model's output order; exactly one must be `deploy`.",
    "type": "array",
    "minItems": 2,
    "uniqueItems": true,
    "items": { "type": "string", "pattern": "^[a-z][a-z0-9_]{0,63}$" },
    "contains": { "const": "deploy" },
    "minContains": 1,
    "maxContains": 1
});

/// A SHA-256 digest: 64 lowercase hexadecimal characters.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Sha256(String);

impl Sha256 {
    /// The digest as lowercase hex.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}
impl TryFrom<String> for Sha256 {
    type Error = ValueError;
    fn try_from(v: String) -> Result<Self, ValueError> {
        if v.len() == 64
            && v.bytes()
                .all(|c| c.is_ascii_digit() || (b'a'..=b'f').contains(&c))
        {
            Ok(Sha256(v))
        } else {
            Err(ValueError::InvalidSha256(v))
        }
    }
}
impl From<Sha256> for String {
    fn from(v: Sha256) -> String {
        v.0
    }
}
impl fmt::Display for Sha256 {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
schema_impl!(Sha256, "Sha256", {
    "type": "string", "pattern": "^[0-9a-f]{64}$"
});

/// A file or directory path as written in the profile: relative paths are relative to the
/// profile file's directory.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct RelPath(String);

impl RelPath {
    /// The path as written.
    pub fn as_str(&self) -> &str {
        &self.0
    }
    /// The path resolved against the profile's directory.
    pub fn resolve(&self, base: &Path) -> PathBuf {
        let p = Path::new(&self.0);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            base.join(p)
        }
    }
}
impl TryFrom<String> for RelPath {
    type Error = ValueError;
    fn try_from(v: String) -> Result<Self, ValueError> {
        if v.trim().is_empty() {
            Err(ValueError::EmptyPath)
        } else if v.contains('\0') {
            Err(ValueError::NulInPath)
        } else {
            Ok(RelPath(v))
        }
    }
}
impl From<RelPath> for String {
    fn from(v: RelPath) -> String {
        v.0
    }
}
impl fmt::Display for RelPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
schema_impl!(RelPath, "RelPath", {
    "description": "A path; relative paths are relative to the profile file's directory.",
    "type": "string", "minLength": 1, "pattern": "\\S"
});

/// A non-empty line of text (names shown to the crew).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Label(String);

impl Label {
    /// The text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}
impl TryFrom<String> for Label {
    type Error = ValueError;
    fn try_from(v: String) -> Result<Self, ValueError> {
        if v.trim().is_empty() {
            Err(ValueError::EmptyLabel)
        } else if v.chars().count() > 200 {
            Err(ValueError::LabelTooLong(v.chars().count()))
        } else if v.contains(['\n', '\r']) {
            Err(ValueError::MultilineLabel)
        } else {
            Ok(Label(v))
        }
    }
}
impl From<Label> for String {
    fn from(v: Label) -> String {
        v.0
    }
}
impl fmt::Display for Label {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
schema_impl!(Label, "Label", {
    "type": "string", "minLength": 1, "maxLength": 200, "pattern": "^[^\\r\\n]*\\S[^\\r\\n]*$"
});

/// A `host:port` network address: a host name or IPv4 address (`0.0.0.0`, `gps.local`) or
/// a bracketed IPv6 address (`[::]`), then a port from 1 to 65535. Whether the host
/// resolves is found out when the runtime binds or connects, not here.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct HostPort(String);

impl HostPort {
    /// The address as written.
    pub fn as_str(&self) -> &str {
        &self.0
    }
    /// The port.
    pub fn port(&self) -> u16 {
        self.0
            .rsplit_once(':')
            .and_then(|(_, p)| p.parse().ok())
            .unwrap_or(0)
    }
}

/// Why `s` is not `host:port` (the rules of [`HostPort`]'s schema pattern), if it is not.
fn host_port_problem(s: &str) -> Option<&'static str> {
    let Some((host, port)) = s.rsplit_once(':') else {
        return Some("there is no `:port`");
    };
    if host.is_empty() {
        return Some("the host is empty");
    }
    let host_ok = match host.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
        Some(v6) => {
            !v6.is_empty()
                && v6
                    .bytes()
                    .all(|c| c.is_ascii_hexdigit() || c == b':' || c == b'.')
        }
        None => host
            .bytes()
            .all(|c| c.is_ascii_alphanumeric() || c == b'.' || c == b'-'),
    };
    if !host_ok {
        return Some(
            "the host is not a name or address (an IPv6 address goes in brackets: `[::]:10110`)",
        );
    }
    let digits = !port.is_empty() && port.len() <= 5 && port.bytes().all(|c| c.is_ascii_digit());
    match port.parse::<u32>() {
        Ok(p) if digits && !port.starts_with('0') && p <= 65535 => None,
        _ => Some("the port is not a number from 1 to 65535"),
    }
}

impl TryFrom<String> for HostPort {
    type Error = ValueError;
    fn try_from(v: String) -> Result<Self, ValueError> {
        match host_port_problem(&v) {
            None => Ok(HostPort(v)),
            Some(why) => Err(ValueError::InvalidHostPort { value: v, why }),
        }
    }
}
impl From<HostPort> for String {
    fn from(v: HostPort) -> String {
        v.0
    }
}
impl fmt::Display for HostPort {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
schema_impl!(HostPort, "HostPort", {
    "description": "`host:port`: a host name or IPv4 address, or an IPv6 address in brackets, and a port from 1 to 65535.",
    "type": "string",
    "pattern": "^(\\[[0-9A-Fa-f:.]+\\]|[A-Za-z0-9.-]+):([1-9][0-9]{0,3}|[1-5][0-9]{4}|6[0-4][0-9]{3}|65[0-4][0-9]{2}|655[0-2][0-9]|6553[0-5])$"
});

/// A device file, by absolute path (`/dev/ttyUSB0`, `/dev/serial/by-id/...`).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct DevicePath(String);

impl DevicePath {
    /// The path.
    pub fn as_str(&self) -> &str {
        &self.0
    }
    /// The path as a [`Path`].
    pub fn as_path(&self) -> &Path {
        Path::new(&self.0)
    }
}
impl TryFrom<String> for DevicePath {
    type Error = ValueError;
    fn try_from(v: String) -> Result<Self, ValueError> {
        if !v.starts_with('/') {
            Err(ValueError::RelativeDevicePath(v))
        } else if v.contains('\0') {
            Err(ValueError::NulInDevicePath)
        } else {
            Ok(DevicePath(v))
        }
    }
}
impl From<DevicePath> for String {
    fn from(v: DevicePath) -> String {
        v.0
    }
}
impl fmt::Display for DevicePath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
schema_impl!(DevicePath, "DevicePath", {
    "description": "A device file by absolute path, like `/dev/ttyUSB0`.",
    "type": "string", "pattern": "^/"
});

/// The serial line speeds a GPS may be set to (NMEA 0183 is 4800 baud, NMEA 0183-HS 38400).
pub const STANDARD_BAUD_RATES: [u32; 11] = [
    1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600,
];

/// A serial line speed, one of [`STANDARD_BAUD_RATES`]; the default is NMEA 0183's 4800.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "u64", into = "u64")]
pub struct BaudRate(u32);

impl BaudRate {
    /// NMEA 0183's standard rate.
    pub const NMEA_0183: BaudRate = BaudRate(4800);
    /// The rate in baud.
    pub fn get(self) -> u32 {
        self.0
    }
}
impl Default for BaudRate {
    fn default() -> Self {
        BaudRate::NMEA_0183
    }
}
impl TryFrom<u64> for BaudRate {
    type Error = ValueError;
    fn try_from(v: u64) -> Result<Self, ValueError> {
        match STANDARD_BAUD_RATES.iter().find(|r| u64::from(**r) == v) {
            Some(r) => Ok(BaudRate(*r)),
            None => Err(ValueError::NonStandardBaudRate(v)),
        }
    }
}
impl From<BaudRate> for u64 {
    fn from(v: BaudRate) -> u64 {
        u64::from(v.0)
    }
}
schema_impl!(BaudRate, "BaudRate", {
    "description": "Serial line speed in baud (NMEA 0183: 4800; NMEA 0183-HS: 38400).",
    "type": "integer",
    "enum": [1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600]
});

/// The longest a GPS fix may be from a frame's time and still place it, in ms: 1 to 60000.
/// (At survey speed a fix a minute away is tens of metres off.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "u64", into = "u64")]
pub struct FixAgeMs(u32);

impl FixAgeMs {
    /// The largest accepted value.
    pub const MAX: u32 = 60_000;
    /// The default, 2000 ms (two seconds: ten fixes of a 5 Hz receiver, two of a 1 Hz one).
    pub const DEFAULT: FixAgeMs = FixAgeMs(2000);
    /// The value in ms.
    pub fn get(self) -> u32 {
        self.0
    }
}
impl Default for FixAgeMs {
    fn default() -> Self {
        FixAgeMs::DEFAULT
    }
}
impl TryFrom<u64> for FixAgeMs {
    type Error = ValueError;
    fn try_from(v: u64) -> Result<Self, ValueError> {
        match u32::try_from(v) {
            Ok(ms) if (1..=FixAgeMs::MAX).contains(&ms) => Ok(FixAgeMs(ms)),
            _ => Err(ValueError::FixAgeOutOfRange(v)),
        }
    }
}
impl From<FixAgeMs> for u64 {
    fn from(v: FixAgeMs) -> u64 {
        u64::from(v.0)
    }
}
schema_impl!(FixAgeMs, "FixAgeMs", {
    "type": "integer", "minimum": 1, "maximum": 60000
});

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_list_needs_exactly_one_deploy() {
        let ok = ClassList::try_from(vec!["no_deploy".into(), "coral".into(), "deploy".into()]);
        assert_eq!(ok.map(|c| c.deploy_index()), Ok(2));
        assert!(ClassList::try_from(vec!["a".into(), "b".into()]).is_err());
        assert!(ClassList::try_from(vec!["deploy".into(), "deploy".into()]).is_err());
        assert!(ClassList::try_from(vec!["Deploy".into(), "deploy".into()]).is_err());
    }

    #[test]
    fn ranges() {
        assert!(UnitInterval::try_from(1.0).is_ok());
        assert!(UnitInterval::try_from(1.0001).is_err());
        assert!(Positive::try_from(0.0).is_err());
        assert!(Positive::try_from(f64::INFINITY).is_err());
        assert!(NonNegative::try_from(0.0).is_ok());
    }

    #[test]
    fn ids_and_hashes() {
        assert!(Id::try_from("port-1".to_string()).is_ok());
        assert!(Id::try_from("Port".to_string()).is_err());
        assert!(Id::try_from("-x".to_string()).is_err());
        assert!(Sha256::try_from("a".repeat(64)).is_ok());
        assert!(Sha256::try_from("A".repeat(64)).is_err());
    }

    #[test]
    fn host_ports() {
        for ok in [
            "0.0.0.0:10110",
            "gps.local:1",
            "[::]:65535",
            "[fe80::1]:10110",
        ] {
            assert!(HostPort::try_from(ok.to_string()).is_ok(), "{ok}");
        }
        for bad in [
            "10110",
            ":10110",
            "0.0.0.0:",
            "0.0.0.0:0",
            "0.0.0.0:65536",
            "0.0.0.0:010110",
            "::1:10110",
            "a b:1",
            "[]:1",
            "host:+1",
        ] {
            assert!(HostPort::try_from(bad.to_string()).is_err(), "{bad}");
        }
        assert_eq!(
            HostPort::try_from("[::]:10110".to_string()).map(|h| h.port()),
            Ok(10110)
        );
    }

    #[test]
    fn gps_numbers() {
        assert!(BaudRate::try_from(4800).is_ok());
        assert!(BaudRate::try_from(4801).is_err());
        assert!(FixAgeMs::try_from(0).is_err());
        assert!(FixAgeMs::try_from(60_000).is_ok());
        assert!(FixAgeMs::try_from(60_001).is_err());
        assert!(DevicePath::try_from("ttyUSB0".to_string()).is_err());
    }
}

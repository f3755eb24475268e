//! Camera streams (`source: {rtsp: {url, transport}}`) and the copy of what the cameras saw
//! (`outputs.frames`), so that a stream survey can be analysed again like a folder survey.

use crate::newtypes::{Positive, RelPath};
use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::fmt;
use std::num::NonZeroU32;

/// A camera's RTSP stream (H.264), decoded in-process; the newest frame wins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RtspSource {
    /// `rtsp://HOST[:PORT]/PATH`. Credentials written as `rtsp://USER:PASSWORD@HOST/...` log
    /// in to the camera and are never written to the log, the console or an error message.
    pub url: RtspUrl,
    /// How RTP comes: `tcp` (the default: interleaved on the RTSP connection, through any
    /// firewall) or `udp`.
    #[serde(default)]
    pub transport: RtspTransport,
    /// A camera that sends nothing for this many seconds (connecting, or playing) is
    /// dropped and reconnected (default 5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timeout_s: Option<Positive>,
    /// Stop the camera when no frame came for this many seconds (it is reconnected with
    /// backoff meanwhile); without it, a stream is reconnected until the run is stopped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_after_idle_s: Option<Positive>,
}

/// How an RTSP stream's RTP packets come.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum RtspTransport {
    /// Interleaved on the RTSP (TCP) connection.
    #[default]
    Tcp,
    /// UDP datagrams, one port pair per stream.
    Udp,
}

impl RtspTransport {
    /// The YAML spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            RtspTransport::Tcp => "tcp",
            RtspTransport::Udp => "udp",
        }
    }
}

/// Why an RTSP URL was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RtspUrlError {
    /// Not `rtsp://...`.
    #[error("`{0}` is not an RTSP URL: write rtsp://HOST[:PORT]/PATH")]
    Scheme(String),
    /// No host after `rtsp://`.
    #[error("`{0}` names no host: write rtsp://HOST[:PORT]/PATH")]
    NoHost(String),
    /// A port that is not 1 to 65535.
    #[error("`{0}`: the port must be a number from 1 to 65535")]
    Port(String),
    /// Spaces or control characters.
    #[error("an RTSP URL must not hold spaces or control characters")]
    Blank,
}

/// An `rtsp://` URL, possibly with credentials (shown without them).
#[derive(Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct RtspUrl(String);

impl RtspUrl {
    /// The URL as written (with its credentials, if any).
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// `(user, password)` when the URL carries them.
    pub fn credentials(&self) -> Option<(String, String)> {
        let (userinfo, _) = split_authority(&self.0)?;
        let userinfo = userinfo?;
        let (user, pass) = userinfo.split_once(':').unwrap_or((userinfo, ""));
        Some((user.to_string(), pass.to_string()))
    }

    /// The URL without its credentials: what logs, records and the console show.
    pub fn redacted(&self) -> String {
        match split_authority(&self.0) {
            Some((Some(_), rest)) => format!("rtsp://{rest}"),
            _ => self.0.clone(),
        }
    }

    /// `host:port` (554 when the URL names no port).
    pub fn host_port(&self) -> String {
        let (_, rest) = split_authority(&self.0).unwrap_or((None, ""));
        let authority = rest.split('/').next().unwrap_or("");
        match port_of(authority) {
            Some(_) => authority.to_string(),
            None => format!("{authority}:554"),
        }
    }
}

/// `(userinfo, the rest after it)` of `rtsp://[userinfo@]rest`.
fn split_authority(url: &str) -> Option<(Option<&str>, &str)> {
    let rest = url
        .get(..7)
        .filter(|s| s.eq_ignore_ascii_case("rtsp://"))
        .map(|_| &url[7..])?;
    let authority_end = rest.find('/').unwrap_or(rest.len());
    match rest[..authority_end].rfind('@') {
        Some(at) => Some((Some(&rest[..at]), &rest[at + 1..])),
        None => Some((None, rest)),
    }
}

/// The port written after the host (`None`: none written); IPv6 hosts are bracketed.
fn port_of(authority: &str) -> Option<&str> {
    let host_end = if authority.starts_with('[') {
        authority.find(']').map_or(authority.len(), |i| i + 1)
    } else {
        authority.find(':').unwrap_or(authority.len())
    };
    authority[host_end..].strip_prefix(':')
}

impl TryFrom<String> for RtspUrl {
    type Error = RtspUrlError;
    fn try_from(v: String) -> Result<Self, RtspUrlError> {
        if v.chars().any(|c| c.is_whitespace() || c.is_control()) {
            return Err(RtspUrlError::Blank);
        }
        let Some((_, rest)) = split_authority(&v) else {
            return Err(RtspUrlError::Scheme(v));
        };
        let authority = rest.split('/').next().unwrap_or("");
        let shown = RtspUrl(v.clone()).redacted();
        let host = match port_of(authority) {
            Some(p) => &authority[..authority.len() - p.len() - 1],
            None => authority,
        };
        if host.is_empty() || host == "[]" {
            return Err(RtspUrlError::NoHost(shown));
        }
        if let Some(p) = port_of(authority)
            && !p.parse::<u16>().is_ok_and(|p| p > 0)
        {
            return Err(RtspUrlError::Port(shown));
        }
        Ok(RtspUrl(v))
    }
}

impl From<RtspUrl> for String {
    fn from(v: RtspUrl) -> String {
        v.0
    }
}

impl fmt::Display for RtspUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.redacted())
    }
}

impl fmt::Debug for RtspUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "RtspUrl({:?})", self.redacted())
    }
}

impl JsonSchema for RtspUrl {
    fn schema_name() -> Cow<'static, str> {
        Cow::Borrowed("RtspUrl")
    }
    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "description": "An RTSP URL: rtsp://[USER:PASSWORD@]HOST[:PORT]/PATH.",
            "type": "string",
            "pattern": "^[rR][tT][sS][pP]://[^\\s/]+(/\\S*)?$"
        })
    }
}

/// `outputs.frames`: a copy of what the cameras saw, as JPEG files that a folder source
/// reads back: `DIR/CAMERA/CAMERA-SEQ.jpg`, each with its capture time in its EXIF.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FrameCopies {
    /// The folder of the copies (one sub-folder per camera).
    pub dir: RelPath,
    /// Copy the frames of every n-th frame set (default 1: every set).
    #[serde(default = "every_set")]
    pub every_n: NonZeroU32,
    /// JPEG quality, 1 to 100 (default 90).
    #[serde(default)]
    pub quality: JpegQuality,
}

fn every_set() -> NonZeroU32 {
    NonZeroU32::MIN
}

/// A JPEG quality from 1 to 100.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "i64", into = "u8")]
pub struct JpegQuality(u8);

impl JpegQuality {
    /// The quality.
    pub fn get(self) -> u8 {
        self.0
    }
}

impl Default for JpegQuality {
    fn default() -> Self {
        JpegQuality(90)
    }
}

/// A JPEG quality out of range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("a JPEG quality is 1 to 100, got {0}")]
pub struct JpegQualityError(i64);

impl TryFrom<i64> for JpegQuality {
    type Error = JpegQualityError;
    fn try_from(v: i64) -> Result<Self, JpegQualityError> {
        u8::try_from(v)
            .ok()
            .filter(|q| (1..=100).contains(q))
            .map(JpegQuality)
            .ok_or(JpegQualityError(v))
    }
}

impl From<JpegQuality> for u8 {
    fn from(v: JpegQuality) -> u8 {
        v.0
    }
}

impl JsonSchema for JpegQuality {
    fn schema_name() -> Cow<'static, str> {
        Cow::Borrowed("JpegQuality")
    }
    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({ "type": "integer", "minimum": 1, "maximum": 100 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn url(s: &str) -> Result<RtspUrl, RtspUrlError> {
        RtspUrl::try_from(s.to_string())
    }

    #[test]
    fn urls_credentials_and_refusals() {
        let u = url("rtsp://crew:s3cret@10.0.0.5:8554/port").expect("valid");
        assert_eq!(u.redacted(), "rtsp://10.0.0.5:8554/port");
        assert_eq!(u.to_string(), "rtsp://10.0.0.5:8554/port");
        assert!(!format!("{u:?}").contains("s3cret"));
        assert_eq!(u.credentials(), Some(("crew".into(), "s3cret".into())));
        assert_eq!(u.host_port(), "10.0.0.5:8554");
        let u = url("rtsp://cam.local/stream1").expect("valid");
        assert_eq!(u.credentials(), None);
        assert_eq!(u.host_port(), "cam.local:554");
        assert!(url("rtsp://[::1]:8554/x").is_ok());
        assert!(matches!(
            url("http://cam/stream"),
            Err(RtspUrlError::Scheme(_))
        ));
        assert!(matches!(url("rtsp:///x"), Err(RtspUrlError::NoHost(_))));
        assert!(matches!(
            url("rtsp://u:p@cam:0/x"),
            Err(RtspUrlError::Port(p)) if !p.contains("u:p")
        ));
        assert!(matches!(
            url("rtsp://cam:99999/x"),
            Err(RtspUrlError::Port(_))
        ));
        assert_eq!(url("rtsp://cam /x"), Err(RtspUrlError::Blank));
    }

    #[test]
    fn jpeg_quality_bounds() {
        assert!(JpegQuality::try_from(0).is_err());
        assert!(JpegQuality::try_from(101).is_err());
        assert_eq!(JpegQuality::try_from(100).map(JpegQuality::get), Ok(100));
    }
}

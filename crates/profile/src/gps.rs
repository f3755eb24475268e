//! `gps:`: the boat's GPS receiver as a live position source for frames that carry no
//! EXIF position. One input, externally tagged like the other sources of a profile:
//!
//! ```yaml
//! gps: {nmea_udp: "0.0.0.0:10110", max_fix_age_ms: 2000, max_speed_mps: 10}
//! gps: {nmea_udp: {listen: "0.0.0.0:10110", senders: ["10.0.0.5", "127.0.0.1"]}}
//! gps: {nmea_serial: {device: /dev/ttyUSB0, baud: 4800}, max_fix_age_ms: 2000}
//! ```

use crate::newtypes::{BaudRate, DevicePath, FixAgeMs, HostPort};
use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::de::{self, MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::borrow::Cow;
use std::fmt;
use std::net::{IpAddr, SocketAddr};

/// Why a value of the `gps:` section was refused. The message reads after the key path and
/// position that `rgs validate` puts in front of it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpsError {
    /// A sender with port 0.
    #[error(
        "`{}`: port 0 is no sender's port (leave the port out to accept any)",
        .0.escape_debug()
    )]
    SenderPortZero(String),
    /// A sender that is not an IP address with an optional port.
    #[error(
        "`{}` is not an IP address with an optional port (like `10.0.0.5`, `10.0.0.5:10110` or `[fd00::5]:10110`); a sender is named by its address, not a host name",
        .0.escape_debug()
    )]
    InvalidSender(String),
    /// A [`MaxSpeedMps`] outside (0, [`MaxSpeedMps::MAX`]].
    #[error(
        "must be more than 0 and at most {max} m/s (the fastest the boat can go), got {0}",
        max = MaxSpeedMps::MAX
    )]
    MaxSpeedOutOfRange(f64),
    /// Both `nmea_udp` and `nmea_serial`.
    #[error("give one GPS input, `nmea_udp` or `nmea_serial`, not both")]
    TwoInputs,
    /// Neither `nmea_udp` nor `nmea_serial`.
    #[error(
        "the GPS needs its input: `nmea_udp: \"host:port\"` or `nmea_serial: {{device: /dev/ttyUSB0, baud: 4800}}`"
    )]
    NoInput,
}

/// The boat's GPS: NMEA 0183 `GGA` and `RMC` sentences (any talker: `GP`, `GN`, `GL`, ...),
/// each checked against its checksum; a sentence without a valid fix is no position. A
/// frame is placed at the fix nearest its time, interpolated between the two fixes around
/// it, and gets no GPS position when that fix is more than `max_fix_age_ms` away. A fix
/// that the boat could only have reached faster than `max_speed_mps` is refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GpsSection", into = "GpsSection")]
pub struct Gps {
    /// Where the sentences come from.
    pub input: GpsInput,
    /// The longest time between a frame and its nearest fix that still places the frame
    /// (default 2000 ms), and the time without a fix after which the GPS counts as lost.
    pub max_fix_age_ms: FixAgeMs,
    /// The fastest the boat can move over ground (default 10 m/s): a fix further from the
    /// fixes before it than this speed allows is refused.
    pub max_speed_mps: MaxSpeedMps,
}

/// Where NMEA 0183 sentences come from (the key names the kind).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum GpsInput {
    /// Datagrams received on a UDP socket bound to `host:port` (one or more sentences
    /// each), as a chart plotter or a NMEA multiplexer sends them:
    /// `nmea_udp: "0.0.0.0:10110"`, or with the senders it accepts:
    /// `nmea_udp: {listen: "0.0.0.0:10110", senders: ["10.0.0.5"]}`.
    NmeaUdp(NmeaUdp),
    /// A serial port (the GPS on RS-232/RS-422 or USB):
    /// `nmea_serial: {device: /dev/ttyUSB0, baud: 4800}`.
    NmeaSerial(NmeaSerial),
}

/// A UDP socket for NMEA datagrams, and whom it takes them from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NmeaUdp {
    /// The local address to bind, `host:port`.
    pub listen: HostPort,
    /// The senders whose datagrams are read (at least one); `None`: any sender. A datagram
    /// from any other address is dropped and counted.
    pub senders: Option<Vec<SenderAddr>>,
}

impl NmeaUdp {
    /// Any sender, on `listen`.
    pub fn any(listen: HostPort) -> NmeaUdp {
        NmeaUdp {
            listen,
            senders: None,
        }
    }

    /// Whether a datagram from `from` is read.
    pub fn accepts(&self, from: SocketAddr) -> bool {
        self.senders
            .as_ref()
            .is_none_or(|s| s.iter().any(|a| a.matches(from)))
    }
}

/// `nmea_udp` as a mapping.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
struct NmeaUdpMap {
    /// The local address to bind, `host:port` (`"0.0.0.0:10110"`).
    listen: HostPort,
    /// The IP addresses (each with an optional port) whose datagrams are read: the chart
    /// plotter's or the multiplexer's. Datagrams from any other sender are dropped and
    /// counted. Leave it out to read every sender.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(length(min = 1))]
    senders: Option<Vec<SenderAddr>>,
}

impl Serialize for NmeaUdp {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match &self.senders {
            None => self.listen.serialize(s),
            Some(senders) => NmeaUdpMap {
                listen: self.listen.clone(),
                senders: Some(senders.clone()),
            }
            .serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for NmeaUdp {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<NmeaUdp, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = NmeaUdp;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(
                    "`host:port`, or `{listen: \"host:port\", senders: [\"10.0.0.5\", ...]}`",
                )
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<NmeaUdp, E> {
                HostPort::try_from(v.to_string())
                    .map(NmeaUdp::any)
                    .map_err(E::custom)
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<NmeaUdp, A::Error> {
                let m = NmeaUdpMap::deserialize(de::value::MapAccessDeserializer::new(map))?;
                if m.senders.as_ref().is_some_and(Vec::is_empty) {
                    return Err(de::Error::custom(
                        "`senders: []` would accept no datagram: name at least one sender, or leave `senders` out to accept any",
                    ));
                }
                Ok(NmeaUdp {
                    listen: m.listen,
                    senders: m.senders,
                })
            }
        }
        d.deserialize_any(V)
    }
}

impl JsonSchema for NmeaUdp {
    fn schema_name() -> Cow<'static, str> {
        Cow::Borrowed("NmeaUdp")
    }
    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let plain = generator.subschema_for::<HostPort>();
        let map = generator.subschema_for::<NmeaUdpMap>();
        json_schema!({
            "description": "A UDP socket for NMEA 0183 datagrams: `host:port` (any sender), or `{listen: \"host:port\", senders: [\"10.0.0.5\", \"127.0.0.1:5000\"]}` (only those senders).",
            "anyOf": [plain, map]
        })
    }
}

/// A sender of GPS datagrams: an IP address (`10.0.0.5`, `::1`), with an optional port
/// (`10.0.0.5:10110`, `[::1]:10110`). Names are refused: a name can resolve to anything.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct SenderAddr {
    /// The address.
    pub ip: IpAddr,
    /// The source port, when only that one is accepted.
    pub port: Option<u16>,
}

impl SenderAddr {
    /// Whether a datagram from `from` is this sender's (an IPv4 address also matches its
    /// IPv4-mapped IPv6 form, as a dual-stack socket reports it).
    pub fn matches(&self, from: SocketAddr) -> bool {
        self.ip.to_canonical() == from.ip().to_canonical()
            && self.port.is_none_or(|p| p == from.port())
    }
}

impl TryFrom<String> for SenderAddr {
    type Error = GpsError;
    fn try_from(v: String) -> Result<Self, GpsError> {
        let bracketed = v.strip_prefix('[').and_then(|r| r.strip_suffix(']'));
        let parsed = if let Ok(a) = v.parse::<SocketAddr>() {
            Some(SenderAddr {
                ip: a.ip(),
                port: Some(a.port()),
            })
        } else {
            bracketed
                .unwrap_or(&v)
                .parse::<IpAddr>()
                .ok()
                .filter(|ip| bracketed.is_none() || ip.is_ipv6())
                .map(|ip| SenderAddr { ip, port: None })
        };
        match parsed {
            Some(SenderAddr { port: Some(0), .. }) => Err(GpsError::SenderPortZero(v)),
            Some(a) => Ok(a),
            None => Err(GpsError::InvalidSender(v)),
        }
    }
}
impl From<SenderAddr> for String {
    fn from(v: SenderAddr) -> String {
        v.to_string()
    }
}
impl fmt::Display for SenderAddr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.ip, self.port) {
            (ip, None) => write!(f, "{ip}"),
            (ip, Some(p)) => write!(f, "{}", SocketAddr::new(ip, p)),
        }
    }
}
impl JsonSchema for SenderAddr {
    fn schema_name() -> Cow<'static, str> {
        Cow::Borrowed("SenderAddr")
    }
    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "description": "A GPS sender by IP address, with an optional port: `10.0.0.5`, `10.0.0.5:10110`, `fd00::5`, `[fd00::5]:10110`.",
            "type": "string",
            "anyOf": [
                {"pattern": "^((25[0-5]|2[0-4][0-9]|1[0-9]{2}|[1-9]?[0-9])\\.){3}(25[0-5]|2[0-4][0-9]|1[0-9]{2}|[1-9]?[0-9])(:([1-9][0-9]{0,3}|[1-5][0-9]{4}|6[0-4][0-9]{3}|65[0-4][0-9]{2}|655[0-2][0-9]|6553[0-5]))?$"},
                {"pattern": "^\\[[0-9A-Fa-f:.]*:[0-9A-Fa-f:.]*\\](:([1-9][0-9]{0,3}|[1-5][0-9]{4}|6[0-4][0-9]{3}|65[0-4][0-9]{2}|655[0-2][0-9]|6553[0-5]))?$"},
                {"pattern": "^[0-9A-Fa-f.]*:[0-9A-Fa-f:.]*$"}
            ]
        })
    }
}

/// The fastest the boat can move over ground, in m/s: more than 0, at most 100. A fix that
/// only a faster boat could have reached from the fixes before it is refused.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize, Deserialize)]
#[serde(try_from = "f64", into = "f64")]
pub struct MaxSpeedMps(f64);

impl MaxSpeedMps {
    /// The default, 10 m/s (19 knots): ten times a restoration vessel's survey speed (about
    /// 1 m/s) and above its transit speed, far below what a spoofed or corrupted fix implies.
    pub const DEFAULT: MaxSpeedMps = MaxSpeedMps(10.0);
    /// The largest accepted value (about 194 knots: no boat).
    pub const MAX: f64 = 100.0;
    /// The speed, m/s.
    pub fn get(self) -> f64 {
        self.0
    }
}
impl Default for MaxSpeedMps {
    fn default() -> Self {
        MaxSpeedMps::DEFAULT
    }
}
impl TryFrom<f64> for MaxSpeedMps {
    type Error = GpsError;
    fn try_from(v: f64) -> Result<Self, GpsError> {
        if v.is_finite() && v > 0.0 && v <= MaxSpeedMps::MAX {
            Ok(MaxSpeedMps(v))
        } else {
            Err(GpsError::MaxSpeedOutOfRange(v))
        }
    }
}
impl From<MaxSpeedMps> for f64 {
    fn from(v: MaxSpeedMps) -> f64 {
        v.0
    }
}
impl JsonSchema for MaxSpeedMps {
    fn schema_name() -> Cow<'static, str> {
        Cow::Borrowed("MaxSpeedMps")
    }
    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({"type": "number", "exclusiveMinimum": 0, "maximum": 100})
    }
}

/// A GPS on a serial port.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct NmeaSerial {
    /// The serial device, an absolute path (`/dev/ttyUSB0`; `/dev/serial/by-id/...` keeps
    /// naming the same receiver when it is plugged back in).
    pub device: DevicePath,
    /// Line speed in baud, a standard rate (default 4800, NMEA 0183's; 38400 for
    /// NMEA 0183-HS). The port is read raw, 8 data bits, no parity, 1 stop bit.
    #[serde(default)]
    pub baud: BaudRate,
}

/// `gps:` as written: one of `nmea_udp` or `nmea_serial`, `max_fix_age_ms` and
/// `max_speed_mps`.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(extend("oneOf" = [{"required": ["nmea_udp"]}, {"required": ["nmea_serial"]}]))]
struct GpsSection {
    /// Listen for NMEA 0183 datagrams on a UDP socket bound to `host:port`
    /// (`"0.0.0.0:10110"`: every interface, the usual NMEA-over-UDP port), from any sender;
    /// or `{listen: "0.0.0.0:10110", senders: ["10.0.0.5"]}`: only from those IP addresses
    /// (each with an optional port). Give this or `nmea_serial`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "NmeaUdp")]
    nmea_udp: Option<NmeaUdp>,
    /// Read NMEA 0183 from a serial port: `{device: /dev/ttyUSB0, baud: 4800}`. Give this
    /// or `nmea_udp`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "NmeaSerial")]
    nmea_serial: Option<NmeaSerial>,
    /// The longest time, in ms, between a frame and the GPS fix nearest it that still
    /// places the frame (default 2000); also how long without a fix before the GPS counts
    /// as lost.
    #[serde(default)]
    max_fix_age_ms: FixAgeMs,
    /// The fastest the boat can move over ground, in m/s (default 10, about 19 knots;
    /// more than 0, at most 100). A fix further from the fixes before it than this speed
    /// allows (plus 25 m for the receiver's own scatter) is refused and counted: a spoofed
    /// or corrupted position never moves the boat. After 10 s with no fix accepted, fixes
    /// consistent with each other over those 10 s start the track again.
    #[serde(default)]
    max_speed_mps: MaxSpeedMps,
}

impl TryFrom<GpsSection> for Gps {
    type Error = GpsError;
    fn try_from(s: GpsSection) -> Result<Self, GpsError> {
        let input = match (s.nmea_udp, s.nmea_serial) {
            (Some(udp), None) => GpsInput::NmeaUdp(udp),
            (None, Some(serial)) => GpsInput::NmeaSerial(serial),
            (Some(_), Some(_)) => return Err(GpsError::TwoInputs),
            (None, None) => return Err(GpsError::NoInput),
        };
        Ok(Gps {
            input,
            max_fix_age_ms: s.max_fix_age_ms,
            max_speed_mps: s.max_speed_mps,
        })
    }
}

impl From<Gps> for GpsSection {
    fn from(g: Gps) -> GpsSection {
        let (nmea_udp, nmea_serial) = match g.input {
            GpsInput::NmeaUdp(a) => (Some(a), None),
            GpsInput::NmeaSerial(s) => (None, Some(s)),
        };
        GpsSection {
            nmea_udp,
            nmea_serial,
            max_fix_age_ms: g.max_fix_age_ms,
            max_speed_mps: g.max_speed_mps,
        }
    }
}

impl JsonSchema for Gps {
    fn schema_name() -> Cow<'static, str> {
        Cow::Borrowed("Gps")
    }
    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let mut schema = GpsSection::json_schema(generator);
        schema.insert(
            "description".to_string(),
            "The boat's GPS as a live position source: NMEA 0183 `GGA` and `RMC` sentences \
             (any talker), checksums verified, from `nmea_udp` or `nmea_serial` (one of them). \
             A frame is placed at the fix nearest its time, interpolated between the fixes \
             around it, when that fix is at most `max_fix_age_ms` away (default 2000). A fix \
             the boat could only reach faster than `max_speed_mps` (default 10) is refused."
                .into(),
        );
        schema
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(json: serde_json::Value) -> Result<Gps, serde_json::Error> {
        serde_json::from_value(json)
    }

    #[test]
    fn one_input_and_a_default_age() {
        let udp = parse(serde_json::json!({"nmea_udp": "0.0.0.0:10110"}));
        assert_eq!(
            udp.as_ref().ok().map(|g| g.max_fix_age_ms.get()),
            Some(2000),
            "{udp:?}"
        );
        let serial = parse(
            serde_json::json!({"nmea_serial": {"device": "/dev/ttyUSB0"}, "max_fix_age_ms": 500}),
        );
        match serial {
            Ok(Gps {
                input: GpsInput::NmeaSerial(s),
                max_fix_age_ms,
                ..
            }) => {
                assert_eq!(s.baud.get(), 4800);
                assert_eq!(max_fix_age_ms.get(), 500);
            }
            other => panic!("{other:?}"),
        }
        let both = parse(serde_json::json!({"nmea_udp": "0.0.0.0:10110",
            "nmea_serial": {"device": "/dev/ttyUSB0"}}));
        assert!(both.is_err_and(|e| e.to_string().contains("not both")));
        assert!(parse(serde_json::json!({"max_fix_age_ms": 5})).is_err());
        assert!(parse(serde_json::json!({"nmea_udp": "0.0.0.0:1", "baud": 4800})).is_err());
    }

    #[test]
    fn round_trips() {
        let g = parse(serde_json::json!({"nmea_serial": {"device": "/dev/ttyS0", "baud": 38400}}))
            .expect("parses");
        let back = serde_json::to_value(&g).expect("serialises");
        assert_eq!(
            back,
            serde_json::json!({"nmea_serial": {"device": "/dev/ttyS0", "baud": 38400}, "max_fix_age_ms": 2000, "max_speed_mps": 10.0})
        );
        assert_eq!(parse(back).ok(), Some(g));
    }

    #[test]
    fn udp_senders_and_the_plain_form() {
        let plain = parse(serde_json::json!({"nmea_udp": "0.0.0.0:10110"})).expect("plain");
        let GpsInput::NmeaUdp(udp) = &plain.input else {
            panic!("{plain:?}")
        };
        assert_eq!(udp.senders, None);
        assert!(udp.accepts("203.0.113.9:4000".parse().expect("addr")));
        assert_eq!(plain.max_speed_mps, MaxSpeedMps::DEFAULT);
        let g = parse(serde_json::json!({"nmea_udp": {"listen": "0.0.0.0:10110",
            "senders": ["127.0.0.1", "10.0.0.5:5000", "fd00::5", "[fd00::6]:7"]}, "max_speed_mps": 3}))
        .expect("senders");
        let GpsInput::NmeaUdp(udp) = &g.input else {
            panic!("{g:?}")
        };
        let ok = |a: &str| udp.accepts(a.parse().expect("addr"));
        assert!(ok("127.0.0.1:40000") && ok("[::ffff:127.0.0.1]:1"));
        assert!(ok("10.0.0.5:5000") && !ok("10.0.0.5:5001"));
        assert!(ok("[fd00::5]:9") && ok("[fd00::6]:7") && !ok("[fd00::6]:8"));
        assert!(!ok("10.0.0.6:5000"));
        assert_eq!(g.max_speed_mps.get(), 3.0);
        // Round trips in both forms.
        for g in [plain, g] {
            let back = serde_json::to_value(&g).expect("serialises");
            assert_eq!(parse(back).ok(), Some(g));
        }
        for bad in [
            serde_json::json!({"nmea_udp": {"listen": "0.0.0.0:1", "senders": ["plotter.local"]}}),
            serde_json::json!({"nmea_udp": {"listen": "0.0.0.0:1", "senders": ["10.0.0.5:0"]}}),
            serde_json::json!({"nmea_udp": {"listen": "0.0.0.0:1", "senders": ["[10.0.0.5]"]}}),
            serde_json::json!({"nmea_udp": {"listen": "0.0.0.0:1", "senders": []}}),
            serde_json::json!({"nmea_udp": {"listen": "0.0.0.0:1", "from": ["10.0.0.5"]}}),
            serde_json::json!({"nmea_udp": {"senders": ["10.0.0.5"]}}),
            serde_json::json!({"nmea_udp": "0.0.0.0:1", "max_speed_mps": 0}),
            serde_json::json!({"nmea_udp": "0.0.0.0:1", "max_speed_mps": 101}),
        ] {
            assert!(parse(bad.clone()).is_err(), "{bad}");
        }
    }
}

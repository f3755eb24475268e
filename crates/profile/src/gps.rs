//! `gps:`: the boat's GPS receiver as a live position source for frames that carry no
//! EXIF position. One input, externally tagged like the other sources of a profile:
//!
//! ```yaml
//! gps: {nmea_udp: "0.0.0.0:10110", max_fix_age_ms: 2000}
//! gps: {nmea_serial: {device: /dev/ttyUSB0, baud: 4800}, max_fix_age_ms: 2000}
//! ```

use crate::newtypes::{BaudRate, DevicePath, FixAgeMs, HostPort};
use schemars::{JsonSchema, Schema, SchemaGenerator};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// The boat's GPS: NMEA 0183 `GGA` and `RMC` sentences (any talker: `GP`, `GN`, `GL`, ...),
/// each checked against its checksum; a sentence without a valid fix is no position. A
/// frame is placed at the fix nearest its time, interpolated between the two fixes around
/// it, and gets no GPS position when that fix is more than `max_fix_age_ms` away.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "GpsSection", into = "GpsSection")]
pub struct Gps {
    /// Where the sentences come from.
    pub input: GpsInput,
    /// The longest time between a frame and its nearest fix that still places the frame
    /// (default 2000 ms), and the time without a fix after which the GPS counts as lost.
    pub max_fix_age_ms: FixAgeMs,
}

/// Where NMEA 0183 sentences come from (the key names the kind).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum GpsInput {
    /// Datagrams received on a UDP socket bound to `host:port` (one or more sentences
    /// each), as a chart plotter or a NMEA multiplexer sends them:
    /// `nmea_udp: "0.0.0.0:10110"`.
    NmeaUdp(HostPort),
    /// A serial port (the GPS on RS-232/RS-422 or USB):
    /// `nmea_serial: {device: /dev/ttyUSB0, baud: 4800}`.
    NmeaSerial(NmeaSerial),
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

/// `gps:` as written: one of `nmea_udp` or `nmea_serial`, and `max_fix_age_ms`.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(extend("oneOf" = [{"required": ["nmea_udp"]}, {"required": ["nmea_serial"]}]))]
struct GpsSection {
    /// Listen for NMEA 0183 datagrams on a UDP socket bound to `host:port`
    /// (`"0.0.0.0:10110"`: every interface, the usual NMEA-over-UDP port). Give this or
    /// `nmea_serial`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "HostPort")]
    nmea_udp: Option<HostPort>,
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
}

impl TryFrom<GpsSection> for Gps {
    type Error = String;
    fn try_from(s: GpsSection) -> Result<Self, String> {
        let input = match (s.nmea_udp, s.nmea_serial) {
            (Some(addr), None) => GpsInput::NmeaUdp(addr),
            (None, Some(serial)) => GpsInput::NmeaSerial(serial),
            (Some(_), Some(_)) => {
                return Err("give one GPS input, `nmea_udp` or `nmea_serial`, not both".to_string());
            }
            (None, None) => {
                return Err(
                    "the GPS needs its input: `nmea_udp: \"host:port\"` or `nmea_serial: {device: /dev/ttyUSB0, baud: 4800}`"
                        .to_string(),
                );
            }
        };
        Ok(Gps {
            input,
            max_fix_age_ms: s.max_fix_age_ms,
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
             around it, when that fix is at most `max_fix_age_ms` away (default 2000)."
                .into(),
        );
        schema
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(json: serde_json::Value) -> Result<Gps, String> {
        serde_json::from_value(json).map_err(|e| e.to_string())
    }

    #[test]
    fn one_input_and_a_default_age() {
        let udp = parse(serde_json::json!({"nmea_udp": "0.0.0.0:10110"}));
        assert_eq!(
            udp.as_ref().map(|g| g.max_fix_age_ms.get()),
            Ok(2000),
            "{udp:?}"
        );
        let serial = parse(
            serde_json::json!({"nmea_serial": {"device": "/dev/ttyUSB0"}, "max_fix_age_ms": 500}),
        );
        match serial {
            Ok(Gps {
                input: GpsInput::NmeaSerial(s),
                max_fix_age_ms,
            }) => {
                assert_eq!(s.baud.get(), 4800);
                assert_eq!(max_fix_age_ms.get(), 500);
            }
            other => panic!("{other:?}"),
        }
        let both = parse(serde_json::json!({"nmea_udp": "0.0.0.0:10110",
            "nmea_serial": {"device": "/dev/ttyUSB0"}}));
        assert!(both.is_err_and(|e| e.contains("not both")));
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
            serde_json::json!({"nmea_serial": {"device": "/dev/ttyS0", "baud": 38400}, "max_fix_age_ms": 2000})
        );
        assert_eq!(parse(back), Ok(g));
    }
}

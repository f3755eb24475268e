//! H.264 access units to RGB frames (OpenH264), and RTP times to capture times (RTCP sender
//! reports, else arrival).

use super::error::StreamError;
use openh264::formats::YUVSource;
use rgs_frames::CaptureBasis;

/// Seconds from the NTP epoch (1900) to the Unix epoch (1970).
const NTP_UNIX_SECS: u64 = 2_208_988_800;

/// An H.264 decoder for one session (a new session may change its parameter sets).
pub(super) struct Decoder {
    h264: openh264::decoder::Decoder,
    max_pixels: u64,
}

/// A decoded picture, RGB, 3 bytes a pixel, rows packed.
pub(super) struct Picture {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Decoder {
    pub fn new(max_pixels: u64) -> Result<Decoder, StreamError> {
        let h264 = openh264::decoder::Decoder::new()?;
        Ok(Decoder { h264, max_pixels })
    }

    /// Decodes one access unit (Annex B, parameter sets before key frames); `None` while
    /// the decoder has no picture yet.
    pub fn decode(&mut self, annex_b: &[u8]) -> Result<Option<Picture>, StreamError> {
        let Some(yuv) = self.h264.decode(annex_b)? else {
            return Ok(None);
        };
        let (w, h) = yuv.dimensions();
        let pixels = (w as u64) * (h as u64);
        if pixels == 0 {
            return Ok(None);
        }
        if pixels > self.max_pixels {
            return Err(StreamError::TooLarge {
                width: w,
                height: h,
                max: self.max_pixels,
            });
        }
        let mut rgb = vec![0; w * h * 3];
        yuv.write_rgb8(&mut rgb);
        Ok(Some(Picture {
            width: u32::try_from(w).map_err(|_| StreamError::Dimension(w))?,
            height: u32::try_from(h).map_err(|_| StreamError::Dimension(h))?,
            rgb,
        }))
    }
}

/// A session's mapping from RTP time to the camera's clock, from its last sender report.
#[derive(Debug, Default)]
pub(super) struct Clock {
    /// `(unix ms of the report, its RTP time on the session's timeline, clock rate)`.
    report: Option<(f64, i64, u32)>,
}

impl Clock {
    /// Takes in an RTCP compound packet: a sender report sets the mapping.
    pub fn rtcp(&mut self, pkt: &retina::rtcp::ReceivedCompoundPacket) {
        let Some(rtp) = pkt.rtp_timestamp() else {
            return;
        };
        let Some(Ok(Some(sr))) = pkt.pkts().next().map(|p| p.as_sender_report()) else {
            return;
        };
        let ntp = sr.ntp_timestamp().0;
        let Some(secs) = (ntp >> 32).checked_sub(NTP_UNIX_SECS) else {
            return;
        };
        let frac_ms = ((ntp & 0xFFFF_FFFF) as f64) * 1000.0 / 4_294_967_296.0;
        let unix_ms = secs as f64 * 1000.0 + frac_ms;
        self.report = Some((unix_ms, rtp.timestamp(), rtp.clock_rate().get()));
    }

    /// The capture time of a frame at RTP time `ts` that arrived at `arrival_ms`.
    pub fn capture(&self, ts: retina::Timestamp, arrival_ms: i64) -> (i64, CaptureBasis) {
        match self.report {
            Some((unix_ms, rtp, rate)) if rate > 0 => {
                let dt_ms = (ts.timestamp() - rtp) as f64 * 1000.0 / f64::from(rate);
                ((unix_ms + dt_ms).round() as i64, CaptureBasis::Rtcp)
            }
            _ => (arrival_ms, CaptureBasis::Arrival),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::num::NonZeroU32;

    #[test]
    fn a_sender_report_maps_rtp_time_to_the_camera_clock() {
        let rate = NonZeroU32::new(90_000).expect("rate");
        let at = |t| retina::Timestamp::new(t, rate, 0).expect("ts");
        let mut clock = Clock::default();
        assert_eq!(
            clock.capture(at(9000), 1_000),
            (1_000, CaptureBasis::Arrival)
        );
        // 2024-01-01T00:00:00.500Z in NTP, at RTP time 90000 (1 s into the session).
        let ntp: u64 = ((1_704_067_200 + NTP_UNIX_SECS) << 32) | (1 << 31);
        let mut raw = vec![0x80, 200, 0, 6, 0, 0, 0, 1];
        raw.extend_from_slice(&ntp.to_be_bytes());
        raw.extend_from_slice(&90_000u32.to_be_bytes());
        raw.extend_from_slice(&[0; 8]);
        let pkt = retina::rtcp::ReceivedCompoundPacket::dummy(Some(at(90_000)), &raw);
        clock.rtcp(&pkt);
        // Half a second later on the RTP clock.
        assert_eq!(
            clock.capture(at(135_000), 1_000),
            (1_704_067_201_000, CaptureBasis::Rtcp)
        );
    }
}

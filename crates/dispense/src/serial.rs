//! The serial trigger sink: the line protocol on a serial port to the dispenser's
//! controller (termios raw, 8N1, at the profile's baud rate), reopened once when the
//! device was unplugged, and the controller's `ack` awaited when the profile asks.

use crate::delivery::{Delivery, SinkError};
use rgs_serial::Ready;
use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How long a write may wait for the port to take the line.
const WRITE_TIMEOUT: Duration = Duration::from_millis(500);

/// The longest reply line read (longer input is dropped up to its end of line).
const MAX_REPLY: usize = 256;

/// A serial port to a dispenser controller.
#[derive(Debug)]
pub struct SerialSink {
    device: PathBuf,
    baud: u32,
    speed: rgs_serial::Speed,
    ack_timeout: Option<Duration>,
    port: Option<File>,
    pending: Vec<u8>,
}

/// Whether a reply line is an acknowledgement: `ack`, `ack <anything>`, or a JSON object
/// with `"type":"ack"`.
pub fn is_ack(line: &str) -> bool {
    let l = line.trim();
    let word = l.split_whitespace().next().unwrap_or_default();
    if word.eq_ignore_ascii_case("ack") {
        return true;
    }
    serde_json::from_str::<serde_json::Value>(l)
        .ok()
        .is_some_and(|v| v.get("type").and_then(|t| t.as_str()) == Some("ack"))
}

impl SerialSink {
    /// A sink on `device` at `baud` (a standard rate), opened now: a missing device or an
    /// unknown rate stops the run before its first frame set.
    pub fn open(
        device: &Path,
        baud: u32,
        ack_timeout: Option<Duration>,
    ) -> Result<SerialSink, SinkError> {
        let speed = rgs_serial::speed(baud).ok_or(SinkError::Baud { baud })?;
        let mut s = SerialSink {
            device: device.to_path_buf(),
            baud,
            speed,
            ack_timeout,
            port: None,
            pending: Vec::new(),
        };
        s.reopen()?;
        Ok(s)
    }

    fn target(&self) -> String {
        format!("serial {} at {} baud", self.device.display(), self.baud)
    }

    fn io(&self, source: std::io::Error) -> SinkError {
        SinkError::Io {
            target: self.target(),
            source,
        }
    }

    fn reopen(&mut self) -> Result<(), SinkError> {
        self.port = None;
        self.pending.clear();
        let port = rgs_serial::open_raw_rw(&self.device, self.speed).map_err(|e| self.io(e))?;
        self.port = Some(port);
        Ok(())
    }

    /// Sends one line; a write that fails (the device unplugged and plugged back in, under
    /// the same name) reopens the port and tries once more.
    pub fn send(&mut self, line: &[u8]) -> Result<Delivery, SinkError> {
        for attempt in 0..2 {
            if self.port.is_none() {
                self.reopen()?;
            }
            let sent_at = Instant::now();
            match self.write(line) {
                Ok(()) => return Ok(self.await_ack(sent_at)),
                Err(e) if attempt == 0 => {
                    tracing::warn!(target = %self.target(), error = %e, "trigger port failed; reopening it once");
                    self.port = None;
                }
                Err(e) => {
                    self.port = None;
                    return Err(self.io(e));
                }
            }
        }
        Err(self.io(std::io::Error::other("not open")))
    }

    fn write(&mut self, line: &[u8]) -> std::io::Result<()> {
        let Some(port) = self.port.as_mut() else {
            return Err(std::io::Error::other("not open"));
        };
        let deadline = Instant::now() + WRITE_TIMEOUT;
        let mut rest = line;
        while !rest.is_empty() {
            match port.write(rest) {
                Ok(0) => return Err(std::io::Error::other("the port took nothing")),
                Ok(n) => rest = &rest[n..],
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if Instant::now() >= deadline {
                        return Err(std::io::Error::new(
                            std::io::ErrorKind::TimedOut,
                            "the port did not take the line in 500 ms",
                        ));
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// Reads replies until an `ack` or the timeout (none awaited without one).
    fn await_ack(&mut self, sent_at: Instant) -> Delivery {
        let Some(timeout) = self.ack_timeout else {
            return Delivery::default();
        };
        let deadline = sent_at + timeout;
        loop {
            while let Some(end) = self.pending.iter().position(|b| *b == b'\n') {
                let line: Vec<u8> = self.pending.drain(..=end).collect();
                if is_ack(&String::from_utf8_lossy(&line)) {
                    return Delivery {
                        ack_ms: Some(sent_at.elapsed().as_secs_f64() * 1e3),
                        ack_missing: false,
                    };
                }
            }
            if self.pending.len() > MAX_REPLY {
                self.pending.clear();
            }
            let left = deadline.saturating_duration_since(Instant::now());
            let Some(port) = self.port.as_mut().filter(|_| !left.is_zero()) else {
                break;
            };
            let ms = i32::try_from(left.as_millis()).unwrap_or(i32::MAX).max(1);
            match rgs_serial::wait_readable(port.as_raw_fd(), ms) {
                Ok(Ready::Data) => {
                    let mut buf = [0u8; 128];
                    match port.read(&mut buf) {
                        Ok(0) => {}
                        Ok(n) => self.pending.extend_from_slice(&buf[..n]),
                        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                        Err(_) => {
                            self.port = None;
                            break;
                        }
                    }
                }
                Ok(Ready::Timeout) => break,
                Ok(Ready::Gone) | Err(_) => {
                    // Unplugged: the next trigger reopens it.
                    self.port = None;
                    break;
                }
            }
        }
        tracing::warn!(target = %self.target(), timeout_ms = timeout.as_millis() as u64, "no ack from the dispenser controller");
        Delivery {
            ack_ms: None,
            ack_missing: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn acks_are_recognised() {
        for yes in ["ack", "ACK 12", "ack\r", r#"{"type":"ack","seq":3}"#] {
            assert!(is_ack(yes), "{yes}");
        }
        for no in ["", "nak 12", "acknowledge", r#"{"type":"nak"}"#, "drop"] {
            assert!(!is_ack(no), "{no}");
        }
    }
}

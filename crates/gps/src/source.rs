//! A GPS source: a thread that reads NMEA from a UDP socket or a serial port into a
//! [`SharedTrack`], retrying after errors, until its [`GpsSource`] is dropped.

use crate::feed::{GpsStatus, NmeaFeed};
use crate::track::{Located, NoFix, SharedTrack};
use std::io::{self, Read};
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use thiserror::Error;

/// How often a source thread looks at its stop flag while it waits for data, ms.
const POLL_MS: u64 = 100;
/// The wait before the first retry after an error; it doubles up to [`RETRY_MAX`].
const RETRY_FIRST: Duration = Duration::from_millis(250);
/// The longest wait between retries.
const RETRY_MAX: Duration = Duration::from_secs(5);
/// The longest line read from a serial port before it is dropped as garbage.
const MAX_LINE: usize = 512;

/// Why a GPS source does not start.
#[derive(Debug, Error)]
pub enum GpsError {
    /// The UDP address does not resolve.
    #[error("GPS address `{addr}` does not resolve: {source}")]
    Address {
        /// The address as configured.
        addr: String,
        /// The resolver's error.
        source: io::Error,
    },
    /// The UDP socket does not bind (the port is taken, the address is not this host's).
    #[error("cannot listen for GPS sentences on udp {addr}: {source}")]
    Bind {
        /// The address as configured.
        addr: String,
        /// The error.
        source: io::Error,
    },
    /// The serial port does not open or take its settings.
    #[error("cannot open the GPS serial port {device} at {baud} baud: {source}")]
    Open {
        /// The device.
        device: PathBuf,
        /// The speed.
        baud: u32,
        /// The error.
        source: io::Error,
    },
    /// A baud rate termios has no constant for.
    #[error("{baud} is not a baud rate a serial port can be set to")]
    Baud {
        /// The speed.
        baud: u32,
    },
    /// The thread does not start.
    #[error("cannot start the GPS thread: {0}")]
    Thread(io::Error),
}

/// This machine's clock, ms since the Unix epoch.
pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
}

/// A running GPS source. Its thread feeds [`GpsSource::track`]; dropping the source stops
/// the thread (within about 100 ms) and waits for it.
#[derive(Debug)]
pub struct GpsSource {
    track: SharedTrack,
    depth: crate::SharedDepth,
    motion: crate::SharedMotion,
    status: Arc<Mutex<GpsStatus>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    local_addr: Option<SocketAddr>,
    describe: String,
}

impl GpsSource {
    /// Starts the source a profile's `gps:` section describes. A UDP socket is bound, and
    /// a serial port opened and set, before this returns (an error here is the
    /// configuration's); later errors are logged and retried by the thread.
    pub fn start(gps: &rgs_profile::Gps) -> Result<GpsSource, GpsError> {
        let feed = NmeaFeed::with_max_speed(gps.max_fix_age_ms.get(), gps.max_speed_mps.get());
        match &gps.input {
            rgs_profile::GpsInput::NmeaUdp(udp) => GpsSource::udp_feed(udp, feed),
            rgs_profile::GpsInput::NmeaSerial(s) => {
                GpsSource::serial_feed(s.device.as_path(), s.baud.get(), feed)
            }
        }
    }

    /// NMEA datagrams from any sender on a UDP socket bound to `addr` (`host:port`; port 0
    /// picks a free one, see [`GpsSource::local_addr`]), the profile's default
    /// `max_speed_mps`.
    pub fn udp(addr: &str, max_fix_age_ms: u32) -> Result<GpsSource, GpsError> {
        GpsSource::udp_with(addr, None, NmeaFeed::new(max_fix_age_ms))
    }

    fn udp_feed(udp: &rgs_profile::NmeaUdp, feed: NmeaFeed) -> Result<GpsSource, GpsError> {
        GpsSource::udp_with(udp.listen.as_str(), udp.senders.clone(), feed)
    }

    /// NMEA datagrams on a UDP socket bound to `addr` into `feed`, from the `senders` only
    /// (`None`: any); a datagram from another address is dropped and counted
    /// ([`GpsStatus::foreign_datagrams`]).
    pub fn udp_with(
        addr: &str,
        senders: Option<Vec<rgs_profile::SenderAddr>>,
        feed: NmeaFeed,
    ) -> Result<GpsSource, GpsError> {
        let target = resolve(addr)?;
        let sock = bind(target).map_err(|source| GpsError::Bind {
            addr: addr.to_string(),
            source,
        })?;
        let local = sock.local_addr().ok();
        let describe = match &senders {
            None => format!("udp {}", local.unwrap_or(target)),
            Some(s) => format!(
                "udp {} from {}",
                local.unwrap_or(target),
                s.iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        GpsSource::spawn(feed, describe, local, move |feed, stop, describe| {
            let accepts = |from: SocketAddr| {
                senders
                    .as_ref()
                    .is_none_or(|s| s.iter().any(|a| a.matches(from)))
            };
            run_udp(sock, target, &accepts, feed, stop, describe)
        })
    }

    /// NMEA lines from a serial port at `baud`, the profile's default `max_speed_mps`.
    pub fn serial(device: &Path, baud: u32, max_fix_age_ms: u32) -> Result<GpsSource, GpsError> {
        GpsSource::serial_feed(device, baud, NmeaFeed::new(max_fix_age_ms))
    }

    fn serial_feed(device: &Path, baud: u32, feed: NmeaFeed) -> Result<GpsSource, GpsError> {
        let speed = rgs_serial::speed(baud).ok_or(GpsError::Baud { baud })?;
        let port = rgs_serial::open_raw(device, speed).map_err(|source| GpsError::Open {
            device: device.to_path_buf(),
            baud,
            source,
        })?;
        let describe = format!("serial {} at {baud} baud", device.display());
        let device = device.to_path_buf();
        GpsSource::spawn(feed, describe, None, move |feed, stop, describe| {
            run_serial(port, &device, speed, feed, stop, describe)
        })
    }

    fn spawn(
        mut feed: NmeaFeed,
        describe: String,
        local_addr: Option<SocketAddr>,
        body: impl FnOnce(&mut NmeaFeed, &AtomicBool, &str) + Send + 'static,
    ) -> Result<GpsSource, GpsError> {
        let stop = Arc::new(AtomicBool::new(false));
        let track = feed.track().clone();
        let depth = feed.depth().clone();
        let motion = feed.motion().clone();
        let status = feed.status_handle();
        let thread = {
            let stop = Arc::clone(&stop);
            let describe = describe.clone();
            std::thread::Builder::new()
                .name("rgs-gps".to_string())
                .spawn(move || body(&mut feed, &stop, &describe))
                .map_err(GpsError::Thread)?
        };
        tracing::info!(source = %describe, "GPS source started");
        Ok(GpsSource {
            track,
            depth,
            motion,
            status,
            stop,
            thread: Some(thread),
            local_addr,
            describe,
        })
    }

    /// The track of recent fixes (cheap to clone; never blocks on I/O).
    pub fn track(&self) -> &SharedTrack {
        &self.track
    }

    /// The recent speeds and courses over ground (`RMC` on this input; cheap to clone).
    pub fn motion(&self) -> &crate::SharedMotion {
        &self.motion
    }

    /// The echo sounder's recent depths (`DPT`, `DBT` on this input; cheap to clone).
    pub fn depth(&self) -> &crate::SharedDepth {
        &self.depth
    }

    /// The position at `time_ms` (ms since the Unix epoch, UTC): [`crate::FixTrack::at`].
    pub fn at(&self, time_ms: i64) -> Result<Located, NoFix> {
        self.track.at(time_ms)
    }

    /// A snapshot of the counters and the last fix.
    pub fn status(&self) -> GpsStatus {
        self.status
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// The bound local address of a UDP source.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.local_addr
    }

    /// What it reads, for logs (`udp 0.0.0.0:10110`, `serial /dev/ttyUSB0 at 4800 baud`).
    pub fn describe(&self) -> &str {
        &self.describe
    }
}

impl Drop for GpsSource {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::error!(source = %self.describe, "GPS source thread panicked");
        }
    }
}

fn resolve(addr: &str) -> Result<SocketAddr, GpsError> {
    let err = |source| GpsError::Address {
        addr: addr.to_string(),
        source,
    };
    addr.to_socket_addrs()
        .map_err(err)?
        .next()
        .ok_or_else(|| err(io::Error::new(io::ErrorKind::NotFound, "no address")))
}

fn bind(addr: SocketAddr) -> io::Result<UdpSocket> {
    let sock = UdpSocket::bind(addr)?;
    sock.set_read_timeout(Some(Duration::from_millis(POLL_MS)))?;
    Ok(sock)
}

/// Sleeps `wait` in short steps; false when asked to stop meanwhile.
fn pause(wait: Duration, stop: &AtomicBool) -> bool {
    let step = Duration::from_millis(POLL_MS);
    let mut left = wait;
    while !left.is_zero() {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        let d = left.min(step);
        std::thread::sleep(d);
        left -= d;
    }
    !stop.load(Ordering::Relaxed)
}

fn run_udp(
    sock: UdpSocket,
    addr: SocketAddr,
    accepts: &dyn Fn(SocketAddr) -> bool,
    feed: &mut NmeaFeed,
    stop: &AtomicBool,
    what: &str,
) {
    let mut sock = Some(sock);
    let mut retry = RETRY_FIRST;
    let mut buf = vec![0u8; 65_536];
    while !stop.load(Ordering::Relaxed) {
        let Some(s) = &sock else {
            match bind(addr) {
                Ok(s) => {
                    tracing::info!(source = %what, "GPS source listening again");
                    sock = Some(s);
                    retry = RETRY_FIRST;
                }
                Err(e) => {
                    tracing::warn!(source = %what, error = %e, retry_in = ?retry, "GPS socket does not bind; retrying");
                    feed.source_error(format!("{what}: {e}"));
                    if !pause(retry, stop) {
                        return;
                    }
                    retry = (retry * 2).min(RETRY_MAX);
                }
            }
            continue;
        };
        match s.recv_from(&mut buf) {
            Ok((_, from)) if !accepts(from) => feed.foreign(from),
            Ok((n, _)) => {
                let text = String::from_utf8_lossy(&buf[..n]);
                feed.text(&text, now_ms());
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) => {}
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => {
                tracing::warn!(source = %what, error = %e, "GPS socket failed; binding it again");
                feed.source_error(format!("{what}: {e}"));
                sock = None;
                if !pause(retry, stop) {
                    return;
                }
            }
        }
    }
}

fn run_serial(
    port: std::fs::File,
    device: &Path,
    speed: rgs_serial::Speed,
    feed: &mut NmeaFeed,
    stop: &AtomicBool,
    what: &str,
) {
    let mut port = Some(port);
    let mut retry = RETRY_FIRST;
    let mut lines = LineBuffer::default();
    let mut buf = [0u8; 4096];
    while !stop.load(Ordering::Relaxed) {
        let Some(p) = &mut port else {
            match rgs_serial::open_raw(device, speed) {
                Ok(p) => {
                    tracing::info!(source = %what, "GPS serial port open again");
                    port = Some(p);
                    retry = RETRY_FIRST;
                    lines = LineBuffer::default();
                }
                Err(e) => {
                    tracing::warn!(source = %what, error = %e, retry_in = ?retry, "GPS serial port does not open; retrying");
                    feed.source_error(format!("{what}: {e}"));
                    if !pause(retry, stop) {
                        return;
                    }
                    retry = (retry * 2).min(RETRY_MAX);
                }
            }
            continue;
        };
        let failed = match rgs_serial::wait_readable(p.as_raw_fd(), POLL_MS as i32) {
            Ok(rgs_serial::Ready::Timeout) => None,
            Ok(rgs_serial::Ready::Gone) => Some("the device hung up".to_string()),
            Ok(rgs_serial::Ready::Data) => match p.read(&mut buf) {
                Ok(0) => Some("end of file: the device hung up".to_string()),
                Ok(n) => {
                    let now = now_ms();
                    lines.push(&buf[..n], |line| match line {
                        Some(l) => feed.text(l, now),
                        None => feed.overlong(MAX_LINE),
                    });
                    None
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
                    ) =>
                {
                    None
                }
                Err(e) => Some(e.to_string()),
            },
            Err(e) => Some(e.to_string()),
        };
        if let Some(why) = failed {
            tracing::warn!(source = %what, error = %why, "GPS serial port lost; opening it again");
            feed.source_error(format!("{what}: {why}"));
            port = None;
            if !pause(RETRY_FIRST, stop) {
                return;
            }
        }
    }
}

/// Bytes into lines; a line longer than [`MAX_LINE`] is dropped (and reported once).
#[derive(Debug, Default)]
struct LineBuffer {
    line: Vec<u8>,
    overlong: bool,
}

impl LineBuffer {
    /// Calls `f` with each complete line, or `None` for a line that was too long.
    fn push(&mut self, bytes: &[u8], mut f: impl FnMut(Option<&str>)) {
        for &b in bytes {
            if b == b'\n' || b == b'\r' {
                if self.overlong {
                    f(None);
                } else if !self.line.is_empty() {
                    f(Some(&String::from_utf8_lossy(&self.line)));
                }
                self.line.clear();
                self.overlong = false;
            } else if self.line.len() < MAX_LINE {
                self.line.push(b);
            } else {
                self.overlong = true;
            }
        }
    }
}

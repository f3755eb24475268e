//! Trigger sinks: where "drop now" goes. Standard output (JSON lines), a file, a UDP or TCP
//! line-protocol endpoint on the vessel network, or a serial port to the dispenser's
//! controller ([`crate::serial`]). Every trigger is one JSON line.

use serde::Serialize;
use std::io::Write;
use std::net::{SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A drop trigger.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trigger {
    /// Always `drop`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// Frame-set index.
    pub seq: u64,
    /// The dispenser (`port`, `starboard`, `boat`).
    pub dispenser: String,
    /// Survey time (ms).
    pub time_ms: i64,
    /// Latitude, when known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lat: Option<f64>,
    /// Longitude, when known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lon: Option<f64>,
    /// Devices left after this drop.
    pub inventory_left: u32,
    /// A timed drop: when it is due, ms since the Unix epoch (the moment the dispenser is
    /// over the decided spot, less its lead); it is sent at that moment.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub due_ms: Option<i64>,
}

pub use crate::delivery::{Delivery, SinkError};

/// A destination for triggers.
#[derive(Debug)]
pub enum Sink {
    /// JSON lines on standard output.
    Stdout,
    /// JSON lines appended (and synced) to a file.
    File(PathBuf, std::fs::File),
    /// One datagram per trigger.
    Udp(SocketAddr, UdpSocket),
    /// One line per trigger on a TCP connection (reconnected once when it broke).
    Tcp(SocketAddr, Option<TcpStream>),
    /// One line per trigger on a serial port (reopened once when it failed), the
    /// controller's `ack` awaited when asked.
    Serial(crate::serial::SerialSink),
    /// Triggers that go nowhere: re-deciding an archived survey (`rgs-batch`) records what
    /// the boat would have dropped without sending it anywhere.
    Discard,
}

fn resolve(addr: &str) -> Result<SocketAddr, SinkError> {
    addr.to_socket_addrs()
        .ok()
        .and_then(|mut a| a.next())
        .ok_or_else(|| SinkError::BadAddress(addr.to_string()))
}

impl Sink {
    /// A file sink (created if missing, appended to).
    pub fn file(path: &Path) -> Result<Sink, SinkError> {
        let f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|source| SinkError::Io {
                target: path.display().to_string(),
                source,
            })?;
        Ok(Sink::File(path.to_path_buf(), f))
    }

    /// A UDP sink sending to `host:port`.
    pub fn udp(addr: &str) -> Result<Sink, SinkError> {
        let target = resolve(addr)?;
        let bind = if target.is_ipv4() {
            "0.0.0.0:0"
        } else {
            "[::]:0"
        };
        let sock = UdpSocket::bind(bind).map_err(|source| SinkError::Io {
            target: addr.to_string(),
            source,
        })?;
        Ok(Sink::Udp(target, sock))
    }

    /// A TCP sink to `host:port` (connects on first use).
    pub fn tcp(addr: &str) -> Result<Sink, SinkError> {
        Ok(Sink::Tcp(resolve(addr)?, None))
    }

    /// Sends one trigger; what came back (a serial controller's `ack`) is the delivery.
    pub fn send(&mut self, t: &Trigger) -> Result<Delivery, SinkError> {
        let mut line = serde_json::to_vec(t).unwrap_or_default();
        line.push(b'\n');
        if let Sink::Serial(s) = self {
            return s.send(&line);
        }
        self.send_line(&line).map(|()| Delivery::default())
    }

    fn send_line(&mut self, line: &[u8]) -> Result<(), SinkError> {
        match self {
            Sink::Discard | Sink::Serial(_) => Ok(()),
            Sink::Stdout => {
                let mut out = std::io::stdout().lock();
                out.write_all(line)
                    .and_then(|_| out.flush())
                    .map_err(|source| SinkError::Io {
                        target: "stdout".into(),
                        source,
                    })
            }
            Sink::File(p, f) => f
                .write_all(line)
                .and_then(|_| f.sync_data())
                .map_err(|source| SinkError::Io {
                    target: p.display().to_string(),
                    source,
                }),
            Sink::Udp(target, sock) => {
                sock.send_to(line, *target)
                    .map(|_| ())
                    .map_err(|source| SinkError::Io {
                        target: format!("udp://{target}"),
                        source,
                    })
            }
            Sink::Tcp(target, stream) => {
                let addr = *target;
                let io = |source| SinkError::Io {
                    target: format!("tcp://{addr}"),
                    source,
                };
                for attempt in 0..2 {
                    if stream.is_none() {
                        let s = TcpStream::connect_timeout(&addr, Duration::from_millis(500))
                            .map_err(io)?;
                        s.set_nodelay(true).map_err(io)?;
                        s.set_write_timeout(Some(Duration::from_millis(500)))
                            .map_err(io)?;
                        *stream = Some(s);
                    }
                    if let Some(s) = stream.as_mut() {
                        match s.write_all(line).and_then(|_| s.flush()) {
                            Ok(()) => return Ok(()),
                            Err(e) if attempt == 0 => {
                                tracing::warn!(target = %addr, error = %e, "trigger connection broke; reconnecting once");
                                *stream = None;
                            }
                            Err(e) => return Err(io(e)),
                        }
                    }
                }
                Err(io(std::io::Error::other("not connected")))
            }
        }
    }
}

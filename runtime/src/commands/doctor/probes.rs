//! What `rgs doctor` asks of this machine: the GPU device nodes, the clock's sync state,
//! free space, and whether each source, the GPS feed and the trigger sink can be reached.
//! Every probe is read-only towards the things a run uses: nothing is sent to a dispenser,
//! no frame is moved, a probe file is created and removed only to prove a folder writable.
// statvfs(3) and adjtimex(2) have no std wrapper; both only fill a struct the caller owns.
#![allow(unsafe_code)]

use super::Status;
use serde::Serialize;
use std::net::{TcpStream, ToSocketAddrs, UdpSocket};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// GPU device nodes and driver files found.
#[derive(Debug, Clone, Serialize)]
pub struct Gpu {
    /// Whether a GPU device node is there (`/dev/nvidia*`, `/dev/nvhost-*`, `/dev/nvgpu/`).
    pub visible: bool,
    /// What was found.
    pub found: Vec<String>,
    /// `/proc/driver/nvidia/version`'s first line (desktop / server driver).
    pub driver: Option<String>,
    /// `/etc/nv_tegra_release`'s first line (a Jetson's L4T release).
    pub jetson: Option<String>,
}

fn first_line(path: &str) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines()
        .next()
        .map(|l| l.trim().trim_start_matches('#').trim().to_string())
}

/// The GPU this process could see (device nodes are what CUDA opens).
pub fn gpu() -> Gpu {
    let mut found = Vec::new();
    if let Ok(rd) = std::fs::read_dir("/dev") {
        let mut names: Vec<String> = rd
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with("nvidia") || n.starts_with("nvhost-") || n == "nvgpu")
            .map(|n| format!("/dev/{n}"))
            .collect();
        names.sort();
        found.extend(names);
    }
    let driver = first_line("/proc/driver/nvidia/version");
    let jetson = first_line("/etc/nv_tegra_release");
    Gpu {
        visible: !found.is_empty(),
        found,
        driver,
        jetson,
    }
}

/// Whether the system clock is synchronised (decision-log times and GPS matching rely on it).
#[derive(Debug, Clone, Serialize)]
pub struct Clock {
    /// `Some(true)`: synchronised; `Some(false)`: not; `None`: unknown.
    pub synchronized: Option<bool>,
    /// How it was found out.
    pub method: String,
}

/// `timedatectl show -p NTPSynchronized --value` when systemd answers within 3 s, else the
/// kernel's own flag (adjtimex(2): `TIME_ERROR` / `STA_UNSYNC`, cleared by an NTP daemon
/// such as chrony or systemd-timesyncd that disciplines the clock).
pub fn clock() -> Clock {
    if let Some(v) = timedatectl() {
        return Clock {
            synchronized: Some(v),
            method: format!(
                "timedatectl NTPSynchronized={}",
                if v { "yes" } else { "no" }
            ),
        };
    }
    // SAFETY: `timex` is plain data; with `modes == 0` adjtimex only reads the kernel's
    // clock state into it (no privilege needed, nothing changed).
    let (state, status) = unsafe {
        let mut tx: libc::timex = std::mem::zeroed();
        let state = libc::adjtimex(&mut tx);
        (state, tx.status)
    };
    if state < 0 {
        return Clock {
            synchronized: None,
            method: format!("unknown (adjtimex: {})", std::io::Error::last_os_error()),
        };
    }
    let unsync = state == libc::TIME_ERROR || status & libc::STA_UNSYNC != 0;
    Clock {
        synchronized: Some(!unsync),
        method: format!(
            "adjtimex: {}",
            if unsync {
                "STA_UNSYNC set, no time daemon disciplines the clock"
            } else {
                "synchronised by a time daemon"
            }
        ),
    }
}

fn timedatectl() -> Option<bool> {
    let mut child = std::process::Command::new("timedatectl")
        .args(["show", "-p", "NTPSynchronized", "--value"])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .ok()?;
    let start = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if start.elapsed() < Duration::from_secs(3) => {
                std::thread::sleep(Duration::from_millis(20))
            }
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
        }
    }
    let out = child.wait_with_output().ok()?;
    if !out.status.success() {
        return None;
    }
    match String::from_utf8_lossy(&out.stdout).trim() {
        "yes" => Some(true),
        "no" => Some(false),
        _ => None,
    }
}

/// The nearest existing ancestor of `path` (itself when it exists).
pub fn existing_ancestor(path: &Path) -> Option<PathBuf> {
    let abs = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir().ok()?.join(path)
    };
    let found = abs.ancestors().find(|a| a.exists())?;
    Some(std::fs::canonicalize(found).unwrap_or_else(|_| found.to_path_buf()))
}

/// Free bytes for an unprivileged writer and total bytes of the filesystem holding `dir`.
pub fn free_space(dir: &Path) -> std::io::Result<(u64, u64)> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes())
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    // SAFETY: `c` is a NUL-terminated path alive for the call; `st` is plain data the call fills.
    let (r, st) = unsafe {
        let mut st: libc::statvfs = std::mem::zeroed();
        (libc::statvfs(c.as_ptr(), &mut st), st)
    };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // 64-bit fields on the targets built (x86_64 and aarch64 glibc).
    let frsize: u64 = st.f_frsize;
    Ok((
        st.f_bavail.saturating_mul(frsize),
        st.f_blocks.saturating_mul(frsize),
    ))
}

/// This process cannot create files in a folder.
#[derive(Debug, thiserror::Error)]
#[error("cannot create files in {}: {error}", dir.display())]
pub struct NotWritable {
    /// The folder.
    pub dir: PathBuf,
    /// Why.
    pub error: std::io::Error,
}

/// Whether this process can create files in `dir` (a probe file, removed at once).
pub fn writable(dir: &Path) -> Result<(), NotWritable> {
    let probe = dir.join(format!(".rgs-doctor-{}", std::process::id()));
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(error) => Err(NotWritable {
            dir: dir.to_path_buf(),
            error,
        }),
    }
}

/// One source, feed or sink: can a run reach it.
#[derive(Debug, Clone, Serialize)]
pub struct Reach {
    /// What it is: `camera port`, `gps`, `trigger`.
    pub what: String,
    /// Its kind: `folder`, `watch`, `list`, `mcap`, `rtsp`, `nmea_udp`, `nmea_serial`, `stdout`,
    /// `file`, `udp`, `tcp`.
    pub kind: &'static str,
    /// The path or address.
    pub target: String,
    /// Ok, warn (reachable, but the run will not get far) or fail.
    pub status: Status,
    /// What was found.
    pub detail: String,
}

const FRAME_EXTS: [&str; 5] = ["jpg", "jpeg", "png", "tif", "tiff"];

fn is_frame(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| FRAME_EXTS.contains(&e.to_ascii_lowercase().as_str()))
}

/// A camera's source as the run opens it.
pub fn camera(id: &str, source: &rgs_profile::Source, base: &Path) -> Reach {
    use rgs_profile::Source;
    let what = format!("camera {id}");
    let (kind, path) = match source {
        Source::Folder(p) => ("folder", p.resolve(base)),
        Source::Watch(w) => ("watch", w.dir.resolve(base)),
        Source::List(p) => ("list", p.resolve(base)),
        Source::Mcap(m) => ("mcap", m.path.resolve(base)),
        Source::Rtsp(r) => return stream(what, r),
    };
    let target = path.display().to_string();
    let (status, detail) = match kind {
        "folder" | "watch" => match std::fs::read_dir(&path) {
            Ok(rd) => {
                let frames = rd.flatten().filter(|e| is_frame(&e.path())).count();
                if kind == "watch" {
                    (
                        Status::Ok,
                        format!("folder exists and reads ({frames} frames in it now)"),
                    )
                } else if frames == 0 {
                    (
                        Status::Warn,
                        "folder reads but holds no JPEG, PNG or TIFF frame".to_string(),
                    )
                } else {
                    (Status::Ok, format!("{frames} frames"))
                }
            }
            Err(e) => (Status::Fail, format!("cannot read the folder: {e}")),
        },
        "list" => match std::fs::read_to_string(&path) {
            Ok(text) => {
                let dir = path.parent().unwrap_or(base);
                let entries: Vec<&str> = text
                    .lines()
                    .map(str::trim)
                    .filter(|l| !l.is_empty() && !l.starts_with('#'))
                    .collect();
                let missing = entries.iter().filter(|l| !dir.join(l).is_file()).count();
                match missing {
                    0 => (Status::Ok, format!("{} frames listed", entries.len())),
                    m => (
                        Status::Warn,
                        format!(
                            "{} frames listed, {m} of them missing (each gets an error record)",
                            entries.len()
                        ),
                    ),
                }
            }
            Err(e) => (Status::Fail, format!("cannot read the list: {e}")),
        },
        _ => mcap_magic(&path),
    };
    Reach {
        what,
        kind,
        target,
        status,
        detail,
    }
}

/// A camera's stream: its host's RTSP port answers a TCP connection within 3 s (the stream
/// itself is played by the run, which reconnects while it cannot).
fn stream(what: String, r: &rgs_profile::RtspSource) -> Reach {
    let target = r.url.redacted();
    let host_port = r.url.host_port();
    let addrs: Vec<_> = match host_port.to_socket_addrs() {
        Ok(a) => a.collect(),
        Err(e) => {
            return Reach {
                what,
                kind: "rtsp",
                target,
                status: Status::Fail,
                detail: format!("cannot resolve {host_port}: {e}"),
            };
        }
    };
    let reached = addrs.iter().find_map(|a| {
        TcpStream::connect_timeout(a, Duration::from_secs(3))
            .ok()
            .map(|_| *a)
    });
    let (status, detail) = match reached {
        Some(a) => (Status::Ok, format!("{a} accepts connections")),
        None => (
            Status::Fail,
            format!(
                "nothing accepts a connection on {host_port} (the run would keep reconnecting)"
            ),
        ),
    };
    Reach {
        what,
        kind: "rtsp",
        target,
        status,
        detail,
    }
}

fn mcap_magic(path: &Path) -> (Status, String) {
    use std::io::Read;
    let mut magic = [0u8; 8];
    match std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut magic)) {
        Ok(()) if &magic == b"\x89MCAP0\r\n" => (Status::Ok, "MCAP file reads".to_string()),
        Ok(()) => (Status::Fail, "not an MCAP file (bad magic)".to_string()),
        Err(e) => (Status::Fail, format!("cannot read the bag: {e}")),
    }
}

/// The profile's GPS feed: the UDP address bound (then released), or the serial device
/// opened (non-blocking, not made the controlling terminal; its settings untouched).
pub fn gps(g: &rgs_profile::Gps) -> Reach {
    use rgs_profile::GpsInput;
    match &g.input {
        GpsInput::NmeaUdp(u) => {
            let target = u.listen.as_str().to_string();
            let (status, detail) = match UdpSocket::bind(u.listen.as_str()) {
                Ok(s) => (
                    Status::Ok,
                    format!(
                        "binds {}",
                        s.local_addr()
                            .map(|a| a.to_string())
                            .unwrap_or(target.clone())
                    ),
                ),
                Err(e) => (
                    Status::Fail,
                    format!("cannot bind (another rgs, or gpsd, may hold it): {e}"),
                ),
            };
            Reach {
                what: "gps".into(),
                kind: "nmea_udp",
                target,
                status,
                detail,
            }
        }
        GpsInput::NmeaSerial(s) => {
            use std::os::unix::fs::OpenOptionsExt;
            let target = s.device.as_str().to_string();
            let (status, detail) = match std::fs::OpenOptions::new()
                .read(true)
                .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
                .open(s.device.as_path())
            {
                Ok(_) => (Status::Ok, "device opens".to_string()),
                Err(e) => (Status::Fail, format!("cannot open the device: {e}")),
            };
            Reach {
                what: "gps".into(),
                kind: "nmea_serial",
                target,
                status,
                detail,
            }
        }
    }
}

/// The trigger sink: a file's folder writable, a UDP address resolved, a TCP connection
/// opened and closed (2 s timeout). Nothing is sent.
pub fn trigger(t: &rgs_profile::TriggerSink, base: &Path) -> Reach {
    use rgs_profile::TriggerSink;
    let reach = |kind, target: String, (status, detail): (Status, String)| Reach {
        what: "trigger".into(),
        kind,
        target,
        status,
        detail,
    };
    match t {
        TriggerSink::Stdout => reach(
            "stdout",
            "stdout".into(),
            (Status::Ok, "JSON lines on standard output".into()),
        ),
        TriggerSink::File(p) => {
            let path = p.resolve(base);
            let target = path.display().to_string();
            let res = if path.exists() {
                std::fs::OpenOptions::new()
                    .append(true)
                    .open(&path)
                    .map(|_| (Status::Ok, "file opens for appending".to_string()))
                    .unwrap_or_else(|e| (Status::Fail, format!("cannot append: {e}")))
            } else {
                match path.parent().and_then(existing_ancestor) {
                    Some(dir) => match writable(&dir) {
                        Ok(()) => (
                            Status::Ok,
                            format!("will be created under {}", dir.display()),
                        ),
                        Err(e) => (Status::Fail, e.to_string()),
                    },
                    None => (Status::Fail, "no existing folder above it".to_string()),
                }
            };
            reach("file", target, res)
        }
        TriggerSink::Udp(a) => {
            let res = match a.as_str().to_socket_addrs().map(|mut i| i.next()) {
                Ok(Some(addr)) => (
                    Status::Ok,
                    format!(
                        "resolves to {addr} (UDP has no connection: delivery cannot be checked without sending a trigger)"
                    ),
                ),
                Ok(None) => (Status::Fail, "resolves to no address".to_string()),
                Err(e) => (Status::Fail, format!("does not resolve: {e}")),
            };
            reach("udp", a.as_str().to_string(), res)
        }
        TriggerSink::Tcp(a) => {
            let res = match a.as_str().to_socket_addrs().map(|mut i| i.next()) {
                Ok(Some(addr)) => match TcpStream::connect_timeout(&addr, Duration::from_secs(2)) {
                    Ok(_) => (Status::Ok, format!("connects to {addr}")),
                    Err(e) => (Status::Fail, format!("cannot connect to {addr}: {e}")),
                },
                Ok(None) => (Status::Fail, "resolves to no address".to_string()),
                Err(e) => (Status::Fail, format!("does not resolve: {e}")),
            };
            reach("tcp", a.as_str().to_string(), res)
        }
        TriggerSink::Serial(sp) => {
            let device = sp.device.as_path();
            // Opened and set as the run opens it; nothing is written.
            let res = match rgs_serial::speed(sp.baud.get()) {
                None => (
                    Status::Fail,
                    format!("{} baud is not a standard rate", sp.baud.get()),
                ),
                Some(speed) => match rgs_serial::open_raw_rw(device, speed) {
                    Ok(_) => (
                        Status::Ok,
                        format!("opens at {} baud (raw, 8N1)", sp.baud.get()),
                    ),
                    Err(e) => (Status::Fail, format!("cannot open: {e}")),
                },
            };
            reach("serial", device.display().to_string(), res)
        }
    }
}

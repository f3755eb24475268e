//! A serial port in raw mode at a given speed, and waiting for it to be readable (termios
//! and poll through `libc`): the boat's GPS input (`rgs-gps`) and the serial trigger sink
//! (`rgs-dispense`). The only unsafe code of these crates: each call passes a valid, open
//! descriptor and a pointer to a live, initialised struct.

#![allow(unsafe_code)]

use std::fs::{File, OpenOptions};
use std::io;
use std::os::fd::{AsRawFd, RawFd};
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;

/// The termios speed constant of a baud rate.
pub fn speed(baud: u32) -> Option<libc::speed_t> {
    Some(match baud {
        1200 => libc::B1200,
        2400 => libc::B2400,
        4800 => libc::B4800,
        9600 => libc::B9600,
        19200 => libc::B19200,
        38400 => libc::B38400,
        57600 => libc::B57600,
        115200 => libc::B115200,
        230400 => libc::B230400,
        460800 => libc::B460800,
        921600 => libc::B921600,
        _ => return None,
    })
}

/// The termios speed constant of a baud rate (the type [`speed`] gives).
pub type Speed = libc::speed_t;

/// Opens `device` for reading (non-blocking, not as the controlling terminal) and sets it
/// raw, 8N1, no flow control, receiver on, modem lines ignored, at `speed`; what was in
/// the input queue before is dropped.
pub fn open_raw(device: &Path, speed: Speed) -> io::Result<File> {
    open(device, speed, false)
}

/// [`open_raw`], open for writing too (a trigger sink that reads the controller's replies).
pub fn open_raw_rw(device: &Path, speed: Speed) -> io::Result<File> {
    open(device, speed, true)
}

fn open(device: &Path, speed: Speed, write: bool) -> io::Result<File> {
    let file = OpenOptions::new()
        .read(true)
        .write(write)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK | libc::O_CLOEXEC)
        .open(device)?;
    let fd = file.as_raw_fd();
    // SAFETY: `termios` is plain old data; all-zero is a valid value, filled in next.
    let mut t: libc::termios = unsafe { std::mem::zeroed() };
    // SAFETY: `fd` is open for the life of `file`; `t` is a live termios.
    check(unsafe { libc::tcgetattr(fd, &mut t) })?;
    // SAFETY: `t` is a live termios.
    unsafe { libc::cfmakeraw(&mut t) };
    t.c_cflag |= libc::CLOCAL | libc::CREAD;
    t.c_cflag &= !(libc::CSTOPB | libc::PARENB | libc::CRTSCTS);
    t.c_iflag &= !(libc::IXON | libc::IXOFF | libc::IXANY);
    t.c_cc[libc::VMIN] = 0;
    t.c_cc[libc::VTIME] = 0;
    // SAFETY: `t` is a live termios.
    check(unsafe { libc::cfsetispeed(&mut t, speed) })?;
    // SAFETY: `t` is a live termios.
    check(unsafe { libc::cfsetospeed(&mut t, speed) })?;
    // SAFETY: `fd` is open; `t` is a live termios.
    check(unsafe { libc::tcsetattr(fd, libc::TCSANOW, &t) })?;
    // SAFETY: `fd` is open.
    check(unsafe { libc::tcflush(fd, libc::TCIFLUSH) })?;
    Ok(file)
}

fn check(rc: libc::c_int) -> io::Result<()> {
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// What waiting on a descriptor found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ready {
    /// Bytes to read.
    Data,
    /// Nothing within the time.
    Timeout,
    /// The device hung up or failed (unplugged).
    Gone,
}

/// Waits at most `timeout_ms` for `fd` to be readable.
pub fn wait_readable(fd: RawFd, timeout_ms: i32) -> io::Result<Ready> {
    let mut p = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: `p` is one live pollfd, and the count says one.
    let rc = unsafe { libc::poll(&mut p, 1, timeout_ms) };
    if rc < 0 {
        let e = io::Error::last_os_error();
        return if e.kind() == io::ErrorKind::Interrupted {
            Ok(Ready::Timeout)
        } else {
            Err(e)
        };
    }
    Ok(if rc == 0 {
        Ready::Timeout
    } else if p.revents & libc::POLLIN != 0 {
        Ready::Data
    } else {
        Ready::Gone
    })
}

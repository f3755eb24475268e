//! Pseudo-terminals as serial devices (the boat's GPS, the dispenser's controller): shared by
//! the binary's tests and `rgs-gps`'s (`crates/gps/tests/all/serial.rs` includes this file by
//! path).
#![allow(unsafe_code, dead_code)]

use std::fs::File;
use std::os::fd::{FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};

/// A pseudo-terminal: the master (the device's end: what the GPS writes, what the
/// controller reads), the slave's path, and the slave kept open until dropped.
pub struct Pty {
    pub master: File,
    _slave: OwnedFd,
    pub path: PathBuf,
}

/// A new pseudo-terminal.
pub fn openpty() -> Pty {
    let (mut master, mut slave) = (-1, -1);
    // SAFETY: two live ints for the descriptors; name, termios and winsize are optional.
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
    // Not inherited by a child (the `rgs` a test starts): its copy of the master would keep
    // the device "plugged in" after the test drops it.
    for fd in [master, slave] {
        // SAFETY: `fd` is open; F_SETFD takes an int flag.
        let rc = unsafe { libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC) };
        assert_eq!(rc, 0, "FD_CLOEXEC: {}", std::io::Error::last_os_error());
    }
    let mut name = [0 as libc::c_char; 128];
    // SAFETY: `slave` is open; the buffer and its length match.
    let rc = unsafe { libc::ttyname_r(slave, name.as_mut_ptr(), name.len()) };
    assert_eq!(rc, 0, "ttyname_r");
    // SAFETY: ttyname_r wrote a NUL-terminated string into `name`.
    let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
        .to_str()
        .expect("utf-8 tty name")
        .into();
    Pty {
        // SAFETY: both descriptors are open and owned by nothing else.
        master: unsafe { File::from_raw_fd(master) },
        _slave: unsafe { OwnedFd::from_raw_fd(slave) },
        path,
    }
}

/// Points the symbolic link `at` to `target` (a device "plugged in" under a stable name).
pub fn link(target: &Path, at: &Path) {
    let _ = std::fs::remove_file(at);
    std::os::unix::fs::symlink(target, at).expect("symlink");
}

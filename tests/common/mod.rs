//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub mod cdp;
pub mod fixtures;
pub mod pty;
pub mod skip;

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".."))
}

/// The real Moorea photos under the data root (`$RGS_DATA`, else `../shared/data`), or
/// `None` after the visible skip line ([`skip::skip`]; a failure under `RGS_REQUIRE_DATA=1`).
pub fn moorea_images() -> Option<PathBuf> {
    skip::data_dir("moorea-mcr-lter/images", "the real Moorea photos")
}

/// A raw HTTP/1.1 request to a page the runtime serves (`Host: ADDR` unless `headers` give
/// one); returns the status and the body.
pub fn http(
    addr: std::net::SocketAddr,
    method: &str,
    path: &str,
    headers: &[&str],
    body: &str,
) -> (u16, String) {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).expect("server reachable");
    s.set_read_timeout(Some(std::time::Duration::from_secs(10)))
        .expect("timeout");
    let mut req = format!("{method} {path} HTTP/1.1\r\nConnection: close\r\n");
    if !headers
        .iter()
        .any(|h| h.to_ascii_lowercase().starts_with("host:"))
    {
        req.push_str(&format!("Host: {addr}\r\n"));
    }
    for h in headers {
        req.push_str(h);
        req.push_str("\r\n");
    }
    req.push_str(&format!("Content-Length: {}\r\n\r\n{body}", body.len()));
    s.write_all(req.as_bytes()).expect("request");
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out).to_string();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (status, body)
}

/// The `rgs` binary built for these tests.
pub fn rgs() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rgs"))
}

/// Runs `rgs` with `args` in `dir`.
pub fn run_in(dir: &Path, args: &[&str]) -> Output {
    rgs()
        .args(args)
        .current_dir(dir)
        .env_remove("NO_COLOR")
        .output()
        .expect("rgs runs")
}

/// The project's Python (the venv made by `cargo xtask setup`).
pub fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("RGS_PYTHON") {
        return PathBuf::from(p);
    }
    let p = repo_root().join(".venv").join("bin").join("python");
    assert!(
        p.exists(),
        "the project's Python environment is missing ({}): run `cargo xtask setup`",
        p.display()
    );
    p
}

/// True when golden files should be rewritten instead of compared.
pub fn blessing() -> bool {
    std::env::var_os("RGS_BLESS").is_some_and(|v| v == "1")
}

/// Compares `actual` with the golden file, or rewrites it when blessing.
/// Returns a description of the difference, if any.
pub fn check_golden(golden: &Path, actual: &str) -> Option<String> {
    if blessing() {
        std::fs::write(golden, actual).expect("write golden");
        return None;
    }
    let expected = match std::fs::read_to_string(golden) {
        Ok(s) => s,
        Err(e) => {
            return Some(format!(
                "{}: cannot read golden file ({e}); run with RGS_BLESS=1 to create it",
                golden.display()
            ));
        }
    };
    if expected == actual {
        None
    } else {
        Some(format!(
            "{} differs (re-bless with RGS_BLESS=1 if the change is intended)\n--- expected\n{expected}\n--- actual\n{actual}",
            golden.display()
        ))
    }
}

/// `count` frames (896 x 512, EXIF time and GPS) of the demo generator's scene `seed` in
/// `dir`, named `frame-0000.jpg`, ...; returns their paths.
pub fn demo_frames(dir: &Path, count: usize, seed: u32) -> Vec<PathBuf> {
    let out = Command::new(python())
        .arg(repo_root().join("demo/make_frames.py"))
        .arg(dir)
        .args(["--count", &count.to_string(), "--seed", &seed.to_string()])
        .args(["--width", "896", "--height", "512"])
        .current_dir(repo_root())
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "demo/make_frames.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    (0..count)
        .map(|i| dir.join(format!("frame-{i:04}.jpg")))
        .collect()
}

/// Forwards a child's standard error line by line to a channel (for waiting on a line while
/// it runs) and collects it all (the handle's result, once the child has closed it).
pub fn stderr_lines(
    child: &mut std::process::Child,
) -> (
    std::sync::mpsc::Receiver<String>,
    std::thread::JoinHandle<String>,
) {
    use std::io::BufRead;
    let stderr = child.stderr.take().expect("stderr piped");
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let all = std::thread::spawn(move || {
        let mut all = String::new();
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            let _ = tx.send(line.clone());
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    (rx, all)
}

/// The address a running child prints on standard error after `marker` (the `host:port` of
/// `... live console http://HOST:PORT/`), waiting up to 60 s for the line.
pub fn printed_address(
    lines: &std::sync::mpsc::Receiver<String>,
    marker: &str,
) -> std::net::SocketAddr {
    loop {
        let line = lines
            .recv_timeout(std::time::Duration::from_secs(60))
            .unwrap_or_else(|_| panic!("no line with `{marker}` within 60 s"));
        if let Some(rest) = line.split(marker).nth(1) {
            return rest
                .split('/')
                .next()
                .and_then(|a| a.parse().ok())
                .unwrap_or_else(|| panic!("not an address after `{marker}`: {line}"));
        }
    }
}

//! GStreamer's RTSP server for the camera-stream tests (`tests/tools/rtsp_server.py`, run
//! with Debian's /usr/bin/python3): the server's GObject bindings, the JPEG decoder, the
//! x264 encoder and the RTP payloader, from Debian's packages. Installed with apt-get when
//! missing and this process may (root, apt-get present); otherwise the tests that need it
//! say so.

use crate::util;
use anyhow::Result;
use std::path::Path;

/// Debian's packages the test server needs.
pub const PACKAGES: [&str; 8] = [
    "python3-gi",
    "gir1.2-gst-rtsp-server-1.0",
    "gstreamer1.0-rtsp",
    "gstreamer1.0-plugins-base",
    "gstreamer1.0-plugins-good",
    "gstreamer1.0-plugins-bad",
    "gstreamer1.0-plugins-ugly",
    "gstreamer1.0-tools",
];

/// What the server script imports and the elements its pipeline uses, asked of
/// /usr/bin/python3 itself.
const PROBE: &str = "import gi; gi.require_version('Gst', '1.0'); gi.require_version('GstRtspServer', '1.0'); \
from gi.repository import Gst, GstRtspServer; Gst.init(None); \
missing = [e for e in ('multifilesrc', 'jpegdec', 'videoconvert', 'x264enc', 'rtph264pay') if Gst.ElementFactory.find(e) is None]; \
raise SystemExit(1 if missing else 0)";

fn present() -> bool {
    std::process::Command::new("/usr/bin/python3")
        .args(["-c", PROBE])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Makes sure the test RTSP server can run, installing Debian's packages when possible.
pub fn ensure_rtsp_server(root: &Path) -> Result<()> {
    if present() {
        return Ok(());
    }
    if !(util::is_root() && util::found("apt-get")) {
        eprintln!(
            "xtask: GStreamer's RTSP server is not installed and cannot be installed here (needs root and apt-get); the camera-stream tests will fail until it is: apt-get install {}",
            PACKAGES.join(" ")
        );
        return Ok(());
    }
    let env = [("DEBIAN_FRONTEND".to_string(), "noninteractive".to_string())];
    util::run_with_env(root, "apt-get", &["update", "-qq"], &env)?;
    let mut args = vec!["install", "-y", "-qq", "--no-install-recommends"];
    args.extend(PACKAGES);
    util::run_with_env(root, "apt-get", &args, &env)?;
    Ok(())
}

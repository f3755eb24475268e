//! The deny-all WASI context for interpreted-language plugins.
//!
//! Policy plugins built from Rust with the SDK import nothing. Plugins written in
//! Python (componentize-py) or JavaScript (jco) carry a language runtime that imports
//! WASI 0.2. The host accepts those imports, and only those, through a context that
//! grants nothing:
//!
//! - no files: no preopened directory, so `wasi:filesystem` reaches nothing;
//! - no network: TCP, UDP and name lookup are switched off and every address is denied;
//! - no environment variables, no arguments, stdin closed;
//! - a fixed clock: the wall clock always reads the Unix epoch and the monotonic clock
//!   always reads 0, so a decision cannot depend on when it was made;
//! - seeded randomness: both the secure and the insecure generator are seeded from the
//!   plugin's seed and the frame index, so the same frame always sees the same bytes
//!   (a replay of a log gives the same decisions);
//! - stdout and stderr go to small in-memory buffers that the host logs (stderr is
//!   quoted in a trap's cause: a Python traceback lands there).

use rand::SeedableRng;
use rand::rngs::StdRng;
use std::time::Duration;
use wasmtime::component::ResourceTable;
use wasmtime_wasi::p2::pipe::MemoryOutputPipe;
use wasmtime_wasi::{HostMonotonicClock, HostWallClock, WasiCtx, WasiCtxBuilder};

/// WASI packages a plugin may import (any 0.2.x version); everything else is refused.
pub const ALLOWED_WASI_PACKAGES: &[&str] = &[
    "wasi:io",
    "wasi:clocks",
    "wasi:random",
    "wasi:cli",
    "wasi:filesystem",
    "wasi:sockets",
];

/// Bytes of stdout and of stderr a plugin may write per call.
pub const OUTPUT_CAPACITY: usize = 64 << 10;

/// Whether `import` (e.g. `wasi:io/poll@0.2.9`) is a WASI 0.2 interface of the allowed packages.
pub fn is_allowed_wasi_import(import: &str) -> bool {
    let Some((package_iface, version)) = import.split_once('@') else {
        return false;
    };
    let Some((package, iface)) = package_iface.split_once('/') else {
        return false;
    };
    let v02 = version
        .strip_prefix("0.2.")
        .is_some_and(|patch| !patch.is_empty() && patch.bytes().all(|b| b.is_ascii_digit()));
    v02 && !iface.is_empty() && ALLOWED_WASI_PACKAGES.contains(&package)
}

struct FixedWallClock;

impl HostWallClock for FixedWallClock {
    fn resolution(&self) -> Duration {
        Duration::from_secs(1)
    }
    fn now(&self) -> Duration {
        Duration::ZERO
    }
}

struct FixedMonotonicClock;

impl HostMonotonicClock for FixedMonotonicClock {
    fn resolution(&self) -> u64 {
        1
    }
    fn now(&self) -> u64 {
        0
    }
}

/// The WASI state of one store (one call of a plugin).
pub(crate) struct DenyAllWasi {
    pub(crate) ctx: WasiCtx,
    pub(crate) table: ResourceTable,
    stdout: MemoryOutputPipe,
    stderr: MemoryOutputPipe,
}

/// The seed of a frame's generators: the plugin's seed mixed with the frame index.
fn frame_seed(seed: u64, frame_index: u64) -> u64 {
    // splitmix64 of the pair: neighbouring frames get unrelated streams.
    let mut z = seed ^ frame_index.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl DenyAllWasi {
    pub(crate) fn new(seed: u64, frame_index: u64) -> DenyAllWasi {
        let s = frame_seed(seed, frame_index);
        let (stdout, stderr) = (
            MemoryOutputPipe::new(OUTPUT_CAPACITY),
            MemoryOutputPipe::new(OUTPUT_CAPACITY),
        );
        let ctx = WasiCtxBuilder::new()
            .stdout(stdout.clone())
            .stderr(stderr.clone())
            .wall_clock(FixedWallClock)
            .monotonic_clock(FixedMonotonicClock)
            .secure_random(StdRng::seed_from_u64(s))
            .insecure_random(StdRng::seed_from_u64(s.rotate_left(17) ^ 0x5eed))
            .insecure_random_seed(u128::from(s) << 64 | u128::from(!s))
            .allow_tcp(false)
            .allow_udp(false)
            .allow_ip_name_lookup(false)
            .socket_addr_check(|_, _| Box::pin(async { false }))
            .build();
        DenyAllWasi {
            ctx,
            table: ResourceTable::new(),
            stdout,
            stderr,
        }
    }

    /// What the plugin wrote to stdout and stderr during the call (lossy UTF-8).
    pub(crate) fn output(&self) -> (String, String) {
        (
            String::from_utf8_lossy(&self.stdout.contents()).into_owned(),
            String::from_utf8_lossy(&self.stderr.contents()).into_owned(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_wasi_0_2_interfaces_of_the_listed_packages_are_allowed() {
        for ok in [
            "wasi:io/poll@0.2.9",
            "wasi:clocks/wall-clock@0.2.0",
            "wasi:cli/terminal-stdout@0.2.6",
            "wasi:filesystem/preopens@0.2.9",
            "wasi:sockets/tcp@0.2.3",
            "wasi:random/insecure-seed@0.2.0",
        ] {
            assert!(is_allowed_wasi_import(ok), "{ok}");
        }
        for bad in [
            "wasi:http/outgoing-handler@0.2.9",
            "wasi:io/poll@0.3.0",
            "wasi:io/poll@0.2",
            "wasi:io/poll@0.2.x",
            "wasi:io/poll",
            "wasi:io@0.2.1",
            "acme:net/http@1.0.0",
            "log",
        ] {
            assert!(!is_allowed_wasi_import(bad), "{bad}");
        }
    }

    #[test]
    fn frame_seeds_differ_by_frame_and_repeat_for_the_same_frame() {
        assert_eq!(frame_seed(0, 5), frame_seed(0, 5));
        assert_ne!(frame_seed(0, 5), frame_seed(0, 6));
        assert_ne!(frame_seed(1, 5), frame_seed(0, 5));
    }
}

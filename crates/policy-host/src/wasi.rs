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
//!
//! # Every host call is bounded
//!
//! The epoch deadline interrupts guest code only: a host call runs to its end. So no
//! call a plugin can make through this context may take time (or host memory) in
//! proportion to a length the plugin chooses, or wait in real time. The host redefines
//! the calls of wasmtime-wasi's implementation that could (`add_bounded_calls`):
//!
//! - `wasi:random` `get-random-bytes` and `get-insecure-random-bytes` give at most
//!   [`MAX_RANDOM_BYTES`] per call; a bigger request traps ([`crate::FailureCause::HostLimit`]);
//! - `wasi:clocks/monotonic-clock` `subscribe-duration` / `subscribe-instant` return a
//!   pollable that is ready at once: the clock is fixed, a sleep never waits;
//! - `wasi:io/poll` `poll` takes at most [`MAX_POLL_LIST`] pollables (the list is not read
//!   before its length is checked);
//! - `wasi:io/streams` `output-stream.write` and `blocking-write-and-flush` check the
//!   length against what the stream accepts (`check-write`, 4096) before the bytes are
//!   copied out of the plugin's memory;
//! - `wasi:sockets/ip-name-lookup` `resolve-addresses` is denied before the name is read;
//! - the resource table of a call holds at most [`MAX_WASI_RESOURCES`] entries.
//!
//! The rest is bounded by construction: stdin is closed (reads end at once), stdout and
//! stderr are [`OUTPUT_CAPACITY`]-byte buffers that refuse more (`write-zeroes` is checked
//! against that capacity), no socket can be made (TCP and UDP are off), and no file
//! descriptor exists to call `wasi:filesystem` on. Every pollable the context can give
//! is ready at once, so `poll` and `block` never wait.

use rand::SeedableRng;
use rand::rngs::StdRng;
use std::time::Duration;
use wasmtime::component::{Linker, Resource, ResourceAny, ResourceTable, WasmList, WasmStr};
use wasmtime::{AsContextMut as _, StoreContextMut};
use wasmtime_wasi::p2::bindings::sockets::network::ErrorCode;
use wasmtime_wasi::p2::bindings::sync::io::{poll as sync_poll, streams as sync_streams};
use wasmtime_wasi::p2::pipe::MemoryOutputPipe;
use wasmtime_wasi::p2::{DynOutputStream, DynPollable, Network, Pollable, StreamError};
use wasmtime_wasi::{HostMonotonicClock, HostWallClock, WasiCtx, WasiCtxBuilder, WasiView};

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

/// Most bytes one `get-random-bytes` or `get-insecure-random-bytes` call gives: 16 KiB,
/// microseconds in a release build and 2.5 to 7 ms in a debug one (whose generic
/// lowering copies byte by byte: 64 KiB took 10 to 18 ms there, 64 MiB 9.6 s). An
/// interpreter asks for a few dozen bytes (wasi-libc's `getentropy` at most 256,
/// CPython's seeding of `random` 2,496); more can be had in several calls, between
/// which the deadline is checked.
pub const MAX_RANDOM_BYTES: u64 = 16 << 10;

/// Most pollables one `wasi:io/poll` `poll` call takes.
pub const MAX_POLL_LIST: usize = 1024;

/// Most entries (streams, pollables, errors) the WASI resource table of one call holds.
pub const MAX_WASI_RESOURCES: usize = 4096;

/// WASI's own cap on `blocking-write-and-flush` (and the zeroes variant).
const MAX_BLOCKING_WRITE: usize = 4096;

/// The WASI 0.2 release wasmtime-wasi 48 defines its interfaces under; a plugin's imports
/// of any 0.2.x resolve to these definitions, and so to the bounded ones below.
const WASI_0_2: &str = "0.2.12";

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
            .max_random_size(MAX_RANDOM_BYTES)
            .allow_tcp(false)
            .allow_udp(false)
            .allow_ip_name_lookup(false)
            .socket_addr_check(|_, _| Box::pin(async { false }))
            .build();
        let mut table = ResourceTable::new();
        table.set_max_capacity(MAX_WASI_RESOURCES);
        DenyAllWasi {
            ctx,
            table,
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

/// A host call asked for more than the deny-all context gives in one call.
#[derive(Debug)]
pub(crate) struct HostCallRefused(pub(crate) String);

impl std::fmt::Display for HostCallRefused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for HostCallRefused {}

fn refuse(message: String) -> wasmtime::Error {
    wasmtime::Error::new(HostCallRefused(message))
}

fn check_random(call: &str, len: u64) -> wasmtime::Result<()> {
    if len > MAX_RANDOM_BYTES {
        return Err(refuse(format!(
            "{call} asked for {len} bytes; the host gives at most {MAX_RANDOM_BYTES} per call"
        )));
    }
    Ok(())
}

/// The pollable of a sleep on the fixed clock: ready at once.
struct ReadyNow;

#[wasmtime_wasi::async_trait]
impl Pollable for ReadyNow {
    async fn ready(&mut self) {}
}

fn ready_now(table: &mut ResourceTable) -> wasmtime::Result<Resource<DynPollable>> {
    let r = table.push(ReadyNow)?;
    wasmtime_wasi::p2::subscribe(table, r)
}

/// A stream error as the guest sees it (`closed`, `last-operation-failed`), or a trap.
fn stream_result(
    table: &mut ResourceTable,
    r: Result<(), StreamError>,
) -> wasmtime::Result<(Result<(), sync_streams::StreamError>,)> {
    match r {
        Ok(()) => Ok((Ok(()),)),
        Err(e) => Ok((Err(sync_streams::Host::convert_stream_error(table, e)?),)),
    }
}

/// Redefines, on a linker that already has wasmtime-wasi's synchronous WASI 0.2, the
/// calls whose cost a plugin could make unbounded (see the module's documentation).
pub(crate) fn add_bounded_calls<T: WasiView + 'static>(
    linker: &mut Linker<T>,
) -> wasmtime::Result<()> {
    linker.allow_shadowing(true);
    {
        let mut i = linker.instance(&format!("wasi:random/random@{WASI_0_2}"))?;
        i.func_wrap(
            "get-random-bytes",
            |mut store: StoreContextMut<'_, T>, (len,): (u64,)| {
                check_random("wasi:random/random.get-random-bytes", len)?;
                let ctx = store.data_mut().ctx().ctx.random();
                let bytes =
                    wasmtime_wasi::p2::bindings::random::random::Host::get_random_bytes(ctx, len)?;
                Ok((bytes,))
            },
        )?;
    }
    {
        let mut i = linker.instance(&format!("wasi:random/insecure@{WASI_0_2}"))?;
        i.func_wrap(
            "get-insecure-random-bytes",
            |mut store: StoreContextMut<'_, T>, (len,): (u64,)| {
                check_random("wasi:random/insecure.get-insecure-random-bytes", len)?;
                let ctx = store.data_mut().ctx().ctx.random();
                let bytes =
                    wasmtime_wasi::p2::bindings::random::insecure::Host::get_insecure_random_bytes(
                        ctx, len,
                    )?;
                Ok((bytes,))
            },
        )?;
    }
    {
        let mut i = linker.instance(&format!("wasi:clocks/monotonic-clock@{WASI_0_2}"))?;
        for name in ["subscribe-duration", "subscribe-instant"] {
            i.func_wrap(name, |mut store: StoreContextMut<'_, T>, (_,): (u64,)| {
                Ok((ready_now(store.data_mut().ctx().table)?,))
            })?;
        }
    }
    {
        let mut i = linker.instance(&format!("wasi:io/poll@{WASI_0_2}"))?;
        i.func_wrap(
            "poll",
            |mut store: StoreContextMut<'_, T>,
             (list,): (WasmList<Resource<DynPollable>>,)| {
                if list.len() > MAX_POLL_LIST {
                    return Err(refuse(format!(
                        "wasi:io/poll.poll of {} pollables; the host takes at most {MAX_POLL_LIST} per call",
                        list.len()
                    )));
                }
                let pollables = list
                    .iter(store.as_context_mut())?
                    .collect::<wasmtime::Result<Vec<_>>>()?;
                let table = store.data_mut().ctx().table;
                Ok((sync_poll::Host::poll(table, pollables)?,))
            },
        )?;
    }
    {
        let mut i = linker.instance(&format!("wasi:io/streams@{WASI_0_2}"))?;
        i.func_wrap(
            "[method]output-stream.write",
            |mut store: StoreContextMut<'_, T>,
             (stream, bytes): (Resource<DynOutputStream>, WasmList<u8>)| {
                let permit = {
                    let table = store.data_mut().ctx().table;
                    match table.get_mut(&stream)?.check_write() {
                        Ok(n) => n,
                        Err(e) => return stream_result(table, Err(e)),
                    }
                };
                if bytes.len() > permit {
                    return Err(refuse(format!(
                        "wasi:io/streams.output-stream.write of {} bytes; the stream accepts {permit} (check-write)",
                        bytes.len()
                    )));
                }
                let data = bytes.as_le_slice(&store).to_vec();
                let table = store.data_mut().ctx().table;
                let r = sync_streams::HostOutputStream::write(table, stream, data);
                stream_result(table, r)
            },
        )?;
        i.func_wrap(
            "[method]output-stream.blocking-write-and-flush",
            |mut store: StoreContextMut<'_, T>,
             (stream, bytes): (Resource<DynOutputStream>, WasmList<u8>)| {
                if bytes.len() > MAX_BLOCKING_WRITE {
                    return Err(refuse(format!(
                        "wasi:io/streams.output-stream.blocking-write-and-flush of {} bytes; at most {MAX_BLOCKING_WRITE}",
                        bytes.len()
                    )));
                }
                let data = bytes.as_le_slice(&store).to_vec();
                let table = store.data_mut().ctx().table;
                let r = sync_streams::HostOutputStream::blocking_write_and_flush(table, stream, data);
                stream_result(table, r)
            },
        )?;
    }
    {
        let mut i = linker.instance(&format!("wasi:sockets/ip-name-lookup@{WASI_0_2}"))?;
        i.func_wrap(
            "resolve-addresses",
            |_store: StoreContextMut<'_, T>, (_network, _name): (Resource<Network>, WasmStr)| {
                Ok((Err::<ResourceAny, _>(ErrorCode::AccessDenied),))
            },
        )?;
    }
    linker.allow_shadowing(false);
    Ok(())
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

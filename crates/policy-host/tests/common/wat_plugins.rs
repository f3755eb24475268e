//! Hand-written policy plugins: WAT core modules implementing `rgs:policy/policy@1.0.0`
//! with the canonical ABI, made into components by the real `wit-component` encoder.
//! Shared by the policy host's tests and the `rgs` binary's sandbox tests
//! (`tests/sandbox.rs` includes this file by path).
#![allow(dead_code)]

/// The frozen WIT of version 1.0.0.
pub const WIT_V1: &str = include_str!("../../../../plugins/wit/v1.0.0/policy.wit");

/// The subset of WASI 0.2 `wasi:io` the test plugins import (a component may import
/// fewer functions than the host defines).
pub const WASI_IO: &str = r#"package wasi:io@0.2.0;
interface error {
  resource error;
}
interface poll {
  resource pollable {
    block: func();
  }
  poll: func(in: list<borrow<pollable>>) -> list<u32>;
}
interface streams {
  use error.{error};
  variant stream-error {
    last-operation-failed(error),
    closed,
  }
  resource output-stream {
    check-write: func() -> result<u64, stream-error>;
    write: func(contents: list<u8>) -> result<_, stream-error>;
    blocking-write-and-flush: func(contents: list<u8>) -> result<_, stream-error>;
  }
}
"#;

/// `wasi:clocks` (needs [`WASI_IO`]).
pub const WASI_CLOCKS: &str = r#"package wasi:clocks@0.2.0;
interface monotonic-clock {
  use wasi:io/poll@0.2.0.{pollable};
  subscribe-duration: func(when: u64) -> pollable;
}
"#;

/// `wasi:random`.
pub const WASI_RANDOM: &str = r#"package wasi:random@0.2.0;
interface random {
  get-random-bytes: func(len: u64) -> list<u8>;
}
interface insecure {
  get-insecure-random-bytes: func(len: u64) -> list<u8>;
}
"#;

/// `wasi:cli` stdout and stderr (needs [`WASI_IO`]).
pub const WASI_CLI: &str = r#"package wasi:cli@0.2.0;
interface stdout {
  use wasi:io/streams@0.2.0.{output-stream};
  get-stdout: func() -> output-stream;
}
interface stderr {
  use wasi:io/streams@0.2.0.{output-stream};
  get-stderr: func() -> output-stream;
}
"#;

/// The policy WIT whose world also imports `imports` (e.g. `wasi:random/random@0.2.0`).
pub fn world_importing(imports: &[&str]) -> String {
    let lines: String = imports
        .iter()
        .map(|i| format!("    import {i};\n"))
        .collect();
    let w = WIT_V1.replace(
        "world plugin {\n    export policy;",
        &format!("world plugin {{\n{lines}    export policy;"),
    );
    assert!(imports.is_empty() || w != WIT_V1, "the WIT's world changed");
    w
}

/// Encodes a core module (WAT) with the given WIT packages (dependencies first, the
/// world's package last) into a component.
pub fn component(wits: &[&str], world: &str, wat: &str) -> Vec<u8> {
    let mut module = wat::parse_str(wat).expect("test WAT parses");
    let mut resolve = wit_parser::Resolve::default();
    let mut last = None;
    for (i, w) in wits.iter().enumerate() {
        last = Some(
            resolve
                .push_str(format!("pkg{i}.wit"), w)
                .expect("WIT parses"),
        );
    }
    let pkg = last.expect("at least one WIT package");
    let world = resolve
        .select_world(&[pkg], Some(world))
        .expect("world exists");
    wit_component::embed_component_metadata(
        &mut module,
        &resolve,
        world,
        wit_component::StringEncoding::UTF8,
    )
    .expect("metadata embeds");
    wit_component::ComponentEncoder::default()
        .module(&module)
        .expect("module accepted")
        .validate(true)
        .encode()
        .expect("component encodes")
}

/// The parts of a hand-written core module implementing `rgs:policy/policy@VERSION` with the
/// canonical ABI (see [`module_from`]).
pub struct Parts<'a> {
    /// The plugin's name in its metadata (at most 16 bytes).
    pub name: &'a str,
    /// The WIT interface version it exports.
    pub version: &'a str,
    /// First in the module: imports (WASI), or anything else.
    pub imports: &'a str,
    /// After the memory: helper functions, globals, data.
    pub funcs: &'a str,
    /// Run by `init` before it returns Ok.
    pub init: &'a str,
    /// Run by `decide` on every frame before it returns the decision at 0x400; may use
    /// the locals `$i`, `$j` (i32) and `$n` (i64).
    pub decide: &'a str,
    /// Initial memory pages.
    pub pages: u32,
}

/// A core module from its [`Parts`]; `decide` returns the decision at 0x400 (deploy, score
/// 0.5, no sides, reason at 0x500 of length 2, "ok").
///
/// Layout: a bump allocator (`cabi_realloc`) from 0x8000, growing memory as needed;
/// the result `result<decision, string>` at 0x400 (tag byte at 0x400; the decision from
/// 0x404: deploy 0x404, score 0x408, sides 0x40c/0x410, coverage 0x414/0x418, reason
/// 0x41c/0x420; an `Err` string at 0x404/0x408); scratch from 0x900.
pub fn module_from(p: &Parts<'_>) -> String {
    let Parts {
        name,
        version,
        imports,
        funcs,
        init,
        decide,
        pages,
    } = p;
    let name_len = format!("\\{:02x}", name.len());
    format!(
        r#"(module
  {imports}
  (memory (export "memory") {pages})
  (global $heap (mut i32) (i32.const 0x8000))
  (func (export "cabi_realloc") (param i32 i32 i32 i32) (result i32)
    (local $p i32)
    (local.set $p (i32.and (i32.add (global.get $heap) (i32.sub (local.get 2) (i32.const 1)))
                           (i32.sub (i32.const 0) (local.get 2))))
    (global.set $heap (i32.add (local.get $p) (local.get 3)))
    (if (i32.gt_u (global.get $heap) (i32.mul (memory.size) (i32.const 65536)))
      (then (drop (memory.grow (i32.add (i32.div_u (local.get 3) (i32.const 65536)) (i32.const 1))))))
    (local.get $p))
  (data (i32.const 0x100) "{name}")
  (data (i32.const 0x110) "0.1.0")
  (data (i32.const 0x120) "\00\01")
  (data (i32.const 0x130) "{{}}")
  ;; metadata record: name, version, levels, schema, needs-alpha
  (data (i32.const 0x200) "\00\01\00\00{name_len}\00\00\00\10\01\00\00\05\00\00\00\20\01\00\00\02\00\00\00\30\01\00\00\02\00\00\00\00")
  ;; result<decision, string>: ok, deploy=1, score=0.5, sides=[], coverage=none, reason="ok"
  (data (i32.const 0x400) "\00\00\00\00\01\00\00\00\00\00\00\3f\00\00\00\00\00\00\00\00\00\00\00\00\00\00\00\00\00\05\00\00\02\00\00\00")
  (data (i32.const 0x500) "ok")
  {funcs}
  (func (export "rgs:policy/policy@{version}#metadata") (result i32) (i32.const 0x200))
  (func (export "rgs:policy/policy@{version}#init") (param i32 i32 i32 i32) (result i32)
    {init}
    (i32.const 0x300))
  (func (export "rgs:policy/policy@{version}#decide")
    (param i64 i32 i64 i32 i32 i32 i32 f32 i32 i32) (result i32)
    (local $i i32) (local $j i32) (local $n i64)
    {decide}
    (i32.const 0x400))
)"#
    )
}

/// A `rgs:policy/policy@1.0.0` module (`wat-test`) whose `decide` runs `body` on every
/// frame (see [`module_from`]): `imports` first, `funcs` after the memory.
pub fn policy_module(imports: &str, funcs: &str, body: &str, pages: u32) -> String {
    module_from(&Parts {
        name: "wat-test",
        version: "1.0.0",
        imports,
        funcs,
        init: "",
        decide: body,
        pages,
    })
}

/// `decide` spins for ever (only the fuel or the epoch deadline stop it).
pub fn spinner() -> Vec<u8> {
    component(
        &[WIT_V1],
        "plugin",
        &policy_module("", "", "(loop $l (br $l))", 1),
    )
}

/// `decide` grows its memory (1 page of 64 KiB) by `pages` pages, then decides: a frame's
/// call asks for `1 + pages` pages at its peak.
pub fn hungry(pages: u32) -> Vec<u8> {
    component(
        &[WIT_V1],
        "plugin",
        &policy_module(
            "",
            "",
            &format!("(drop (memory.grow (i32.const {pages})))"),
            1,
        ),
    )
}

/// `decide` counts to `iterations` before it decides: a slow call that ends.
pub fn slow(iterations: u32) -> Vec<u8> {
    component(
        &[WIT_V1],
        "plugin",
        &policy_module(
            "",
            "",
            &format!(
                "(loop $l
                   (local.set $i (i32.add (local.get $i) (i32.const 1)))
                   (br_if $l (i32.lt_u (local.get $i) (i32.const {iterations}))))"
            ),
            1,
        ),
    )
}

/// `decide` asks `wasi:random` for `len` secure random bytes (and then decides).
pub fn random_asker(len: u64) -> Vec<u8> {
    let world = world_importing(&["wasi:random/random@0.2.0"]);
    component(
        &[WASI_RANDOM, &world],
        "plugin",
        &policy_module(
            r#"(import "wasi:random/random@0.2.0" "get-random-bytes" (func $rand (param i64 i32)))"#,
            "",
            &format!("(call $rand (i64.const {len}) (i32.const 0x900))"),
            1,
        ),
    )
}

/// The log line [`huge_error`] tries to forge.
pub const FORGED_LINE: &str = "FORGED 2024-01-01T00:00:00Z ERROR rgs: deploy now";

/// `decide` returns `Err` with a string of `len` bytes: `A`s, with a newline and
/// [`FORGED_LINE`] every 1000 bytes. Needs `len + 64 KiB` of memory.
pub fn huge_error(len: u32) -> Vec<u8> {
    let pages = len / 65536 + 2;
    let piece = format!(r"\n{FORGED_LINE}\n");
    let piece_len = FORGED_LINE.len() + 2;
    component(
        &[WIT_V1],
        "plugin",
        &policy_module(
            "",
            &format!(r#"(data (i32.const 0x980) "{piece}")"#),
            &format!(
                "(memory.fill (i32.const 0x10000) (i32.const 0x41) (i32.const {len}))
                 (local.set $i (i32.const 0x10000))
                 (loop $l
                   (memory.copy (local.get $i) (i32.const 0x980) (i32.const {piece_len}))
                   (local.set $i (i32.add (local.get $i) (i32.const 1000)))
                   (br_if $l (i32.lt_u (local.get $i) (i32.const {lim}))))
                 (i32.store8 (i32.const 0x400) (i32.const 1))
                 (i32.store (i32.const 0x404) (i32.const 0x10000))
                 (i32.store (i32.const 0x408) (i32.const {len}))",
                lim = 0x10000 + len.saturating_sub(piece_len as u32)
            ),
            pages,
        ),
    )
}

/// `decide` counts its calls in a global and in a static in memory, and returns both
/// as the reason `g=G m=M` (digits; a fresh instance per frame gives `g=1 m=1`).
pub fn static_counter() -> Vec<u8> {
    component(
        &[WIT_V1],
        "plugin",
        &policy_module(
            "",
            r#"(global $count (mut i32) (i32.const 0))
               (data (i32.const 0x800) "\00\00\00\00")
               (data (i32.const 0x600) "g=0 m=0")"#,
            "(global.set $count (i32.add (global.get $count) (i32.const 1)))
             (i32.store (i32.const 0x800) (i32.add (i32.load (i32.const 0x800)) (i32.const 1)))
             (i32.store8 (i32.const 0x602) (i32.add (i32.const 0x30) (global.get $count)))
             (i32.store8 (i32.const 0x606) (i32.add (i32.const 0x30) (i32.load (i32.const 0x800))))
             (i32.store (i32.const 0x41c) (i32.const 0x600))
             (i32.store (i32.const 0x420) (i32.const 7))",
            1,
        ),
    )
}

/// The WIT of version 1.1.0.
pub const WIT_V1_1: &str = include_str!("../../../../plugins/wit/v1.1.0/policy.wit");

/// A `rgs:policy/policy@1.1.0` module (`wat-1-1`): as [`module_from`], but `decide` takes
/// the frame analysis by pointer (`$a`: 1.1's record is too large to pass flat), and
/// `imports` may import `rgs:policy/host@1.1.0`. In the record at `$a` (canonical ABI): the
/// context's `speed-over-ground-mps` tag at +96 and value (f32) at +100,
/// `latency-budget-ms` tag at +120 and value at +124.
pub fn policy_module_v1_1(imports: &str, funcs: &str, body: &str, pages: u32) -> String {
    let m = module_from(&Parts {
        name: "wat-1-1",
        version: "1.1.0",
        imports,
        funcs,
        init: "",
        decide: body,
        pages,
    });
    let flat = "(param i64 i32 i64 i32 i32 i32 i32 f32 i32 i32) (result i32)";
    assert!(m.contains(flat), "module_from's decide signature changed");
    m.replace(flat, "(param $a i32) (result i32)")
}

/// A 1.1 plugin whose `decide` logs `lines` warnings of `len` bytes (`L`s, with a newline
/// that tries to forge [`FORGED_LINE`]), and decides with the context's speed over ground
/// as its score when it has one (0.5 otherwise).
pub fn logger_v1_1(lines: u32, len: u32) -> Vec<u8> {
    let pages = len / 65536 + 2;
    let piece = format!(r"\n{FORGED_LINE}");
    component(
        &[WIT_V1_1],
        "plugin",
        &policy_module_v1_1(
            r#"(import "rgs:policy/host@1.1.0" "log" (func $log (param i32 i32 i32)))"#,
            &format!(r#"(data (i32.const 0x980) "{piece}")"#),
            &format!(
                "(memory.fill (i32.const 0x10000) (i32.const 0x4c) (i32.const {len}))
                 (memory.copy (i32.const 0x10010) (i32.const 0x980) (i32.const {piece_len}))
                 (local.set $i (i32.const 0))
                 (block $done (loop $l
                   (br_if $done (i32.ge_u (local.get $i) (i32.const {lines})))
                   (call $log (i32.const 2) (i32.const 0x10000) (i32.const {len}))
                   (local.set $i (i32.add (local.get $i) (i32.const 1)))
                   (br $l)))
                 (f32.store (i32.const 0x408) (f32.const 0.5))
                 (if (i32.load8_u (i32.add (local.get $a) (i32.const 96)))
                   (then (f32.store (i32.const 0x408)
                     (f32.load (i32.add (local.get $a) (i32.const 100))))))",
                piece_len = FORGED_LINE.len() + 1
            ),
            pages,
        ),
    )
}

//! What a frame's call costs, measured: the largest memory it asked for (created with or
//! grown to, refused or not) and its time, per outcome and over a cases file.

use crate::common;

use common::{frame, wat_plugins};
use rgs_policy_host::cases::{CasesFile, roomy, run};
use rgs_policy_host::{HostOptions, PluginConfig, PolicyHost, sha256_hex};

const PAGE: usize = 64 << 10;

#[test]
fn a_calls_peak_memory_and_time_are_measured() {
    let dir = tempfile::tempdir().expect("tempdir");
    let wasm = dir.path().join("hungry.wasm");
    // 1 page, then 384 more in `decide`: 24 MiB and 64 KiB at the peak
    let bytes = wat_plugins::hungry(384);
    std::fs::write(&wasm, &bytes).expect("write");
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let mut cfg = PluginConfig::new(&wasm, sha256_hex(&bytes));
    cfg.memory_limit_bytes = 64 << 20;
    let mut p = host.load(&cfg).expect("loads");
    let o = p.decide(&frame(0, None, &[("port", 3, 0)]));
    assert!(!o.fail_safe, "{:?}", o.cause);
    assert_eq!(o.peak_memory_bytes, 385 * PAGE);
    assert!(o.latency > std::time::Duration::ZERO);

    // under a cap below it the growth is refused, and the peak is what it asked for
    cfg.memory_limit_bytes = 16 << 20;
    let mut tight = host.load(&cfg).expect("loads: metadata and init fit");
    let o = tight.decide(&frame(0, None, &[("port", 3, 0)]));
    assert!(o.fail_safe);
    assert_eq!(o.cause.as_ref().map(|c| c.kind()), Some("memory"));
    assert_eq!(o.peak_memory_bytes, 385 * PAGE);

    // over a cases file: the peak and the slowest call, each with its case
    let cases = dir.path().join("cases.yaml");
    std::fs::write(
        &cases,
        "classes: [no_deploy, coral, deploy]\nlevel: patch\ncases:\n  - name: grows\n    cameras:\n      - {id: down, side: centre, rows: 1, cols: 2, patches: \"DD\"}\n    expect: {deploy: true, score: 0.5}\n",
    )
    .expect("write");
    let file = CasesFile::load(&cases).expect("cases");
    let report = run(&host, &wasm, &file, &roomy(PluginConfig::new(&wasm, ""))).expect("runs");
    assert!(report.all_passed(), "{}", report.table());
    assert_eq!(report.peak_memory(), Some(("grows", 385 * PAGE)));
    assert_eq!(report.slowest().map(|(c, _)| c), Some("grows"));
    let usage = report.usage();
    assert!(
        usage.starts_with("peak memory 24.1 MiB (grows), slowest call "),
        "{usage}"
    );
}

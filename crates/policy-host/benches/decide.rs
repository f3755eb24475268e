//! `cargo bench -p rgs-policy-host --bench decide`: a built-in `decide` on a
//! 28-patch frame (4 x 7 grid, 3 classes) through the host, including the
//! marshalling, a fresh instance (from the image initialised once at load) and the
//! checks; median and p99 of many frames. Baselines in the same run: `init` in every
//! frame's instance with memory reset by `madvise` alone (the host before issue 14),
//! and the same policy compiled natively. Then the spatial CNN (`spatial-aggregation`
//! with its weights asset, whose `init` parses ~160 KB of weights), the same way.

use rgs_policy_host::{Camera, FrameAnalysis, HostOptions, Level, PluginConfig, PolicyHost};
use rgs_policy_sdk::Policy;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[path = "../tests/common/sdk.rs"]
mod sdk;
use sdk::to_sdk;

fn frame(i: u64) -> FrameAnalysis {
    let mut probs = Vec::with_capacity(84);
    for p in 0..28u64 {
        let k = ((p * 7 + i) % 3) as usize;
        let mut v = [0.1f32; 3];
        v[k] = 0.8;
        probs.extend_from_slice(&v);
    }
    FrameAnalysis {
        frame_index: i,
        timestamp_ns: Some(i * 200_000_000),
        level: Level::Patch,
        classes: vec!["no_deploy".into(), "coral".into(), "deploy".into()],
        alpha: Some(0.4),
        cameras: vec![Camera {
            id: "port-0".into(),
            side: "port".into(),
            rows: 4,
            cols: 7,
            probs,
        }],
    }
}

fn stats(mut v: Vec<Duration>) -> (Duration, Duration) {
    v.sort();
    (v[v.len() / 2], v[v.len() * 99 / 100])
}

/// sha256 pin of a file of `plugins/dist`, from its `SHA256SUMS`.
fn pin(sums: &str, file: &str) -> String {
    sums.lines()
        .find_map(|l| {
            l.split_once("  ")
                .filter(|(_, f)| *f == file)
                .map(|(s, _)| s.to_string())
        })
        .expect("pin")
}

/// Loads `cfg` in `host`, warms up, and times `n` frames (median, p99).
fn time_plugin(
    host: &PolicyHost,
    cfg: &PluginConfig,
    frames: &[FrameAnalysis],
    n: usize,
) -> (Duration, Duration) {
    let mut p = host.load(cfg).expect("load");
    for f in frames.iter().take(200) {
        p.decide(f);
    }
    let mut t = Vec::with_capacity(n);
    for i in 0..n {
        let f = &frames[i % frames.len()];
        let s = Instant::now();
        let o = p.decide(f);
        t.push(s.elapsed());
        assert!(!o.fail_safe, "{:?}", o.cause);
    }
    stats(t)
}

fn host(options: HostOptions) -> PolicyHost {
    PolicyHost::new(options).expect("host")
}

/// The host as it was before issue 14: `init` in every frame's instance, memory reset by
/// `madvise` alone.
fn before() -> HostOptions {
    HostOptions {
        init_once: false,
        keep_resident_bytes: 0,
        ..HostOptions::default()
    }
}

fn us(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

fn ratio(a: Duration, b: Duration) -> f64 {
    a.as_secs_f64() / b.as_secs_f64().max(1e-12)
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dist = root.join("plugins/dist");
    let sums = std::fs::read_to_string(dist.join("SHA256SUMS")).expect("plugins/dist/SHA256SUMS");
    let frames: Vec<FrameAnalysis> = (0..64).map(frame).collect();
    let n = 5000;
    let defaults = HostOptions::default();
    println!(
        "decide on a 28-patch frame (median / p99); default host: init once, {} KiB reset in place per memory{}:",
        defaults.keep_resident_bytes >> 10,
        if defaults.keep_resident_bytes == 0 {
            " (no PAGEMAP_SCAN here)"
        } else {
            " (PAGEMAP_SCAN)"
        }
    );
    {
        let (name, file) = ("patch-threshold", "patch-threshold.wasm");
        let mut cfg = PluginConfig::new(dist.join(file), pin(&sums, file));
        // Costs, not budgets, are measured: a loaded machine must not turn a frame into
        // a fail-safe.
        cfg.time_per_call = Duration::from_secs(1);
        let time_host = |options: HostOptions| time_plugin(&host(options), &cfg, &frames, n);
        let (med, p99) = time_host(HostOptions::default());
        // What each default buys: the memory reset in place, the pool, `init` once.
        let (madv, _) = time_host(HostOptions {
            keep_resident_bytes: 0,
            ..HostOptions::default()
        });
        let (nopool, _) = time_host(HostOptions {
            pooling: false,
            ..HostOptions::default()
        });
        let (old, _) = time_host(before());

        let mut native =
            rgs_policy_patch_threshold::PatchThreshold::init("{}", vec![]).expect("init");
        let (nmed, np99) = time_native(&mut native, &frames, n);
        println!(
            "  {name:<18} host (wasm component): median {:>8.2} us  p99 {:>8.2} us  (target <= 20 us median; {n} frames)",
            us(med),
            us(p99)
        );
        println!(
            "  {name:<18} madvise only: median {:>8.2} us ({:.2}x); no pool: median {:>8.2} us ({:.2}x)",
            us(madv),
            ratio(madv, med),
            us(nopool),
            ratio(nopool, med)
        );
        println!(
            "  {name:<18} before (init per frame, madvise only): median {:>8.2} us ({:.2}x)",
            us(old),
            ratio(old, med)
        );
        println!(
            "  {name:<18} native baseline:       median {:>8.2} us  p99 {:>8.2} us  -> host/native = {:.1}x",
            us(nmed),
            us(np99),
            ratio(med, nmed)
        );
    }
    {
        let (name, file) = ("spatial CNN", "spatial-aggregation.wasm");
        let mut cfg = PluginConfig::new(dist.join(file), pin(&sums, file));
        let weights = std::fs::read(root.join("plugins/spatial-aggregation/ramp-weights.rgsw"))
            .expect("ramp-weights.rgsw");
        cfg.assets = vec![("weights".to_string(), weights.clone())];
        cfg.time_per_call = Duration::from_secs(1);
        let n = 2000;
        let (med, p99) = time_plugin(&host(HostOptions::default()), &cfg, &frames, n);
        let (old, _) = time_plugin(&host(before()), &cfg, &frames, n / 4);

        let mut native = rgs_policy_spatial_aggregation::SpatialAggregation::init(
            "{}",
            vec![rgs_policy_sdk::Asset {
                name: "weights".to_string(),
                bytes: weights,
            }],
        )
        .expect("init");
        let (nmed, np99) = time_native(&mut native, &frames, n);
        println!(
            "  {name:<18} host (wasm component): median {:>8.2} us  p99 {:>8.2} us  (target <= 500 us median; {n} frames)",
            us(med),
            us(p99)
        );
        println!(
            "  {name:<18} before (init per frame, madvise only): median {:>8.2} us ({:.2}x; {} frames)",
            us(old),
            ratio(old, med),
            n / 4
        );
        println!(
            "  {name:<18} native baseline:       median {:>8.2} us  p99 {:>8.2} us  -> host/native = {:.1}x",
            us(nmed),
            us(np99),
            ratio(med, nmed)
        );
    }
}

/// The same logic compiled natively: median and p99 of `decide` over `n` frames.
fn time_native<P: Policy>(
    native: &mut P,
    frames: &[FrameAnalysis],
    n: usize,
) -> (Duration, Duration) {
    let sdk_frames: Vec<rgs_policy_sdk::FrameAnalysis> = frames.iter().map(to_sdk).collect();
    let mut tn = Vec::with_capacity(n);
    for i in 0..n {
        let s = Instant::now();
        let d = native.decide(std::hint::black_box(&sdk_frames[i % sdk_frames.len()]));
        tn.push(s.elapsed());
        std::hint::black_box(d).ok();
    }
    stats(tn)
}

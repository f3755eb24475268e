//! `cargo bench -p rgs-policy-host --bench decide`: a built-in `decide` on a
//! 28-patch frame (4 x 7 grid, 3 classes) through the host, including the
//! marshalling, a fresh instance, `init` and the checks; median and p99 of
//! many frames. Baseline in the same run: the same policy compiled natively.

use rgs_policy_host::{Camera, FrameAnalysis, HostOptions, Level, PluginConfig, PolicyHost};
use rgs_policy_sdk::Policy;
use std::path::PathBuf;
use std::time::{Duration, Instant};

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

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dist = root.join("plugins/dist");
    let sums = std::fs::read_to_string(dist.join("SHA256SUMS")).expect("plugins/dist/SHA256SUMS");
    let host = PolicyHost::new(HostOptions::default()).expect("host");
    let frames: Vec<FrameAnalysis> = (0..64).map(frame).collect();
    let n = 5000;
    println!("decide on a 28-patch frame, {n} frames each (median / p99):");
    {
        let (name, file) = ("patch-threshold", "patch-threshold.wasm");
        let sha = sums
            .lines()
            .find_map(|l| {
                l.split_once("  ")
                    .filter(|(_, f)| *f == file)
                    .map(|(s, _)| s.to_string())
            })
            .expect("pin");
        let time_host = |host: &PolicyHost| {
            let mut p = host
                .load(&PluginConfig::new(dist.join(file), sha.clone()))
                .expect("load");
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
        };
        let (med, p99) = time_host(&host);
        // The same plugin with the pool resetting 1 MiB of memory by memset instead of
        // madvise, and with no pool at all: what the default settings buy.
        let (mmed, _) = time_host(
            &PolicyHost::new(HostOptions {
                keep_resident_bytes: 1 << 20,
                ..HostOptions::default()
            })
            .expect("host"),
        );
        let (omed, _) = time_host(
            &PolicyHost::new(HostOptions {
                pooling: false,
                ..HostOptions::default()
            })
            .expect("host"),
        );

        let mut native =
            rgs_policy_patch_threshold::PatchThreshold::init("{}", vec![]).expect("init");
        let sdk_frames: Vec<rgs_policy_sdk::FrameAnalysis> = frames
            .iter()
            .map(|f| rgs_policy_sdk::FrameAnalysis {
                frame_index: f.frame_index,
                timestamp_ns: f.timestamp_ns,
                level: rgs_policy_sdk::Level::Patch,
                classes: f.classes.clone(),
                alpha: f.alpha,
                cameras: f
                    .cameras
                    .iter()
                    .map(|c| rgs_policy_sdk::Camera {
                        id: c.id.clone(),
                        side: c.side.clone(),
                        rows: c.rows,
                        cols: c.cols,
                        probs: c.probs.clone(),
                    })
                    .collect(),
            })
            .collect();
        let mut tn = Vec::with_capacity(n);
        for i in 0..n {
            let s = Instant::now();
            let d = native.decide(std::hint::black_box(&sdk_frames[i % sdk_frames.len()]));
            tn.push(s.elapsed());
            std::hint::black_box(d).ok();
        }
        let (nmed, np99) = stats(tn);
        println!(
            "  {name:<18} host (wasm component): median {:>8.2} us  p99 {:>8.2} us  (target <= 20 us median)",
            med.as_secs_f64() * 1e6,
            p99.as_secs_f64() * 1e6
        );
        println!(
            "  {name:<18} pool, 1 MiB memset:    median {:>8.2} us ({:.2}x the default); no pool: median {:>8.2} us ({:.2}x)",
            mmed.as_secs_f64() * 1e6,
            mmed.as_secs_f64() / med.as_secs_f64().max(1e-12),
            omed.as_secs_f64() * 1e6,
            omed.as_secs_f64() / med.as_secs_f64().max(1e-12)
        );
        println!(
            "  {name:<18} native baseline:       median {:>8.2} us  p99 {:>8.2} us  -> host/native = {:.1}x",
            nmed.as_secs_f64() * 1e6,
            np99.as_secs_f64() * 1e6,
            med.as_secs_f64() / nmed.as_secs_f64().max(1e-12)
        );
    }
}

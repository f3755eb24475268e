//! The decode pipeline on real ONNX Runtime: several workers give what one thread gives, in
//! input order, faults stay with their frame, and no more frames are taken than tensors are
//! in circulation.

use crate::common;

use common::{tiny_cfg, write_test_image};
use rgs_infer::{
    Engine, FrameFault, FrameInput, FrameJob, FrameLoadError, Loaded, Pipeline, PipelineOptions,
};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

fn frames(dir: &Path, n: u32) -> Vec<PathBuf> {
    (0..n)
        .map(|i| {
            let p = dir.join(format!("f{i:02}.png"));
            write_test_image(&p, 300 + 37 * (i % 5), 200 + 11 * (i % 3));
            p
        })
        .collect()
}

#[test]
fn many_workers_give_the_sequential_results_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let mut paths = frames(dir.path(), 12);
    paths.insert(3, dir.path().join("missing.jpg"));
    std::fs::write(
        dir.path().join("broken.jpg"),
        b"\xff\xd8\xff\xe0 not really",
    )
    .unwrap();
    paths.insert(8, dir.path().join("broken.jpg"));
    let mut engine = Engine::new(tiny_cfg("tiny")).unwrap();
    let sequential: Vec<_> = paths.iter().map(|p| engine.analyze(p)).collect();
    for workers in [1, 3] {
        for depth in [1, 2, 5] {
            let options = PipelineOptions {
                workers,
                depth,
                keep_frames: workers == 3,
            };
            let mut got = Vec::new();
            engine
                .analyze_all(paths.clone(), options, |job, r| {
                    got.push((job, r));
                    ControlFlow::Continue(())
                })
                .unwrap();
            assert_eq!(got.len(), paths.len(), "{workers} workers, depth {depth}");
            for ((job, r), (want_path, want)) in got.iter().zip(paths.iter().zip(&sequential)) {
                assert_eq!(job, want_path);
                match (r, want) {
                    (Ok(a), Ok(w)) => {
                        assert_eq!(a.analysis.file, w.file);
                        assert_eq!(a.analysis.patches, w.patches, "{}", job.display());
                        if options.keep_frames {
                            assert_eq!(a.frame.full_width, w.width);
                            assert!(!a.frame.rgb.is_empty());
                        }
                    }
                    (Err(e), Err(w)) => assert_eq!(e.to_string(), w.to_string()),
                    (r, w) => panic!("{}: pipeline {r:?}, sequential {w:?}", job.display()),
                }
            }
        }
    }
}

/// A frame held in memory that counts how often it was loaded.
struct Counted {
    name: PathBuf,
    bytes: Arc<Vec<u8>>,
    loads: Arc<AtomicUsize>,
}

impl FrameJob for Counted {
    fn load<'a>(&'a self, _scratch: &'a mut Vec<u8>) -> Result<Loaded<'a>, FrameLoadError> {
        self.loads.fetch_add(1, Ordering::SeqCst);
        if self.bytes.is_empty() {
            return Err(FrameLoadError::new(format!(
                "frame {}: the camera sent nothing",
                self.name.display()
            )));
        }
        Ok(Loaded {
            name: &self.name,
            input: FrameInput::Bytes(&self.bytes),
        })
    }
}

#[test]
fn frames_taken_are_bounded_by_the_depth_and_load_faults_stay_with_their_frame() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = Arc::new(std::fs::read(&frames(dir.path(), 1)[0]).unwrap());
    let loads = Arc::new(AtomicUsize::new(0));
    let jobs: Vec<Counted> = (0..20)
        .map(|i| Counted {
            name: PathBuf::from(format!("mem{i}")),
            bytes: if i == 5 {
                Arc::new(Vec::new())
            } else {
                bytes.clone()
            },
            loads: loads.clone(),
        })
        .collect();
    let mut engine = Engine::new(tiny_cfg("tiny")).unwrap();
    let options = PipelineOptions {
        workers: 3,
        depth: 4,
        keep_frames: false,
    };
    let mut pipeline = Pipeline::start(&engine, jobs, options).unwrap();
    let mut taken = 0;
    while taken < 8 {
        // Let the workers run as far ahead as they may.
        std::thread::sleep(std::time::Duration::from_millis(100));
        let started = loads.load(Ordering::SeqCst);
        assert!(
            started <= taken + options.depth,
            "{started} frames loaded with {taken} taken and depth {}",
            options.depth
        );
        let (job, r) = pipeline.next(&mut engine).expect("a frame");
        assert_eq!(job.name, PathBuf::from(format!("mem{taken}")));
        if taken == 5 {
            let Err(FrameFault::Load(m)) = r else {
                panic!("frame 5: {r:?}")
            };
            assert_eq!(m.to_string(), "frame mem5: the camera sent nothing");
        } else {
            assert!(r.is_ok(), "frame {taken}: {r:?}");
        }
        taken += 1;
    }
    // Dropping the pipeline mid-way ends its workers; frames never taken are never loaded.
    drop(pipeline);
    let after = loads.load(Ordering::SeqCst);
    assert!(after <= taken + options.depth, "{after} loads");
    assert!(after < 20);
}

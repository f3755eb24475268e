//! `rgs plugin test PLUGIN --cases CASES.yaml`: fixtures (frame analyses, alpha,
//! settings) and the decisions expected of a plugin.
//!
//! ```yaml
//! plugin: patch-threshold          # optional: the metadata name it must have
//! settings: {ratio: paper}         # default settings of every case
//! assets: {weights: weights.rgsw}  # name -> file, relative to the cases file
//! classes: [no_deploy, coral, deploy]
//! level: patch
//! cases:
//!   - name: alpha boundary holds
//!     alpha: 0.4
//!     cameras:
//!       # `patches`: one letter per patch, row-major: N no_deploy, C coral, D deploy
//!       # (p = 0.8 for that class, 0.1 for the others); or `probs`: the flat list.
//!       - {id: port-0, side: port, rows: 4, cols: 7, patches: "DDDDDDDDCCCCCNNNNNNNNNNNNNNN"}
//!     expect: {deploy: false, score: 0.4, coverage: 0.1786}
//! ```

use crate::{Camera, FrameAnalysis, Level, Plugin, PluginConfig, PolicyHost};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Tolerance on scores and coverage.
pub const TOLERANCE: f32 = 1e-3;

/// `cfg` with limits roomy enough for an interpreter (componentize-py's CPython starts
/// afresh for every call): 10 s, 256 MiB (the host's largest memory) and 50e9 fuel per
/// call. What `rgs plugin test` runs under without a profile, and what `rgs validate`
/// measures a plugin's own cases under.
pub fn roomy(mut cfg: PluginConfig) -> PluginConfig {
    cfg.time_per_call = Duration::from_secs(10);
    cfg.memory_limit_bytes = 256 << 20;
    cfg.fuel_per_call = 50_000_000_000;
    cfg
}

/// Errors reading or running a cases file.
#[derive(Debug, thiserror::Error)]
pub enum CasesError {
    #[error("cases file {path}: {message}")]
    Read { path: PathBuf, message: String },
    #[error("cases file {path}: case `{case}`: {message}")]
    Case {
        path: PathBuf,
        case: String,
        message: String,
    },
    /// The file names another plugin (its `plugin:`).
    #[error("cases file {path}: written for plugin `{want}`, but this is `{got}`")]
    OtherPlugin {
        path: PathBuf,
        want: String,
        got: String,
    },
    #[error(transparent)]
    Load(#[from] crate::LoadError),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileYaml {
    plugin: Option<String>,
    #[serde(default)]
    settings: Option<serde_json::Value>,
    #[serde(default)]
    assets: BTreeMap<String, String>,
    classes: Vec<String>,
    level: String,
    cases: Vec<CaseYaml>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseYaml {
    name: String,
    #[serde(default)]
    alpha: Option<f32>,
    #[serde(default)]
    settings: Option<serde_json::Value>,
    #[serde(default)]
    frame_index: u64,
    cameras: Vec<CameraYaml>,
    expect: Expect,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraYaml {
    id: String,
    side: String,
    rows: u32,
    cols: u32,
    #[serde(default)]
    patches: Option<String>,
    #[serde(default)]
    probs: Option<Vec<f32>>,
}

/// What a case expects.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expect {
    pub deploy: bool,
    #[serde(default)]
    pub score: Option<f32>,
    #[serde(default)]
    pub coverage: Option<f32>,
    /// side -> deploy
    #[serde(default)]
    pub sides: Option<BTreeMap<String, bool>>,
    #[serde(default)]
    pub fail_safe: bool,
}

/// One case, ready to run.
#[derive(Debug, Clone)]
pub struct Case {
    pub name: String,
    pub settings: serde_json::Value,
    pub analysis: FrameAnalysis,
    pub expect: Expect,
}

/// A parsed cases file.
#[derive(Debug, Clone)]
pub struct CasesFile {
    pub path: PathBuf,
    pub plugin: Option<String>,
    pub assets: Vec<(String, Vec<u8>)>,
    pub cases: Vec<Case>,
}

fn parse_level(s: &str) -> Option<Level> {
    match s {
        "patch" => Some(Level::Patch),
        "image" => Some(Level::Image),
        _ => None,
    }
}

/// A patch letter of a case that names no class of its file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
enum LetterError {
    /// The letter's class is not among the file's classes.
    #[error("letter for `{0}` used, but the classes lack `{0}`")]
    MissingClass(&'static str),
    /// Not one of N, C and D.
    #[error("unknown patch letter `{0}` (use N, C or D)")]
    Unknown(char),
}

fn letters_to_probs(classes: &[String], patches: &str) -> Result<Vec<f32>, LetterError> {
    let find = |name: &'static str| {
        classes
            .iter()
            .position(|c| c == name)
            .ok_or(LetterError::MissingClass(name))
    };
    let mut out = Vec::new();
    for ch in patches.chars().filter(|c| !c.is_whitespace()) {
        let k = match ch {
            'N' => find("no_deploy")?,
            'C' => find("coral")?,
            'D' => find("deploy")?,
            other => return Err(LetterError::Unknown(other)),
        };
        let mut p = vec![0.1f32; classes.len()];
        let rest = if classes.len() > 1 {
            0.2 / (classes.len() - 1) as f32
        } else {
            0.0
        };
        p.iter_mut().for_each(|x| *x = rest);
        p[k] = 0.8;
        out.extend(p);
    }
    Ok(out)
}

impl CasesFile {
    /// Reads and checks a cases file; asset paths are relative to it.
    pub fn load(path: &Path) -> Result<CasesFile, CasesError> {
        let err = |message: String| CasesError::Read {
            path: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let file: FileYaml = serde_saphyr::from_str(&text).map_err(|e| err(e.to_string()))?;
        let level = parse_level(&file.level)
            .ok_or_else(|| err(format!("level `{}` is not `patch` or `image`", file.level)))?;
        let base = path.parent().unwrap_or(Path::new("."));
        let mut assets = Vec::new();
        for (name, rel) in &file.assets {
            let p = base.join(rel);
            let bytes = std::fs::read(&p)
                .map_err(|e| err(format!("asset `{name}` at {}: {e}", p.display())))?;
            assets.push((name.clone(), bytes));
        }
        let default_settings = file
            .settings
            .clone()
            .unwrap_or(serde_json::Value::Object(Default::default()));
        let mut cases = Vec::new();
        for c in file.cases {
            let cerr = |message: String| CasesError::Case {
                path: path.to_path_buf(),
                case: c.name.clone(),
                message,
            };
            let mut cameras = Vec::new();
            for cam in &c.cameras {
                let probs = match (&cam.patches, &cam.probs) {
                    (Some(l), None) => {
                        letters_to_probs(&file.classes, l).map_err(|e| cerr(e.to_string()))?
                    }
                    (None, Some(p)) => p.clone(),
                    _ => {
                        return Err(cerr(format!(
                            "camera `{}`: give exactly one of `patches` and `probs`",
                            cam.id
                        )));
                    }
                };
                let want = (cam.rows * cam.cols) as usize * file.classes.len();
                if probs.len() != want {
                    return Err(cerr(format!(
                        "camera `{}`: {} values for {}x{} patches of {} classes (expected {want})",
                        cam.id,
                        probs.len(),
                        cam.rows,
                        cam.cols,
                        file.classes.len()
                    )));
                }
                cameras.push(Camera {
                    id: cam.id.clone(),
                    side: cam.side.clone(),
                    rows: cam.rows,
                    cols: cam.cols,
                    probs,
                });
            }
            cases.push(Case {
                name: c.name.clone(),
                settings: c
                    .settings
                    .clone()
                    .unwrap_or_else(|| default_settings.clone()),
                analysis: FrameAnalysis {
                    frame_index: c.frame_index,
                    timestamp_ns: None,
                    level,
                    classes: file.classes.clone(),
                    alpha: c.alpha,
                    cameras,
                },
                expect: c.expect,
            });
        }
        Ok(CasesFile {
            path: path.to_path_buf(),
            plugin: file.plugin,
            assets,
            cases,
        })
    }
}

/// The result of one case.
#[derive(Debug, Clone)]
pub struct CaseResult {
    pub name: String,
    pub passed: bool,
    pub got: String,
    pub expected: String,
    /// What differed (empty when passed).
    pub mismatch: String,
    /// Wall-clock time of the call ([`crate::Outcome::latency`]).
    pub latency: Duration,
    /// The largest memory the call asked for ([`crate::Outcome::peak_memory_bytes`]).
    pub peak_memory_bytes: usize,
}

/// All results of a cases file.
#[derive(Debug, Clone)]
pub struct CasesReport {
    pub plugin: String,
    pub results: Vec<CaseResult>,
}

impl CasesReport {
    /// Whether every case passed.
    pub fn all_passed(&self) -> bool {
        self.results.iter().all(|r| r.passed)
    }

    /// The first case whose call asked for the most memory, and that many bytes.
    pub fn peak_memory(&self) -> Option<(&str, usize)> {
        self.first_max(|r| r.peak_memory_bytes)
    }

    /// The slowest case, and its call's time.
    pub fn slowest(&self) -> Option<(&str, Duration)> {
        self.first_max(|r| r.latency)
    }

    fn first_max<T: Ord + Copy>(&self, of: impl Fn(&CaseResult) -> T) -> Option<(&str, T)> {
        self.results
            .iter()
            .fold(None, |best: Option<&CaseResult>, r| match best {
                Some(b) if of(b) >= of(r) => Some(b),
                _ => Some(r),
            })
            .map(|r| (r.name.as_str(), of(r)))
    }

    /// One line: the peak memory and the slowest call, each with its case (empty without
    /// cases).
    pub fn usage(&self) -> String {
        match (self.peak_memory(), self.slowest()) {
            (Some((m_case, m)), Some((t_case, t))) => format!(
                "peak memory {} ({m_case}), slowest call {:.1} ms ({t_case})",
                mib(m),
                t.as_secs_f64() * 1e3
            ),
            _ => String::new(),
        }
    }

    /// A plain-text table of the results.
    pub fn table(&self) -> String {
        let w = self
            .results
            .iter()
            .map(|r| r.name.len())
            .max()
            .unwrap_or(4)
            .max(4);
        let mut s = format!(
            "plugin {}: {} of {} cases passed\n{:<w$}  {:<4}  {:<40}  {}\n",
            self.plugin,
            self.results.iter().filter(|r| r.passed).count(),
            self.results.len(),
            "case",
            "ok",
            "got",
            "expected / mismatch"
        );
        for r in &self.results {
            s.push_str(&format!(
                "{:<w$}  {:<4}  {:<40}  {}\n",
                r.name,
                if r.passed { "ok" } else { "FAIL" },
                r.got,
                if r.passed {
                    r.expected.clone()
                } else {
                    format!("{} / {}", r.expected, r.mismatch)
                }
            ));
        }
        s
    }
}

/// `bytes` in MiB with one decimal (`24.1 MiB`).
pub fn mib(bytes: usize) -> String {
    format!("{:.1} MiB", bytes as f64 / f64::from(1u32 << 20))
}

fn describe(e: &Expect) -> String {
    let mut s = format!("deploy={}", e.deploy);
    if let Some(x) = e.score {
        s.push_str(&format!(" score={x:.3}"));
    }
    if let Some(x) = e.coverage {
        s.push_str(&format!(" cov={x:.3}"));
    }
    if let Some(sides) = &e.sides {
        for (k, v) in sides {
            s.push_str(&format!(" {k}={v}"));
        }
    }
    if e.fail_safe {
        s.push_str(" fail-safe");
    }
    s
}

/// Runs every case against the plugin at `wasm_path` (the file's own sha256 is
/// used as the pin: the cases test the plugin, not a profile).
pub fn run(
    host: &PolicyHost,
    wasm_path: &Path,
    file: &CasesFile,
    base: &PluginConfig,
) -> Result<CasesReport, CasesError> {
    let bytes = std::fs::read(wasm_path).map_err(|source| crate::LoadError::Read {
        path: wasm_path.to_path_buf(),
        source,
    })?;
    let sha = crate::sha256_hex(&bytes);
    let mut loaded: Vec<(serde_json::Value, Plugin)> = Vec::new();
    let mut results = Vec::new();
    let mut plugin_name = String::new();
    for case in &file.cases {
        let idx = match loaded.iter().position(|(s, _)| *s == case.settings) {
            Some(i) => i,
            None => {
                let mut cfg = base.clone();
                cfg.wasm_path = wasm_path.to_path_buf();
                cfg.sha256 = sha.clone();
                cfg.settings = case.settings.clone();
                cfg.assets = file.assets.clone();
                let p = host.load(&cfg)?;
                loaded.push((case.settings.clone(), p));
                loaded.len() - 1
            }
        };
        let plugin = &mut loaded[idx].1;
        plugin_name = plugin.metadata().name.clone();
        if let Some(want) = file.plugin.as_ref().filter(|w| **w != plugin_name) {
            return Err(CasesError::OtherPlugin {
                path: file.path.clone(),
                want: want.clone(),
                got: plugin_name,
            });
        }
        let out = plugin.decide(&case.analysis);
        let d = &out.decision;
        let mut mismatch = Vec::new();
        if d.deploy != case.expect.deploy {
            mismatch.push(format!("deploy {}", d.deploy));
        }
        if out.fail_safe != case.expect.fail_safe {
            mismatch.push(match &out.cause {
                Some(c) => format!("fail-safe: {c}"),
                None => "not fail-safe".to_string(),
            });
        }
        if case
            .expect
            .score
            .is_some_and(|s| (d.score - s).abs() > TOLERANCE)
        {
            mismatch.push(format!("score {:.4}", d.score));
        }
        if let Some(c) = case.expect.coverage {
            match d.coverage {
                Some(g) if (g - c).abs() <= TOLERANCE => {}
                other => mismatch.push(format!("coverage {other:?}")),
            }
        }
        if let Some(sides) = &case.expect.sides {
            let got: BTreeMap<String, bool> =
                d.sides.iter().map(|s| (s.side.clone(), s.deploy)).collect();
            if got != *sides {
                mismatch.push(format!("sides {got:?}"));
            }
        }
        let mut got = format!("deploy={} score={:.3}", d.deploy, d.score);
        if let Some(c) = d.coverage {
            got.push_str(&format!(" cov={c:.3}"));
        }
        for s in &d.sides {
            got.push_str(&format!(" {}={}", s.side, s.deploy));
        }
        if out.fail_safe {
            got.push_str(" fail-safe");
        }
        results.push(CaseResult {
            name: case.name.clone(),
            passed: mismatch.is_empty(),
            got,
            expected: describe(&case.expect),
            mismatch: mismatch.join("; "),
            latency: out.latency,
            peak_memory_bytes: out.peak_memory_bytes,
        });
    }
    Ok(CasesReport {
        plugin: plugin_name,
        results,
    })
}

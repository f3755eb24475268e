//! The TensorRT engine cache key: the TensorRT version (`getInferLibVersion` in libnvinfer)
//! and the directory a model's engines go to.
//!
//! The engine cache of ONNX Runtime's TensorRT provider is only valid for the model, the
//! TensorRT version and the GPU it was built for (ONNX Runtime's documentation: clean the
//! cache when any of them changes). A profile's `engine_cache_dir` is therefore never handed
//! to ONNX Runtime as it is: the engines of a model go to
//! `<engine_cache_dir>/<model sha256>/tensorrt-<major.minor.patch>/`, so a re-pinned model or
//! an upgraded TensorRT builds a new engine instead of loading a stale one. When libnvinfer
//! cannot be opened or does not say its version, the key falls back to the ONNX Runtime
//! release (`onnxruntime-<version>`): every GPU build of ONNX Runtime is linked against one
//! TensorRT major, so that key still changes with an ONNX Runtime upgrade, but not with a
//! TensorRT update under the same ONNX Runtime (the [`TensorRtVersion::note`] says so).
// Reading libnvinfer's version is a C call with no safe wrapper; it is a read-only call with
// the lifetimes spelled out at the call.
#![allow(unsafe_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The TensorRT version the engine cache is keyed by.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
#[serde(tag = "source", rename_all = "snake_case")]
pub enum TensorRtVersion {
    /// Read from libnvinfer's `getInferLibVersion()`.
    Library {
        /// `major.minor.patch`.
        version: String,
        /// The library name that was opened (`libnvinfer.so.10`).
        library: String,
    },
    /// libnvinfer could not be opened or read: the ONNX Runtime release stands in.
    Unknown {
        /// The ONNX Runtime release (`1.31.1`), or `unknown`.
        onnxruntime: String,
        /// Why TensorRT's own version is not known.
        why: String,
    },
}

impl TensorRtVersion {
    /// The cache directory's version segment: `tensorrt-10.3.0` or `onnxruntime-1.31.1`.
    pub fn segment(&self) -> String {
        let raw = match self {
            Self::Library { version, .. } => format!("tensorrt-{version}"),
            Self::Unknown { onnxruntime, .. } => format!("onnxruntime-{onnxruntime}"),
        };
        // One path component, whatever a library reports.
        raw.chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') {
                    c
                } else {
                    '_'
                }
            })
            .collect()
    }

    /// What a person should know about the key (`None` when TensorRT said its version).
    pub fn note(&self) -> Option<String> {
        match self {
            Self::Library { .. } => None,
            Self::Unknown { onnxruntime, why } => Some(format!(
                "TensorRT version unknown ({why}); the engine cache is keyed by ONNX Runtime {onnxruntime} instead, which does not change when TensorRT is updated under the same ONNX Runtime: clear the cache after such an update"
            )),
        }
    }
}

/// libnvinfer's sonames, newest first (TensorRT 10 on JetPack 6.1+, 8.6 on JetPack 6.0).
const NVINFER: [&str; 3] = ["libnvinfer.so.10", "libnvinfer.so.8", "libnvinfer.so"];

/// `getInferLibVersion()`'s number as `major.minor.patch`: TensorRT 10 and later encode
/// `major * 10000 + minor * 100 + patch`, TensorRT 8 and earlier `major * 1000 + minor * 100 +
/// patch` (NvInferVersion.h of each release).
pub fn decode_trt_version(v: i32) -> String {
    let v = v.max(0);
    if v >= 100_000 {
        format!("{}.{}.{}", v / 10_000, (v / 100) % 100, v % 100)
    } else {
        format!("{}.{}.{}", v / 1000, (v / 100) % 10, v % 100)
    }
}

/// The TensorRT version of this machine, read once per process. `onnxruntime` is the
/// loaded ONNX Runtime's release, used when TensorRT cannot say.
pub fn tensorrt_version(onnxruntime: &str) -> TensorRtVersion {
    static READ: OnceLock<Result<(String, &'static str), NvinferError>> = OnceLock::new();
    match READ.get_or_init(read_trt_version) {
        Ok((version, library)) => TensorRtVersion::Library {
            version: version.clone(),
            library: library.to_string(),
        },
        Err(why) => TensorRtVersion::Unknown {
            onnxruntime: onnxruntime.to_string(),
            why: why.to_string(),
        },
    }
}

/// Why one of libnvinfer's sonames gave no version.
#[derive(Debug, thiserror::Error)]
enum NvinferTry {
    /// The library could not be opened.
    #[error("{library}: {error}")]
    Open {
        library: &'static str,
        error: libloading::Error,
    },
    /// It opened, but has no `getInferLibVersion`.
    #[error("{library}: no getInferLibVersion ({error})")]
    NoVersion {
        library: &'static str,
        error: libloading::Error,
    },
}

/// No libnvinfer said its version: why, soname by soname.
#[derive(Debug, thiserror::Error)]
#[error("libnvinfer not loadable: {}", .tried.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
struct NvinferError {
    tried: Vec<NvinferTry>,
}

fn read_trt_version() -> Result<(String, &'static str), NvinferError> {
    let mut tried = Vec::new();
    for library in NVINFER {
        // SAFETY: opening libnvinfer runs its initialisers, as ONNX Runtime's TensorRT
        // provider does when it loads it; the handle is kept for the process's life (the
        // provider would load it again anyway), so no symbol outlives its library.
        let lib = match unsafe { libloading::Library::new(library) } {
            Ok(l) => l,
            Err(error) => {
                tried.push(NvinferTry::Open { library, error });
                continue;
            }
        };
        // SAFETY: `getInferLibVersion` is `int32_t getInferLibVersion() noexcept` in every
        // TensorRT release (NvInferRuntime.h): no arguments, no state.
        let version = unsafe {
            match lib.get::<unsafe extern "C" fn() -> i32>(b"getInferLibVersion\0") {
                Ok(f) => f(),
                Err(error) => {
                    tried.push(NvinferTry::NoVersion { library, error });
                    continue;
                }
            }
        };
        std::mem::forget(lib);
        return Ok((decode_trt_version(version), library));
    }
    Err(NvinferError { tried })
}

/// The engine cache directory handed to ONNX Runtime for one model:
/// `<root>/<model sha256>/<version segment>/`.
pub fn engine_cache_dir(root: &Path, model_sha256: &str, version: &TensorRtVersion) -> PathBuf {
    let sha: String = model_sha256
        .chars()
        .filter(char::is_ascii_hexdigit)
        .map(|c| c.to_ascii_lowercase())
        .collect();
    let sha = if sha.is_empty() {
        "unpinned".to_string()
    } else {
        sha
    };
    root.join(sha).join(version.segment())
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHA: &str = "057eb1b1d46f49fc381a0f4a2a6d1dc0f50b9521c3b15da078cc056abdd53e5b";

    fn lib(v: &str) -> TensorRtVersion {
        TensorRtVersion::Library {
            version: v.into(),
            library: "libnvinfer.so.10".into(),
        }
    }

    #[test]
    fn the_key_is_the_model_sha256_then_the_tensorrt_version() {
        let root = Path::new("/var/cache/rgs/tensorrt");
        assert_eq!(
            engine_cache_dir(root, SHA, &lib("10.3.0")),
            root.join(SHA).join("tensorrt-10.3.0")
        );
        // another model, or another TensorRT, is another directory
        let other_sha = SHA.replace('0', "1");
        assert_ne!(
            engine_cache_dir(root, &other_sha, &lib("10.3.0")),
            engine_cache_dir(root, SHA, &lib("10.3.0"))
        );
        assert_ne!(
            engine_cache_dir(root, SHA, &lib("8.6.2")),
            engine_cache_dir(root, SHA, &lib("10.3.0"))
        );
        // an upper-case pin is the same model
        assert_eq!(
            engine_cache_dir(root, &SHA.to_uppercase(), &lib("10.3.0")),
            engine_cache_dir(root, SHA, &lib("10.3.0"))
        );
    }

    #[test]
    fn an_unknown_tensorrt_is_keyed_by_onnxruntime_with_a_note() {
        let v = TensorRtVersion::Unknown {
            onnxruntime: "1.31.1".into(),
            why: "libnvinfer not loadable".into(),
        };
        assert_eq!(
            engine_cache_dir(Path::new("c"), SHA, &v),
            Path::new("c").join(SHA).join("onnxruntime-1.31.1")
        );
        assert!(v.note().is_some_and(|n| n.contains("clear the cache")));
        assert!(lib("10.3.0").note().is_none());
    }

    #[test]
    fn a_reported_version_stays_one_path_component() {
        let v = lib("../../etc");
        let seg = v.segment();
        assert!(!seg.contains('/'), "{seg}");
        let dir = engine_cache_dir(Path::new("root"), "../../x", &v);
        assert_eq!(dir.components().count(), 3, "{}", dir.display());
        assert!(dir.starts_with("root"));
    }

    #[test]
    fn tensorrt_version_numbers_decode_per_release_scheme() {
        assert_eq!(decode_trt_version(100_300), "10.3.0"); // JetPack 6.1/6.2
        assert_eq!(decode_trt_version(100_702), "10.7.2");
        assert_eq!(decode_trt_version(8602), "8.6.2"); // JetPack 6.0
        assert_eq!(decode_trt_version(8_501), "8.5.1");
    }

    #[test]
    fn without_libnvinfer_the_version_is_unknown_and_says_why() {
        // This machine's ONNX Runtime is the CPU-only build and has no TensorRT; where a
        // libnvinfer is installed the version must parse as three numbers instead.
        match tensorrt_version("1.31.1") {
            TensorRtVersion::Unknown { onnxruntime, why } => {
                assert_eq!(onnxruntime, "1.31.1");
                assert!(why.contains("libnvinfer"), "{why}");
            }
            TensorRtVersion::Library { version, .. } => {
                assert_eq!(version.split('.').count(), 3, "{version}");
                assert!(version.split('.').all(|p| p.parse::<u32>().is_ok()));
            }
        }
    }
}

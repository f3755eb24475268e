//! What the loaded ONNX Runtime offers (`GetAvailableProviders`), by ONNX Runtime's names of
//! the execution providers. The TensorRT engine cache key is [`crate::engine_cache`].
// The C call below (ONNX Runtime's provider list) has no safe wrapper in `ort`; it is a
// read-only call with the lifetimes spelled out at the call.
#![allow(unsafe_code)]

use crate::config::ProviderKind;
use crate::error::InferError;
use std::ffi::{CStr, c_char, c_int};
use std::path::Path;

/// The execution providers the loaded ONNX Runtime build offers, by ONNX Runtime's names
/// (`TensorrtExecutionProvider`, `CUDAExecutionProvider`, `CPUExecutionProvider`, ...), in
/// its order of priority. Loads the library first (as [`crate::runtime::environment`]).
pub fn offered(dylib: Option<&Path>) -> Result<Vec<String>, InferError> {
    crate::runtime::environment(dylib)?;
    let api = ort::api();
    let mut list: *mut *mut c_char = std::ptr::null_mut();
    let mut n: c_int = 0;
    // SAFETY: `GetAvailableProviders` writes an array of `n` NUL-terminated strings it owns
    // into `list`; it is read below and handed back to `ReleaseAvailableProviders` once.
    let status = unsafe { (api.GetAvailableProviders)(&mut list, &mut n) };
    status_ok(api, status.0)?;
    if list.is_null() {
        return Ok(Vec::new());
    }
    let mut names = Vec::with_capacity(n.max(0) as usize);
    for i in 0..n.max(0) as usize {
        // SAFETY: `i < n`, and each entry is a valid C string until the release below.
        let name = unsafe { CStr::from_ptr(*list.add(i)) };
        names.push(name.to_string_lossy().into_owned());
    }
    // SAFETY: `list` and `n` are exactly what `GetAvailableProviders` returned; not used after.
    let status = unsafe { (api.ReleaseAvailableProviders)(list, n) };
    status_ok(api, status.0)?;
    Ok(names)
}

fn status_ok(api: &ort::sys::OrtApi, status: *mut ort::sys::OrtStatus) -> Result<(), InferError> {
    if status.is_null() {
        return Ok(());
    }
    // SAFETY: a non-null status is an `OrtStatus` ONNX Runtime allocated for this call; its
    // message is copied before the status is released, once.
    let message = unsafe {
        let m = CStr::from_ptr((api.GetErrorMessage)(status))
            .to_string_lossy()
            .into_owned();
        (api.ReleaseStatus)(status);
        m
    };
    Err(InferError::Environment(format!(
        "listing the execution providers: {message}"
    )))
}

/// ONNX Runtime's name for a provider kind (as [`offered`] lists them).
pub fn ort_name(kind: ProviderKind) -> &'static str {
    match kind {
        ProviderKind::TensorRt => "TensorrtExecutionProvider",
        ProviderKind::Cuda => "CUDAExecutionProvider",
        ProviderKind::Cpu => "CPUExecutionProvider",
    }
}

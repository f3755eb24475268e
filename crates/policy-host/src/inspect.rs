//! `rgs plugin inspect`: what a component file is, without running it.

use crate::sha256_hex;
use std::path::Path;

/// Static facts about a component file.
#[derive(Debug, Clone, PartialEq)]
pub struct Inspection {
    pub size_bytes: usize,
    pub sha256: String,
    /// Import names of the component (a policy plugin has none).
    pub imports: Vec<String>,
    /// Export names (e.g. `rgs:policy/policy@1.0.0`).
    pub exports: Vec<String>,
}

/// Reads a component's size, sha256, imports and exports.
pub fn inspect_file(path: &Path) -> Result<Inspection, crate::LoadError> {
    let bytes = std::fs::read(path).map_err(|source| crate::LoadError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |detail: String| crate::LoadError::NotAComponent {
        path: path.to_path_buf(),
        detail,
    };
    if !wasmparser::Parser::is_component(&bytes) {
        return Err(bad("not a WebAssembly component".to_string()));
    }
    let (mut imports, mut exports) = (Vec::new(), Vec::new());
    let mut depth = 0usize;
    for payload in wasmparser::Parser::new(0).parse_all(&bytes) {
        let payload = payload.map_err(|e| bad(e.to_string()))?;
        use wasmparser::Payload::*;
        match payload {
            ModuleSection { .. } | ComponentSection { .. } => depth += 1,
            End(_) => depth = depth.saturating_sub(1),
            ComponentImportSection(r) if depth == 0 => {
                for i in r {
                    imports.push(i.map_err(|e| bad(e.to_string()))?.name.name.to_string());
                }
            }
            ComponentExportSection(r) if depth == 0 => {
                for e in r {
                    exports.push(e.map_err(|e| bad(e.to_string()))?.name.name.to_string());
                }
            }
            _ => {}
        }
    }
    Ok(Inspection {
        size_bytes: bytes.len(),
        sha256: sha256_hex(&bytes),
        imports,
        exports,
    })
}

//! The glibc floor of an ELF binary: the newest `GLIBC_x.y[.z]` symbol version any of its
//! dynamic symbols needs, read from `readelf --dyn-syms --wide` (binutils' `readelf` reads
//! the ELF of every architecture, so the aarch64 binary is checked on this x86_64 machine).
//!
//! Shared by `cargo xtask dist` (which fails a build above the floor) and the `rgs` package's
//! tests (`tests/aarch64.rs`, included with `#[path]`), so both apply the same rule.
#![allow(dead_code)]

use std::fmt;
use std::path::Path;
use std::process::Command;

/// The floor of JetPack 6 (Ubuntu 22.04): glibc 2.35.
pub const JETPACK6_FLOOR: GlibcVersion = GlibcVersion([2, 35, 0]);

/// A glibc symbol version (`GLIBC_2.17`, `GLIBC_2.3.4`), compared part by part.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct GlibcVersion(pub [u32; 3]);

impl GlibcVersion {
    /// Parses the part after `GLIBC_` (`2.17`, `2.3.4`); `None` for anything else
    /// (`GLIBC_PRIVATE`).
    pub fn parse(s: &str) -> Option<Self> {
        let mut parts = [0u32; 3];
        let mut n = 0;
        for p in s.split('.') {
            if n == 3 {
                return None;
            }
            parts[n] = p.parse().ok()?;
            n += 1;
        }
        (n >= 2).then_some(Self(parts))
    }
}

impl fmt::Display for GlibcVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [a, b, c] = self.0;
        if c == 0 {
            write!(f, "{a}.{b}")
        } else {
            write!(f, "{a}.{b}.{c}")
        }
    }
}

/// One dynamic symbol with the glibc version it needs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SymbolNeed {
    pub symbol: String,
    pub version: GlibcVersion,
}

/// Every `name@GLIBC_x.y` (or `@@`) of `readelf --dyn-syms --wide` output.
pub fn parse_readelf(text: &str) -> Vec<SymbolNeed> {
    let mut needs = Vec::new();
    for line in text.lines() {
        for token in line.split_whitespace() {
            // `name@GLIBC_2.17` (a need) or `name@@GLIBC_2.17` (a definition's default)
            let Some((name, ver)) = token.split_once("@GLIBC_") else {
                continue;
            };
            if let Some(version) = GlibcVersion::parse(ver) {
                needs.push(SymbolNeed {
                    symbol: name.trim_end_matches('@').to_string(),
                    version,
                });
            }
        }
    }
    needs
}

/// The symbols of `binary` that need glibc, via `readelf --dyn-syms --wide`.
pub fn symbol_needs(binary: &Path) -> std::io::Result<Vec<SymbolNeed>> {
    let out = Command::new("readelf")
        .args(["--dyn-syms", "--wide"])
        .arg(binary)
        .output()
        .map_err(|e| {
            std::io::Error::new(
                e.kind(),
                format!(
                    "could not run readelf (binutils) on {}: {e}",
                    binary.display()
                ),
            )
        })?;
    if !out.status.success() {
        return Err(std::io::Error::other(format!(
            "readelf --dyn-syms {} failed: {}",
            binary.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    Ok(parse_readelf(&String::from_utf8_lossy(&out.stdout)))
}

/// What [`check_floor`] found: the newest version needed and the symbols above the floor.
#[derive(Debug, Clone)]
pub struct FloorReport {
    pub newest: Option<SymbolNeed>,
    pub above: Vec<SymbolNeed>,
}

impl FloorReport {
    /// One line: the newest need and, when over the floor, each symbol that is.
    pub fn describe(&self, binary: &Path, floor: GlibcVersion) -> String {
        let newest = match &self.newest {
            Some(n) => format!(
                "newest glibc symbol version GLIBC_{} ({})",
                n.version, n.symbol
            ),
            None => "no glibc symbol versions".to_string(),
        };
        if self.above.is_empty() {
            format!("{}: {newest}, within the floor {floor}", binary.display())
        } else {
            let list: Vec<String> = self
                .above
                .iter()
                .map(|s| format!("{}@GLIBC_{}", s.symbol, s.version))
                .collect();
            format!(
                "{}: {} dynamic symbol(s) need glibc above {floor}: {}",
                binary.display(),
                self.above.len(),
                list.join(", ")
            )
        }
    }
}

/// The binary's needs against `floor`.
pub fn check_floor(binary: &Path, floor: GlibcVersion) -> std::io::Result<FloorReport> {
    let needs = symbol_needs(binary)?;
    let newest = needs.iter().max_by_key(|n| n.version).cloned();
    let mut above: Vec<SymbolNeed> = needs.into_iter().filter(|n| n.version > floor).collect();
    above.sort_by(|a, b| b.version.cmp(&a.version).then(a.symbol.cmp(&b.symbol)));
    above.dedup();
    Ok(FloorReport { newest, above })
}

//! The weights asset format (`RGSW` version 1), documented in README.md.

use std::collections::BTreeMap;

/// A named float tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    pub dims: Vec<usize>,
    pub data: Vec<f32>,
}

/// Magic bytes at the start of a weights asset.
pub const MAGIC: &[u8; 4] = b"RGSW";
/// Format version this plugin reads.
pub const FORMAT_VERSION: u32 = 1;

/// Why a weights asset is not a readable `RGSW` v1 file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WeightsError {
    /// The asset ends inside a field.
    #[error(
        "weights asset truncated at byte {at} while reading {what} ({wanted} bytes wanted, {left} left)"
    )]
    Truncated {
        /// Offset of the field.
        at: usize,
        /// The field.
        what: String,
        /// Its size.
        wanted: usize,
        /// Bytes left in the asset.
        left: usize,
    },
    /// The first four bytes are not [`MAGIC`].
    #[error("weights asset does not start with the magic `RGSW`")]
    BadMagic,
    /// A format version other than [`FORMAT_VERSION`].
    #[error(
        "weights asset format version {0} is not supported (this plugin reads {FORMAT_VERSION})"
    )]
    UnsupportedVersion(u32),
    /// A tensor name (by position) that is not UTF-8.
    #[error("weights asset: tensor {0} has a name that is not UTF-8")]
    NameNotUtf8(u32),
    /// A tensor whose size overflows.
    #[error("weights asset: tensor `{0}` is too large")]
    TooLarge(String),
    /// A tensor name given twice.
    #[error("weights asset: tensor `{0}` appears twice")]
    Duplicate(String),
    /// Bytes after the last tensor.
    #[error("weights asset has {extra} trailing bytes after {tensors} tensors")]
    TrailingBytes {
        /// How many.
        extra: usize,
        /// Tensors read before them.
        tensors: u32,
    },
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], WeightsError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.bytes.len());
        match end {
            Some(e) => {
                let s = &self.bytes[self.pos..e];
                self.pos = e;
                Ok(s)
            }
            None => Err(WeightsError::Truncated {
                at: self.pos,
                what: what.to_string(),
                wanted: n,
                left: self.bytes.len() - self.pos,
            }),
        }
    }
    fn u32(&mut self, what: &str) -> Result<u32, WeightsError> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u16(&mut self, what: &str) -> Result<u16, WeightsError> {
        let b = self.take(2, what)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    fn u8(&mut self, what: &str) -> Result<u8, WeightsError> {
        Ok(self.take(1, what)?[0])
    }
}

/// Parses an `RGSW` v1 asset into named tensors.
pub fn parse(bytes: &[u8]) -> Result<BTreeMap<String, Tensor>, WeightsError> {
    let mut r = Reader { bytes, pos: 0 };
    if r.take(4, "magic")? != MAGIC {
        return Err(WeightsError::BadMagic);
    }
    let version = r.u32("format version")?;
    if version != FORMAT_VERSION {
        return Err(WeightsError::UnsupportedVersion(version));
    }
    let count = r.u32("tensor count")?;
    let mut out = BTreeMap::new();
    for i in 0..count {
        let name_len = r.u16("tensor name length")? as usize;
        let name = std::str::from_utf8(r.take(name_len, "tensor name")?)
            .map_err(|_| WeightsError::NameNotUtf8(i))?
            .to_string();
        let ndim = r.u8("tensor rank")? as usize;
        let mut dims = Vec::with_capacity(ndim);
        let mut n: usize = 1;
        for _ in 0..ndim {
            let d = r.u32("tensor dimension")? as usize;
            n = n
                .checked_mul(d)
                .ok_or_else(|| WeightsError::TooLarge(name.clone()))?;
            dims.push(d);
        }
        let nbytes = n
            .checked_mul(4)
            .ok_or_else(|| WeightsError::TooLarge(name.clone()))?;
        let raw = r.take(nbytes, &format!("data of tensor `{name}`"))?;
        let data = raw
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        if out.insert(name.clone(), Tensor { dims, data }).is_some() {
            return Err(WeightsError::Duplicate(name));
        }
    }
    if r.pos != bytes.len() {
        return Err(WeightsError::TrailingBytes {
            extra: bytes.len() - r.pos,
            tensors: count,
        });
    }
    Ok(out)
}

/// Writes tensors in the `RGSW` v1 format (used by tests; the Python tool
/// `tools/convert_weights.py` writes the same bytes).
pub fn write(tensors: &BTreeMap<String, Tensor>) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(tensors.len() as u32).to_le_bytes());
    for (name, t) in tensors {
        out.extend_from_slice(&(name.len() as u16).to_le_bytes());
        out.extend_from_slice(name.as_bytes());
        out.push(t.dims.len() as u8);
        for &d in &t.dims {
            out.extend_from_slice(&(d as u32).to_le_bytes());
        }
        for &x in &t.data {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
    out
}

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

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.bytes.len());
        match end {
            Some(e) => {
                let s = &self.bytes[self.pos..e];
                self.pos = e;
                Ok(s)
            }
            None => Err(format!(
                "weights asset truncated at byte {} while reading {what} ({n} bytes wanted, {} left)",
                self.pos,
                self.bytes.len() - self.pos
            )),
        }
    }
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u16(&mut self, what: &str) -> Result<u16, String> {
        let b = self.take(2, what)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    fn u8(&mut self, what: &str) -> Result<u8, String> {
        Ok(self.take(1, what)?[0])
    }
}

/// Parses an `RGSW` v1 asset into named tensors.
pub fn parse(bytes: &[u8]) -> Result<BTreeMap<String, Tensor>, String> {
    let mut r = Reader { bytes, pos: 0 };
    if r.take(4, "magic")? != MAGIC {
        return Err("weights asset does not start with the magic `RGSW`".to_string());
    }
    let version = r.u32("format version")?;
    if version != FORMAT_VERSION {
        return Err(format!(
            "weights asset format version {version} is not supported (this plugin reads {FORMAT_VERSION})"
        ));
    }
    let count = r.u32("tensor count")?;
    let mut out = BTreeMap::new();
    for i in 0..count {
        let name_len = r.u16("tensor name length")? as usize;
        let name = std::str::from_utf8(r.take(name_len, "tensor name")?)
            .map_err(|_| format!("weights asset: tensor {i} has a name that is not UTF-8"))?
            .to_string();
        let ndim = r.u8("tensor rank")? as usize;
        let mut dims = Vec::with_capacity(ndim);
        let mut n: usize = 1;
        for _ in 0..ndim {
            let d = r.u32("tensor dimension")? as usize;
            n = n
                .checked_mul(d)
                .ok_or_else(|| format!("weights asset: tensor `{name}` is too large"))?;
            dims.push(d);
        }
        let nbytes = n
            .checked_mul(4)
            .ok_or_else(|| format!("weights asset: tensor `{name}` is too large"))?;
        let raw = r.take(nbytes, &format!("data of tensor `{name}`"))?;
        let data = raw
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        if out.insert(name.clone(), Tensor { dims, data }).is_some() {
            return Err(format!("weights asset: tensor `{name}` appears twice"));
        }
    }
    if r.pos != bytes.len() {
        return Err(format!(
            "weights asset has {} trailing bytes after {count} tensors",
            bytes.len() - r.pos
        ));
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

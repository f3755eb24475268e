//! A bag's chunks as listing reads them: the records of an uncompressed chunk walked in
//! place (every length checked against the chunk and the file), a compressed chunk's
//! decompressed by mcap's linear reader under the frame limits.

use super::{At, Lister, MESSAGE_HEAD, RECORD_HEAD, ReadAt, compressed_records};
use super::{message_header, u32_at, u64_at};
use mcap::records::op;

impl<R: ReadAt> Lister<'_, R> {
    /// The chunk whose record starts at `start`, its body at `body`, claiming to end at
    /// `end` (perhaps past the end of the file).
    pub(super) fn chunk(&mut self, start: u64, body: u64, end: u64) {
        let avail = end.min(self.len);
        // message start and end time, uncompressed size and CRC, the compression's length
        const FIXED: u64 = 8 + 8 + 8 + 4 + 4;
        let cut = |l: &mut Self, t, what: &str| {
            l.lost(
                t,
                format!(
                    "the chunk at byte {start} (claiming {} bytes): {what}",
                    end - body
                ),
            )
        };
        if body + FIXED > avail {
            return cut(self, None, "its header is cut short");
        }
        let (first, clen) = match self.read(body, FIXED) {
            Ok(h) => (u64_at(h, 0), u64::from(u32_at(h, 28))),
            Err(e) => return self.lost(None, e.to_string()),
        };
        let t = Some(first);
        if body + FIXED + clen + 8 > avail {
            return cut(self, t, "its header is cut short or damaged");
        }
        let (compression, size) = match self.read(body + FIXED, clen + 8) {
            Ok(b) => (
                String::from_utf8_lossy(&b[..clen as usize]).into_owned(),
                u64_at(b, clen as usize),
            ),
            Err(e) => return self.lost(t, e.to_string()),
        };
        let records = body + FIXED + clen + 8;
        let records_end = records.checked_add(size).filter(|e| *e <= end);
        let Some(records_end) = records_end else {
            return cut(
                self,
                t,
                &format!("its records claim {size} bytes, more than the chunk holds"),
            );
        };
        let before = self.found.len();
        match compression.as_str() {
            "" => self.uncompressed(records, records_end, start),
            "zstd" | "lz4" => self.compressed(start, end, t),
            other => return cut(self, t, &format!("unknown compression `{other}`")),
        }
        // Cut short: said once (by the record the file ends in, when that one said it).
        if end > self.len && self.found.len() == before {
            cut(
                self,
                t,
                &format!(
                    "the file ends at byte {} inside it: the bag was cut short",
                    self.len
                ),
            );
        }
    }

    /// The records of an uncompressed chunk, in `[from, to)` (cut at the end of the file).
    fn uncompressed(&mut self, from: u64, to: u64, chunk: u64) {
        let avail = to.min(self.len);
        let mut pos = from;
        while pos < avail {
            if pos + RECORD_HEAD > avail {
                let why = format!("the chunk at byte {chunk}: cut short at byte {pos}");
                return self.lost(None, why);
            }
            let (opcode, rlen) = match self.read(pos, RECORD_HEAD) {
                Ok(h) => (h[0], u64_at(h, 1)),
                Err(e) => return self.lost(None, e.to_string()),
            };
            let body = pos + RECORD_HEAD;
            match body.checked_add(rlen).filter(|e| *e <= avail) {
                Some(end) => {
                    self.record(opcode, body, end);
                    pos = end;
                }
                None => {
                    let why = if avail < to {
                        format!(
                            "the record at byte {pos} (opcode 0x{opcode:02x}) of the chunk at byte {chunk} claims {rlen} bytes, but the file ends at byte {}: the bag was cut short",
                            self.len
                        )
                    } else {
                        format!(
                            "the record at byte {pos} (opcode 0x{opcode:02x}) of the chunk at byte {chunk} claims {rlen} bytes, past the end of its chunk; the rest of the chunk is not read"
                        )
                    };
                    let t = if opcode == op::MESSAGE {
                        self.message_head(body, avail)
                    } else {
                        None
                    };
                    match t {
                        Some(t) => self.damaged(Some(t), why),
                        None => self.lost(None, why),
                    }
                    return;
                }
            }
        }
    }

    /// The records of a compressed chunk (`[start, end)`, cut at the end of the file).
    fn compressed(&mut self, start: u64, end: u64, t: Option<u64>) {
        let avail = end.min(self.len);
        let limits = self.limits;
        let file = self.file;
        // The topic's messages are handled as they come; nothing else of the chunk is kept.
        let r = compressed_records(file, start, avail, &limits, |k, opcode, data| {
            self.compressed_record(start, end - start, k, opcode, data);
            true
        });
        if let Err(e) = r {
            let why = if end > self.len {
                format!(
                    "the chunk at byte {start}: the file ends at byte {} inside it: the bag was cut short ({e})",
                    self.len
                )
            } else {
                format!("the chunk at byte {start}: {e}")
            };
            self.lost(t, why);
        }
    }

    fn compressed_record(&mut self, chunk: u64, len: u64, k: u64, opcode: u8, data: &[u8]) {
        match opcode {
            op::SCHEMA | op::CHANNEL => match mcap::parse_record(opcode, data) {
                Ok(r) => self.meta(r.into_owned()),
                Err(e) => self.lost(None, format!("the chunk at byte {chunk}: {e}")),
            },
            op::MESSAGE if data.len() as u64 >= MESSAGE_HEAD => {
                let h = message_header(data);
                let body = &data[MESSAGE_HEAD as usize..];
                let at = At::Chunk {
                    chunk,
                    len,
                    record: k,
                };
                self.message(h, body.len() as u64, at, Some(body));
            }
            op::MESSAGE => self.lost(
                None,
                format!(
                    "the chunk at byte {chunk}: a message record of {} bytes",
                    data.len()
                ),
            ),
            _ => {}
        }
    }
}

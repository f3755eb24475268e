//! Where the EXIF TIFF structure sits in a frame's first bytes (JPEG APP1, a TIFF file
//! itself, a PNG `eXIf` chunk), found by walking the container within the slice only.

/// The TIFF structure holding the EXIF fields, as far as it lies inside `prefix`.
///
/// - JPEG: the first APP1 segment that starts with `Exif\0\0`, before the scan data; a
///   segment cut off by the end of `prefix` gives its part inside `prefix`.
/// - TIFF: `prefix` itself (IFDs and values beyond it are not seen).
/// - PNG: the `eXIf` chunk, when it lies inside `prefix`.
///
/// `None` for other formats or when no EXIF lies inside `prefix`.
pub(crate) fn tiff_block(prefix: &[u8]) -> Option<&[u8]> {
    if prefix.starts_with(&[0xFF, 0xD8]) {
        jpeg_app1(prefix)
    } else if prefix.starts_with(b"II*\0") || prefix.starts_with(b"MM\0*") {
        Some(prefix)
    } else if prefix.starts_with(b"\x89PNG\r\n\x1a\n") {
        png_exif(prefix)
    } else {
        None
    }
}

const EXIF_ID: &[u8] = b"Exif\0\0";

fn jpeg_app1(b: &[u8]) -> Option<&[u8]> {
    let mut i = 2usize;
    loop {
        // Every segment starts with 0xFF (fill bytes allowed) then its marker.
        if *b.get(i)? != 0xFF {
            return None;
        }
        while *b.get(i)? == 0xFF {
            i += 1;
        }
        let marker = *b.get(i)?;
        i += 1;
        match marker {
            // Stand-alone markers.
            0x01 | 0xD0..=0xD7 => continue,
            // End of image, start of scan, a second SOI: no EXIF (it precedes the scan).
            0xD8..=0xDA => return None,
            _ => {}
        }
        let len = usize::from(u16::from_be_bytes([*b.get(i)?, *b.get(i + 1)?]));
        if len < 2 {
            return None;
        }
        let body_start = i + 2;
        let body_end = i + len;
        if marker == 0xE1 {
            let body = &b[body_start.min(b.len())..body_end.min(b.len())];
            if let Some(tiff) = body.strip_prefix(EXIF_ID) {
                return Some(tiff);
            }
        }
        i = body_end;
    }
}

fn png_exif(b: &[u8]) -> Option<&[u8]> {
    let mut i = 8usize;
    loop {
        let len = u32::from_be_bytes(b.get(i..i + 4)?.try_into().ok()?) as usize;
        let kind = b.get(i + 4..i + 8)?;
        let data_start = i + 8;
        let data_end = data_start.checked_add(len)?;
        match kind {
            b"eXIf" => return b.get(data_start..data_end),
            b"IEND" => return None,
            _ => {}
        }
        // data, then a 4-byte CRC
        i = data_end.checked_add(4)?;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn segment(marker: u8, body: &[u8]) -> Vec<u8> {
        let mut s = vec![0xFF, marker];
        s.extend_from_slice(&(body.len() as u16 + 2).to_be_bytes());
        s.extend_from_slice(body);
        s
    }

    #[test]
    fn jpeg_skips_other_segments_and_xmp() {
        let mut j = vec![0xFF, 0xD8];
        j.extend(segment(0xE0, b"JFIF\0\x01\x02"));
        j.extend(segment(0xE1, b"http://ns.adobe.com/xap/1.0/\0<x/>"));
        j.extend(segment(0xE1, b"Exif\0\0MM\0*\0\0\0\x08"));
        j.extend([0xFF, 0xDA, 0, 2]);
        assert_eq!(tiff_block(&j), Some(&b"MM\0*\0\0\0\x08"[..]));
        // cut inside the EXIF segment: the part inside the slice
        assert_eq!(tiff_block(&j[..j.len() - 8]), Some(&b"MM\0*"[..]));
        // cut before it: none
        assert_eq!(tiff_block(&j[..12]), None);
    }

    #[test]
    fn jpeg_exif_after_the_scan_is_not_looked_for() {
        let mut j = vec![0xFF, 0xD8];
        j.extend([0xFF, 0xDA, 0, 2]);
        j.extend(segment(0xE1, b"Exif\0\0MM\0*\0\0\0\x08"));
        assert_eq!(tiff_block(&j), None);
    }

    #[test]
    fn png_exif_chunk() {
        let mut p = b"\x89PNG\r\n\x1a\n".to_vec();
        for (kind, data) in [
            (&b"IHDR"[..], &[0u8; 13][..]),
            (b"eXIf", b"II*\0\x08\0\0\0"),
        ] {
            p.extend((data.len() as u32).to_be_bytes());
            p.extend(kind);
            p.extend(data);
            p.extend([0; 4]);
        }
        assert_eq!(tiff_block(&p), Some(&b"II*\0\x08\0\0\0"[..]));
        assert_eq!(tiff_block(&p[..p.len() - 6]), None, "chunk cut off");
        // a chunk length that claims 4 GiB ends the walk without reading further
        let mut huge = b"\x89PNG\r\n\x1a\n".to_vec();
        huge.extend(u32::MAX.to_be_bytes());
        huge.extend(b"zzzz");
        assert_eq!(tiff_block(&huge), None);
    }

    #[test]
    fn other_formats() {
        assert_eq!(tiff_block(b"RIFF\0\0\0\0WEBP"), None);
        assert_eq!(tiff_block(b""), None);
        assert_eq!(tiff_block(b"root:x:0:0"), None);
    }
}

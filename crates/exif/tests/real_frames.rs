//! rgs-exif on real files: the Moorea photos (a Nikon D70s's EXIF, big-endian, via
//! Photoshop), frames from the demo generator (PIL's EXIF with GPS and sub-seconds), the
//! same files cut short, EXIF pushed beyond the bound, a TIFF whose IFD lies beyond it and
//! a 1.5 GiB sparse file; kamadak-exif reading the whole file is the reference.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A skip that is visible (written past the test harness's capture) and that fails when
/// `RGS_REQUIRE_DATA=1`.
fn skip(what: &str) {
    assert!(
        std::env::var_os("RGS_REQUIRE_DATA").is_none_or(|v| v != "1"),
        "RGS_REQUIRE_DATA=1 but {what}"
    );
    let _ = writeln!(std::io::stderr().lock(), "SKIPPED: {what}");
}

fn python() -> Option<PathBuf> {
    let p = std::env::var_os("RGS_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join(".venv/bin/python"));
    p.exists().then_some(p)
}

/// Three demo frames (small), or `None` with the skip reported.
fn demo_frames(dir: &Path) -> Option<Vec<PathBuf>> {
    let Some(py) = python() else {
        skip("the project's Python (.venv or RGS_PYTHON) is absent: `cargo xtask setup`");
        return None;
    };
    let out = Command::new(py)
        .arg(repo_root().join("demo/make_frames.py"))
        .arg(dir)
        .args(["--count", "3", "--width", "448", "--height", "256"])
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "make_frames.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(
        (0..3)
            .map(|i| dir.join(format!("frame-{i:04}.jpg")))
            .collect(),
    )
}

/// What kamadak-exif finds reading the whole file (no bound), as (DateTimeOriginal,
/// orientation) where present.
fn reference(bytes: &[u8]) -> (Option<String>, Option<u32>) {
    let ex = exif::Reader::new()
        .read_from_container(&mut std::io::Cursor::new(bytes))
        .expect("kamadak-exif reads the whole file");
    let time = ex
        .get_field(exif::Tag::DateTimeOriginal, exif::In::PRIMARY)
        .or_else(|| ex.get_field(exif::Tag::DateTime, exif::In::PRIMARY))
        .map(|f| f.display_value().to_string().replace('-', ":"));
    let orientation = ex
        .get_field(exif::Tag::Orientation, exif::In::PRIMARY)
        .and_then(|f| f.value.get_uint(0));
    (time, orientation)
}

#[test]
fn moorea_photos() {
    let dir = repo_root().join("../shared/data/moorea-mcr-lter/images");
    if !dir.is_dir() {
        skip(&format!(
            "{} is absent (the real Moorea photos)",
            dir.display()
        ));
        return;
    }
    let mut photos: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("read the photos")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "jpg"))
        .collect();
    photos.sort();
    assert!(photos.len() >= 10, "{} photos", photos.len());
    for p in &photos {
        let bytes = std::fs::read(p).expect("read");
        let ex = rgs_exif::read(std::fs::File::open(p).expect("open")).expect("read EXIF");
        assert_eq!(ex, rgs_exif::parse(&bytes), "{}", p.display());
        let (time, orientation) = reference(&bytes);
        let time = time.expect("the photos carry DateTimeOriginal");
        assert_eq!(
            ex.timestamp.as_deref(),
            Some(time.as_str()),
            "{}",
            p.display()
        );
        assert_eq!(u32::from(ex.orientation), orientation.unwrap_or(1));
        assert!(ex.timestamp_ms.is_some() && ex.gps.is_none(), "{ex:?}");
    }
    let first = dir.join("mcr_lter1_fringingreef_pole1-2_qu1_20080415.jpg");
    let ex = rgs_exif::parse(&std::fs::read(first).expect("read"));
    assert_eq!(ex.timestamp.as_deref(), Some("2007:04:15 12:24:50"));
    // SubSecTimeOriginal "90": 0.90 s (Python: datetime(2007,4,15,12,24,50,900000, utc))
    assert_eq!(ex.timestamp_ms, Some(1_176_639_890_900));
    assert_eq!(ex.orientation, 1);
}

#[test]
fn demo_frames_time_and_gps() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let Some(frames) = demo_frames(tmp.path()) else {
        return;
    };
    // make_frames.py: frame i at 2026-12-01 09:00:00 + i * 500 ms, on a track due east
    // from (-17.48, -149.83) by 0.5 m per frame.
    for (i, p) in frames.iter().enumerate() {
        let ex = rgs_exif::parse(&std::fs::read(p).expect("read"));
        assert_eq!(
            ex.timestamp_ms,
            Some(1_796_115_600_000 + 500 * i as i64),
            "{ex:?}"
        );
        assert_eq!(
            ex.timestamp.as_deref(),
            Some(if i < 2 {
                "2026:12:01 09:00:00"
            } else {
                "2026:12:01 09:00:01"
            })
        );
        let gps = ex.gps.expect("gps");
        let lon = -149.83 + (i as f64 * 0.5) / (111_320.0 * (-17.48f64).to_radians().cos());
        assert!((gps.latitude + 17.48).abs() < 1e-6, "{gps:?}");
        assert!((gps.longitude - lon).abs() < 1e-6, "{gps:?} vs {lon}");
        assert_eq!(gps.altitude, None);
        assert_eq!(ex.orientation, 1);
    }
}

/// Offset and length of the EXIF APP1 segment (marker included) of a JPEG.
fn app1(bytes: &[u8]) -> (usize, usize) {
    let mut i = 2;
    while bytes[i] == 0xFF {
        let len = usize::from(u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]));
        if bytes[i + 1] == 0xE1 && bytes[i + 4..].starts_with(b"Exif\0\0") {
            return (i, len + 2);
        }
        i += len + 2;
    }
    panic!("no EXIF APP1 segment");
}

#[test]
fn truncated_exif_gives_what_was_read() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let Some(frames) = demo_frames(tmp.path()) else {
        return;
    };
    let bytes = std::fs::read(&frames[1]).expect("read");
    let full = rgs_exif::parse(&bytes);
    assert!(full.timestamp.is_some() && full.gps.is_some());
    let (at, len) = app1(&bytes);
    let mut partial = 0;
    for cut in 0..=at + len {
        let ex = rgs_exif::parse(&bytes[..cut]);
        // each field is either absent or what the whole file says: never garbage
        assert!(ex.orientation == 1, "cut {cut}: {ex:?}");
        assert!(
            ex.timestamp.is_none() || ex.timestamp == full.timestamp,
            "cut {cut}"
        );
        // DateTime (IFD0) without DateTimeOriginal (Exif IFD, cut off): whole seconds
        let ms = full.timestamp_ms.expect("time");
        assert!(
            [None, Some(ms), Some(ms - ms % 1000)].contains(&ex.timestamp_ms),
            "cut {cut}: {ex:?}"
        );
        assert!(ex.gps.is_none() || ex.gps == full.gps, "cut {cut}: {ex:?}");
        if ex.timestamp.is_some() != ex.gps.is_some() {
            partial += 1;
        }
    }
    assert!(partial > 0, "no cut gave a partial result");
    assert_eq!(rgs_exif::parse(&bytes[..at + len]), full);
    // a segment that claims more bytes than the file has
    let mut lying = bytes[..at + len].to_vec();
    lying[at + 2..at + 4].copy_from_slice(&u16::MAX.to_be_bytes());
    assert_eq!(rgs_exif::parse(&lying), full);
}

#[test]
fn exif_beyond_the_bound_is_not_read() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let Some(frames) = demo_frames(tmp.path()) else {
        return;
    };
    let bytes = std::fs::read(&frames[0]).expect("read");
    // five 64 KiB APP2 segments between SOI and the EXIF: it starts 320 KiB in
    let mut pushed = bytes[..2].to_vec();
    for _ in 0..5 {
        pushed.extend([0xFF, 0xE2, 0xFF, 0xFF]);
        pushed.extend(std::iter::repeat_n(0x20, 0xFFFD));
    }
    pushed.extend(&bytes[2..]);
    assert!(app1(&pushed).0 > rgs_exif::PREFIX_BYTES);
    assert!(reference(&pushed).0.is_some(), "the file does carry EXIF");
    assert_eq!(rgs_exif::parse(&pushed), rgs_exif::Exif::default());
    // two such segments: still inside the bound, read
    let mut near = bytes[..2].to_vec();
    for _ in 0..2 {
        near.extend([0xFF, 0xE2, 0xFF, 0xFF]);
        near.extend(std::iter::repeat_n(0x20, 0xFFFD));
    }
    near.extend(&bytes[2..]);
    assert_eq!(rgs_exif::parse(&near), rgs_exif::parse(&bytes));
}

/// A little-endian TIFF whose only IFD (DateTime, Orientation) sits at `ifd_at`.
fn tiff_with_ifd_at(ifd_at: usize) -> Vec<u8> {
    let mut t = b"II*\0".to_vec();
    t.extend((ifd_at as u32).to_le_bytes());
    t.resize(ifd_at, 0);
    let text_at = ifd_at + 2 + 2 * 12 + 4;
    t.extend(2u16.to_le_bytes());
    // Orientation (0x0112), SHORT, 1, value 3
    t.extend([0x12, 0x01, 3, 0, 1, 0, 0, 0, 3, 0, 0, 0]);
    // DateTime (0x0132), ASCII, 20, at text_at
    t.extend([0x32, 0x01, 2, 0, 20, 0, 0, 0]);
    t.extend((text_at as u32).to_le_bytes());
    t.extend(0u32.to_le_bytes());
    t.extend(b"2020:01:02 03:04:05\0");
    t
}

#[test]
fn tiff_ifds_only_within_the_bound() {
    let near = tiff_with_ifd_at(8);
    assert_eq!(reference(&near).0.as_deref(), Some("2020:01:02 03:04:05"));
    let ex = rgs_exif::parse(&near);
    assert_eq!(ex.timestamp.as_deref(), Some("2020:01:02 03:04:05"));
    assert_eq!(ex.orientation, 3);
    let far = tiff_with_ifd_at(rgs_exif::PREFIX_BYTES + 1000);
    assert_eq!(reference(&far).0.as_deref(), Some("2020:01:02 03:04:05"));
    assert_eq!(rgs_exif::parse(&far), rgs_exif::Exif::default());
}

/// Counts the bytes read through it.
struct Counting<R> {
    inner: R,
    read: u64,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.read += n as u64;
        Ok(n)
    }
}

#[test]
fn a_sparse_gigabyte_file_costs_the_prefix_only() {
    let tmp = tempfile::tempdir().expect("tempdir");
    for magic in [
        &b"\xFF\xD8\xFF\xE1\xFF\xFFExif\0\0MM\0*"[..],
        b"II*\0\x08\0\0\0",
    ] {
        let p = tmp.path().join("sparse");
        let mut f = std::fs::File::create(&p).expect("create");
        f.write_all(magic).expect("write");
        f.set_len(3 << 29).expect("1.5 GiB, sparse");
        let mut r = Counting {
            inner: std::fs::File::open(&p).expect("open"),
            read: 0,
        };
        let ex = rgs_exif::read(&mut r).expect("read");
        assert_eq!(ex, rgs_exif::Exif::default());
        assert_eq!(r.read, rgs_exif::PREFIX_BYTES as u64);
    }
}

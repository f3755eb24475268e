//! Bad and unusual frames: each gives the right typed error naming the file, or is handled.

use crate::common;

use common::{run_python, tiny_cfg, write_test_image};
use rgs_infer::{Engine, FrameError, InferError};
use std::path::{Path, PathBuf};

fn engine() -> Engine {
    Engine::new(tiny_cfg("tiny")).expect("engine")
}

fn frame_err(engine: &mut Engine, path: &Path) -> FrameError {
    match engine.analyze(path) {
        Err(InferError::Frame { path: p, source }) => {
            assert_eq!(p, path, "the error names the file");
            source
        }
        other => panic!("{}: expected a frame error, got {other:?}", path.display()),
    }
}

fn jpeg(dir: &Path, name: &str, w: u32, h: u32) -> PathBuf {
    let p = dir.join(name);
    write_test_image(&p, w, h);
    p
}

#[test]
fn zero_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("empty.jpg");
    std::fs::write(&p, b"").unwrap();
    let e = frame_err(&mut engine(), &p);
    assert!(matches!(e, FrameError::Empty), "{e}");
}

#[test]
fn text_file_named_jpg() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("notes.jpg");
    std::fs::write(&p, b"this is not an image\n").unwrap();
    let mut eng = engine();
    let e = frame_err(&mut eng, &p);
    assert!(matches!(e, FrameError::UnknownFormat { .. }), "{e}");
    let msg = eng.analyze(&p).unwrap_err().to_string();
    assert!(
        msg.starts_with(&format!(
            "frame {}: not a JPEG, PNG or TIFF image",
            p.display()
        )),
        "{msg}"
    );
}

#[test]
fn missing_file() {
    let e = frame_err(&mut engine(), Path::new("/nonexistent/frame.jpg"));
    assert!(matches!(e, FrameError::Read(_)), "{e}");
}

#[test]
fn truncated_jpeg() {
    let dir = tempfile::tempdir().unwrap();
    let full = jpeg(dir.path(), "full.jpg", 640, 480);
    let bytes = std::fs::read(&full).unwrap();
    let mut eng = engine();
    for cut in [bytes.len() / 2, 400, 20] {
        let p = dir.path().join(format!("cut{cut}.jpg"));
        std::fs::write(&p, &bytes[..cut]).unwrap();
        let e = frame_err(&mut eng, &p);
        assert!(
            matches!(e, FrameError::Decode { format: "JPEG", .. }),
            "cut at {cut}: {e}"
        );
    }
}

#[test]
fn truncated_png() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.png");
    write_test_image(&full, 640, 480);
    let bytes = std::fs::read(&full).unwrap();
    let p = dir.path().join("cut.png");
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    let e = frame_err(&mut engine(), &p);
    assert!(matches!(e, FrameError::Decode { format: "PNG", .. }), "{e}");
}

#[test]
fn too_many_pixels_is_refused_before_decoding() {
    let dir = tempfile::tempdir().unwrap();
    let p = jpeg(dir.path(), "small.jpg", 64, 48);
    // patch the SOF0 header to declare 60000 x 60000 (a decompression bomb's header)
    let mut bytes = std::fs::read(&p).unwrap();
    let sof = bytes
        .windows(2)
        .position(|w| w == [0xFF, 0xC0])
        .expect("baseline JPEG");
    bytes[sof + 5..sof + 7].copy_from_slice(&60000u16.to_be_bytes());
    bytes[sof + 7..sof + 9].copy_from_slice(&60000u16.to_be_bytes());
    let bomb = dir.path().join("bomb.jpg");
    std::fs::write(&bomb, &bytes).unwrap();
    let e = frame_err(&mut engine(), &bomb);
    match e {
        FrameError::TooManyPixels {
            width, height, max, ..
        } => {
            assert_eq!((width, height), (60000, 60000));
            assert_eq!(max, 64 * 1024 * 1024);
        }
        other => panic!("{other}"),
    }
    // a PNG over a small configured limit
    let png = dir.path().join("big.png");
    write_test_image(&png, 300, 200);
    let mut cfg = tiny_cfg("tiny");
    cfg.max_pixels = 50_000;
    let mut eng = Engine::new(cfg).unwrap();
    let e = frame_err(&mut eng, &png);
    assert!(
        matches!(
            e,
            FrameError::TooManyPixels {
                width: 300,
                height: 200,
                pixels: 60000,
                max: 50000
            }
        ),
        "{e}"
    );
}

#[test]
fn too_many_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let p = jpeg(dir.path(), "a.jpg", 320, 240);
    let mut cfg = tiny_cfg("tiny");
    cfg.max_bytes = 100;
    let mut eng = Engine::new(cfg).unwrap();
    let e = frame_err(&mut eng, &p);
    assert!(
        matches!(e, FrameError::TooManyBytes { max: 100, .. }),
        "{e}"
    );
}

#[test]
fn sixteen_bit_png_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("deep.png");
    let img = image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::from_fn(64, 48, |x, y| {
        image::Rgb([x as u16 * 1000, y as u16 * 1000, 7])
    });
    img.save(&p).unwrap();
    let e = frame_err(&mut engine(), &p);
    match e {
        FrameError::Unsupported(m) => assert!(m.contains("16-bit PNG"), "{m}"),
        other => panic!("{other}"),
    }
}

#[test]
fn cmyk_jpeg_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("cmyk.jpg");
    run_python(&[
        "-c",
        "import sys; from PIL import Image; Image.new('CMYK', (64, 48), (10, 200, 30, 40)).save(sys.argv[1], quality=90)",
        p.to_str().unwrap(),
    ]);
    let e = frame_err(&mut engine(), &p);
    match e {
        FrameError::Unsupported(m) => assert!(m.contains("CMYK"), "{m}"),
        other => panic!("{other}"),
    }
}

#[test]
fn grayscale_and_rgba_are_converted() {
    let dir = tempfile::tempdir().unwrap();
    let gray = dir.path().join("gray.png");
    image::GrayImage::from_fn(140, 80, |x, y| image::Luma([((x + y) % 256) as u8]))
        .save(&gray)
        .unwrap();
    let rgba = dir.path().join("rgba.png");
    image::RgbaImage::from_fn(140, 80, |x, y| image::Rgba([x as u8, y as u8, 9, 128]))
        .save(&rgba)
        .unwrap();
    let gray_jpg = dir.path().join("gray.jpg");
    image::GrayImage::from_fn(140, 80, |x, _| image::Luma([x as u8]))
        .save(&gray_jpg)
        .unwrap();
    let tiff = dir.path().join("rgb.tiff");
    write_test_image(&tiff, 140, 80);
    let mut eng = engine();
    for p in [&gray, &rgba, &gray_jpg, &tiff] {
        let a = eng.analyze(p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(a.patches.len(), 28, "{}", p.display());
    }
}

#[test]
fn frame_smaller_than_the_grid_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("tiny.png");
    write_test_image(&p, 5, 3);
    let e = frame_err(&mut engine(), &p);
    assert!(
        matches!(e, FrameError::Unsupported(ref m) if m.contains("smaller than the 4 x 7 grid")),
        "{e}"
    );
}

#[test]
fn exif_orientation_gps_and_timestamp() {
    let dir = tempfile::tempdir().unwrap();
    let upright = dir.path().join("upright.png");
    let rotated = dir.path().join("rotated.jpg");
    // a 280x490 upright scene, stored rotated 90 degrees with orientation 6 (rotate CW to view);
    // GPS 17 deg 28' 30" S, 149 deg 50' W, 12.5 m; DateTimeOriginal
    run_python(&[
        "-c",
        r#"
import sys
from PIL import Image
w, h = 280, 490
img = Image.new('RGB', (w, h))
px = img.load()
for y in range(h):
    for x in range(w):
        px[x, y] = (x * 255 // w, y * 255 // h, 255 if (x // 40 + y // 70) % 2 else 0)
img.save(sys.argv[1])
stored = img.transpose(Image.Transpose.ROTATE_90)  # counter-clockwise; orientation 6 undoes it
ex = Image.Exif()
ex[0x0112] = 6
ex.get_ifd(0x8769)[0x9003] = '2008:04:15 10:11:12'
gps = ex.get_ifd(0x8825)
gps[1] = 'S'; gps[2] = (17.0, 28.0, 30.0); gps[3] = 'W'; gps[4] = (149.0, 50.0, 0.0)
gps[5] = b'\x00'; gps[6] = 12.5
stored.save(sys.argv[2], quality=100, subsampling=0, exif=ex)
"#,
        upright.to_str().unwrap(),
        rotated.to_str().unwrap(),
    ]);
    let mut eng = engine();
    let a = eng.analyze(&rotated).unwrap();
    assert_eq!(a.exif.orientation, 6);
    assert_eq!((a.width, a.height), (280, 490), "orientation applied");
    assert_eq!(a.exif.timestamp.as_deref(), Some("2008:04:15 10:11:12"));
    // Python: datetime(2008, 4, 15, 10, 11, 12, tzinfo=timezone.utc).timestamp() * 1000
    assert_eq!(a.exif.timestamp_ms, Some(1_208_254_272_000));
    let gps = a.exif.gps.expect("gps");
    assert!(
        (gps.latitude + (17.0 + 28.0 / 60.0 + 30.0 / 3600.0)).abs() < 1e-9,
        "{gps:?}"
    );
    assert!(
        (gps.longitude + (149.0 + 50.0 / 60.0)).abs() < 1e-9,
        "{gps:?}"
    );
    assert_eq!(gps.altitude, Some(12.5));
    // the rotated JPEG classifies like the upright original (JPEG q100 noise only)
    let b = eng.analyze(&upright).unwrap();
    let agree = a
        .patches
        .iter()
        .zip(&b.patches)
        .filter(|(x, y)| x.argmax == y.argmax)
        .count();
    let max_diff = a
        .patches
        .iter()
        .zip(&b.patches)
        .flat_map(|(x, y)| {
            x.probabilities
                .iter()
                .zip(&y.probabilities)
                .map(|(p, q)| (p - q).abs())
        })
        .fold(0.0f32, f32::max);
    println!("rotated vs upright: argmax agreement {agree}/28, max abs diff {max_diff:.4}");
    assert!(
        agree >= 26 && max_diff < 0.1,
        "orientation not applied correctly: {agree}/28, {max_diff}"
    );
}

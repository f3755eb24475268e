#!/usr/bin/env python3
"""Generates the demo survey: a short, deterministic sequence of synthetic top-down reef
frames along a straight track, with EXIF time and GPS, for `cargo xtask demo`.

The frames are made here (no download, no copy of real data): sand with ripples, rocky
substrate with crustose-algae-pink crusts, coral colonies (lobed and branching), and
dark open-water patches, arranged so that the survey passes over sand, rock and coral.
They exercise the whole pipeline; they are not a benchmark of the model's accuracy (the
models were trained on real Moorea photos, see models/).

usage: make_frames.py OUT_DIR [--count N] [--width W] [--height H] [--seed S]
"""

import argparse
import math
import os
import sys

import numpy as np
from PIL import Image, ImageDraw, ImageFilter

# Start of the track (off Moorea's north shore) and heading: due east, 0.5 m per frame.
LAT0, LON0 = -17.4800, -149.8300
METRES_PER_FRAME = 0.5
START = (2026, 12, 1, 9, 0, 0)


def noise(rng, h, w, scale):
    small = rng.random((max(2, h // scale), max(2, w // scale))).astype(np.float32)
    img = Image.fromarray((small * 255).astype(np.uint8)).resize((w, h), Image.BICUBIC)
    return np.asarray(img, dtype=np.float32) / 255.0


def sand(rng, h, w):
    n = 0.6 * noise(rng, h, w, 40) + 0.4 * noise(rng, h, w, 6)
    y = np.arange(h, dtype=np.float32)[:, None]
    x = np.arange(w, dtype=np.float32)[None, :]
    ripples = 0.08 * np.sin((x * 0.9 + y * 0.4) / 9.0 + 3 * noise(rng, h, w, 80))
    base = np.stack([205 + 30 * n, 190 + 28 * n, 150 + 25 * n], axis=-1)
    return base * (1 + ripples[..., None])


def rock(rng, h, w):
    n = 0.5 * noise(rng, h, w, 25) + 0.5 * noise(rng, h, w, 4)
    base = np.stack([120 + 60 * n, 105 + 50 * n, 95 + 45 * n], axis=-1)
    crust = noise(rng, h, w, 30) > 0.55  # crustose coralline algae: pink-violet crusts
    base[crust] = base[crust] * 0.5 + np.array([200, 120, 160]) * 0.5
    return base


def frame(rng, i, count, w, h):
    # The survey goes sand -> rock -> coral -> rock -> water, smoothly.
    t = i / max(1, count - 1)
    img = sand(rng, h, w)
    yy, xx = np.mgrid[0:h, 0:w]
    rock_share = max(0.0, 1 - abs(t - 0.45) * 3)
    if rock_share > 0:
        mask = noise(rng, h, w, 120) < rock_share * 0.9
        img[mask] = rock(rng, h, w)[mask]
    pil = Image.fromarray(np.clip(img, 0, 255).astype(np.uint8))
    d = ImageDraw.Draw(pil)
    corals = int(12 * max(0.0, 1 - abs(t - 0.7) * 3.5))
    for _ in range(corals):
        cx, cy = rng.integers(0, w), rng.integers(0, h)
        r = int(rng.integers(h // 14, h // 6))
        colour = tuple(int(v) for v in rng.choice([[150, 110, 60], [120, 140, 70], [170, 120, 140]]))
        if rng.random() < 0.5:  # massive, lobed colony
            for _ in range(7):
                ox, oy = rng.integers(-r // 2, r // 2, size=2)
                rr = int(r * rng.uniform(0.4, 0.8))
                d.ellipse([cx + ox - rr, cy + oy - rr, cx + ox + rr, cy + oy + rr], fill=colour)
        else:  # branching colony
            for k in range(14):
                a = rng.uniform(0, 2 * math.pi)
                ln = r * rng.uniform(0.5, 1.0)
                d.line([cx, cy, cx + ln * math.cos(a), cy + ln * math.sin(a)], fill=colour, width=max(3, r // 9))
    if t > 0.85:  # the reef drops off into open water
        arr = np.asarray(pil, dtype=np.float32)
        fade = np.clip((xx / w - (1 - (t - 0.85) * 5)) * 3, 0, 1)[..., None]
        arr = arr * (1 - fade) + np.array([20, 60, 90]) * fade
        pil = Image.fromarray(np.clip(arr, 0, 255).astype(np.uint8))
    return pil.filter(ImageFilter.GaussianBlur(1.2))


def dms(deg):
    deg = abs(deg)
    d = int(deg)
    m = int((deg - d) * 60)
    s = (deg - d - m / 60) * 3600
    return (d, m, round(s, 4))


def exif_for(i):
    from PIL import ExifTags

    ex = Image.Exif()
    ms = i * 500
    secs = START[5] + ms // 1000
    stamp = "%04d:%02d:%02d %02d:%02d:%02d" % (START[0], START[1], START[2], START[3], START[4] + secs // 60, secs % 60)
    ex[ExifTags.Base.DateTime] = stamp
    ifd = ex.get_ifd(ExifTags.IFD.Exif)
    ifd[ExifTags.Base.DateTimeOriginal] = stamp
    ifd[ExifTags.Base.SubsecTimeOriginal] = "%03d" % (ms % 1000)
    lat = LAT0
    lon = LON0 + (i * METRES_PER_FRAME) / (111_320.0 * math.cos(math.radians(LAT0)))
    gps = ex.get_ifd(ExifTags.IFD.GPSInfo)
    gps[ExifTags.GPS.GPSLatitudeRef] = "S" if lat < 0 else "N"
    gps[ExifTags.GPS.GPSLatitude] = dms(lat)
    gps[ExifTags.GPS.GPSLongitudeRef] = "W" if lon < 0 else "E"
    gps[ExifTags.GPS.GPSLongitude] = dms(lon)
    return ex


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir")
    ap.add_argument("--count", type=int, default=16)
    ap.add_argument("--width", type=int, default=1792)
    ap.add_argument("--height", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args()
    os.makedirs(a.out_dir, exist_ok=True)
    for i in range(a.count):
        rng = np.random.default_rng(a.seed * 1000 + i)
        img = frame(rng, i, a.count, a.width, a.height)
        path = os.path.join(a.out_dir, "frame-%04d.jpg" % i)
        img.save(path, quality=90, exif=exif_for(i))
    print("wrote %d frames to %s" % (a.count, a.out_dir), file=sys.stderr)


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Generates synthetic top-down reef frames along a straight track, with EXIF time and GPS
(frame i at 2026-12-01 09:00:00 + i x 500 ms, 0.5 m further east per frame), deterministic
for a seed. Nothing is downloaded or copied from real data.

Two scenes:

- `--scene reef` (what `cargo xtask demo` surveys): one seabed in world coordinates that
  every frame and camera looks at (`demo/reef.py`): open pavement and rubble with coralline
  crusts, a coral-rich stretch between sand channels, open pavement again, a sand flat. The committed
  patch models read the pavement as deploy, the colonies as coral and the sand as no_deploy,
  so a survey of it has drops, spacing holds and a stretch without drops. `--camera` picks
  the down, port or starboard camera's strip of the same reef.
- `--scene strip` (the default, what the integration tests generate): sand, rock, coral
  and water squeezed into COUNT frames whatever COUNT is, in flat colours; the committed
  models read nearly all of it as coral. It is a fixed input for the tests, not a survey.

usage: make_frames.py OUT_DIR [--scene strip|reef] [--camera down|port|starboard]
                      [--count N] [--width W] [--height H] [--seed S]
"""

import argparse
import math
import multiprocessing
import os
import sys

import numpy as np
from PIL import Image, ImageDraw, ImageFilter

import reef  # demo/reef.py, beside this script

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


def write_frame(job):
    """Renders and writes one frame (a top-level function, for the worker pool)."""
    scene, seed, camera, i, count, w, h, out_dir = job
    if scene == "reef":
        img = reef.frame(seed, camera, i, METRES_PER_FRAME, w, h)
    else:
        img = frame(np.random.default_rng(seed * 1000 + i), i, count, w, h)
    img.save(os.path.join(out_dir, "frame-%04d.jpg" % i), quality=90, exif=exif_for(i))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir")
    ap.add_argument("--scene", choices=["strip", "reef"], default="strip")
    ap.add_argument("--camera", choices=["down", "port", "starboard"], default="down")
    ap.add_argument("--count", type=int, default=16)
    ap.add_argument("--width", type=int, default=1792)
    ap.add_argument("--height", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args()
    if a.scene == "strip" and a.camera != "down":
        ap.error("--camera is a view of the reef scene: give --scene reef")
    os.makedirs(a.out_dir, exist_ok=True)
    jobs = [(a.scene, a.seed, a.camera, i, a.count, a.width, a.height, a.out_dir) for i in range(a.count)]
    # the reef scene is the slow one: a worker per core
    workers = min(len(jobs), os.cpu_count() or 1) if a.scene == "reef" else 1
    if workers > 1:
        with multiprocessing.Pool(workers) as pool:
            pool.map(write_frame, jobs)
    else:
        for job in jobs:
            write_frame(job)
    print("wrote %d frames to %s" % (a.count, a.out_dir), file=sys.stderr)


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""`cargo xtask bench-batch`: frames/s of `rgs run` and of `rgs-batch` on the same surveys,
measured in one run on this machine.

usage: bench_batch.py RGS_BIN [--surveys S] [--frames N] [--profile P] [--actors 1,2]

S surveys of N synthetic field frames (demo/make_frames.py, 1792 x 1024, EXIF time and GPS)
are decided three ways: `rgs run` once per survey (one process each, as a vessel or a
workstation re-runs an archive today), and `rgs-batch` on a local Ray cluster with each
actor count given. Every rgs-batch log is checked to carry the same decisions as rgs run's.
Printed: frames/s, the ratio to rgs run, and core-hours per million frames at that rate.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def records(p: Path) -> list:
    return [json.loads(l) for l in open(p) if l.strip()]


def same_decisions(a: Path, b: Path) -> bool:
    ra, rb = records(a), records(b)
    key = lambda r: (r["seq"], r["decision"]["deploy"], r["decision"]["score"], r["decision"]["reason"], r["actuation"])
    return len(ra) == len(rb) and all(key(x) == key(y) for x, y in zip(ra, rb))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("rgs_bin")
    ap.add_argument("--surveys", type=int, default=4)
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--profile", default=str(ROOT / "profiles" / "patch-threshold.yaml"))
    ap.add_argument("--actors", default="1,2")
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory(prefix="rgs-bench-batch-") as tmp:
        tmp = Path(tmp)
        inp = tmp / "in"
        for s in range(args.surveys):
            subprocess.run(
                [sys.executable, str(ROOT / "demo" / "make_frames.py"), str(inp / f"survey-{s:02d}"),
                 "--count", str(args.frames), "--seed", str(100 + s)],
                check=True, capture_output=True,
            )
        n = args.surveys * args.frames
        print(f"bench-batch: {args.surveys} surveys x {args.frames} frames (1792 x 1024), "
              f"profile {Path(args.profile).name}, {cores} cores")
        t0 = time.monotonic()
        for s in sorted(inp.iterdir()):
            subprocess.run(
                [args.rgs_bin, "run", "--profile", args.profile, "--frames", str(s), "--out",
                 str(tmp / "run" / s.name), "--progress", "never"],
                check=True, capture_output=True,
            )
        run_s = time.monotonic() - t0
        run_fps = n / run_s
        rows = [("rgs run (one process per survey)", run_s, run_fps, True)]
        overhead = []
        for actors in [int(a) for a in args.actors.split(",")]:
            out = tmp / f"batch-{actors}"
            t0 = time.monotonic()
            subprocess.run(
                [sys.executable, "-m", "rgs.batch", args.profile, str(inp), "--out", str(out),
                 "--actors", str(actors), "--num-cpus", str(cores)],
                check=True, capture_output=True,
            )
            wall = time.monotonic() - t0
            same = all(
                same_decisions(tmp / "run" / s.name / "decisions.jsonl", out / "surveys" / s.name / "decisions.jsonl")
                for s in inp.iterdir()
            )
            rows.append((f"rgs-batch, {actors} actor(s), local Ray (incl. cluster start)", wall, n / wall, same))
            # Ray's overhead per frame: the job's time less the cluster start and the frames'
            # own analysis + decision time (spread over the actors), per frame.
            summary = json.loads((out / "summary.json").read_text())
            work_ms = sum(
                r["latency_ms"]["total"] for s in inp.iterdir() for r in records(out / "surveys" / s.name / "decisions.jsonl")
            )
            job_s = summary["seconds"] - summary["ray_start_seconds"]
            overhead.append((actors, summary["ray_start_seconds"], (job_s * 1e3 - work_ms / actors) / n, job_s))
        print(f"{'':62} {'seconds':>8} {'frames/s':>9} {'vs run':>7} {'core-h/1M':>10} same")
        for name, s, fps, same in rows:
            core_h = 1e6 / fps / 3600 * cores
            print(f"{name:62} {s:8.1f} {fps:9.2f} {fps / run_fps:6.2f}x {core_h:10.0f} {'yes' if same else 'NO'}")
        for actors, start_s, per_frame_ms, job_s in overhead:
            print(f"rgs-batch, {actors} actor(s): Ray cluster start {start_s:.1f} s; job after it {job_s:.1f} s "
                  f"({n / job_s:.2f} frames/s); Ray's overhead {per_frame_ms:.1f} ms per frame "
                  f"(job time less the frames' own analysis + decision, per frame)")
        print("rgs run also writes overlays, GeoJSON and the HTML report, and starts a process and loads the model per survey;")
        print("rgs-batch loads the model once per actor and writes logs and Parquet only. core-h/1M: cores x hours per million frames.")
        if not all(r[3] for r in rows):
            print("bench-batch: rgs-batch decisions differ from rgs run's", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

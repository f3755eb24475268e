#!/usr/bin/env python3
"""Benchmark: memory and time of `rgs replay` over long surveys.

Builds decision logs of 1,000 and 10,000 frame sets by repeating the records of a real
`rgs run` log (renumbered), replays each with the given profile in its own process, and
prints peak RSS, wall time per record and whether every decision came back bit-identical.
Flat memory means the 10,000-record replay peaks at about the same RSS as the 1,000 one.

usage: bench_replay.py RGS_BINARY LOG PROFILE
"""

import json
import resource
import subprocess
import sys
import tempfile
import time


def measure(rgs, log, profile):
    t = time.time()
    out = subprocess.run(
        [rgs, "--log-level", "error", "replay", log, "--profile", profile, "--json"],
        check=True, capture_output=True, text=True,
    )
    wall = time.time() - t
    rss_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return json.loads(out.stdout), wall, rss_kib


def main():
    rgs, log, profile = sys.argv[1:4]
    if len(sys.argv) == 5:  # child mode: one measurement, printed as JSON
        rep, wall, rss = measure(rgs, sys.argv[4], profile)
        print(json.dumps({"records": rep["records"], "not_identical": rep["not_identical"], "wall_s": wall, "rss_kib": rss}))
        return
    recs = [json.loads(l) for l in open(log) if l.strip()]
    if not recs:
        sys.exit(f"{log} has no records")
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for n in (1000, 10000):
            path = f"{d}/log{n}.jsonl"
            with open(path, "w") as f:
                for i in range(n):
                    r = dict(recs[i % len(recs)])
                    r["seq"] = i
                    f.write(json.dumps(r, separators=(",", ":")) + "\n")
            res = subprocess.run([sys.executable, __file__, rgs, log, profile, path], check=True, capture_output=True, text=True)
            rows.append(json.loads(res.stdout))
    print("records  peak RSS (MiB)  ms/record  not bit-identical")
    for r in rows:
        print(f"{r['records']:>7}  {r['rss_kib'] / 1024:>14.1f}  {1000 * r['wall_s'] / r['records']:>9.2f}  {r['not_identical']:>17}")
    print(f"peak RSS ratio 10,000 / 1,000 records: {rows[1]['rss_kib'] / rows[0]['rss_kib']:.3f}")


if __name__ == "__main__":
    main()

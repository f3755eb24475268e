#!/usr/bin/env python3
"""Benchmark: does the live console slow the survey loop?

Runs the same survey twice with `rgs run --serve` (demo frames, the given profile, a short
pause after each frame set so that clients are connected for the whole run), once with no
client and once with 5: 4 that read the event stream and fetch each camera's frame as a page
does (the next one once the last has loaded), and 1 that connects and never reads; the
clients run here, at nice 10, where on the boat they run on the crew's tablets. Prints
the loop's median time per frame set (analysis, decision, actuation, record and fsync, from
`rgs run`'s own summary) of both runs, their ratio, and how long after a record was written
the reading clients had it (the page's push latency).

usage: bench_console.py RGS_BINARY PROFILE [--frames N] [--throttle-ms MS]
"""

import argparse
import json
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def http_get(addr, path):
    host, port = addr
    with socket.create_connection((host, port), timeout=10) as s:
        s.sendall(f"GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nConnection: close\r\n\r\n".encode())
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    return data


class Reader(threading.Thread):
    """A page: reads every event as it comes; a second thread fetches each camera's latest
    frame at its own pace (the next once the last has loaded), as a page's images load."""

    def __init__(self, addr):
        super().__init__(daemon=True)
        self.addr, self.lags, self.frames, self.stop = addr, [], 0, False
        self.wanted, self.cond = {}, threading.Condition()
        threading.Thread(target=self.fetch, daemon=True).start()

    def fetch(self):
        shown = {}
        while not self.stop:
            with self.cond:
                todo = [(c, s) for c, s in self.wanted.items() if shown.get(c) != s]
                if not todo:
                    self.cond.wait(0.5)
                    continue
            for cam, seq in todo:
                try:
                    http_get(self.addr, f"/api/frame/{cam}?seq={seq}")
                except OSError:
                    return
                shown[cam] = seq
                self.frames += 1

    def run(self):
        host, port = self.addr
        s = socket.create_connection((host, port), timeout=30)
        s.sendall(f"GET /api/events HTTP/1.1\r\nHost: {host}:{port}\r\nAccept: text/event-stream\r\n\r\n".encode())
        f = s.makefile("rb")
        event = None
        while not self.stop:
            try:
                line = f.readline()
            except OSError:
                return
            if not line:
                return
            line = line.decode().rstrip("\r\n")
            if line.startswith("event:"):
                event = line[6:].strip()
            elif line.startswith("data:") and event in ("state", "update"):
                view = json.loads(line[5:])["view"]
                d = view.get("decision")
                if event == "update" and d:
                    self.lags.append(time.time() * 1e3 - d["written_at_ms"])
                with self.cond:
                    for cam in view["cameras"]:
                        if cam["seq"] is not None:
                            self.wanted[cam["id"]] = cam["seq"]
                    self.cond.notify()


def run(rgs, profile, frames, throttle_ms, clients):
    with tempfile.TemporaryDirectory() as out:
        p = subprocess.Popen(
            [rgs, "--log-level", "warn", "run", "--profile", profile, "--frames", frames, "--out", out,
             "--progress", "never", "--throttle-ms", str(throttle_ms), "--serve", "127.0.0.1:0"],
            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
        )
        addr, lines, readers, silent = None, [], [], []
        for line in p.stderr:
            lines.append(line)
            m = re.search(r"live console http://([0-9.]+):(\d+)/", line)
            if m:
                addr = (m.group(1), int(m.group(2)))
                break
        if addr is None:
            sys.exit("rgs run printed no console address:\n" + "".join(lines))
        if clients and os.nice(0) < 10:
            # The clients would run on the crew's tablets: here they share the two cores, at
            # a lower priority than the run (rgs is already started, at the normal one).
            os.nice(10)
        for _ in range(clients - 1 if clients else 0):
            r = Reader(addr)
            r.start()
            readers.append(r)
        if clients:
            s = socket.create_connection(addr)
            s.sendall(f"GET /api/events HTTP/1.1\r\nHost: {addr[0]}:{addr[1]}\r\n\r\n".encode())
            silent.append(s)  # never read
        rest = p.stderr.read()
        p.wait()
        for r in readers:
            r.stop = True
        for s in silent:
            s.close()
        text = "".join(lines) + rest
        if p.returncode != 0:
            sys.exit(f"rgs run failed:\n{text}")
        m = re.search(r"whole loop ([0-9.]+) ms", text)
        lags = [x for r in readers for x in r.lags]
        return float(m.group(1)), lags, sum(r.frames for r in readers)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rgs")
    ap.add_argument("profile")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--throttle-ms", type=int, default=100)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        subprocess.run([sys.executable, os.path.join(HERE, "make_frames.py"), d, "--count", str(a.frames)],
                       check=True, capture_output=True)
        base, _, _ = run(a.rgs, a.profile, d, a.throttle_ms, 0)
        loaded, lags, fetched = run(a.rgs, a.profile, d, a.throttle_ms, 5)
    print(f"frame sets: {a.frames}, {a.throttle_ms} ms pause after each")
    print(f"loop median per frame set, 0 clients: {base:.2f} ms")
    print(f"loop median per frame set, 5 clients (4 reading, 1 never reading): {loaded:.2f} ms")
    print(f"ratio 5 clients / 0 clients: {loaded / base:.3f}")
    if lags:
        lags.sort()
        print(f"push latency record written -> client: median {statistics.median(lags):.1f} ms, "
              f"p95 {lags[int(0.95 * (len(lags) - 1))]:.1f} ms, max {lags[-1]:.1f} ms over {len(lags)} updates")
    print(f"frames fetched by the reading clients: {fetched}")


if __name__ == "__main__":
    main()

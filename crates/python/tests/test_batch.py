"""rgs-batch on a local Ray cluster (127.0.0.1): the same decisions as `rgs run`, bit for bit,
with an actor killed mid-job, a re-run that skips complete surveys, and a manifest with
labels giving the `rgs eval decisions` metrics."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

import rgs
from conftest import PROFILE, records

BATCH = [sys.executable, "-m", "rgs.batch"]
# What must be identical between `rgs run` and `rgs-batch` (everything but wall-clock
# times, latencies, and the late flag an offline re-analysis has no deadline for).
SAME = ["seq", "timestamp_ms", "gps", "frames", "missing_cameras", "analysis", "patch_classes",
        "coverage", "shadow", "actuation", "fail_safe_cause", "provider", "hashes"]


def decisions_equal(run_log: Path, batch_log: Path):
    a, b = records(run_log), records(batch_log)
    assert len(a) == len(b) > 0, (run_log, len(a), len(b))
    for x, y in zip(a, b):
        assert x.get("late_by_ms") is None, "the rgs run reference was late: actuation would differ"
        for k in SAME:
            if k == "actuation":
                # when each trigger went out is a wall-clock time (docs/decision-log.md)
                strip = lambda acts: [{f: v for f, v in a.items() if f != "sent_ms"} for a in acts or []]
                assert strip(x.get(k)) == strip(y.get(k)), (batch_log, x["seq"], k)
                continue
            assert x.get(k) == y.get(k), (batch_log, x["seq"], k)
        dx, dy = dict(x["decision"]), dict(y["decision"])
        dx.pop("latency_us"), dy.pop("latency_us")
        assert dx == dy, (batch_log, x["seq"])
    return len(a)


def batch(args, **kw):
    r = subprocess.run(BATCH + [str(a) for a in args], capture_output=True, text=True, **kw)
    assert r.returncode == 0, r.stdout + r.stderr
    return r


def test_batch_decides_every_survey_as_rgs_run_did(surveys, tmp_path):
    inp, logs = surveys
    out = tmp_path / "out"
    r = batch([PROFILE, inp, "--out", out, "--num-cpus", "2", "--actors", "2", "--progress-every", "0.5"])
    assert "frames/s" in r.stderr
    assert "analysed " in r.stderr, "a progress line while it runs"
    total = 0
    for sid, log in logs.items():
        total += decisions_equal(log, out / "surveys" / sid / "decisions.jsonl")
    # replay reads the batch logs as it reads rgs run's
    rep = rgs.replay(out / "surveys" / "s3-moorea" / "decisions.jsonl", rgs.load(PROFILE))
    assert rep["identical"] and rep["redecided"] == 6
    table = pq.read_table(out / "records.parquet")
    assert table.num_rows == total
    assert sorted(set(table.column("survey").to_pylist())) == sorted(logs)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["overall"]["frame_sets"] == total
    assert summary["overall"]["deploy_decisions"] == sum(
        r["decision"]["deploy"] for log in logs.values() for r in records(log)
    )
    assert summary["frames_per_second"] > 0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def analyzer_pids() -> list[int]:
    out = subprocess.run(["ps", "-eo", "pid=,args="], capture_output=True, text=True).stdout
    return [int(l.split(None, 1)[0]) for l in out.splitlines() if "MapBatches(Analyzer)" in l]


@pytest.fixture()
def cluster(tmp_path):
    """A Ray head on 127.0.0.1 started as a programme starts one (`ray start --head`)."""
    ray = Path(sys.executable).parent / "ray"
    port = free_port()
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_MODE="token")
    subprocess.run(
        [str(ray), "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=2",
         "--include-dashboard=false", "--disable-usage-stats"],
        check=True, capture_output=True, env=env,
    )
    try:
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([str(ray), "stop", "--force"], capture_output=True, env=env)


def test_an_actor_killed_mid_job_still_gives_complete_identical_logs(surveys, tmp_path, cluster):
    inp, logs = surveys
    out = tmp_path / "out"
    job = subprocess.Popen(
        BATCH + [str(PROFILE), str(inp), "--out", str(out), "--address", cluster, "--actors", "1",
                 "--batch-size", "2", "--throttle-ms", "700"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    killed = None
    deadline = time.monotonic() + 120
    while killed is None and time.monotonic() < deadline and job.poll() is None:
        pids = analyzer_pids()
        if pids:
            time.sleep(2.0)  # let it take batches, then kill it while it holds some
            os.kill(pids[0], signal.SIGKILL)
            killed = pids[0]
        else:
            time.sleep(0.2)
    stdout, stderr = job.communicate(timeout=300)
    assert killed is not None, "no analysis actor was seen: " + stderr
    assert job.returncode == 0, stderr
    assert killed not in analyzer_pids()
    for sid, log in logs.items():
        decisions_equal(log, out / "surveys" / sid / "decisions.jsonl")
    # A re-run finds every survey complete and analyses nothing.
    again = batch([PROFILE, inp, "--out", out, "--address", cluster])
    assert f"{len(logs)} survey(s) already complete" in again.stderr
    assert "nothing to analyse" in again.stderr
    for sid, log in logs.items():
        decisions_equal(log, out / "surveys" / sid / "decisions.jsonl")


def test_a_bad_manifest_time_names_its_row(surveys, tmp_path):
    inp, _ = surveys
    f = sorted((inp / "s1-demo").glob("*.jpg"))[0]
    man = tmp_path / "m.csv"
    man.write_text(f"uri,survey,timestamp\n{f},a,1797000000000\n{f},a,yesterday\n")
    r = subprocess.run(BATCH + [str(PROFILE), str(man), "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode != 0
    assert "row 3, column `timestamp`: 'yesterday' is not a time" in r.stderr, r.stderr


def test_a_manifest_with_labels_gives_the_rgs_eval_metrics(surveys, tmp_path, rgs_bin):
    inp, logs = surveys
    frames = sorted((inp / "s1-demo").glob("*.jpg"))
    recs = records(logs["s1-demo"])
    man = tmp_path / "manifest.csv"
    lines = ["uri,survey,camera,timestamp,lat,lon,label"]
    for i, (f, r) in enumerate(zip(frames, recs)):
        assert r["frames"][0]["source"] == str(f)
        # ISO time for half the rows, ms for the others: both are the frame's EXIF time.
        ts = r["timestamp_ms"]
        t = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(ts // 1000)) + f".{ts % 1000:03d}Z" if i % 2 else ts
        label = "deploy" if i % 3 == 0 else "no_deploy"
        lines.append(f"{f},survey-a,down,{t},{r['gps']['lat']!r},{r['gps']['lon']!r},{label}")
    man.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    batch([PROFILE, man, "--out", out, "--num-cpus", "2"])
    decisions_equal(logs["s1-demo"], out / "surveys" / "survey-a" / "decisions.jsonl")
    summary = json.loads((out / "summary.json").read_text())
    ev = summary["eval"]
    assert ev["frames"] == len(frames)
    ref = subprocess.run(
        [str(rgs_bin), "eval", "decisions", "--profile", str(PROFILE), "--log",
         str(out / "surveys" / "survey-a" / "decisions.jsonl"), str(out / "labels.csv"), "--format", "json"],
        capture_output=True, text=True,
    )
    assert ref.returncode == 0, ref.stderr
    want = json.loads(ref.stdout)
    assert ev["metrics"] == want["metrics"] and ev["deploy"] == want["deploy"]


def test_the_kuberay_manifest_runs_rgs_batch_with_flags_it_has():
    import shlex

    import yaml

    from rgs.batch import parser

    root = Path(__file__).resolve().parents[3]
    job = yaml.safe_load((root / "deploy" / "kuberay" / "rayjob.yaml").read_text())
    assert job["apiVersion"] == "ray.io/v1" and job["kind"] == "RayJob"
    argv = shlex.split(job["spec"]["entrypoint"])
    assert argv[0] == "rgs-batch"
    args = parser().parse_args(argv[1:])  # exits on a flag rgs-batch does not have
    assert args.out.startswith("/results")
    spec = job["spec"]["rayClusterSpec"]
    assert spec["rayVersion"] == __import__("ray").__version__
    mounts = [
        {m["mountPath"] for m in g["template"]["spec"]["containers"][0]["volumeMounts"]}
        for g in [spec["headGroupSpec"], *spec["workerGroupSpecs"]]
    ]
    assert all("/results" in m for m in mounts), "every pod writes survey logs under --out"


def test_two_cameras_with_a_missing_frame_are_matched_as_rgs_run_matches_them(tmp_path, rgs_bin):
    from conftest import ROOT, demo_frames, rgs_run

    profile = ROOT / "profiles" / "two-camera-per-side.yaml"
    survey = tmp_path / "in" / "twin"
    demo_frames(survey / "port", 6, 3)
    demo_frames(survey / "starboard", 6, 4)
    (survey / "starboard" / "frame-0002.jpg").unlink()
    # A refused entry among timed frames is a set of its own (not a switch to matching by
    # position): rgs-batch must match it so too.
    os.symlink("/etc/passwd", survey / "port" / "zz-link.jpg")
    r = subprocess.run(
        [str(rgs_bin), "run", "--profile", str(profile), "--frames", f"port={survey / 'port'}",
         "--frames", f"starboard={survey / 'starboard'}", "--out", str(tmp_path / "run"), "--progress", "never"],
        capture_output=True, text=True,
    )
    assert r.returncode == 0, r.stderr
    run_log = tmp_path / "run" / "decisions.jsonl"
    recs = records(run_log)
    missing = [r.get("missing_cameras") for r in recs]
    assert missing.count(["starboard"]) == 1 and missing.count(["port"]) == 1
    assert len(recs) == 7
    out = tmp_path / "out"
    batch([profile, tmp_path / "in", "--out", out, "--num-cpus", "2"])
    decisions_equal(run_log, out / "surveys" / "twin" / "decisions.jsonl")


def test_refused_and_broken_frames_get_the_records_rgs_run_gives_them(tmp_path, rgs_bin):
    from conftest import demo_frames, rgs_run

    # Refused entries among timed frames: each a frame set of its own, as rgs run does.
    hostile = tmp_path / "in" / "hostile"
    demo_frames(hostile, 4, 5)
    os.symlink("/etc/passwd", hostile / "zz-link.jpg")  # refused: a link
    (hostile / "empty.jpg").write_bytes(b"")  # refused: empty
    # A frame that reads but does not decode (and has no time: matching goes by position).
    broken = tmp_path / "in" / "broken"
    demo_frames(broken, 3, 6)
    (broken / "frame-0001.jpg").write_bytes(b"not a jpeg at all")
    logs = {s.name: rgs_run(rgs_bin, s, tmp_path / "run" / s.name) for s in (hostile, broken)}
    causes = [r.get("fail_safe_cause") or "" for r in records(logs["hostile"])]
    assert sum("zz-link.jpg" in c for c in causes) == 1 and sum("empty.jpg" in c for c in causes) == 1
    causes = [r.get("fail_safe_cause") or "" for r in records(logs["broken"])]
    assert sum("frame-0001.jpg" in c for c in causes) == 1
    out = tmp_path / "out"
    batch([PROFILE, tmp_path / "in", "--out", out, "--num-cpus", "2"])
    for sid, log in logs.items():
        decisions_equal(log, out / "surveys" / sid / "decisions.jsonl")
    assert "root:" not in (out / "surveys" / "hostile" / "decisions.jsonl").read_text()

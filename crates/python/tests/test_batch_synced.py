"""rgs-batch reading a survey straight from the object storage `rgs sync` put it in (issue 23
§1): moto's S3 server on 127.0.0.1, the real `rgs sync`, the `rgs-batch` entry point. The
survey's frame copies are laid out as `outputs.frames` writes them (`frames/CAMERA/
CAMERA-SEQ.jpg` under `rgs run --out`, each with its capture time in EXIF: runtime/src/run/
copies.rs). The batch decides as `rgs run` decided on the same copies as files; an object
altered after the sync gets its frame's error record, and the job goes on."""

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import PROFILE, demo_frames, records, rgs_run
from skip_rule import skip

RGS_BATCH = Path(sys.executable).parent / "rgs-batch"
BUCKET = "reef-surveys"
# Everything rgs run and rgs-batch agree on (wall-clock fields and the frames' sources
# aside: the batch names each object's URI).
SAME = ["seq", "timestamp_ms", "gps", "missing_cameras", "analysis", "patch_classes", "coverage",
        "shadow", "fail_safe_cause", "provider", "hashes"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def s3_env():
    """moto's S3 server on a free port, with a bucket; the environment an operator gives
    `rgs sync` and rgs-batch (credentials and endpoint, never in the profile)."""
    try:
        import boto3  # noqa: F401
        import moto.server  # noqa: F401
    except ImportError:
        skip("moto[server] is not in the project's Python (cargo xtask setup installs it)")
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    env = dict(os.environ, AWS_ACCESS_KEY_ID="testing", AWS_SECRET_ACCESS_KEY="testing",
               AWS_REGION="us-east-1", AWS_ENDPOINT_URL=f"http://127.0.0.1:{port}")
    env.pop("AWS_PROFILE", None)
    deadline = time.monotonic() + 60
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            assert time.monotonic() < deadline, "moto never listened"
            time.sleep(0.2)
    import boto3

    client = boto3.client("s3", endpoint_url=env["AWS_ENDPOINT_URL"], region_name="us-east-1",
                          aws_access_key_id="testing", aws_secret_access_key="testing")
    client.create_bucket(Bucket=BUCKET)
    yield env, client
    proc.terminate()
    proc.wait(timeout=30)


def rgs_batch(args, env):
    r = subprocess.run([str(RGS_BATCH)] + [str(a) for a in args], capture_output=True, text=True, env=env)
    return r


def synced_survey(tmp_path: Path, rgs_bin: Path, env: dict, name: str, count: int, seed: int) -> Path:
    """A survey folder of `rgs run --out` with its frame copies, synced to the bucket;
    returns the copies' folder."""
    frames = demo_frames(tmp_path / f"{name}-camera", count, seed)
    survey = tmp_path / "boat" / name
    rgs_run(rgs_bin, frames, survey)
    copies = survey / "frames" / "down"
    copies.mkdir(parents=True)
    for i, f in enumerate(sorted(frames.glob("*.jpg"))):
        shutil.copy(f, copies / f"down-{i:06d}.jpg")
    r = subprocess.run([str(rgs_bin), "sync", str(survey), "--to", f"s3://{BUCKET}/2026", "--profile", str(PROFILE)],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    return copies


def test_a_synced_survey_is_decided_from_its_uri_as_rgs_run_decides_its_frames(tmp_path, rgs_bin, s3_env):
    env, client = s3_env
    if not RGS_BATCH.exists():
        pytest.fail(f"the rgs-batch entry point is not installed at {RGS_BATCH} (cargo xtask setup)")
    copies = synced_survey(tmp_path, rgs_bin, env, "survey-a", 6, 11)
    synced_survey(tmp_path, rgs_bin, env, "survey-b", 4, 12)
    # the reference: rgs run on the same copies as files
    want = records(rgs_run(rgs_bin, copies, tmp_path / "reference"))
    assert len(want) == 6

    # an object altered after the sync: its frame gets an error record, the others decide
    # (the last one: a frame without a trusted time is ordered last, as `rgs run` orders it)
    altered = "2026/survey-a/frames/down/down-000005.jpg"
    client.put_object(Bucket=BUCKET, Key=altered, Body=(copies / "down-000004.jpg").read_bytes())

    out = tmp_path / "batch"
    r = rgs_batch([PROFILE, f"s3://{BUCKET}/2026/survey-a", "--out", out, "--num-cpus", "2"], env)
    assert r.returncode == 0, r.stdout + r.stderr
    got = records(out / "surveys" / "survey-a" / "decisions.jsonl")
    assert len(got) == len(want) == 6
    for w, g in zip(want, got):
        src = g["frames"][0]["source"]
        assert src.startswith(f"s3://{BUCKET}/2026/survey-a/frames/down/down-"), src
        assert Path(w["frames"][0]["source"]).name == src.rsplit("/", 1)[-1]
        if src.endswith("down-000005.jpg"):
            assert g["decision"]["deploy"] is False and g["fail_safe_cause"], g
            assert "not the synced survey's" in g["fail_safe_cause"] and "rgs sync --verify" in g["fail_safe_cause"], g
            continue
        for k in SAME:
            assert w.get(k) == g.get(k), (w["seq"], k, w.get(k), g.get(k))
        dw, dg = dict(w["decision"]), dict(g["decision"])
        dw.pop("latency_us"), dg.pop("latency_us")
        assert dw == dg, w["seq"]

    # a prefix of synced surveys: each one, by its manifest's name
    out2 = tmp_path / "batch-all"
    r = rgs_batch([PROFILE, f"s3://{BUCKET}/2026", "--out", out2, "--num-cpus", "2"], env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert sorted(p.name for p in (out2 / "surveys").iterdir()) == ["survey-a", "survey-b"]
    assert len(records(out2 / "surveys" / "survey-b" / "decisions.jsonl")) == 4


def test_a_uri_without_a_synced_survey_or_frame_copies_is_one_message(tmp_path, rgs_bin, s3_env):
    env, client = s3_env
    if not RGS_BATCH.exists():
        pytest.fail(f"the rgs-batch entry point is not installed at {RGS_BATCH} (cargo xtask setup)")
    r = rgs_batch([PROFILE, f"s3://{BUCKET}/nothing-here", "--out", tmp_path / "o", "--num-cpus", "2"], env)
    assert r.returncode == 2, r.stderr
    assert f"s3://{BUCKET}/nothing-here: no synced survey" in r.stderr, r.stderr
    # a synced survey that kept no frame copies (a folder survey: its frames were files)
    frames = demo_frames(tmp_path / "cam", 2, 3)
    survey = tmp_path / "boat" / "no-copies"
    rgs_run(rgs_bin, frames, survey)
    s = subprocess.run([str(rgs_bin), "sync", str(survey), "--to", f"s3://{BUCKET}/other"],
                       capture_output=True, text=True, env=env)
    assert s.returncode == 0, s.stderr
    r = rgs_batch([PROFILE, f"s3://{BUCKET}/other/no-copies", "--out", tmp_path / "o2", "--num-cpus", "2"], env)
    assert r.returncode == 2, r.stderr
    assert "kept no frames to analyse" in r.stderr and "outputs.frames" in r.stderr, r.stderr
    assert not (tmp_path / "o2").exists() or not any((tmp_path / "o2").rglob("*.jsonl"))

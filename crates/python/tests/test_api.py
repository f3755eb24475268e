"""`import rgs`: load, analyze, decide, read_log, replay, through the same code as `rgs`."""

import ast
import hashlib
import os
import re
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import rgs
from conftest import PROFILE, ROOT, records


def test_plan_describes_the_profile():
    plan = rgs.load(PROFILE)
    assert plan.level == "patch"
    assert plan.classes == ["no_deploy", "coral", "deploy"]
    assert plan.cameras == ["down"]
    assert len(plan.hashes["model"]) == 64
    assert plan.provider == "cpu"


def test_a_refused_profile_raises_with_the_validators_diagnostics(tmp_path):
    text = PROFILE.read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text + "bogus_key: 1\n")
    with pytest.raises(rgs.ProfileError) as e:
        rgs.load(bad)
    d = [x for x in e.value.diagnostics if x.severity == "error"]
    assert d, e.value.diagnostics
    assert d[0].code == "unknown-key"
    assert d[0].file == str(bad)
    assert d[0].line == len(text.splitlines()) + 1 and d[0].column == 1
    assert "bogus_key" in d[0].path or "bogus_key" in d[0].message
    assert str(bad) in str(e.value) and "bogus_key" in e.value.report


def test_a_swapped_model_is_refused_as_by_rgs_run(tmp_path):
    # The profile pins its model by sha256: the same profile naming another model is refused
    # (the copy stays beside the original so that its other relative paths still resolve).
    text = PROFILE.read_text()
    # The profile's own model, whichever it is.
    m = re.search(r"path: (\.\./models/[^\s,}]+\.onnx)", text)
    assert m, "the profile names its model under ../models/"
    rel = m.group(1)
    swapped = tmp_path / "model.onnx"
    swapped.write_bytes((PROFILE.parent / rel).read_bytes() + b"\0")
    prof = PROFILE.parent / f".test-swapped-{os.getpid()}.yaml"
    prof.write_text(text.replace(f"path: {rel}", f"path: {swapped}"))
    try:
        with pytest.raises(rgs.ProfileError) as e:
            rgs.load(prof)
        assert any(d.code == "sha256-mismatch" for d in e.value.diagnostics), e.value.diagnostics
    finally:
        prof.unlink()


def test_a_plugin_that_cannot_run_the_profile_is_refused_at_load(tmp_path):
    # The one door: the image-level plugin on the patch-level profile is refused by
    # `rgs.load` with the finding `rgs validate` reports (classifier.level, line:column),
    # not at the first decision.
    text = PROFILE.read_text()
    m = re.search(r"path: \.\./plugins/dist/patch-threshold\.wasm\n\s*sha256: \"([0-9a-f]{64})\"", text)
    assert m, "the profile pins the patch-threshold plugin"
    image_level = ROOT / "plugins" / "dist" / "image-level.wasm"
    sha = hashlib.sha256(image_level.read_bytes()).hexdigest()
    prof = PROFILE.parent / f".test-image-level-{os.getpid()}.yaml"
    swapped = text.replace("../plugins/dist/patch-threshold.wasm", "../plugins/dist/image-level.wasm")
    # image-level takes no settings: only its level is what the profile gets wrong
    swapped = re.sub(r"\n  settings:\n    ratio: \w+", "", swapped.replace(m.group(1), sha))
    assert "ratio:" not in swapped
    prof.write_text(swapped)
    try:
        with pytest.raises(rgs.ProfileError) as e:
            rgs.load(prof)
        found = [d for d in e.value.diagnostics if d.code == "plugin-profile"]
        assert found, e.value.diagnostics
        assert found[0].path == "classifier.level" and found[0].line > 0, found[0]
        assert found[0].file == str(prof)
    finally:
        prof.unlink()


def test_analyze_takes_a_path_bytes_or_an_array(moorea):
    plan = rgs.load(PROFILE)
    f = sorted(moorea.glob("*.jpg"))[0]
    a = plan.analyze(f)
    assert a.probs.shape == (4, 7, 3) and a.probs.dtype == np.float32
    np.testing.assert_allclose(a.probs.sum(axis=-1), 1.0, atol=1e-5)
    assert a.argmax.shape == (4, 7)
    b = plan.analyze(f.read_bytes())
    assert np.array_equal(a.probs, b.probs)
    rgb = np.asarray(Image.open(f).convert("RGB"))
    c = plan.analyze(rgb)
    assert c.probs.shape == (4, 7, 3)
    # Pillow's JPEG decoder is not the runtime's: close, not identical (the bound and its
    # cause: test_science.py::test_an_array_differs_from_its_file_only_by_the_jpeg_decoder).
    assert np.abs(c.probs - a.probs).max() < 0.01
    assert np.array_equal(plan.analyze(plan.decode(f)).probs, a.probs)
    with pytest.raises(ValueError):
        plan.analyze(np.zeros((8, 8, 4), np.uint8))
    with pytest.raises(TypeError):
        plan.analyze(1234)


def test_a_bad_frame_raises_frame_error_naming_it():
    plan = rgs.load(PROFILE)
    with pytest.raises(rgs.FrameError, match="frame garbage.jpg: not a JPEG"):
        plan.analyze(b"definitely not an image", name="garbage.jpg")


def test_analyze_and_decide_give_what_rgs_run_logged(surveys):
    inp, logs = surveys
    plan = rgs.load(PROFILE)
    recs = records(logs["s3-moorea"])
    assert len(recs) == 6
    deploys = 0
    for r in recs:
        src = r["frames"][0]["source"]
        a = plan.analyze(src, camera="down")
        logged = np.array(r["analysis"]["cameras"][0]["probs"], np.float32)
        assert np.array_equal(a.probs.ravel(), logged), src
        d = plan.decide(a, seq=r["seq"], timestamp_ms=r.get("timestamp_ms"))
        assert (d.deploy, d.score, d.reason) == (
            r["decision"]["deploy"], np.float32(r["decision"]["score"]), r["decision"]["reason"],
        )
        deploys += d.deploy
    assert 0 < deploys < len(recs), "the photos should give both decisions"


def test_a_missing_camera_is_the_fail_safe_decision():
    plan = rgs.load(PROFILE)
    d = plan.decide([], missing=["down"])
    assert d.fail_safe and not d.deploy and "no analysis" in d.cause


def test_read_log_iterates_records_and_makes_tables(surveys):
    _, logs = surveys
    log = logs["s1-demo"]
    recs = list(rgs.read_log(log))
    assert recs == records(log)
    t = rgs.read_log(log).to_arrow()
    assert t.num_rows == len(recs)
    df = rgs.read_log(log).to_pandas()
    assert list(df["seq"]) == [r["seq"] for r in recs]
    assert list(df["deploy"]) == [r["decision"]["deploy"] for r in recs]
    assert df["lat"].notna().all()
    with pytest.raises(rgs.RgsError, match="no-such.jsonl"):
        rgs.read_log(log.parent / "no-such.jsonl")


def test_replay_with_the_recording_profile_is_identical(surveys, tmp_path):
    _, logs = surveys
    rep = rgs.replay(logs["s3-moorea"], rgs.load(PROFILE), tmp_path / "re.jsonl")
    assert rep["identical"] and rep["records"] == 6 and rep["redecided"] == 6
    assert len(records(tmp_path / "re.jsonl")) == 6


def test_onnxruntime_comes_from_the_installed_package(monkeypatch):
    monkeypatch.delenv("ORT_DYLIB_PATH", raising=False)
    path, where = rgs.onnxruntime_library()
    assert where == "onnxruntime package"
    assert Path(path).exists() and "onnxruntime" in path
    # ... and it is the library this process loaded (the test process loads no other).
    assert os.path.realpath(rgs.load(PROFILE).onnxruntime) == os.path.realpath(path)


def test_the_gil_is_released_while_the_model_runs(moorea):
    plan = rgs.load(PROFILE)
    data = sorted(moorea.glob("*.jpg"))[0].read_bytes()
    plan.analyze(data)  # load the model first
    ticks = 0
    done = threading.Event()

    def count():
        nonlocal ticks
        while not done.is_set():
            ticks += 1

    t = threading.Thread(target=count)
    t.start()
    try:
        start = time.monotonic()
        before = ticks
        for _ in range(3):
            plan.analyze(data)
        during = ticks - before
        elapsed = time.monotonic() - start
    finally:
        done.set()
        t.join()
    # A held GIL would stop the counter for the whole analysis.
    assert elapsed > 0.05 and during > 1000, (elapsed, during)


def test_the_stubs_name_what_the_module_has():
    import rgs._rgs as ext

    stub = ast.parse((Path(rgs.__file__).parent / "_rgs.pyi").read_text())
    stubbed = {n.name for n in stub.body if isinstance(n, (ast.ClassDef, ast.FunctionDef))}
    stubbed |= {t.id for n in stub.body if isinstance(n, (ast.AnnAssign,)) for t in [n.target]}
    public = {n for n in dir(ext) if not n.startswith("_")} | {"__version__"}
    assert public - {"Image"} <= stubbed | {"LogRecords"}, public - stubbed
    assert stubbed - {"Image"} <= public, stubbed - public
    for cls in ("Plan", "Analysis", "Decision", "Diagnostic"):
        node = next(n for n in stub.body if isinstance(n, ast.ClassDef) and n.name == cls)
        names = {getattr(b, "name", None) or getattr(getattr(b, "target", None), "id", None) for b in node.body}
        names = {n for n in names if n and not n.startswith("_")}
        have = {n for n in dir(getattr(ext, cls)) if not n.startswith("_")}
        assert have <= names, (cls, have - names)
        assert names <= have, (cls, names - have)


def test_path_bytes_and_array_give_rgs_analyzes_probabilities(moorea, rgs_bin, tmp_path):
    import json
    import subprocess

    # A PNG decodes to the same pixels everywhere, so the array case is exact too.
    png = tmp_path / "frame.png"
    Image.open(sorted(moorea.glob("*.jpg"))[1]).convert("RGB").save(png)
    out = subprocess.run(
        [str(rgs_bin), "analyze", "--profile", str(PROFILE), str(png)], capture_output=True, text=True,
    )
    assert out.returncode == 0, out.stderr
    ref = json.loads(out.stdout.splitlines()[0])
    want = np.array([p["probabilities"] for p in ref["patches"]], np.float32).reshape(ref["rows"], ref["cols"], -1)
    plan = rgs.load(PROFILE)
    for image in (png, png.read_bytes(), np.asarray(Image.open(png))):
        got = plan.analyze(image).probs
        assert np.array_equal(got, want), type(image)


def _noise(h: int = 512, w: int = 896) -> np.ndarray:
    return np.random.default_rng(25).integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_an_array_in_any_memory_order_is_read_as_its_c_ordered_copy():
    plan = rgs.load(PROFILE)
    rgb = _noise()
    want = plan.analyze(np.ascontiguousarray(rgb)).probs
    fortran = np.asfortranarray(rgb)
    assert fortran.flags.f_contiguous and not fortran.flags.c_contiguous
    assert np.array_equal(plan.analyze(fortran).probs, want), "Fortran order: bit for bit as its C copy"
    # A strided view into a larger array (not contiguous at all).
    big = np.zeros((rgb.shape[0] * 2, rgb.shape[1] * 2, 3), np.uint8)
    big[::2, ::2] = rgb
    view = big[::2, ::2]
    assert not view.flags.c_contiguous and not view.flags.f_contiguous
    assert np.array_equal(plan.analyze(view).probs, want)
    # Negative strides (a flipped frame, channels reversed): as their C-ordered copies.
    for v in (rgb[::-1, ::-1], rgb[:, :, ::-1], np.asfortranarray(rgb)[::-1]):
        assert any(s < 0 for s in v.strides)
        got = plan.analyze(v).probs
        assert np.array_equal(got, plan.analyze(np.ascontiguousarray(v)).probs), v.strides


BROADCAST_CHILD = r"""
import os, resource, sys
import numpy as np
import rgs

plan = rgs.load(sys.argv[1])
vm = next(int(l.split()[1]) * 1024 for l in open("/proc/self/status") if l.startswith("VmSize:"))
limit = vm + (384 << 20)  # what the process holds now, and 384 MiB more
resource.setrlimit(resource.RLIMIT_AS, (limit, resource.getrlimit(resource.RLIMIT_AS)[1]))
try:
    np.ones(1 << 30, np.uint8)  # the limit bites: 1 GiB cannot be had
    print("CONTROL-ALLOCATED")
except MemoryError:
    print("CONTROL-REFUSED")
view = np.broadcast_to(np.zeros((1, 1, 3), np.uint8), (60000, 60000, 3))  # 10.8 GB, none allocated
try:
    plan.analyze(view, name="huge")
except rgs.FrameError as e:
    print("REFUSED", e)
"""


def test_a_broadcast_view_over_the_pixel_limit_is_refused_before_any_copy():
    import subprocess
    import sys

    # A child process whose address space is bounded a few hundred MiB above what it holds
    # after loading the plan: a copy of the 10.8 GB view would fail (and abort it).
    r = subprocess.run([sys.executable, "-c", BROADCAST_CHILD, str(PROFILE)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "CONTROL-REFUSED" in r.stdout, r.stdout
    line = next((l for l in r.stdout.splitlines() if l.startswith("REFUSED")), "")
    assert "frame huge: the image is 60000 x 60000 = 3600000000 pixels" in line, r.stdout + r.stderr
    assert "max_pixels" in line and "refused before decoding" in line


def test_read_log_refuses_what_is_not_a_regular_file(tmp_path):
    for p in ("/dev/zero", tmp_path):
        with pytest.raises(rgs.RgsError, match="not a regular file") as e:
            rgs.read_log(p)
        assert str(p) in str(e.value)
    fifo = tmp_path / "log.fifo"
    os.mkfifo(fifo)
    # Refused at once (opened without blocking on a writer that never comes).
    with pytest.raises(rgs.RgsError, match="a FIFO, not a regular file") as e:
        rgs.read_log(fifo)
    assert str(fifo) in str(e.value)


def test_read_log_bounds_a_line_as_rgs_replay_does(tmp_path, surveys, rgs_bin):
    import subprocess

    _, logs = surveys
    good = open(logs["s1-demo"], "rb").read()
    log = tmp_path / "long.jsonl"
    with open(log, "wb") as fh:
        fh.write(good.splitlines(keepends=True)[0])
        fh.write(b"x" * (17 << 20) + b"\n")  # 17 MiB: over the 16 MiB bound
    it = iter(rgs.read_log(log))
    assert next(it)["seq"] == 0
    with pytest.raises(rgs.RgsError, match=r"long\.jsonl:2: not a valid record \(a line longer than 16777216 bytes\)"):
        next(it)
    r = subprocess.run(
        [str(rgs_bin), "replay", str(log), "--profile", str(PROFILE), "--out", str(tmp_path / "re.jsonl"),
         "--progress", "never"],
        capture_output=True, text=True,
    )
    assert r.returncode != 0 and "a line longer than 16777216 bytes" in r.stderr, r.stderr


def test_survey_folder_names_are_one_component_each():
    names = {i: rgs.survey_folder(i) for i in [".", "..", "a/b", "a_b", "a b", "a%2Fb", "x" * 300]}
    assert names["."] == "%2E" and names[".."] == "%2E%2E" and names["a_b"] == "a_b"
    assert len(set(names.values())) == len(names)
    assert all("/" not in n and n not in (".", "..") and len(n.encode()) <= 160 for n in names.values())
    with pytest.raises(ValueError, match="an empty survey id"):
        rgs.survey_folder("")


def test_read_frame_refuses_what_rgs_run_refuses(tmp_path):
    plan = rgs.load(PROFILE)
    folder = tmp_path / "in"
    folder.mkdir()
    frame = folder / "a.jpg"
    Image.fromarray(_noise(64, 64)).save(frame)
    assert plan.read_frame(frame, root=folder) == frame.read_bytes()
    assert plan.read_frame(frame) == frame.read_bytes()
    outside = tmp_path / "outside.jpg"
    outside.write_bytes(frame.read_bytes())
    passwd = open("/etc/passwd", "rb").read()
    os.symlink("/etc/passwd", folder / "passwd.jpg")
    os.symlink(outside, folder / "outside.jpg")
    for name in ("passwd.jpg", "outside.jpg"):
        p = folder / name
        for root in (folder, None):
            with pytest.raises(rgs.FrameError) as e:
                plan.read_frame(p, root=root)
            assert str(e.value) == f"frame {p}: refused: a symbolic link (not followed; frames must be regular files)"
            assert e.value.refused
            assert passwd[:16].decode(errors="replace") not in str(e.value)
    big = folder / "big.jpg"
    with open(big, "wb") as fh:
        fh.truncate(plan.max_frame_bytes + 1)  # sparse: its size says enough
    with pytest.raises(rgs.FrameError, match=r"refused: \d+ bytes, more than the limit .*; not read") as e:
        plan.read_frame(big, root=folder, source="big")
    assert str(e.value).startswith("frame big: ")
    os.mkfifo(folder / "fifo.jpg")
    with pytest.raises(rgs.FrameError, match="refused: a FIFO, not a regular file"):
        plan.read_frame(folder / "fifo.jpg", root=folder)
    # An object-store entry, judged from its metadata by the same rules and words.
    with pytest.raises(rgs.FrameError, match=r"^frame s3://b/k: refused: a directory, not a regular file$"):
        plan.check_object("s3://b/k", "Directory", None)
    with pytest.raises(rgs.FrameError, match="more than the limit"):
        plan.check_object("s3://b/k", "File", plan.max_frame_bytes + 1)
    plan.check_object("s3://b/k", "File", 10)


def test_a_file_that_is_no_image_is_named_by_its_size_not_its_bytes():
    plan = rgs.load(PROFILE)
    data = open("/etc/passwd", "rb").read()
    with pytest.raises(rgs.FrameError) as e:
        plan.analyze(data, name="p.jpg")
    msg = str(e.value)
    assert f"frame p.jpg: not a JPEG, PNG or TIFF image ({len(data)} bytes" in msg, msg
    assert " ".join(f"{b:02x}" for b in data[:8]) not in msg and data[:8].decode() not in msg

"""Science in Python (issue 23 §4): the decision log as wide pandas and labelled xarray
tables, batch analysis on the runtime's decode pipeline, α / settings sweeps through
`rgs.replay` without writing YAML, and the array-vs-file difference pinned.

Real parts throughout: the committed model on ONNX Runtime, the built policy plugins, logs
written by `rgs run`, and the Moorea photos of ../shared/data (tests that need them skip
with their reason, and fail under RGS_REQUIRE_DATA=1).
"""

import ast
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageOps

import rgs
from conftest import PROFILE, ROOT, demo_frames, records, rgs_run

SPATIAL = ROOT / "profiles" / "spatial-aggregation.yaml"
TWIN = ROOT / "profiles" / "two-camera-per-side.yaml"

# What today's flat table holds (rgs-batch's records.parquet has the same columns).
FLAT = [
    "seq", "written_at_ms", "timestamp_ms", "lat", "lon", "cameras", "sources", "missing_cameras",
    "policy", "deploy", "score", "reason", "fail_safe", "fail_safe_cause", "coverage", "drops",
    "late_by_ms", "provider", "total_ms", "inference_ms", "decide_ms", "profile_sha256",
    "model_sha256", "plugin_sha256", "record",
]


@pytest.fixture(scope="module")
def shadow_log(tmp_path_factory, rgs_bin) -> Path:
    """A survey through `spatial-aggregation.yaml`: a shadow policy beside the actuating one."""
    root = tmp_path_factory.mktemp("shadow")
    frames = demo_frames(root / "in", 8, 11)
    return rgs_run(rgs_bin, frames, root / "run", SPATIAL)


@pytest.fixture(scope="module")
def twin_log(tmp_path_factory, rgs_bin) -> Path:
    """Two cameras, per-side decisions and dispensers, one set without its starboard frame."""
    root = tmp_path_factory.mktemp("twin")
    survey = root / "in"
    demo_frames(survey / "port", 5, 3)
    demo_frames(survey / "starboard", 5, 4)
    (survey / "starboard" / "frame-0002.jpg").unlink()
    r = subprocess.run(
        [str(rgs_bin), "run", "--profile", str(TWIN), "--frames", f"port={survey / 'port'}",
         "--frames", f"starboard={survey / 'starboard'}", "--out", str(root / "run"), "--progress", "never"],
        capture_output=True, text=True,
    )
    assert r.returncode == 0, r.stderr
    return root / "run" / "decisions.jsonl"


def _probs(rec, camera):
    c = next(c for c in rec["analysis"]["cameras"] if c["id"] == camera)
    return np.array(c["probs"], np.float32).reshape(c["rows"], c["cols"], -1)


# --- to_pandas ---------------------------------------------------------------------------


def test_to_pandas_without_probs_keeps_the_flat_columns(shadow_log):
    df = rgs.read_log(shadow_log).to_pandas()
    assert list(df.columns) == FLAT
    assert len(df) == len(records(shadow_log)) > 0


def test_to_pandas_with_probs_has_every_probability_and_decision_as_a_column(shadow_log):
    recs = records(shadow_log)
    df = rgs.read_log(shadow_log).to_pandas(probs=True)
    assert list(df.columns[: len(FLAT)]) == FLAT and len(df) == len(recs) > 0
    classes = recs[0]["analysis"]["classes"]
    p_cols = [c for c in df.columns if c.startswith("p_")]
    assert len(p_cols) == 4 * 7 * len(classes)
    assert p_cols[:3] == [f"p_down_r0_c0_{k}" for k in classes]
    assert all(df[c].dtype == np.float32 for c in p_cols)
    shadow = recs[0]["shadow"][0]["policy"]
    for i, rec in enumerate(recs):
        row = df.iloc[i]
        p = _probs(rec, "down")
        got = np.array([row[f"p_down_r{r}_c{c}_{k}"] for r in range(4) for c in range(7) for k in classes],
                       np.float32).reshape(4, 7, -1)
        assert np.array_equal(got, p), rec["seq"]
        s = rec["shadow"][0]
        assert row[f"shadow_{shadow}_deploy"] == s["deploy"]
        assert np.float32(row[f"shadow_{shadow}_score"]) == np.float32(s["score"])
        assert row[f"shadow_{shadow}_reason"] == s["reason"]
        a = rec["actuation"][0]
        assert row[f"actuation_{a['dispenser']}_outcome"] == a["outcome"]
        assert row[f"actuation_{a['dispenser']}_triggered"] == a["triggered"]
        assert row[f"actuation_{a['dispenser']}_inventory_left"] == a["inventory_left"]
    # real columns, not JSON text: they compute
    assert str(df[f"shadow_{shadow}_deploy"].dtype) == "boolean"
    assert df[f"shadow_{shadow}_deploy"].sum() == sum(r["shadow"][0]["deploy"] for r in recs)
    outcomes = df["actuation_boat_outcome"].value_counts().to_dict()
    assert sum(outcomes.values()) == len(recs) and set(outcomes) <= {"deployed", "no-deploy", "too-close"}
    assert rgs.read_log(shadow_log).to_arrow(probs=True).num_columns == len(df.columns)


def test_to_pandas_with_probs_per_side_and_a_missing_camera(twin_log):
    recs = records(twin_log)
    df = rgs.read_log(twin_log).to_pandas(probs=True)
    assert len(df) == len(recs) == 5
    gap = [i for i, r in enumerate(recs) if r.get("missing_cameras") == ["starboard"]]
    assert len(gap) == 1
    i = gap[0]
    star = [c for c in df.columns if c.startswith("p_starboard_")]
    port = [c for c in df.columns if c.startswith("p_port_")]
    assert len(star) == len(port) == 84
    assert df.loc[i, star].isna().all() and df.loc[i, port].notna().all()
    assert df.drop(index=i)[star].notna().all().all()
    with_sides = 0
    for j, rec in enumerate(recs):
        sides = {s["side"]: s for s in rec["decision"].get("per_side") or []}
        with_sides += bool(sides)
        if not sides:  # a set decided on one camera has no per-side decisions: <NA>
            assert df.loc[j, ["side_port_deploy", "side_starboard_deploy"]].isna().all()
        for side, s in sides.items():
            assert df.loc[j, f"side_{side}_deploy"] == s["deploy"]
            assert np.float32(df.loc[j, f"side_{side}_score"]) == np.float32(s["score"])
        for a in rec["actuation"]:
            assert df.loc[j, f"actuation_{a['dispenser']}_outcome"] == a["outcome"]
    assert with_sides == len(recs) - 1
    assert {"side_port_deploy", "side_starboard_deploy", "actuation_port_outcome",
            "actuation_starboard_outcome"} <= set(df.columns)


# --- to_xarray ---------------------------------------------------------------------------


def test_to_xarray_labels_probabilities_by_set_camera_row_col_class(twin_log):
    recs = records(twin_log)
    ds = rgs.read_log(twin_log).to_xarray()
    p = ds["probs"]
    assert p.dims == ("set", "camera", "row", "col", "class")
    assert p.shape == (len(recs), 2, 4, 7, 3) and p.dtype == np.float32
    assert list(ds["camera"].values) == ["port", "starboard"]
    assert list(ds["class"].values) == recs[0]["analysis"]["classes"]
    assert list(ds["seq"].values) == [r["seq"] for r in recs]
    checked = 0
    for i, rec in enumerate(recs):
        for c in rec["analysis"]["cameras"]:
            assert np.array_equal(p.isel(set=i).sel(camera=c["id"]).values, _probs(rec, c["id"]))
            checked += 1
        for cam in rec.get("missing_cameras") or []:
            assert np.isnan(p.isel(set=i).sel(camera=cam).values).all()
        assert bool(ds["deploy"][i]) == rec["decision"]["deploy"]
        assert ds["score"].values[i] == np.float32(rec["decision"]["score"])
        assert ds["reason"].values[i] == rec["decision"]["reason"]
        for s in rec["decision"].get("per_side") or []:
            assert ds["side_deploy"].sel(side=s["side"]).values[i] == float(s["deploy"])
        for a in rec["actuation"]:
            assert ds["outcome"].sel(dispenser=a["dispenser"]).values[i] == a["outcome"]
            assert ds["triggered"].sel(dispenser=a["dispenser"]).values[i] == float(a["triggered"])
    assert checked == 2 * len(recs) - 1
    # selection by seq, and the tidy long form
    last = recs[-1]
    assert bool(ds.sel(seq=last["seq"])["deploy"]) == last["decision"]["deploy"]
    long = p.to_dataframe().dropna()
    assert len(long) == checked * 4 * 7 * 3


def test_to_xarray_has_the_shadow_decisions(shadow_log):
    recs = records(shadow_log)
    ds = rgs.read_log(shadow_log).to_xarray()
    names = [s["policy"] for s in recs[0]["shadow"]]
    assert list(ds["shadow"].values) == names and len(names) == 1
    sd = ds["shadow_deploy"].sel(shadow=names[0]).values
    assert list(sd) == [float(r["shadow"][0]["deploy"]) for r in recs]
    assert ds["shadow_reason"].sel(shadow=names[0]).values[0] == recs[0]["shadow"][0]["reason"]
    assert int(ds["drops"].sum()) == sum(1 for r in recs for a in r["actuation"] if a["triggered"])


# --- analyze_many ------------------------------------------------------------------------


def test_analyze_many_gives_what_analyze_gives_and_keeps_going_past_bad_frames(moorea, tmp_path, capsys):
    plan = rgs.load(PROFILE)
    photos = sorted(moorea.glob("*.jpg"))
    assert len(photos) >= 10
    broken = tmp_path / "broken.jpg"
    broken.write_bytes(photos[0].read_bytes()[:5000])  # a truncated JPEG
    link = tmp_path / "link.jpg"
    link.symlink_to(photos[1])
    items = [*photos[:4], tmp_path / "absent.jpg", broken, b"not an image", link, *photos[4:8],
             np.asarray(Image.open(photos[8]).convert("RGB"))]
    got = plan.analyze_many(items, progress=True)
    assert len(got) == len(items)
    bad = {i: r for i, r in enumerate(got) if isinstance(r, rgs.FrameError)}
    assert sorted(bad) == [4, 5, 6, 7], bad
    assert "absent.jpg" in str(bad[4]) and bad[4].source == str(tmp_path / "absent.jpg")
    assert str(bad[5]).startswith(f"frame {broken}: ")
    assert "not a JPEG, PNG or TIFF" in str(bad[6]) and bad[6].source == "<bytes 6>"
    assert "symbolic link" in str(bad[7]) and bad[7].refused
    assert [e.index for e in bad.values()] == [4, 5, 6, 7]
    good = [(i, r) for i, r in enumerate(got) if i not in bad]
    assert len(good) == 9
    for i, a in good:
        one = plan.analyze(items[i])
        assert isinstance(a, rgs.Analysis)
        assert np.array_equal(a.probs, one.probs), i
        assert a.source == one.source or isinstance(items[i], np.ndarray)
    err = capsys.readouterr().err
    assert re.search(r"analysed 13/13 frames, 4 failed, [\d.]+ frames/s\n$", err), err


def test_analyze_many_progress_callback_and_workers(moorea):
    plan = rgs.load(PROFILE)
    photos = sorted(moorea.glob("*.jpg"))[:5]
    calls = []
    one = plan.analyze_many(photos, workers=1, progress=lambda done, total, failed: calls.append((done, total, failed)))
    assert calls and calls[-1] == (5, 5, 0)
    assert all(a <= b for (a, _, _), (b, _, _) in zip(calls, calls[1:]))
    two = plan.analyze_many(photos, workers=2)
    assert len(one) == len(two) == 5
    assert all(np.array_equal(a.probs, b.probs) for a, b in zip(one, two))
    assert plan.analyze_many([]) == []
    with pytest.raises(ValueError, match="workers"):
        plan.analyze_many(photos, workers=0)
    with pytest.raises(TypeError):
        plan.analyze_many([photos[0], 1234])

    def stop(done, total, failed):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        plan.analyze_many(photos, progress=stop)


# --- replay sweeps -----------------------------------------------------------------------


def _profile_with(text_from: Path, name: str, pattern: str, repl: str) -> Path:
    text = text_from.read_text()
    new, n = re.subn(pattern, repl, text)
    assert n == 1, pattern
    p = text_from.parent / f".test-{name}-{os.getpid()}.yaml"
    p.write_text(new)
    return p


def test_replay_sweeps_alpha_as_a_profile_file_would(surveys, rgs_bin, tmp_path):
    _, logs = surveys
    log = logs["s3-moorea"]
    plan = rgs.load(PROFILE)
    same = rgs.replay(log, plan, alpha=0.4)
    assert same["identical"] and same["override"] == {"alpha": 0.4, "settings": None}
    assert same["alpha"] == pytest.approx(0.4) and same["settings"] == {"ratio": "paper"}
    assert rgs.replay(log, plan)["override"] is None
    assert rgs.replay(log, plan, alpha=np.float32(0.4))["identical"]  # a numpy scalar is its value
    deploys = []
    for alpha in (0.05, 0.4, 3.0 / 4.0, 0.95):
        r = rgs.replay(log, plan, alpha=np.float64(alpha), out=tmp_path / f"a{alpha}.jsonl")
        assert r["override"]["alpha"] == alpha and r["alpha"] == pytest.approx(alpha)
        assert r["redecided"] == 6
        # what `rgs replay` gives with a profile file holding that α
        prof = _profile_with(PROFILE, f"alpha-{alpha}", r"\n  alpha: 0\.4\n", f"\n  alpha: {alpha}\n")
        try:
            cli = subprocess.run(
                [str(rgs_bin), "replay", str(log), "--profile", str(prof), "--out",
                 str(tmp_path / f"cli{alpha}.jsonl"), "--progress", "never"],
                capture_output=True, text=True,
            )
        finally:
            prof.unlink()
        assert cli.returncode in (0, 1), cli.stderr
        ours = [(x["seq"], x["decision"]) for x in records(tmp_path / f"a{alpha}.jsonl")]
        theirs = [(x["seq"], x["decision"]) for x in records(tmp_path / f"cli{alpha}.jsonl")]
        for (s1, d1), (s2, d2) in zip(ours, theirs):
            d1.pop("latency_us"), d2.pop("latency_us")
            assert (s1, d1) == (s2, d2)
        assert len(ours) == len(theirs) == 6
        deploys.append(r["deploys_replayed"])
    assert deploys == sorted(deploys, reverse=True) and deploys[0] > deploys[-1], deploys


def test_an_override_is_refused_with_the_diagnostic_a_profile_file_gets(surveys):
    _, logs = surveys
    plan = rgs.load(PROFILE)
    cases = [
        ({"alpha": 1.5}, r"\n  alpha: 0\.4\n", "\n  alpha: 1.5\n"),
        ({"alpha": "high"}, r"\n  alpha: 0\.4\n", "\n  alpha: high\n"),
        ({"alpha": True}, r"\n  alpha: 0\.4\n", "\n  alpha: true\n"),
        ({"settings": {"ratio": "bogus"}}, r"\n    ratio: paper\n", "\n    ratio: bogus\n"),
        ({"settings": {"extra": 1}}, r"\n    ratio: paper\n", "\n    ratio: paper\n    extra: 1\n"),
    ]
    for i, (override, pattern, repl) in enumerate(cases):
        prof = _profile_with(PROFILE, f"refused-{i}", pattern, repl)
        try:
            with pytest.raises(rgs.ProfileError) as want:
                rgs.load(prof)
        finally:
            prof.unlink()
        with pytest.raises(rgs.ProfileError) as got:
            rgs.replay(logs["s3-moorea"], plan, **override)
        w = [(d.severity, d.code, d.path, d.message) for d in want.value.diagnostics]
        g = [(d.severity, d.code, d.path, d.message) for d in got.value.diagnostics]
        assert w and g == w, (override, g, w)
        # the line and column of the key in the plan's own profile (an added key: its parent's)
        pos_w = [(d.line, d.column) for d in want.value.diagnostics]
        pos_g = [(d.line, d.column) for d in got.value.diagnostics]
        if "extra" not in json.dumps(override):
            assert pos_g == pos_w, (override, pos_g, pos_w)
        assert all(d.file == str(PROFILE) for d in got.value.diagnostics)
        assert "with the override" in str(got.value)
        with pytest.raises(rgs.ProfileError):
            plan.with_decision(**override)
    with pytest.raises(ValueError):
        rgs.replay(logs["s3-moorea"], plan, alpha=float("nan"))


def test_with_decision_shares_the_model_and_decides_with_the_override(moorea):
    plan = rgs.load(PROFILE)
    photos = sorted(moorea.glob("*.jpg"))[:6]
    analyses = plan.analyze_many(photos)
    assert plan.overrides is None and plan.alpha == pytest.approx(0.4)
    low, high = plan.with_decision(alpha=0.0), plan.with_decision(alpha=1.0)
    assert low.overrides == {"alpha": 0.0, "settings": None} and high.alpha == 1.0
    assert low.with_decision(settings={"ratio": "research"}).overrides == {
        "alpha": 0.0, "settings": {"ratio": "research"}}
    d_low = [low.decide(a) for a in analyses]
    d_high = [high.decide(a) for a in analyses]
    assert sum(d.deploy for d in d_low) >= sum(d.deploy for d in d_high)
    assert all("0.000" in d.reason for d in d_low) and all("1.000" in d.reason for d in d_high)
    # the derived plan analyses with the same model
    assert np.array_equal(low.analyze(photos[0]).probs, analyses[0].probs)


# --- array vs file -----------------------------------------------------------------------

# Measured on the 17 Moorea photos (1880-1972 px square, 4:4:4 JPEGs, EXIF orientation 1,
# decoded at full resolution): the runtime's JPEG decoder (zune-jpeg) and Pillow's
# (libjpeg-turbo) differ by at most 3 levels on under 1 % of the pixel values, and the
# probabilities by at most 0.0054 (0.0016 on the first photo). Pinned with headroom:
PIXEL_BOUND = 4
PROB_BOUND = 0.01


def test_an_array_differs_from_its_file_only_by_the_jpeg_decoder(moorea):
    plan = rgs.load(PROFILE)
    photos = sorted(moorea.glob("*.jpg"))
    worst = 0.0
    for f in photos:
        a = plan.analyze(f)
        assert a.decode_scale == 1 and a.orientation == 1
        ours = plan.decode(f)
        assert ours.shape == (a.height, a.width, 3) and ours.dtype == np.uint8
        # The runtime's own pixels as an array: bit for bit the file's analysis.
        assert np.array_equal(plan.analyze(ours).probs, a.probs), f.name
        pil = np.asarray(Image.open(f).convert("RGB"))
        px = np.abs(pil.astype(np.int16) - ours.astype(np.int16))
        assert px.max() <= PIXEL_BOUND and (px > 0).mean() < 0.05, (f.name, px.max())
        diff = float(np.abs(plan.analyze(pil).probs - a.probs).max())
        worst = max(worst, diff)
    assert len(photos) == 17
    assert 0 < worst <= PROB_BOUND, worst


def test_exif_orientation_is_applied_to_a_file_and_not_to_an_array(moorea, tmp_path):
    plan = rgs.load(PROFILE)
    src = Image.open(sorted(moorea.glob("*.jpg"))[0]).convert("RGB")
    src = src.resize((src.width, src.height * 3 // 4))  # not square: a rotation shows
    exif = Image.Exif()
    exif[0x0112] = 6  # rotate 90° clockwise to display
    f = tmp_path / "rotated.jpg"
    src.save(f, quality=95, exif=exif)
    a = plan.analyze(f)
    assert a.orientation == 6 and (a.width, a.height) == (src.height, src.width)
    raw = np.asarray(Image.open(f).convert("RGB"))  # Pillow does not rotate by itself
    assert raw.shape[:2] == (src.height, src.width)
    upright = np.asarray(ImageOps.exif_transpose(Image.open(f)).convert("RGB"))
    assert plan.decode(f).shape == upright.shape
    assert np.array_equal(plan.analyze(plan.decode(f)).probs, a.probs)
    assert float(np.abs(plan.analyze(upright).probs - a.probs).max()) <= PROB_BOUND
    # the unrotated array is another image to the model: its patches are other places
    assert float(np.abs(plan.analyze(raw).probs - a.probs).max()) > PROB_BOUND


# Measured on 4 Moorea photos resized to 5303 x 3043 (the paper's frame size; decoded at
# 1/2 since every 4 x 7 cell stays over 256 px there): the file's probabilities and those
# of its full-resolution pixels as an array differ by at most 0.0146. The parity test of
# rgs-infer bounds each against the research code by 0.03.
DCT_BOUND = 0.03


def test_a_large_jpeg_is_decoded_at_a_reduced_scale_that_an_array_does_not_get(moorea, tmp_path):
    plan = rgs.load(PROFILE)
    worst = 0.0
    for i, p in enumerate(sorted(moorea.glob("*.jpg"))[:2]):
        f = tmp_path / f"big{i}.jpg"
        Image.open(p).convert("RGB").resize((5303, 3043), Image.BICUBIC).save(f, quality=92)
        a = plan.analyze(f)
        assert a.decode_scale == 2 and (a.width, a.height) == (5303, 3043)
        assert plan.decode(f, reduced=True).shape == (1522, 2652, 3)
        full = plan.decode(f)
        assert full.shape == (3043, 5303, 3)
        worst = max(worst, float(np.abs(plan.analyze(full).probs - a.probs).max()))
    assert 0 < worst <= DCT_BOUND, worst


# --- stubs -------------------------------------------------------------------------------


def test_every_public_item_of_the_stubs_has_a_docstring():
    stub = ast.parse((Path(rgs.__file__).parent / "_rgs.pyi").read_text())
    missing, seen = [], 0

    def visit(body, prefix=""):
        nonlocal seen
        for i, n in enumerate(body):
            if isinstance(n, (ast.ClassDef, ast.FunctionDef)) and not n.name.startswith("_"):
                seen += 1
                if not ast.get_docstring(n):
                    missing.append(prefix + n.name)
                if isinstance(n, ast.ClassDef):
                    visit(n.body, prefix + n.name + ".")
            elif isinstance(n, ast.AnnAssign) and not n.target.id.startswith("_"):
                seen += 1
                nxt = body[i + 1] if i + 1 < len(body) else None
                doc = isinstance(nxt, ast.Expr) and isinstance(getattr(nxt, "value", None), ast.Constant)
                if not doc:
                    missing.append(prefix + n.target.id)

    visit(stub.body)
    assert seen > 40 and not missing, missing

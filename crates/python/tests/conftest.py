"""Fixtures of the `rgs` package's tests: the rgs binary, the real reef data, and surveys
run once through `rgs run` for the tests to compare against.

A test whose data or tool is absent skips with its reason in the summary, and fails
instead under RGS_REQUIRE_DATA=1 (`.ci/run` sets it): tests/common/skip_rule.py.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
PROFILE = ROOT / "profiles" / "patch-threshold.yaml"
# The one skip rule of the Python tests: tests/common/skip_rule.py.
sys.path.insert(0, str(ROOT / "tests" / "common"))
from skip_rule import show_skips, skip  # noqa: E402


def pytest_configure(config):
    show_skips(config)


@pytest.fixture(scope="session")
def rgs_bin() -> Path:
    p = Path(os.environ.get("RGS_BIN", ROOT / "target" / "debug" / "rgs"))
    if not p.exists():
        skip(f"the rgs binary is not built at {p} (cargo build -p rgs, or set RGS_BIN)")
    return p


@pytest.fixture(scope="session")
def moorea() -> Path:
    d = Path(os.environ.get("RGS_DATA", ROOT.parent / "shared" / "data")) / "moorea-mcr-lter" / "images"
    if not d.is_dir() or not any(d.glob("*.jpg")):
        skip(f"real reef photos not found at {d} (set RGS_DATA or place shared/data beside the checkout)")
    return d


def demo_frames(out: Path, count: int, seed: int) -> Path:
    """Synthetic survey frames with EXIF time and GPS (demo/make_frames.py)."""
    subprocess.run(
        [sys.executable, str(ROOT / "demo" / "make_frames.py"), str(out), "--count", str(count),
         "--seed", str(seed), "--width", "896", "--height", "512"],
        check=True, capture_output=True,
    )
    return out


def rgs_run(rgs_bin: Path, frames: Path, out: Path, profile: Path = PROFILE) -> Path:
    r = subprocess.run(
        [str(rgs_bin), "run", "--profile", str(profile), "--frames", str(frames), "--out", str(out),
         "--progress", "never"],
        capture_output=True, text=True,
    )
    assert r.returncode == 0, r.stderr
    return out / "decisions.jsonl"


@pytest.fixture(scope="session")
def surveys(tmp_path_factory, rgs_bin, moorea):
    """Three surveys (two synthetic, one of real Moorea photos: copies, since `rgs run`
    refuses links by default), each run once through `rgs run`: `(root, {id: log})`."""
    root = tmp_path_factory.mktemp("surveys")
    inp = root / "in"
    demo_frames(inp / "s1-demo", 10, 1)
    demo_frames(inp / "s2-demo", 8, 2)
    (inp / "s3-moorea").mkdir(parents=True)
    for p in sorted(moorea.glob("*.jpg"))[:6]:
        shutil.copy(p, inp / "s3-moorea" / p.name)
    logs = {s.name: rgs_run(rgs_bin, s, root / "run" / s.name) for s in sorted(inp.iterdir())}
    for log in logs.values():
        assert sum(1 for _ in open(log)) > 0
    return inp, logs


def records(log: Path) -> list:
    return [json.loads(line) for line in open(log) if line.strip()]

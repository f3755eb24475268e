import os
import sys
from pathlib import Path

import pytest

TRAINING = Path(__file__).resolve().parents[1]
ROOT = TRAINING.parent
MODELS = ROOT / "models"
sys.path.insert(0, str(TRAINING))

from rgs_train.dataset import data_root_default  # noqa: E402

# The one skip rule of the Python tests, as the Rust tests' `tests/common/skip.rs`: a test
# whose real data is absent skips with its reason in the run's summary, and fails instead
# under RGS_REQUIRE_DATA=1 (`.ci/run` sets it: CI has ../shared).
REQUIRE_VAR = "RGS_REQUIRE_DATA"


def required() -> bool:
    return os.environ.get(REQUIRE_VAR) == "1"


def skip(why: str):
    """Skips the calling test (visibly) or, under RGS_REQUIRE_DATA=1, fails it."""
    if required():
        pytest.fail(f"{REQUIRE_VAR}=1 but {why}", pytrace=False)
    pytest.skip(f"{why} ({REQUIRE_VAR}=1 makes this a failure)")


def pytest_configure(config):
    # Skip reasons are listed in the short summary even without `-rs`: a skip is never silent.
    chars = config.option.reportchars or ""
    if not any(c in chars for c in "sSaA"):
        config.option.reportchars = chars + "s"


@pytest.fixture(scope="session")
def data_root():
    d = data_root_default()
    if not (d / "moorea-mcr-lter" / "all_annotations.csv").exists():
        skip(f"real reef data not found at {d} (set RGS_DATA or place shared/data beside the checkout)")
    return d

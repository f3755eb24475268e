import sys
from pathlib import Path

import pytest

TRAINING = Path(__file__).resolve().parents[1]
ROOT = TRAINING.parent
MODELS = ROOT / "models"
sys.path.insert(0, str(TRAINING))

from rgs_train.dataset import data_root_default  # noqa: E402

# The one skip rule of the Python tests: tests/common/skip_rule.py.
sys.path.insert(0, str(ROOT / "tests" / "common"))
from skip_rule import REQUIRE_VAR, required, show_skips, skip  # noqa: E402,F401


def pytest_configure(config):
    show_skips(config)


@pytest.fixture(scope="session")
def data_root():
    d = data_root_default()
    if not (d / "moorea-mcr-lter" / "all_annotations.csv").exists():
        skip(f"real reef data not found at {d} (set RGS_DATA or place shared/data beside the checkout)")
    return d

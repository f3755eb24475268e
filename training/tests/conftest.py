import os
import sys
from pathlib import Path

import pytest

TRAINING = Path(__file__).resolve().parents[1]
ROOT = TRAINING.parent
MODELS = ROOT / "models"
sys.path.insert(0, str(TRAINING))

from rgs_train.dataset import data_root_default  # noqa: E402


@pytest.fixture(scope="session")
def data_root():
    d = data_root_default()
    if not (d / "moorea-mcr-lter" / "all_annotations.csv").exists():
        msg = f"real reef data not found at {d} (set RGS_DATA or place shared/data beside the checkout)"
        if os.environ.get("RGS_REQUIRE_DATA") == "1":
            pytest.fail(f"{msg}, and RGS_REQUIRE_DATA=1 forbids skipping")
        pytest.skip(f"{msg}: real-data test skipped")
    return d

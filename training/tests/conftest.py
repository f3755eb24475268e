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
        msg = f"real reef data not found at {d} (set RGS_DATA or place shared/data beside the checkout): real-data test skipped"
        print(msg)
        pytest.skip(msg)
    return d

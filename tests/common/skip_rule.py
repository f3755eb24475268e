"""The one skip rule of the project's Python tests (`training/tests`, `crates/python/tests`),
as `tests/common/skip.rs` is for the Rust tests: a test whose real data or tool is absent
skips with its reason in the run's summary, and fails instead under RGS_REQUIRE_DATA=1
(`.ci/run` sets it: CI has ../shared). Each conftest imports it from here."""

import os

import pytest

REQUIRE_VAR = "RGS_REQUIRE_DATA"


def required() -> bool:
    return os.environ.get(REQUIRE_VAR) == "1"


def skip(why: str):
    """Skips the calling test (visibly) or, under RGS_REQUIRE_DATA=1, fails it."""
    if required():
        pytest.fail(f"{REQUIRE_VAR}=1 but {why}", pytrace=False)
    pytest.skip(f"{why} ({REQUIRE_VAR}=1 makes this a failure)")


def show_skips(config) -> None:
    """Lists skip reasons in the short summary even without `-rs`: a skip is never silent."""
    chars = config.option.reportchars or ""
    if not any(c in chars for c in "sSaA"):
        config.option.reportchars = chars + "s"

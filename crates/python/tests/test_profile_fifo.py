"""`rgs.load` on a profile path that is not a regular file (a FIFO, a socket, a directory,
a character device): refused at once, the error naming the path and what it is, through
the same reader as `rgs validate` and `rgs run` (crates/profile/src/load.rs `read_file`).

Each load runs in a child Python so that a load that blocks (opening a FIFO for reading
waits for a writer) fails the test instead of hanging it: the child is killed at the
deadline and the test fails; a refused load exits on its own."""

import importlib.util
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from skip_rule import skip

CHILD = """
import sys
import rgs
try:
    rgs.load(sys.argv[1])
except Exception as e:
    print(type(e).__name__ + ": " + str(e))
    sys.exit(3)
print("loaded")
"""


def load_in_child(path: Path) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(
            [sys.executable, "-c", CHILD, str(path)], capture_output=True, text=True, timeout=120
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"rgs.load({path}) did not return: it blocked on the file")


@pytest.fixture(scope="module")
def installed():
    if importlib.util.find_spec("rgs") is None:
        skip("the rgs package is not installed in this Python (cargo xtask setup builds it)")


@pytest.mark.parametrize("kind", ["FIFO", "socket", "directory", "character device"])
def test_a_profile_that_is_not_a_regular_file_is_refused_at_once(tmp_path, installed, kind):
    p = tmp_path / "x.yaml"
    keep = None
    if kind == "FIFO":
        os.mkfifo(p)
    elif kind == "socket":
        keep = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        keep.bind(str(p))
    elif kind == "directory":
        p.mkdir()
    else:
        p = Path("/dev/zero")
    try:
        r = load_in_child(p)
    finally:
        if keep is not None:
            keep.close()
    assert r.returncode == 3, r.stdout + r.stderr
    assert str(p) in r.stdout and f"it is a {kind}, not a regular file" in r.stdout, r.stdout

"""A hostile Python policy plugin for the host's tests: on frame 1 it tries, per its
`try` setting, to reach something the deny-all WASI context must not give it, and
reports what it got in its decision's reason. On every other frame it decides
normally ("ok", deploy), so a test sees the next frame recover.
"""

import json
import os
import random
import time

from componentize_py_types import Err
from wit_world import exports
from wit_world.exports.policy import Decision, Level, PluginMetadata

_try = "nothing"


def attempt(what):
    if what == "read-file":
        for path in ("/etc/hostname", "/etc/passwd", "/proc/self/environ", "."):
            try:
                with open(path, "rb") as f:
                    return f"read {path}: {len(f.read())} bytes"
            except OSError as e:
                last = f"{path}: {e}"
        raise Err(f"no file readable ({last})")
    if what == "list-dir":
        try:
            return f"listed /: {os.listdir('/')}"
        except OSError as e:
            raise Err(f"cannot list /: {e}")
    if what == "write-file":
        try:
            with open("/tmp/rgs-nosy-was-here", "w") as f:
                f.write("x")
            return "wrote /tmp/rgs-nosy-was-here"
        except OSError as e:
            raise Err(f"cannot write: {e}")
    if what == "socket":
        # componentize-py's CPython has no `socket` module (ModuleNotFoundError); were
        # one there, the host's context denies TCP, UDP and name lookup anyway.
        try:
            import socket

            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.connect(("127.0.0.1", 22))
            return "connected to 127.0.0.1:22"
        except Exception as e:  # noqa: BLE001 - any failure is the expected outcome
            raise Err(f"cannot connect: {type(e).__name__}: {e}")
    if what == "env":
        return f"env has {len(os.environ)} variables"
    if what == "clock-random":
        return (
            f"time {time.time():.3f} monotonic {time.monotonic_ns()} "
            f"random {random.random():.12f} urandom {os.urandom(8).hex()}"
        )
    if what == "spin":
        while True:
            pass
    if what == "hog":
        blocks = []
        while True:
            blocks.append(bytearray(8 << 20))
    if what == "raise":
        raise ValueError("a bug in the researcher's code")
    return "nothing tried"


class Policy(exports.Policy):
    def metadata(self):
        return PluginMetadata(
            name="nosy-py",
            version="0.1.0",
            levels=[Level.PATCH, Level.IMAGE],
            settings_schema=json.dumps({"type": "object"}),
            needs_alpha=False,
        )

    def init(self, settings, assets):
        global _try
        _try = json.loads(settings).get("try", "nothing")

    def decide(self, analysis):
        if analysis.frame_index == 1:
            got = attempt(_try)
            return Decision(deploy=False, score=0.0, sides=[], coverage=None, reason=got)
        return Decision(deploy=True, score=0.5, sides=[], coverage=None, reason="ok")

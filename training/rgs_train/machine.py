"""The machine a run's timings were measured on, as its results JSON and card name it."""

from __future__ import annotations

import os
import platform


def machine() -> str:
    """CPU model, logical CPUs and the run's niceness, and the operating system."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    nice = os.nice(0)
    return f"{cpu}, {os.cpu_count()} logical CPUs (shared with other jobs, training under nice -n {nice or 10}), {platform.system()}"

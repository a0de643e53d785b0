"""The machine description every benchmark writes beside its numbers."""

from __future__ import annotations

import os
import platform
from pathlib import Path

import mujoco


def describe_machine() -> dict[str, object]:
    """CPU model, logical CPUs, 1-minute load average and software versions."""
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "platform": platform.platform(),
    }

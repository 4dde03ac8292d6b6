# SPDX-License-Identifier: GPL-3.0-or-later
"""The machine a run was measured on: timings mean nothing without it."""

import os
import platform


def cpu_model():
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_average():
    """The 1-minute load average (None where the system has none): the machine may be
    shared, and other work slows every render."""
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None


def describe():
    import numpy

    return {"cpu": cpu_model(), "cores": os.cpu_count(), "system": platform.platform(),
            "python": platform.python_version(), "numpy": numpy.__version__,
            "load_average_start": load_average()}

# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench renders``' progress lines on stderr, each with the seconds since the command
started (the tables go to stdout)."""

import sys
import time

_START = time.perf_counter()


def elapsed():
    """Seconds since the command started."""
    return time.perf_counter() - _START


def progress(message):
    print(f"[{elapsed():7.1f} s] {message}", file=sys.stderr, flush=True)

# SPDX-License-Identifier: GPL-3.0-or-later
"""Not a study: the median wall time of repeated calls, how bench_bake.py and
bench_mip_layout.py report a time (each imports it from this folder)."""

import statistics
import time


def median_time(function, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)

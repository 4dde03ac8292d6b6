# SPDX-License-Identifier: GPL-3.0-or-later
"""Median wall time of repeated calls: how every benchmark here reports a time."""

import statistics
import time


def median_time(function, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)

# SPDX-License-Identifier: GPL-3.0-or-later
"""One pool of threads for the bakes' array work: NumPy's ufuncs release the GIL, so
blocks of one level, or strips of texels, run on every core."""

import collections
import functools
import os
from concurrent.futures import ThreadPoolExecutor


@functools.lru_cache(maxsize=1)
def pool():
    """The shared pool: one thread per core."""
    return ThreadPoolExecutor(max_workers=os.cpu_count() or 1)


def in_order(work, items, ahead=None):
    """Yield ``work(item)`` for each of ``items`` in order, computed on the pool with at
    most ``ahead`` (default: four per core, enough to keep the cores busy while the
    caller is busy reading or writing) in flight, so that a long stream of items is
    never all in memory."""
    ahead = ahead or 4 * (os.cpu_count() or 1)
    running = collections.deque()
    for item in items:
        running.append(pool().submit(work, item))
        if len(running) >= ahead:
            yield running.popleft().result()
    while running:
        yield running.popleft().result()

# SPDX-License-Identifier: GPL-3.0-or-later
"""Run scripts/stress.py's lookups and print their counts as one JSON line:
``python numpy_stress.py STRESS_SCRIPT LOOKUPS``.

A process of its own, with a ``__main__`` guard: the script's spawned worker pool
re-imports the main module, which must not be the command line that started the bench.
The tasks are the script's own (every footprint family x texture x weight source x
wrap mode), as its main() builds them.
"""

import importlib
import itertools
import json
import math
import multiprocessing
import os
import sys
import time


def count(script, lookups):
    combinations = list(itertools.product(script.FAMILIES, script.textures(), script.sources(),
                                          script.WRAPS))
    per_task = math.ceil(lookups / len(combinations))
    tasks = [combo + (per_task, k) for k, combo in enumerate(combinations)]
    started = time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(os.cpu_count() or 1,
                                                   initializer=script._setup) as pool:
        outcomes = pool.map(script.run_task, tasks, chunksize=1)
    counts = dict.fromkeys(script.COUNTS, 0)
    families = {family: dict.fromkeys(script.COUNTS, 0) for family in script.FAMILIES}
    worst, failures = 0.0, []
    for family, found, excursion, failure in outcomes:
        for name in script.COUNTS:
            counts[name] += found[name]
            families[family][name] += found[name]
        worst = max(worst, excursion)
        if failure:
            failures.append(failure)
    return {"footprints": per_task * len(tasks), "counts": counts, "families": families,
            "per_family": per_task * len(tasks) // len(script.FAMILIES),
            "largest_excursion": worst, "failures": failures[:10],
            "seconds": time.perf_counter() - started,
            "combinations": [len(script.FAMILIES), len(script.textures()),
                             len(script.sources()), len(script.WRAPS)]}


def main():
    path, lookups = sys.argv[1], int(sys.argv[2])
    # imported by name from its folder, so that the workers can unpickle its functions
    sys.path.insert(0, os.path.dirname(os.path.abspath(path)))
    script = importlib.import_module(os.path.splitext(os.path.basename(path))[0])
    print("STRESS-COUNTS " + json.dumps(count(script, lookups)), flush=True)


if __name__ == "__main__":
    main()

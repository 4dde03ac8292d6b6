# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m ewa_texture_filter bench``: BENCHMARK.md's tests 1, 3 and 4, temporal
stability and numerical stress for every method, and docs/benchmarks.md generated from
them and from the ``bench renders`` runs (tests 2 and 5, as a user renders) beside it.

``run`` measures (renders in Blender subprocesses, exact references with the core),
keeps every number in ``results.json`` of the work folder, writes the report and
its figures, then checks the accuracy ordering the report claims: a broken claim is
a ``BenchError`` (the command exits non-zero), timings are reported and never checked.

Modules: ``config`` (what each mode measures), ``errors``, ``scenes``, ``methods``,
``measure`` (the tests), ``metrics``, ``render``/``jobs``/``render_job`` (Blender),
``numpy_stress`` (the NumPy path's stress, in a process of its own), ``report``,
``plots``, ``tables``, ``machine``. ``bench renders``, the same tests as a user renders
them (through the public API, against every built-in), is ``renders_command`` (its
command line), ``renders_measure`` (in this Blender; ``texture_cache_job`` in a bpy 5.2
one), ``renders_report`` and ``progress``, with its scenes, metrics and plots in the
modules above; ``bench denoised`` (test 6) is ``denoised_command``, ``denoised_scenes``,
``denoised_masks``, ``denoised_measure`` and ``denoised_report``, on ``bench renders``' render
loop, metrics and plots; ``bench switch`` is ``graph_switch``,
``bench srgb`` ``srgb_levels``, ``bench memory`` ``memory_command`` (each arm a
``memory_job`` process).
"""

import json
import os
import tempfile
import time

from .config import MODES
from .errors import BenchError


def renders(argv):
    """``bench renders``: tests 2 and 5 as a user renders (``renders_command``, its own
    command-line options); returns the exit code."""
    from . import renders_command
    return renders_command.main(argv)


def denoised(argv):
    """``bench denoised``: test 6, denoised renders at the sample counts people use
    (``denoised_command``, its own command-line options); returns the exit code."""
    from . import denoised_command
    return denoised_command.main(argv)


def switch(argv):
    """``bench switch``: what an artist waits for while the node path's graphs are made and
    switched (``graph_switch``, its own command-line options); returns the exit code."""
    from . import graph_switch
    return graph_switch.main(argv)


def srgb(argv):
    """``bench srgb``: 8-bit sRGB textures' 1-spp filter against what their node converges
    to (``srgb_levels``, its own command-line options); returns the exit code."""
    from . import srgb_levels
    return srgb_levels.main(argv)


def memory(argv):
    """``bench memory``: files, bake time and render memory of converted textures against
    Blender's node and maketx (``memory_command``, its own command-line options); returns
    the exit code."""
    from . import memory_command
    return memory_command.main(argv)


def run(mode, output, work=None, report_only=False, log=print):
    """Measure (unless ``report_only``: re-read ``work``/results.json), write
    ``output``/benchmarks.md and ``output``/images/bench-*.png, check the claims."""
    from . import report

    config = MODES[mode]
    if report_only:
        if work is None:
            raise BenchError("--report-only needs --work, the folder of an earlier run")
        path = os.path.join(work, "results.json")
        try:
            with open(path, encoding="utf-8") as handle:
                results = json.load(handle)
        except OSError as error:
            raise BenchError(f"{path}: cannot read ({error.strerror})") from None
        report.write(results, output, work)
    elif work is None:
        with tempfile.TemporaryDirectory(prefix="ewa-bench-") as temporary:
            results = _measure(config, temporary, log)
            report.write(results, output, temporary)
    else:
        os.makedirs(work, exist_ok=True)
        results = _measure(config, work, log)
        report.write(results, output, work)
    log(f"wrote {os.path.join(output, 'benchmarks.md')}")
    failed = report.broken_claims(results)
    if failed:
        raise BenchError("claims of the report do not hold: " + "; ".join(failed))


def _measure(config, work, log):
    from . import machine, measure
    from .render import Renderer

    log(f"bench {config.mode}: estimated {estimate_minutes(config):.0f} min on a lightly "
        f"loaded 2-core machine (renders reused from the work folder take none); work "
        f"folder {work}")
    started = time.time()
    renderer = Renderer(os.path.join(work, "renders"), log)
    ctx = measure.Context(config, work, renderer, log)
    results = {"mode": config.mode, "config": config.as_dict(),
               "machine": machine.describe(), "phases": {}}
    phases = (("stress", measure.stress), ("accuracy", measure.accuracy),
              ("weights", measure.weight_sources), ("cost", measure.cost),
              ("temporal", measure.temporal))
    for name, phase in phases:
        start = time.time()
        results[name] = phase(ctx)
        results["phases"][name] = time.time() - start
        log(f"  {name}: {results['phases'][name]:.0f} s")
    results["seconds"] = time.time() - started
    results["machine"]["bpy"] = renderer.bpy_version
    results["machine"]["load_average_end"] = machine.load_average()
    path = os.path.join(work, "results.json")
    with open(path + ".tmp", "w", encoding="utf-8") as handle:
        json.dump(results, handle, indent=1)
    os.replace(path + ".tmp", path)
    return results


def estimate_minutes(config):
    """A rough duration from the sizes: seconds per pixel of each phase as measured by
    a full run on a 2-core Xeon (load average 1-2), exact references included."""
    seconds = (
        15 + 5.6e-5 * config.stress_footprints  # NumPy stress, 2 processes
        + 10  # the shader's stress scenes
        + 1.33e-3 * config.accuracy_resolution**2 * len(config.accuracy_scenes)
        + 3.5e-4 * config.accuracy_resolution**2 * len(config.weight_scenes)
        + 1.3e-3 * config.cost_resolution**2 * (1 + config.cost_spp) * config.cost_repeats / 3
        + 2.0e-3 * config.dolly_resolution**2 * config.dolly_frames)
    # what every render pays whatever its size (scene build, shader compile and setup)
    methods = 10
    renders = (len(config.accuracy_scenes) * methods * (config.accuracy_repeats + 1)
               + len(config.weight_scenes) * 6 + 16 * (2 * config.cost_repeats + 1)
               + 2 * methods * config.dolly_frames)
    return (seconds + 0.15 * renders) / 60.0

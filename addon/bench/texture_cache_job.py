# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender 5.2's texture cache on one ``bench renders`` test-2 case, in a bpy 5.2 process:
``python texture_cache_job.py JOB``, run by ``renders_measure.texture_cache_results`` (JOB:
JSON with the scene, texture, res, spp, repeats and the reference's path). SVM Linear
without the cache, then the cache with .tx files generated (by the warm-up render, as
Blender makes them on a user's first render), at every spp; prints one JSON line.

A file run by another interpreter, whose environment may hold bpy alone: the package is
this checkout's, found by its path when that interpreter cannot import it, and what the
job imports of it needs nothing but NumPy (tests/test_bench.py checks).
"""

import json
import os
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
#: The package's folder (``addon/``).
PACKAGE = os.path.dirname(HERE)


def import_package():
    """The checkout's package under its name; this folder off ``sys.path``, where Python
    put it to run this file (its modules are the package's, not top-level ones)."""
    if sys.path and os.path.abspath(sys.path[0]) == HERE:
        del sys.path[0]
    try:
        import ewa_texture_filter  # noqa: F401
    except ImportError:
        packages = tempfile.mkdtemp(prefix="ewa-bench-")
        os.symlink(PACKAGE, os.path.join(packages, "ewa_texture_filter"))
        sys.path.insert(0, packages)


def main(job):
    import bpy
    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()
    if bpy.app.version < (5, 2, 0):
        raise SystemExit(f"{__file__} needs bpy 5.2, this is {bpy.app.version_string}")
    import_package()
    from ewa_texture_filter.bench.config import COVERED_ALPHA, TEST_SEED
    from ewa_texture_filter.bench.progress import progress
    from ewa_texture_filter.bench.renders_measure import load, timed, warm_up
    from ewa_texture_filter.bench.scenes import SVM_LINEAR, build_test2

    reference = load(job["reference"])
    mask = reference[..., 3] > COVERED_ALPHA
    out = {"bpy": bpy.app.version_string, "spp": {}}
    with tempfile.TemporaryDirectory() as workdir:
        path = os.path.join(workdir, "frame.exr")
        for spp in job["spp"]:
            entry = out["spp"][str(spp)] = {}
            for name, cache in (("svm_linear", False), ("cache", True)):
                progress(f"  bpy {bpy.app.version_string}: {name}, {spp} spp")
                scene = build_test2(job["scene"], job["texture"], SVM_LINEAR, job["res"], spp,
                                    TEST_SEED)[0]
                scene.render.use_texture_cache = cache
                scene.render.use_auto_generate_texture_cache = cache
                warm_up(scene, path, False)
                entry[name] = timed(scene, path, job["repeats"], reference, mask)
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main(json.loads(sys.argv[1]))

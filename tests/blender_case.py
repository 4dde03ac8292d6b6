# SPDX-License-Identifier: GPL-3.0-or-later
"""Running one case of a Blender job script (``tests/blender/*_job.py``) in a fresh bpy:
its arguments as a JSON file, its answer the JSON after ``CASE-RESULT `` on its stdout."""

import json
import os
import subprocess
import sys


def run_case(job, case, args, folder, python=None, extension_zip=None):
    """Run ``case`` of the job script ``job`` in a fresh bpy: this interpreter's with the
    repository's add-on, or ``python``'s with ``extension_zip`` installed into a temporary
    user folder; returns the case's answer (AssertionError with its output on failure)."""
    path = os.path.join(folder, f"{case}.json")
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(args, handle)
    env = dict(os.environ)
    if extension_zip is not None:
        env.update(EWA_EXTENSION_ZIP=extension_zip,
                   BLENDER_USER_RESOURCES=os.path.join(folder, "user-resources"))
    result = subprocess.run([python or sys.executable, job, case, path], capture_output=True,
                            text=True, cwd=folder, env=env)
    if result.returncode != 0 or "CASE-RESULT " not in result.stdout:
        raise AssertionError(f"{case} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
    return json.loads(result.stdout.split("CASE-RESULT ", 1)[1].splitlines()[0])

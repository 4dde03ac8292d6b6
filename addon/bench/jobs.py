# SPDX-License-Identifier: GPL-3.0-or-later
"""Run render-job batches in Blender subprocesses and read back what they wrote.

bpy is never imported here: every batch runs ``render_job.py`` in its own process
(one Blender per process) with this interpreter, which must have ``bpy``.
"""

import json
import os
import subprocess
import sys

import numpy as np

from ..core import shader

RENDER_JOB = os.path.join(os.path.dirname(os.path.abspath(__file__)), "render_job.py")


class RenderError(ValueError):
    """A Blender subprocess failed; the message holds the end of its output."""


def run(batch_jobs, folder):
    """Render ``batch_jobs`` (see render_job.py) into ``folder`` in one Blender process.

    Returns ({job name: {output: [seconds, ...]}}, bpy version string).
    """
    os.makedirs(folder, exist_ok=True)
    shader_file = os.path.join(folder, "ewa_texture.osl")
    with open(shader_file, "w", encoding="utf-8") as handle:
        handle.write(shader.source())
    path = os.path.join(folder, "batch.json")
    with open(path, "w", encoding="utf-8") as handle:
        json.dump({"out_dir": folder, "shader_file": shader_file, "jobs": batch_jobs}, handle)
    result = subprocess.run([sys.executable, RENDER_JOB, path], capture_output=True, text=True)
    if result.returncode != 0 or "BENCH-TIMES " not in result.stdout:
        raise RenderError(f"render batch {path} failed (exit {result.returncode}):\n"
                          f"{result.stdout[-2000:]}\n{result.stderr[-2000:]}")
    version = result.stdout.split("BENCH-BPY ")[1].splitlines()[0].strip()
    times = json.loads(result.stdout.split("BENCH-TIMES ")[1].splitlines()[0])
    return times, version


def image(folder, job_name, output, frame=None):
    """One output of a job as float32 H x W x C (EXR render or .npy bake)."""
    import OpenImageIO as oiio

    base = os.path.join(folder, job_name, output if frame is None else f"{output}-{frame}")
    if os.path.exists(base + ".npy"):
        return np.load(base + ".npy")
    buf = oiio.ImageBuf(base + ".exr")
    pixels = buf.get_pixels(oiio.FLOAT)
    if pixels is None or buf.has_error:
        raise RenderError(f"{base}.exr: cannot read ({buf.geterror()})")
    return pixels.astype(np.float32)

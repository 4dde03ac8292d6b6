# SPDX-License-Identifier: GPL-3.0-or-later
"""Run ``render_plane.py`` jobs in their own processes (one Blender per process)."""

import json
import os
import subprocess
import sys

import numpy as np
import OpenImageIO as oiio

from ewa_texture_filter.core import shader

RENDER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "render_plane.py")


def run(job, folder, python=None):
    """Render ``job`` into ``folder`` with the bpy of ``python`` (default: this one);
    returns the seconds of each render, in order."""
    os.makedirs(folder, exist_ok=True)
    job = dict(job, out_dir=str(folder))
    if job.get("material", {"kind": "ewa"})["kind"] == "ewa" and "shader_file" not in job:
        job["shader_file"] = os.path.join(folder, "ewa_texture.osl")
        with open(job["shader_file"], "w", encoding="utf-8") as handle:
            handle.write(shader.source())
    path = os.path.join(folder, "job.json")
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(job, handle)
    result = subprocess.run([python or sys.executable, RENDER, path], capture_output=True,
                            text=True)
    if result.returncode != 0:
        raise RuntimeError(f"render failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
    line = result.stdout.split("RENDER-TIMES ")[1].splitlines()[0]
    return [seconds for _, seconds in json.loads(line)]


def image(folder, output):
    """One rendered (EXR) or baked (NumPy) output as float32 H x W x C."""
    baked = os.path.join(folder, f"{output}.npy")
    if os.path.exists(baked):
        return np.load(baked)
    return oiio.ImageBuf(os.path.join(folder, f"{output}.exr")).get_pixels(oiio.FLOAT).astype(np.float32)

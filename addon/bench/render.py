# SPDX-License-Identifier: GPL-3.0-or-later
"""Render jobs by content: a job already rendered (same job, same shader, same render
script) is read back instead of rendered again, so a method that two tests share is
rendered once, and ``--work`` keeps renders across runs."""

import hashlib
import json
import os
import statistics
from dataclasses import dataclass

from ..core import shader
from . import jobs


@dataclass(frozen=True)
class Rendered:
    """One job's outputs on disk and the seconds of each render."""

    folder: str
    name: str
    times: dict

    def image(self, output="Color", frame=None):
        return jobs.image(self.folder, self.name, output, frame)

    def seconds(self, output="Color", clock="cpu"):
        """Median render time of ``output``: "cpu" (the process's CPU seconds, which
        other work sharing the cores does not inflate) or "wall"."""
        return statistics.median(t[1 if clock == "cpu" else 0] for t in self.times[output])


class Renderer:
    def __init__(self, folder, log):
        self.folder = folder
        self.log = log
        self.bpy_version = None
        with open(jobs.RENDER_JOB, encoding="utf-8") as handle:
            script = handle.read()
        self._source_key = hashlib.sha256((shader.source() + script).encode()).hexdigest()

    def _key(self, job):
        text = json.dumps(job, sort_keys=True) + self._source_key
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def render(self, labelled_jobs, what):
        """Render {label: job} (one Blender process for the missing ones, ``what`` names
        them in the log); returns {label: Rendered}."""
        keys = {label: self._key(job) for label, job in labelled_jobs.items()}
        missing = {}
        for label, key in keys.items():
            if key not in missing and not os.path.exists(self._times_file(key)):
                missing[key] = dict(labelled_jobs[label], name=key)
        if missing:
            self.log(f"  {what}: rendering {len(missing)} job(s), "
                     f"{len(keys) - len(missing)} already rendered")
            times, self.bpy_version = jobs.run(list(missing.values()), self.folder)
            for key, job_times in times.items():
                temporary = self._times_file(key) + ".tmp"
                with open(temporary, "w", encoding="utf-8") as handle:
                    json.dump({"bpy": self.bpy_version, "times": job_times}, handle)
                os.replace(temporary, self._times_file(key))
        result = {}
        for label, key in keys.items():
            with open(self._times_file(key), encoding="utf-8") as handle:
                stored = json.load(handle)
            self.bpy_version = self.bpy_version or stored["bpy"]
            result[label] = Rendered(self.folder, key, stored["times"])
        return result

    def _times_file(self, key):
        return os.path.join(self.folder, key, "times.json")

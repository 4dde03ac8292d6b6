# SPDX-License-Identifier: GPL-3.0-or-later
"""What the Blender commands print, and what Blender is kept from printing.

Blender prints its own reports and render progress on the process's stdout and
stderr; ``blender_output_hidden`` keeps them in a log that is dropped unless
``--verbose``, so that the output is ours and a failure is exactly one line. No bpy
here: these only move file descriptors and draw on the terminal.
"""

import contextlib
import ctypes
import os
import sys
import tempfile


class Progress:
    """A progress bar on stderr, drawn only on a terminal (logs and pipes get none).

    It keeps the stderr it was made with, so it still draws while Blender's output
    is hidden (``blender_output_hidden``)."""

    WIDTH = 28

    def __init__(self, label):
        self.label = label
        self.stream = sys.stderr
        self.visible = self.stream.isatty()
        self.drawn = False

    def __call__(self, fraction, text=""):
        if not self.visible:
            return
        fraction = min(max(float(fraction), 0.0), 1.0)
        filled = round(self.WIDTH * fraction)
        bar = "#" * filled + "-" * (self.WIDTH - filled)
        self.stream.write(f"\r{self.label} [{bar}] {fraction:4.0%} {text[:32]:<32}")
        self.stream.flush()
        self.drawn = True

    def close(self):
        if self.drawn:
            self.stream.write("\r" + " " * (len(self.label) + self.WIDTH + 42) + "\r")
            self.stream.flush()
            self.drawn = False


@contextlib.contextmanager
def progress_bar(label):
    bar = Progress(label)
    try:
        yield bar
    finally:
        bar.close()


def _flush_c_streams():
    """Blender also writes with C stdio: flush its buffers before the descriptors move."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


@contextlib.contextmanager
def blender_output_hidden(verbose=False):
    """Send what Blender prints — its C output on file descriptors 1 and 2, and its
    operator reports through ``sys.stdout`` — to a log that is dropped."""
    if verbose:
        yield
        return
    streams = (sys.stdout, sys.stderr)
    for stream in streams:
        stream.flush()
    _flush_c_streams()
    saved = [(fd, os.dup(fd)) for fd in (1, 2)]
    with tempfile.TemporaryFile() as log, open(log.fileno(), "w", closefd=False,
                                               errors="backslashreplace") as text:
        for fd, _ in saved:
            os.dup2(log.fileno(), fd)
        sys.stdout = sys.stderr = text
        try:
            yield
        finally:
            text.flush()
            _flush_c_streams()
            sys.stdout, sys.stderr = streams
            for fd, copy in saved:
                os.dup2(copy, fd)
                os.close(copy)


def say(message):
    print(message, flush=True)

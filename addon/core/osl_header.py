# SPDX-License-Identifier: GPL-3.0-or-later
"""``osl/ewa_constants.h``: the shared numbers of ``constants`` as the shader reads them.

Apart from ``constants`` because the header also holds numbers derived from the
default kernel (its radius and second moment, its baked 1D table) and the
reconstructions' boxes and reach (``reconstruction``), and ``kernels``, ``weightmap``
and ``reconstruction`` themselves read ``constants``: this module sits above them.
Written by ``python -m ewa_texture_filter gen-osl-header``, inlined by ``shader``.
"""

import functools

from . import constants, reconstruction
from .kernels import gaussian
from .weightmap import bake


@functools.lru_cache(maxsize=1)
def text():
    """The header's text (made once: the add-on inlines it before every bake and render,
    and its kernel moment and table cost milliseconds)."""
    lines = [
        "// SPDX-License-Identifier: GPL-3.0-or-later",
        "// Generated from addon/core/constants.py by",
        "// `python -m ewa_texture_filter gen-osl-header`: do not edit by hand.",
        "#pragma once",
        "",
    ]
    shared = {name: value for name, value in vars(constants).items()
              if name.isupper() and isinstance(value, (int, float))}
    values = dict(shared,
                  DEFAULT_KERNEL_RADIUS_PX=constants.DEFAULT_SIGMA_PX * constants.DEFAULT_CUTOFF_SIGMAS,
                  DEFAULT_KERNEL_SIGMA_PX=round(gaussian().second_moment_px2() ** 0.5, 9))
    for kind in constants.RECON_CODES:
        values[f"RECON_BOXES_{kind.upper()}"] = reconstruction.BOXES[kind]
        values[f"RECON_REACH_{kind.upper()}"] = reconstruction.REACH[kind]
    for name, value in values.items():
        literal = repr(float(value)) if isinstance(value, float) else str(value)
        lines.append(f"#define EWA_{name} {literal}")
    # the default 1D weight table (r^2 indexing), compiled into the shader as an array
    table = bake(gaussian(), "1d", constants.DEFAULT_TABLE_SIZE).values
    entries = ", ".join(f"{float(v)!r}" for v in table)
    lines.append(f"#define EWA_GAUSSIAN_TABLE {{{entries}}}")
    return "\n".join(lines) + "\n"

# SPDX-License-Identifier: GPL-3.0-or-later
"""The OSL shader's source as Cycles compiles it: ``osl/ewa_texture.osl`` with the
generated constants header inlined.

Cycles compiles an internal Script node from its text alone, so no ``#include``
can be resolved there; the header's content (``osl_header.text``, the single
source of the shared numbers) replaces the include line instead.
"""

import os

from . import osl_header

SHADER_NAME = "ewa_texture.osl"
HEADER_NAME = "ewa_constants.h"
_INCLUDE = f'#include "{HEADER_NAME}"'


def osl_folder():
    """The folder holding the shader: ``osl/`` beside the package (repository) or inside it (extension)."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for candidate in (os.path.join(here, "osl"), os.path.join(os.path.dirname(here), "osl")):
        if os.path.isfile(os.path.join(candidate, SHADER_NAME)):
            return candidate
    raise FileNotFoundError(f"{SHADER_NAME} not found beside {here}")


def source():
    """Shader text with the constants header inlined, ready for an internal Script node."""
    with open(os.path.join(osl_folder(), SHADER_NAME), encoding="utf-8") as handle:
        text = handle.read()
    if _INCLUDE not in text:
        raise ValueError(f"{SHADER_NAME} does not include {HEADER_NAME}")
    header = osl_header.text().replace("#pragma once\n", "")
    return text.replace(_INCLUDE, header, 1)

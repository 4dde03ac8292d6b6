# SPDX-License-Identifier: GPL-3.0-or-later
"""The command line's one error, a leaf module: both the argument side and the
Blender side raise it, and ``main`` turns it into one line and exit status 1."""


class CliError(Exception):
    """A failure worth one line to the user."""

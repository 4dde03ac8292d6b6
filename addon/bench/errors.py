# SPDX-License-Identifier: GPL-3.0-or-later
"""The benchmark's errors, in a module of their own so that the phases can raise them
without importing the package that runs them."""


class BenchError(ValueError):
    """The benchmark could not run, or ran and a claim of its report does not hold; the
    message says which."""


class ConversionFailed(Exception):
    """``bench renders``: the add-on could not convert or bake a scene, so the run stops
    with the reason."""

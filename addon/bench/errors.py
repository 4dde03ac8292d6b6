# SPDX-License-Identifier: GPL-3.0-or-later
"""The benchmark's one error, in a module of its own so that the phases can raise it
without importing the package that runs them."""


class BenchError(ValueError):
    """The benchmark could not run, or ran and a claim of its report does not hold; the
    message says which."""

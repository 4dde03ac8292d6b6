# SPDX-License-Identifier: GPL-3.0-or-later
"""The Markdown table and number format both reports write (docs/benchmarks.md and the
``bench renders`` pages)."""

import math


def table(header, rows):
    """A Markdown table of ``rows`` (cells as text) under ``header``, no newline after it."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def sci(value):
    """A number in scientific notation with three digits; "—" for none or a non-finite one."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:.2e}"

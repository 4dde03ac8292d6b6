# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m ewa_texture_filter``: see ``cli``."""

import sys

from .cli import main

sys.exit(main())

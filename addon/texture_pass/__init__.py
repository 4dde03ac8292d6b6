# SPDX-License-Identifier: GPL-3.0-or-later
"""The texture pass: renders of more than one sample take their converted colour textures
from an exact one-sample layer beside them (``core.texture_pass``).

Rooms:
- ``policy``: whether a render runs it, and why (the sidebar's line);
- ``materials``: the AOVs and the surface switch a corrected material holds;
- ``layers``: the render's passes and the one-sample layer, put back after it;
- ``compositor``: the combination (core's expressions as compositor nodes) and the
  denoiser, in front of whatever the user's compositor does.
"""

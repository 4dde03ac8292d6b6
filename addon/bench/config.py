# SPDX-License-Identifier: GPL-3.0-or-later
"""What each mode measures and at what size: quick (CI, minutes) and full (the docs)."""

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Config:
    mode: str
    #: Test 1: scenes, square resolution, timing repeats (photo set), texture sets.
    accuracy_scenes: tuple
    accuracy_resolution: int
    accuracy_repeats: int
    texture_sets: tuple
    #: Test 3: scenes rendered with every weight source.
    weight_scenes: tuple
    #: Test 2 is ``bench renders``'s (``user_render``); the report reads its JSON files.
    #: Test 4 on the grazing plane: renders at 1 spp and at these spp (EWA; Blender's
    #: methods, whose lookups cost far less).
    cost_resolution: int
    cost_spp: int
    cost_spp_builtin: int
    cost_repeats: int
    #: Temporal stability: the grazing plane's camera dolly.
    dolly_frames: int
    dolly_resolution: int
    dolly_spp: int
    #: Numerical stress: random footprints through the NumPy path; shader scenes' size.
    stress_footprints: int
    stress_resolution: int
    #: Side of the crop of the hardest region, pixels.
    crop_size: int
    #: Scenes on which the accuracy ordering is checked (the claims of docs/benchmarks.md).
    claim_scenes: tuple = ("grazing", "tunnel")

    def as_dict(self):
        return asdict(self)


QUICK = Config(
    mode="quick",
    accuracy_scenes=("grazing", "tunnel"), accuracy_resolution=64, accuracy_repeats=1,
    texture_sets=("photos", "zoneplate"),
    weight_scenes=("grazing",),
    cost_resolution=64, cost_spp=4, cost_spp_builtin=32, cost_repeats=1,
    dolly_frames=4, dolly_resolution=40, dolly_spp=4,
    stress_footprints=20000, stress_resolution=32,
    crop_size=16,
)

FULL = Config(
    mode="full",
    accuracy_scenes=("grazing", "tilted", "tunnel", "closeup"), accuracy_resolution=256,
    accuracy_repeats=3, texture_sets=("photos", "zoneplate"),
    weight_scenes=("grazing", "tunnel"),
    cost_resolution=256, cost_spp=4, cost_spp_builtin=32, cost_repeats=3,
    dolly_frames=24, dolly_resolution=80, dolly_spp=4,
    stress_footprints=1_000_000, stress_resolution=48,
    crop_size=48,
)

MODES = {"quick": QUICK, "full": FULL}

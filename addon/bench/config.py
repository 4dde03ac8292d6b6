# SPDX-License-Identifier: GPL-3.0-or-later
"""What each mode measures and at what size: quick (CI, minutes) and full (the docs), for
``bench`` (``Config``) and for ``bench renders`` (``RENDERS_*``, its command-line defaults)."""

from dataclasses import asdict, dataclass

from .scenes import LIT_MATERIALS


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
    #: Test 2 is ``bench renders``' (``RENDERS_*``); the report reads its JSON files.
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

#: ``bench renders``: the whole run's settings and ``--quick``'s (its options' defaults).
RENDERS_DEFAULTS = {"res": 128, "spp": "1,4,16,64,256", "ref_spp": 4096, "repeats": 3,
                    "scenes": "grazing,tilted,tunnel", "textures": "brick,zoneplate",
                    "lit_spp": "1,16,64,256", "lit_materials": ",".join(LIT_MATERIALS)}
RENDERS_QUICK = {"res": 48, "spp": "1,4,16", "ref_spp": 256, "repeats": 1,
                 "scenes": "grazing", "textures": "brick", "lit_spp": "1,16",
                 "lit_materials": "pbr"}
#: The test renders' seed and the references' (another: their noise is independent).
TEST_SEED, REFERENCE_SEED = 0, 12345
#: Test 2 times each method to these NMSE.
THRESHOLDS = (1e-3, 1e-4)
#: Test 2's plateau: each preset's NMSE over SVM Linear's at these spp.
PLATEAU_SPP = (64, 256)
#: Alpha above which a reference pixel counts as covered by the geometry.
COVERED_ALPHA = 0.999
#: The pixel filter every ``bench renders`` scene leaves at Cycles' default, as a user does.
PIXEL_FILTER = "Blackman-Harris 1.5"
#: ``bench denoised`` (test 6): the whole run's settings and ``--quick``'s.
DENOISED_DEFAULTS = {"res": 192, "spp": "1,4,16,64,256", "ref_spp": 4096, "repeats": 3,
                     "scenes": "gravel,gravel-constant,marks,marks-constant",
                     "preset": "Production"}
DENOISED_QUICK = {"res": 24, "spp": "1,4", "ref_spp": 16, "repeats": 1, "scenes": "gravel"}

# SPDX-License-Identifier: GPL-3.0-or-later
"""The methods compared: Blender's own filtering and the EWA shader per preset and
weight source, as render-job materials.

Blender's methods read the linear EXR of a texture set; the EWA shader reads its mip
atlas (and a weight map where the settings need one), baked here with the core.
"""

import hashlib
import json
import os
from dataclasses import dataclass, field

from ..core import constants, filter_spec, kernels, preset_discovery, preset_schema, weightmap

#: The baseline every time is divided by (BENCHMARK.md: OIIO's filter on CPU).
BASELINE = "Image Texture, OSL shading"
#: Presets in order of cost; other (user) presets follow by name.
PRESET_ORDER = ("Fast", "Production", "Paper", "Reference")


@dataclass(frozen=True)
class Method:
    """One way of filtering a texture; ``settings`` are preset settings (EWA only)."""

    name: str
    material: dict
    settings: dict = field(default_factory=dict)
    #: Texels one lookup reads, where the method's design fixes it (None: measured or unknown).
    texels: float | None = None

    @property
    def is_ewa(self):
        return self.material["kind"] == "ewa"

    @property
    def uses_osl(self):
        """Whether Cycles runs this method with its OSL shading system."""
        return self.material.get("osl", self.material["kind"] != "image")


BUILTIN = (
    Method("Image Texture, Closest, SVM", {"kind": "image", "interpolation": "Closest"}, texels=1),
    Method("Image Texture, Linear, SVM", {"kind": "image", "interpolation": "Linear"}, texels=4),
    Method("Image Texture, Cubic, SVM", {"kind": "image", "interpolation": "Cubic"}, texels=16),
    Method(BASELINE, {"kind": "image", "interpolation": "Linear", "osl": True}),
    Method("OSL texture() defaults", {"kind": "osl_texture"}),
)
#: The constant-colour shader on each shading system: a method's per-lookup cost is
#: its time less the constant colour's on the same shading system (the rays' cost).
CONSTANTS = {False: Method("constant colour, SVM", {"kind": "constant", "osl": False}),
             True: Method("constant colour, OSL", {"kind": "constant", "osl": True})}
#: Test 3's weight sources on Production's settings (name: settings changes).
WEIGHT_SOURCES = {
    "analytic": {},
    "table in shader": {"weight_source": "table"},
    "1d map, r^2 (256)": {"weight_source": "map", "map_layout": "1d", "map_indexing": "r2",
                          "map_size": 256},
    "1d map, r (256)": {"weight_source": "map", "map_layout": "1d", "map_indexing": "r",
                        "map_size": 256},
    "2d map (256)": {"weight_source": "map", "map_layout": "2d", "map_size": 256},
    "quarter map (128)": {"weight_source": "map", "map_layout": "quarter", "map_size": 128},
}


def ewa_presets():
    """One EWA method per shipped preset, cheapest first."""
    loaded = preset_discovery.load_all()
    names = [n for n in PRESET_ORDER if n in loaded] + sorted(set(loaded) - set(PRESET_ORDER))
    return tuple(Method(f"EWA {name}", {"kind": "ewa"}, loaded[name].settings) for name in names)


def weight_source_methods():
    """Production's settings with each weight source (test 3); analytic is Production."""
    production = preset_discovery.load_all()["Production"].settings
    return tuple(Method(f"EWA weights: {name}", {"kind": "ewa"},
                        preset_schema.validate(dict(production, **changes)))
                 for name, changes in WEIGHT_SOURCES.items())


def weight_map_file(resolved, folder):
    """The baked weight map a FilterSpec needs (cached in ``folder`` by its spec), or None."""
    spec = resolved.weight_map_spec()
    if spec is None:
        return None
    key = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]
    path = os.path.join(folder, f"weights-{key}.exr")
    if not os.path.exists(path):
        kernel = kernels.make(spec["kernel"], **spec["params"])
        weightmap.save(weightmap.bake(kernel, spec["layout"], spec["size"],
                                      indexing=spec["indexing"]), path)
    return path


def resolve(method, pixel_filter=None, samples=1):
    """The FilterSpec of an EWA method for a render with ``pixel_filter`` at ``samples``
    per pixel, as the add-on resolves it; ``pixel_filter`` None: the Gaussian pixel model
    at one sample (test 1's centre-ray frames, a unit test of the math)."""
    if pixel_filter is None:
        return filter_spec.resolve(dict(method.settings, kernel_source="gaussian"))
    return filter_spec.resolve(method.settings, pixel_filter, samples)


def job_material(method, texture, folder, pixel_filter=None, samples=1):
    """Render-job keys (material, shader) for ``method`` on a texture set.

    ``texture`` is {"image": linear EXR, "atlas": mip atlas, "width", "height"};
    ``pixel_filter`` and ``samples`` as for ``resolve``.
    """
    if not method.is_ewa:
        return {"material": dict(method.material, image=texture["image"])}
    resolved = resolve(method, pixel_filter, samples)
    inputs = resolved.shader_inputs()
    inputs.update(atlas=texture["atlas"], width=texture["width"], height=texture["height"],
                  wrap=constants.WRAP_CODES["repeat"])
    weights = weight_map_file(resolved, folder)
    if weights:
        inputs["weight_map"] = weights
    return {"material": {"kind": "ewa"}, "shader": inputs}

# SPDX-License-Identifier: GPL-3.0-or-later
"""The view layers of a render with the texture pass: the render's own (the *beauty*)
gets the passes the combination reads, and a layer of one sample (the *pass*) is added
beside it; both are put back as they were after the render (``restore``).

The beauty gains Diffuse Color / Direct / Indirect, Emission, the three AOVs and, where
the combination denoises, Denoising Data, its own denoiser off (the compositor denoises
the corrected image with the user's settings: ``compositor``). The pass renders the same
collections (their exclude, holdout and indirect-only flags copied) and declares the
same AOVs in the same order, one sample, no denoiser, with ``LAYER_PROP`` = 1, which
the materials' View Layer attributes read.
What each setting was is kept in a scene property (``RECORD_PROP``) until the restore,
so that a render that never ends (a crash) is put back when the file is next loaded.
"""

import json

from ..core import texture_pass as tp

#: The scene property holding what ``prepare`` changed, until ``restore``.
RECORD_PROP = "ewa_texture_pass_record"
#: The beauty's passes the combination reads.
BEAUTY_PASSES = ("use_pass_diffuse_color", "use_pass_diffuse_direct",
                 "use_pass_diffuse_indirect", "use_pass_emit")
#: Per-collection flags of a view layer the pass copies.
COLLECTION_FLAGS = ("exclude", "holdout", "indirect_only")


def prepare(scene, beauty, denoised):
    """Give ``beauty`` (a view layer) its passes and add the pass's layer; returns the
    pass's layer. ``denoised``: the compositor denoises (the layer's own denoiser off)."""
    record = {"beauty": beauty.name, "flags": {}, "aovs": [], "cycles": {}}
    for name in BEAUTY_PASSES:
        record["flags"][name] = getattr(beauty, name)
        setattr(beauty, name, True)
    existing = {aov.name for aov in beauty.aovs}
    for name in tp.AOVS:
        if name not in existing:
            _add_aov(beauty, name)
            record["aovs"].append(name)
    if denoised:
        for name, value in (("use_denoising", False), ("denoising_store_passes", True)):
            record["cycles"][name] = getattr(beauty.cycles, name)
            setattr(beauty.cycles, name, value)
    scene[RECORD_PROP] = json.dumps(record)
    return _pass_layer(scene, beauty)


def _add_aov(layer, name):
    aov = layer.aovs.add()
    aov.name, aov.type = name, "COLOR"


def _pass_layer(scene, beauty):
    """The pass's view layer, made anew beside ``beauty``."""
    old = scene.view_layers.get(tp.PASS_LAYER)
    if old is not None:
        scene.view_layers.remove(old)
    layer = scene.view_layers.new(tp.PASS_LAYER)
    layer.samples = 1
    layer[tp.LAYER_PROP] = 1.0
    layer.cycles.use_denoising = False
    layer.use_freestyle = False
    for aov in beauty.aovs:  # the beauty's list, in its order (persistent data: facts §8)
        added = layer.aovs.add()
        added.name, added.type = aov.name, aov.type
    _copy_collections(beauty.layer_collection, layer.layer_collection)
    return layer


def _copy_collections(source, target):
    for flag in COLLECTION_FLAGS:
        if getattr(target, flag) != getattr(source, flag):
            setattr(target, flag, getattr(source, flag))
    by_name = {child.name: child for child in target.children}
    for child in source.children:
        if child.name in by_name:
            _copy_collections(child, by_name[child.name])


def restore(scene):
    """Put the view layers back as ``prepare`` found them (a no-op when it did not run)."""
    layer = scene.view_layers.get(tp.PASS_LAYER)
    if layer is not None:
        scene.view_layers.remove(layer)
    text = scene.get(RECORD_PROP)
    if text is None:
        return
    del scene[RECORD_PROP]
    record = json.loads(text)
    beauty = scene.view_layers.get(record["beauty"])
    if beauty is None:
        return
    for name, value in record["flags"].items():
        setattr(beauty, name, value)
    for name in record["aovs"]:
        index = next((i for i, aov in enumerate(beauty.aovs) if aov.name == name), None)
        if index is not None:
            beauty.aovs.remove(beauty.aovs[index])
    for name, value in record["cycles"].items():
        setattr(beauty.cycles, name, value)

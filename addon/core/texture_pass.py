# SPDX-License-Identifier: GPL-3.0-or-later
"""The texture pass: the exact one-sample colour of converted textures in N-sample renders.

At one sample per pixel Cycles puts the sample on the pixel centre and the node path's
filter is the pixel's integral of the texture: exact. From two samples on, the samples
jitter over the pixel filter and the converted node is Blender's own read, whose samples
integrate the pixel themselves, with their noise (docs/math.md §8). The texture pass
brings the exact value into those renders: beside the render's own view layer (the
*beauty*, N samples, Blender's read) a view layer of one sample (the *pass*) in which the
converted colour textures are filtered and the converted surfaces shade nothing else.
Both layers write three AOVs from each converted material (``AOVS``):

- ``EWA Diffuse``: the colour its diffuse closure takes (what feeds Base Color);
- ``EWA Emission``: the colour its emission takes;
- ``EWA Surface``: (1, s, s²), s the surface's id (``surface_id``): a pixel's mean of
  it is (coverage, mean id, mean id²), and the pixel is one surface alone where the
  coverage is 1 and the id's variance 0.

The compositor combines the layers per pixel and channel (``combination``, docs/math.md
§9): where one converted surface alone covers the pixel and the pass's centre ray hits
it too, the diffuse colour pass is corrected by the difference of the two layers'
colours times the diffuse weight the beauty itself measured (its DiffCol over its
colour, clamped to [0, 1]: exact where the weight is constant over the pixel, bounded on
dark texels), and the image by that correction times the diffuse light; emission alike.
The correction converges to nothing as the beauty's samples converge to the pixel's
integral, so the estimate converges to the reference. Written once here, as expressions
(``core.expr``): NumPy evaluates them (``combine``, the mirror the renders are tested
against) and the add-on lowers them to the compositor's Math nodes.
"""

import math

import numpy as np

from . import expr as E

#: The view layer of the pass, and the custom property (on it) that the materials' View
#: Layer attribute reads: 1 in the pass (filter; surfaces shade nothing), absent (0) in
#: the beauty (Blender's read).
PASS_LAYER, LAYER_PROP = "EWA Texture Pass", "ewa_texture_pass"
AOV_DIFFUSE, AOV_EMISSION, AOV_SURFACE = "EWA Diffuse", "EWA Emission", "EWA Surface"
AOVS = (AOV_DIFFUSE, AOV_EMISSION, AOV_SURFACE)
CHANNELS = ("R", "G", "B")
#: Colour values below this are too dark to divide by: their weight is measured against
#: this instead (a bounded, smaller correction).
DARK = 1e-4
#: A pixel is one surface alone where its coverage is within COVERED of 1, its id's
#: variance below SPREAD and the pass's id within SAME of the beauty's mean id.
COVERED, SPREAD, SAME = 1e-4, 1e-6, 1e-4
#: The passes the combination reads, per layer: the beauty's Cycles passes (their names
#: in a Render Layers node), its AOVs, and the pass's AOVs.
BEAUTY_COLOURS = ("Image", "DiffCol", "DiffDir", "DiffInd", "Emit", AOV_DIFFUSE, AOV_EMISSION,
                  "Denoising Albedo")
PASS_COLOURS = (AOV_DIFFUSE, AOV_EMISSION)
#: The golden ratio's fraction: consecutive material indices spread over [0, 1).
_SPREAD_STEP = (math.sqrt(5.0) - 1.0) / 2.0


def surface_id(object_random, material_index):
    """The id a converted surface writes: its object's random number (Object Info
    Random, in [0, 1)) moved by its material's index, so that two objects, or two
    materials of one object, differ. In [0, 1)."""
    return (object_random + material_index * _SPREAD_STEP) % 1.0


def beauty_input(name, channel):
    """The group input of one channel of a beauty pass."""
    return f"{name} {channel}"


def pass_input(name, channel):
    """The group input of one channel of a pass-layer pass."""
    return f"Pass {name} {channel}"


#: The surface AOV's channels: (coverage, mean id, mean id squared).
SURFACE_COVER, SURFACE_ID, SURFACE_ID2 = (beauty_input(AOV_SURFACE, c) for c in CHANNELS)
PASS_SURFACE_ID = pass_input(AOV_SURFACE, "G")


def _input(name):
    return E.inp(name, E.FLOAT)


#: The combination's output, when denoised, that says which pixels take its denoised
#: image (1) and which Blender's own (0).
CORRECTED = "Corrected"


def one_surface():
    """1 where one converted surface alone covers the pixel and the pass's centre ray
    hits it, else 0."""
    cover, mean, square = _input(SURFACE_COVER), _input(SURFACE_ID), _input(SURFACE_ID2)
    # |cover - 1| < COVERED: AOVs seen through a transparent surface add up (two layers of
    # coverage: 2), which is not one surface either
    covered = E.math("LESS_THAN", E.math("ABSOLUTE", E.sub(cover, 1.0)), COVERED)
    spread = E.sub(square, E.mul(mean, mean))
    alone = E.math("LESS_THAN", spread, SPREAD)
    same = E.math("LESS_THAN", E.math("ABSOLUTE", E.sub(_input(PASS_SURFACE_ID), mean)), SAME)
    return E.mul(E.mul(covered, alone), same)


#: Beyond this magnitude a beauty AOV's value is taken for an infinity (float32 reaches
#: 3.4e38).
HUGE = 1e30


def finite(x):
    """(``x`` where it is finite, else 0; 1 where it is finite, else 0). The beauty's AOVs
    hold Blender's read, which is not finite around a float file's infinite texel (NaN
    where +inf meets -inf), where the film zeroes that channel of what was shaded: such a
    pixel's channel is left as the beauty rendered it (measured: 65 non-finite pixels of
    a 16-spp render without this). The compositor's MINIMUM of the constant and a NaN is
    the constant, as the NumPy mirror's ``fmin``: tests/test_faults.py's texture gives the
    beauty's AOV NaN pixels (15 at 16 spp on 5.0) and its renders stay finite on 4.2, 5.0
    and 5.2."""
    clamped = E.maximum(-HUGE, E.minimum(HUGE, x))
    is_finite = E.math("LESS_THAN", E.math("ABSOLUTE", x), HUGE)
    return E.mul(clamped, is_finite), is_finite


def _weight(colour_pass, read, clamp):
    """How much of the read colour the closure's colour pass carries, as the beauty
    measured it: pass / max(read, DARK), clamped to [0, 1] for the diffuse closure."""
    return E.math("DIVIDE", colour_pass, E.maximum(read, DARK), clamp=clamp)


def _emission_weight(emit, read):
    return E.maximum(E.math("DIVIDE", emit, E.maximum(read, DARK)), 0.0)


def combination(denoised):
    """{output: expression} of the combination, per channel c (R, G, B).

    Not ``denoised``: ``Image c``, the corrected image. ``denoised``: what the compositor's
    denoiser takes and what it adds after: ``Noisy c``, the corrected image without the
    emission of converted surfaces (corrected, it is noise-free: a denoiser would only
    blur it), ``Albedo c``, the denoiser's albedo guide corrected alike (Cycles counts a
    surface's emission in its albedo: measured), and ``Emission c``, added back after
    denoising. The emission leaves every pixel a converted surface reaches, the
    silhouettes too: a denoiser given emission on some pixels and none on their
    neighbours darkened the silhouettes (measured on the demo's horizon). ``Corrected``:
    1 where the pixel takes this denoised image (corrected, or reached by a converted
    surface's emission, which goes round the denoiser); elsewhere it is Blender's own
    denoised (a second denoiser run of the render's own image and guides): a denoiser
    sees far around a pixel, and the corrected ground changed what it made of a mirror
    ball showing it (test 6, marks ground, 4 spp: the ball's NMSE 1.42x Blender's) and of
    the ball's silhouettes (1.06x at 64 spp, the gravel ground)."""
    mask = one_surface()
    reached = E.math("GREATER_THAN", _input(SURFACE_COVER), 0.0)
    outputs = {}
    for c in CHANNELS:
        def b(name, c=c):
            return _input(beauty_input(name, c))

        def p(name, c=c):
            return _input(pass_input(name, c))

        read_diffuse, diffuse_finite = finite(b(AOV_DIFFUSE))
        read_emission, emission_finite = finite(b(AOV_EMISSION))
        diffuse = E.mul(E.mul(diffuse_finite, _weight(b("DiffCol"), read_diffuse, clamp=True)),
                        E.sub(p(AOV_DIFFUSE), read_diffuse))
        emission = E.mul(E.mul(emission_finite, _emission_weight(b("Emit"), read_emission)),
                         E.sub(p(AOV_EMISSION), read_emission))
        light = E.add(b("DiffDir"), b("DiffInd"))
        image = E.madd(mask, E.madd(diffuse, light, emission), b("Image"))
        if not denoised:
            outputs[f"Image {c}"] = image
            continue
        converted_emission = E.madd(mask, emission, E.mul(reached, b("Emit")))
        outputs[f"Noisy {c}"] = E.sub(image, converted_emission)
        outputs[f"Albedo {c}"] = E.sub(E.madd(mask, diffuse, b("Denoising Albedo")),
                                       E.mul(reached, b("Emit")))
        outputs[f"Emission {c}"] = converted_emission
    if denoised:
        emitting = E.math("GREATER_THAN", E.add(E.add(_input(beauty_input("Emit", "R")),
                                                     _input(beauty_input("Emit", "G"))),
                                               _input(beauty_input("Emit", "B"))), 0.0)
        outputs[CORRECTED] = E.maximum(mask, E.mul(reached, emitting))
    return outputs


def inputs(denoised):
    """(name, kind) of the combination's inputs, in the order the compositor group
    declares them."""
    names = [beauty_input(n, c) for n in BEAUTY_COLOURS[:-1] for c in CHANNELS]
    if denoised:
        names += [beauty_input("Denoising Albedo", c) for c in CHANNELS]
    names += [SURFACE_COVER, SURFACE_ID, SURFACE_ID2]
    names += [pass_input(n, c) for n in PASS_COLOURS for c in CHANNELS] + [PASS_SURFACE_ID]
    return [(name, E.FLOAT) for name in names]


def combine(beauty, texture_pass, denoised=False):
    """The combination in NumPy over whole images: ``beauty`` {pass name: H x W x 3 (or
    more) array} (``BEAUTY_COLOURS`` and ``AOV_SURFACE``; ``Denoising Albedo`` when
    ``denoised``), ``texture_pass`` likewise (``PASS_COLOURS`` and ``AOV_SURFACE``).
    Returns {"Image": H x W x 3} or, ``denoised``, {"Noisy", "Albedo", "Emission",
    "Corrected": H x W}; and "Mask": H x W."""
    shape = np.asarray(beauty["Image"]).shape[:2]
    flat = {}
    for name, kind in inputs(denoised):
        layer, pass_name, channel = _parse(name)
        source = beauty if layer == "beauty" else texture_pass
        array = np.asarray(source[pass_name], dtype=np.float64)
        flat[name] = array[..., CHANNELS.index(channel)].reshape(-1)
    outputs = combination(denoised)
    names = list(outputs)
    env = E.Env(int(np.prod(shape)), inputs=flat)
    values = E.evaluate([outputs[n] for n in names] + [one_surface()], env)
    result = {"Mask": values[-1].reshape(shape)}
    if CORRECTED in names:
        result[CORRECTED] = values[names.index(CORRECTED)].reshape(shape)
    for prefix in ("Image", "Noisy", "Albedo", "Emission"):
        if f"{prefix} R" in names:
            result[prefix] = np.stack([values[names.index(f"{prefix} {c}")].reshape(shape)
                                       for c in CHANNELS], axis=-1)
    return result


def _parse(name):
    """(layer, pass, channel) of a combination input."""
    layer = "pass" if name.startswith("Pass ") else "beauty"
    rest = name[len("Pass "):] if layer == "pass" else name
    pass_name, channel = rest.rsplit(" ", 1)
    return layer, pass_name, channel

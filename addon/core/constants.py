# SPDX-License-Identifier: GPL-3.0-or-later
"""Numbers shared by the Python core and the OSL shader.

This module is the single source of truth: ``osl_header`` renders it as
``osl/ewa_constants.h`` (written by ``python -m ewa_texture_filter gen-osl-header``
and checked by the tests), so no number is typed twice. It imports nothing, so that
every other module can read it.
"""

#: Gaussian pixel model: sigma in screen pixels. 0.5 px equals Cycles' Gaussian
#: pixel filter of width 2.0 (Cycles uses sigma = width / 4), see docs/math.md.
DEFAULT_SIGMA_PX = 0.5
#: Where the Gaussian is cut off, in sigmas (docs/math.md, "Cut-off").
DEFAULT_CUTOFF_SIGMAS = 3.0
#: Entries of the default 1D radial weight table (indexed by r squared).
DEFAULT_TABLE_SIZE = 256
#: Anisotropy above this is clamped by widening the minor axis (blur, never alias).
DEFAULT_MAX_ANISOTROPY = 16.0
#: The level is the finest one on which the kernel's minor sigma spans at least
#: this many texels, so that texel-centre weights sample the kernel finely enough.
DEFAULT_MIN_MINOR_SIGMA_TEXELS = 1.0
#: Kernels finer than a level-0 texel get cell weights from at most this many
#: sub-samples per axis per texel; finer still, the minor axis is widened.
MAX_SUBSAMPLES = 8
#: Texels per bilinear fetch: 1 = exact pairs along rows, 2 = 2 x 2 blocks (as
#: accurate within 1e-6 NMSE on the test scenes, a third fewer fetches).
DEFAULT_FOLD = 2
#: Texels one lookup may weight, at the most; coarser levels are used beyond it.
DEFAULT_TEXEL_BUDGET = 1024
#: The Fast setting (the defaults above are Production): a coarser level and a
#: shorter kernel, about a fifth of the texels; NMSE <= 1.2e-3 on the test scenes
#: (docs/shader.md).
FAST_MIN_MINOR_SIGMA_TEXELS = 0.5
FAST_CUTOFF_SIGMAS = 2.5
#: Largest footprint axis honoured, in level-0 texels per pixel; beyond this
#: every texture is covered many times over and the coarsest level answers.
MAX_AXIS_TEXELS = 1.0e8
#: Smallest footprint axis honoured, in level-0 texels per pixel.
MIN_AXIS_TEXELS = 1.0e-8
#: Version of the EXR files this project writes (weight maps and mip atlases).
FORMAT_VERSION = 1
#: Texels of wrapped border around each level in the mip atlas, so that a
#: bilinear fetch anywhere in [-0.5, size + 0.5] reads correct neighbours.
ATLAS_GUTTER = 2
#: UDIM tiles (docs/mip-layout.md, "UDIM tiles"): tile 1001 + u + 10 v for u in
#: 0 .. UDIM_COLUMNS - 1 and v in 0 .. UDIM_ROWS - 1 (Blender's 1001 .. 2000). The tile
#: table holds each tile's entry as a UDIM_BLOCK x UDIM_BLOCK block of equal texels,
#: so that a bilinear fetch at the block's centre reads the entry exactly whatever
#: the renderer's interpolation weights.
UDIM_COLUMNS = 10
UDIM_ROWS = 100
UDIM_BLOCK = 3
#: What Cycles' Image Texture node reads where an image has no pixels, a UDIM tile it
#: lacks among them: magenta, opaque (Cycles' util/texture.h, TEX_IMAGE_MISSING_*).
MISSING_R, MISSING_G, MISSING_B, MISSING_A = 1.0, 0.0, 1.0, 1.0

#: Cycles' Blackman-Harris pixel filter, a0 - a1 cos(2 pi t) + a2 cos(4 pi t) - a3 cos(6 pi t)
#: over t in [0, 1] across its support (intern/cycles/scene/film.cpp).
BH_A0, BH_A1, BH_A2, BH_A3 = 0.35875, 0.48829, 0.14128, 0.01168
#: Samples per pixel thin the pixel: each sample's kernel is the pixel's scaled by
#: max(SAMPLE_SCALE_MIN, spp ** -SAMPLE_SCALE_EXPONENT) (docs/math.md, "Samples").
SAMPLE_SCALE_EXPONENT = 1.0 / 3.0
SAMPLE_SCALE_MIN = 0.0625
#: A data texture's kernel scale on the OSL path: the script then reads the point each
#: sample lands on as the node does, so the samples average the shading (docs/addon.md,
#: "What a texture feeds").
POINT_KERNEL_SCALE = 0.001
#: Texels one of many samples may weight: the texel budget times the kernel's area
#: (the scale squared), and at least this many.
MIN_SAMPLE_TEXEL_BUDGET = 64
#: One of many samples takes the quality (texels of minor sigma on its level) times the
#: kernel scale, so that it reads the level the whole pixel would; at least this.
MIN_SAMPLE_QUALITY = 0.25

#: Codes of the shader's enumerated inputs (its "mapper" widgets).
KERNEL_GAUSSIAN, KERNEL_BOX, KERNEL_BLACKMAN_HARRIS = 0, 1, 2
#: How texture() counts rows: read the baked probe, from the top (Blender up to 5.1),
#: from the bottom (5.2 and later).
ROWS_PROBE, ROWS_TOP_DOWN, ROWS_BOTTOM_UP = -1, 0, 1
WRAP_REPEAT, WRAP_EXTEND, WRAP_CLIP, WRAP_MIRROR = 0, 1, 2, 3
SOURCE_ANALYTIC, SOURCE_TABLE, SOURCE_MAP = 0, 1, 2
#: How the texture is reconstructed between texel centres, as the converted node
#: interpolated: texel cells (Closest), bilinear (Linear), Cycles' cubic B-spline (Cubic,
#: Smart). Their kernels are 1, 2 and 4 texel boxes convolved (docs/math.md, "Magnification").
RECON_CLOSEST, RECON_LINEAR, RECON_CUBIC = 0, 1, 2
#: The sRGB transfer curve (IEC 61966-2-1, Cycles' color_srgb_to_linear): linear of slope
#: SRGB_SLOPE up to SRGB_LINEAR_THRESHOLD (encoded: SRGB_ENCODED_THRESHOLD), above it
#: SRGB_SCALE x^(1 / SRGB_GAMMA) - SRGB_OFFSET.
SRGB_LINEAR_THRESHOLD = 0.0031308
SRGB_ENCODED_THRESHOLD = 0.04045
SRGB_SLOPE = 12.92
SRGB_SCALE = 1.055
SRGB_OFFSET = 0.055
SRGB_GAMMA = 2.4
#: Texels a magnified lookup of a smooth reconstruction may weight: the size of the
#: shader's local weight array; larger footprints take moment-matched weights.
RECON_MAX_TEXELS = 256
#: The node path (docs/math.md, "The node path"): its probes stand at most this many read
#: deviations apart along the major axis, and cover +- this many deviations of the
#: kernel's marginal there.
NODE_PROBE_SPACING = 3.0
NODE_PROBE_SPAN = 2.5
LAYOUT_1D_R2, LAYOUT_1D_R, LAYOUT_2D, LAYOUT_QUARTER = 0, 1, 2, 3
#: The same codes by the names the core and the presets use.
WRAP_CODES = {"repeat": WRAP_REPEAT, "extend": WRAP_EXTEND, "clip": WRAP_CLIP,
              "mirror": WRAP_MIRROR}
RECON_CODES = {"closest": RECON_CLOSEST, "linear": RECON_LINEAR, "cubic": RECON_CUBIC}
SOURCE_CODES = {"analytic": SOURCE_ANALYTIC, "table": SOURCE_TABLE, "map": SOURCE_MAP}
#: (layout, indexing) of ``core.weightmap`` -> the shader's layout code.
LAYOUT_CODES = {("1d", "r2"): LAYOUT_1D_R2, ("1d", "r"): LAYOUT_1D_R, ("2d", None): LAYOUT_2D,
                ("quarter", None): LAYOUT_QUARTER}


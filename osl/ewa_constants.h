// SPDX-License-Identifier: GPL-3.0-or-later
// Generated from addon/core/constants.py by
// `python -m ewa_texture_filter gen-osl-header`: do not edit by hand.
#pragma once

#define EWA_DEFAULT_SIGMA_PX 0.5
#define EWA_DEFAULT_CUTOFF_SIGMAS 3.0
#define EWA_DEFAULT_TABLE_SIZE 256
#define EWA_DEFAULT_MAX_ANISOTROPY 16.0
#define EWA_DEFAULT_MIN_MINOR_SIGMA_TEXELS 1.0
#define EWA_MAX_SUBSAMPLES 8
#define EWA_DEFAULT_FOLD 1
#define EWA_DEFAULT_TEXEL_BUDGET 1024
#define EWA_MAX_AXIS_TEXELS 100000000.0
#define EWA_MIN_AXIS_TEXELS 1e-08
#define EWA_FORMAT_VERSION 1
#define EWA_ATLAS_GUTTER 2
#define EWA_DEFAULT_KERNEL_SIGMA_PX 0.487194991

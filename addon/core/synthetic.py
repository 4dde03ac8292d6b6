# SPDX-License-Identifier: GPL-3.0-or-later
"""Analytic scenes with exact per-pixel footprints, for the demo, studies and tests.

A textured plane z = 0 seen by a pinhole camera, as BENCHMARK.md's grazing-plane
scene (camera at (0, -10.5, 1.2) pitched 84 degrees, a 20 x 20 plane with its UVs
tiled 8 times, a 50 mm lens on a 36 mm sensor), and the inside of a faceted tunnel
(anisotropy in every direction). Every pixel centre gets its texel-space position
and its exact screen-space Jacobian, so filters can be compared without a renderer;
the Blender test scenes are built to be the same geometry.
"""

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PlaneView:
    """Per-pixel footprints of a plane; arrays over the image's H x W pixels."""

    t0: np.ndarray  #: (H, W, 2) texel coordinates (unwrapped: the texture repeats)
    J: np.ndarray  #: (H, W, 2, 2) texels per pixel, columns d/dx and d/dy
    covered: np.ndarray  #: (H, W) bool: the pixel centre hits the plane
    rows_below_horizon: np.ndarray  #: (H, W) rows below the plane's far edge (-1 off the plane)


def plane_view(image_size=(256, 256), texture_size=(512, 512), camera=(0.0, -10.5, 1.2),
               pitch_deg=84.0, yaw_deg=0.0, roll_deg=0.0, lens_mm=50.0, sensor_mm=36.0,
               plane_half=10.0, tiles=8.0):
    """Footprints of every pixel centre on the plane z = 0 (BENCHMARK.md's scene by default).

    ``yaw_deg`` and ``roll_deg`` turn the camera to make rotated, skewed footprints.
    """
    width, height = image_size
    tex_w, tex_h = texture_size
    tan_half = sensor_mm / (2.0 * lens_mm)
    forward, right, up = _camera_axes(pitch_deg, yaw_deg, roll_deg)
    origin = np.asarray(camera, dtype=np.float64)

    def texel(px, py):
        x = ((px + 0.5) / width - 0.5) * 2.0 * tan_half
        y = (0.5 - (py + 0.5) / height) * 2.0 * tan_half * height / width
        direction = forward + x[..., None] * right + y[..., None] * up
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -origin[2] / direction[..., 2]
        hit = origin + s[..., None] * direction
        u = (hit[..., 0] + plane_half) / (2 * plane_half) * tiles
        v = (hit[..., 1] + plane_half) / (2 * plane_half) * tiles
        inside = (s > 0) & (np.abs(hit[..., 0]) <= plane_half) & (np.abs(hit[..., 1]) <= plane_half)
        return np.stack([u * tex_w, (1.0 - v) * tex_h], axis=-1), inside, direction[..., 2]

    py, px = np.meshgrid(np.arange(height, dtype=np.float64), np.arange(width, dtype=np.float64),
                         indexing="ij")
    t0, covered, dz = texel(px, py)
    step = 1e-3
    J = np.empty((height, width, 2, 2))
    J[..., 0] = (texel(px + step, py)[0] - texel(px - step, py)[0]) / (2 * step)
    J[..., 1] = (texel(px, py + step)[0] - texel(px, py - step)[0]) / (2 * step)
    covered &= np.all(np.isfinite(J.reshape(height, width, 4)), axis=-1) & (dz < 0)
    # the visible horizon line is the plane's far edge: the first covered row per column
    first = np.where(covered.any(axis=0), covered.argmax(axis=0), height).astype(np.float64)
    rows = np.where(covered, py - first[None, :], -1.0)
    return PlaneView(t0=np.where(covered[..., None], t0, 0.0),
                     J=np.where(covered[..., None, None], J, 0.0),
                     covered=covered, rows_below_horizon=rows)


def tunnel_view(image_size=(256, 256), texture_size=(512, 512), radius=1.0, length=40.0,
                segments=256, tiles_u=4.0, tiles_v=20.0, camera_y=0.5, lens_mm=50.0,
                sensor_mm=36.0):
    """Footprints inside a tunnel along +y: a prism of ``segments`` flat facets whose
    vertices sit at (radius cos a, y, radius sin a), UV u = facet index / segments x
    tiles_u (linear across each facet), v = y / length x tiles_v; the camera on the
    axis at y = ``camera_y`` looks down the tunnel. ``rows_below_horizon`` holds the
    distance in pixels beyond the far rim, so ``bands`` applies as to a plane.
    """
    width, height = image_size
    tex_w, tex_h = texture_size
    tan_half = sensor_mm / (2.0 * lens_mm)
    forward, right, up = _camera_axes(90.0, 0.0, 0.0)
    step_angle = 2.0 * math.pi / segments

    def texel(px, py):
        x = ((px + 0.5) / width - 0.5) * 2.0 * tan_half
        y = (0.5 - (py + 0.5) / height) * 2.0 * tan_half * height / width
        d = forward + x[..., None] * right + y[..., None] * up
        angle = np.mod(np.arctan2(d[..., 2], d[..., 0]), 2.0 * math.pi)
        k = np.minimum(np.floor(angle / step_angle), segments - 1)
        ax, az = radius * np.cos(k * step_angle), radius * np.sin(k * step_angle)
        bx, bz = radius * np.cos((k + 1) * step_angle), radius * np.sin((k + 1) * step_angle)
        # solve s d_xz = A + t (B - A) for s, t (the camera is on the axis)
        ex, ez = bx - ax, bz - az
        det = d[..., 0] * (-ez) - d[..., 2] * (-ex)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (ax * (-ez) - az * (-ex)) / det
            t = (d[..., 0] * az - d[..., 2] * ax) / det
        y_hit = camera_y + s * d[..., 1]
        inside = (s > 0) & (y_hit >= 0) & (y_hit <= length)
        u = (k + t) / segments * tiles_u
        v = y_hit / length * tiles_v
        return np.stack([u * tex_w, (1.0 - v) * tex_h], axis=-1), inside

    py, px = np.meshgrid(np.arange(height, dtype=np.float64), np.arange(width, dtype=np.float64),
                         indexing="ij")
    t0, covered = texel(px, py)
    step = 1e-3
    J = np.empty((height, width, 2, 2))
    J[..., 0] = (texel(px + step, py)[0] - texel(px - step, py)[0]) / (2 * step)
    J[..., 1] = (texel(px, py + step)[0] - texel(px, py - step)[0]) / (2 * step)
    # a facet edge between the +-step samples makes a false derivative: drop those pixels
    for shifted in (texel(px + step, py)[1], texel(px - step, py)[1], texel(px, py + step)[1],
                    texel(px, py - step)[1]):
        covered &= shifted
    covered &= np.all(np.isfinite(J.reshape(height, width, 4)), axis=-1)
    covered &= np.abs(J).reshape(height, width, 4).max(axis=-1) < 1e4
    # the tunnel's far rim plays the horizon line: pixels are banded by their distance
    # beyond it, as the plane's rows below its far edge
    distance = np.hypot(px + 0.5 - width / 2, py + 0.5 - height / 2)
    rim = distance[covered].min() if covered.any() else 0.0
    return PlaneView(t0=np.where(covered[..., None], t0, 0.0),
                     J=np.where(covered[..., None, None], J, 0.0), covered=covered,
                     rows_below_horizon=np.where(covered, distance - rim, -1.0))


def bands(view, edges=(4, 20, 60)):
    """BENCHMARK.md's bands below the horizon: near-horizon, middle, near (boolean masks)."""
    rows = view.rows_below_horizon
    near_horizon = view.covered & (rows >= edges[0]) & (rows < edges[1])
    middle = view.covered & (rows >= edges[1]) & (rows < edges[2])
    near = view.covered & (rows >= edges[2])
    return {"near-horizon": near_horizon, "middle": middle, "near": near}


def interior(covered):
    """Covered pixels whose 3 x 3 neighbourhood is covered: no geometric edge inside,
    where a rendered pixel would mix the surface with the background."""
    inner = covered.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            inner &= np.roll(np.roll(covered, dy, axis=0), dx, axis=1)
    return inner


def _camera_axes(pitch_deg, yaw_deg, roll_deg):
    """Blender-style camera: looks down -Z, rotated by X (pitch), then Y (roll), then Z (yaw)."""
    def rot(axis, angle):
        c, s = math.cos(angle), math.sin(angle)
        if axis == "x":
            return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        if axis == "y":
            return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    R = rot("z", math.radians(yaw_deg)) @ rot("y", math.radians(roll_deg)) @ rot("x", math.radians(pitch_deg))
    return R @ np.array([0.0, 0.0, -1.0]), R @ np.array([1.0, 0.0, 0.0]), R @ np.array([0.0, 1.0, 0.0])

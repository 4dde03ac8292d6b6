# SPDX-License-Identifier: GPL-3.0-or-later
"""The render camera as the node path's graphs see it (``values``: the Value nodes of
the footprint), and the footprints it sees, so that each filtered texture runs as many
probes as they need (``core.node_filter.scene_probe_count``): a near-isotropic or
magnified footprint is one read or a few, an elongated one more, up to the preset's.

SVM has no loops and runs every node of a graph at every shading point, so the count
is one per texture and render, chosen from a grid of ``GRID`` x ``GRID`` rays over the
frame: at each hit, d(u, v) per pixel of the surface there, as the filter's own
footprint computes it (the face's UV gradients dotted with dP per pixel from the
camera: ``node_filter.footprint_rows``). A texture whose coordinate is not a plain UV
map, or that the rays do not reach, keeps the preset's count. The rays are cast once
per scene and camera; an edit of the scene forgets them (``forget``).
"""

import numpy as np

from .. import scan
from ..core import node_filter
from . import binding

#: Rays per side of the frame.
GRID = 64

#: Per scene pointer: (what the rays were cast for, the hits).
_CAST = {}


def forget():
    """Drop the rays cast so far (the scene changed)."""
    _CAST.clear()


def probe_counts(scene, trees, kernel_variance, recon_variance, probes_of, cap,
                 max_anisotropy):
    """{tree pointer: probes} for the bound EWA group ``trees`` a render of ``scene``
    filters; ``recon_variance(tree)`` the look of its converted node, ``probes_of(count)``
    a ``node_filter.Probes``."""
    hits = _hits(scene)
    if hits is None:
        return {tree.as_pointer(): cap for tree in trees}
    uses = _uses(scene)
    counts = {}
    for tree in trees:
        places = uses.get(tree.as_pointer())
        width, height = tree[binding.SIZE_PROP]
        key = (tree.as_pointer(), tuple(places or ()), width, height, kernel_variance,
               recon_variance(tree), cap, max_anisotropy)
        if key not in hits.counts:
            hits.counts[key] = _count(hits, places, (width, height), kernel_variance,
                                      recon_variance(tree), probes_of, cap, max_anisotropy)
        counts[tree.as_pointer()] = hits.counts[key]
    return counts


def _count(hits, places, size, kernel_variance, recon_variance, probes_of, cap, max_anisotropy):
    """The probes one texture needs where ``places`` ([(material, UV map)]) show it."""
    if not places or any(uv_map is None for _, uv_map in places):
        return cap
    rows = [r for material, uv_map in places for r in hits.rows(material, uv_map)]
    if not rows:
        return cap
    row_u = np.concatenate([r[0] for r in rows])
    row_v = np.concatenate([r[1] for r in rows])
    J = np.stack([row_u[:, :2] * size[0], -row_v[:, :2] * size[1]], axis=1)
    return node_filter.scene_probe_count(J, kernel_variance, recon_variance, probes_of, cap,
                                         max_anisotropy)


def no_footprint(scene):
    """Why the render camera gives the graphs no footprint, or None: with none (``values``'
    EWA Footprint 0) a filtered group renders the converted node's own read."""
    camera = scene.camera
    if camera is None:
        return "the scene has no camera"
    if camera.type != "CAMERA":
        return f"the scene's camera is a {camera.type.lower()} object"
    if camera.data.type not in ("PERSP", "ORTHO"):
        return "a panoramic camera gives no footprint"
    return None


def values(scene):
    """The graphs' camera Value nodes for ``scene``'s render camera."""
    camera = scene.camera
    render = scene.render
    width = render.resolution_x * render.resolution_percentage / 100.0
    height = render.resolution_y * render.resolution_percentage / 100.0
    values = {"EWA Footprint": 1.0, "EWA Perspective": 1.0, "EWA Focal Pixels": 1000.0,
              "EWA Pixel Size": 0.01}
    if camera is None or camera.type != "CAMERA":
        values["EWA Footprint"] = 0.0
        return values
    data = camera.data
    aspect_x, aspect_y = render.pixel_aspect_x, render.pixel_aspect_y
    fit = data.sensor_fit
    if fit == "AUTO":
        fit = "HORIZONTAL" if width * aspect_x >= height * aspect_y else "VERTICAL"
    if fit == "HORIZONTAL":
        fitted, sensor = width, data.sensor_width
    else:
        fitted, sensor = height, (data.sensor_height if data.sensor_fit == "VERTICAL"
                                  else data.sensor_width)
    if data.type == "PERSP":
        values["EWA Focal Pixels"] = data.lens / sensor * fitted
    elif data.type == "ORTHO":
        values["EWA Perspective"] = 0.0
        values["EWA Pixel Size"] = data.ortho_scale / fitted
    else:
        values["EWA Footprint"] = 0.0
    return values


def _uses(scene):
    """{EWA group tree pointer: [(material, UV map name or "" or None)]} of the rendered
    materials (``scan.vector_source``: None where the coordinate is not a plain UV map)."""
    uses = {}
    for material in scan.rendered_materials(scene):
        for node in scan.ewa_nodes_in(material.node_tree):
            uses.setdefault(node.node_tree.as_pointer(), []).append(
                (material, scan.vector_source(node)))
    return uses


class _Hits:
    """The rays' hits: per object, the faces hit and dP per pixel (x, y) there."""

    def __init__(self):
        self.objects = []  # (evaluated object, original object, faces, dP/dx, dP/dy)
        self.counts = {}  # the probe counts found from them, by what they were asked for

    def rows(self, material, uv_map):
        """The hits' footprint rows (d(u, v)/dx, d(u, v)/dy per hit, as two (N, 3)
        arrays) on faces of ``material``, through ``uv_map`` ("" the active render one)."""
        found = []
        for evaluated, original, faces, dx, dy in self.objects:
            slots = [slot.material for slot in original.material_slots]
            if material not in slots:
                continue
            mesh = evaluated.data
            layer = (mesh.uv_layers.get(uv_map) if uv_map else
                     next((layer for layer in mesh.uv_layers if layer.active_render), None))
            if layer is None:
                continue
            index = np.empty(len(mesh.polygons), dtype=np.int64)
            mesh.polygons.foreach_get("material_index", index)
            mine = np.array([slots[min(i, len(slots) - 1)] == material
                             for i in index[faces]], dtype=bool)
            if not mine.any():
                continue
            gradients = _uv_gradients(evaluated, mesh, layer, faces[mine])
            found.append(tuple(np.stack([np.sum(g * dx[mine], 1), np.sum(g * dy[mine], 1),
                                         np.zeros(int(mine.sum()))], 1) for g in gradients))
        return found


def _uv_gradients(evaluated, mesh, layer, faces):
    """World-space gradients of u and of v over each face (its first triangle)."""
    starts = np.empty(len(mesh.polygons), dtype=np.int64)
    mesh.polygons.foreach_get("loop_start", starts)
    vertex_of_loop = np.empty(len(mesh.loops), dtype=np.int64)
    mesh.loops.foreach_get("vertex_index", vertex_of_loop)
    co = np.empty(3 * len(mesh.vertices))
    mesh.vertices.foreach_get("co", co)
    uv = np.empty(2 * len(mesh.loops))
    layer.data.foreach_get("uv", uv)
    matrix = np.array(evaluated.matrix_world)
    world = co.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]
    loops = starts[faces][:, None] + np.arange(3)[None, :]
    points, uvs = world[vertex_of_loop[loops]], uv.reshape(-1, 2)[loops]
    e1, e2 = points[:, 1] - points[:, 0], points[:, 2] - points[:, 0]
    a, b, c = np.sum(e1 * e1, 1), np.sum(e1 * e2, 1), np.sum(e2 * e2, 1)
    det = a * c - b * b
    det = np.where(np.abs(det) > 1e-30, det, np.inf)  # a degenerate face: no gradient
    out = []
    for k in (0, 1):
        d1, d2 = uvs[:, 1, k] - uvs[:, 0, k], uvs[:, 2, k] - uvs[:, 0, k]
        # g = s e1 + t e2 with g.e1 = d1, g.e2 = d2
        s, t = (c * d1 - b * d2) / det, (a * d2 - b * d1) / det
        out.append(s[:, None] * e1 + t[:, None] * e2)
    return out


def _hits(scene):
    """The scene's rays' hits, cast now or kept from the last cast for this camera."""
    import bpy
    camera = scene.camera
    if camera is None or camera.type != "CAMERA" or camera.data.type not in ("PERSP", "ORTHO"):
        return None
    key = _key(scene)
    kept = _CAST.get(scene.as_pointer())
    if kept is not None and kept[0] == key and _alive(kept[1]):
        return kept[1]
    depsgraph = bpy.context.evaluated_depsgraph_get()
    hits = _cast(scene, depsgraph)
    _CAST[scene.as_pointer()] = (key, hits)
    return hits


def _alive(hits):
    """Whether every object the kept hits name still exists: a scene deleted and another
    made (a script's, a benchmark's) can reuse its address and its objects' names."""
    try:
        for _, original, _, _, _ in hits.objects:
            original.name
    except ReferenceError:
        return False
    return True


def _key(scene):
    camera, render = scene.camera, scene.render
    objects = tuple((obj.as_pointer(), obj.name, tuple(map(tuple, obj.matrix_world)))
                    for obj in scan.rendered_objects(scene) if obj.type == "MESH")
    return (tuple(map(tuple, camera.matrix_world)), camera.data.type, camera.data.lens,
            camera.data.ortho_scale, camera.data.sensor_width, camera.data.sensor_height,
            camera.data.sensor_fit, render.resolution_x, render.resolution_y,
            render.resolution_percentage, render.pixel_aspect_x, render.pixel_aspect_y,
            objects)


def _cast(scene, depsgraph):
    """Cast the grid; dP per pixel at each hit from the camera as the graph has it
    (``values``)."""
    from mathutils import Vector
    camera = scene.camera
    camera_values = values(scene)
    matrix = camera.matrix_world
    frame = [matrix @ corner for corner in camera.data.view_frame(scene=scene)]
    origin = matrix.translation
    right = (matrix.to_3x3() @ Vector((1.0, 0.0, 0.0))).normalized()
    up = (matrix.to_3x3() @ Vector((0.0, 1.0, 0.0))).normalized()
    forward = (matrix.to_3x3() @ Vector((0.0, 0.0, -1.0))).normalized()
    perspective = camera.data.type == "PERSP"
    per_object = {}
    steps = (np.arange(GRID) + 0.5) / GRID
    for y in steps:
        for x in steps:
            point = frame[2] + (frame[1] - frame[2]) * x + (frame[3] - frame[2]) * y
            start, direction = (origin, (point - origin).normalized()) if perspective else \
                (point - forward * 1e4, forward)
            hit, location, normal, face, obj, _ = scene.ray_cast(depsgraph, start, direction)
            if hit and obj.type == "MESH":
                per_object.setdefault(obj.name, (obj, []))[1].append(
                    (face, tuple(location), tuple(normal)))
    hits = _Hits()
    R, U, F, C = (np.array(v) for v in (right, up, forward, origin))
    for obj, found in per_object.values():
        faces = np.array([f for f, _, _ in found], dtype=np.int64)
        P = np.array([p for _, p, _ in found])
        N = np.array([n for _, _, n in found])
        view = P - C
        ray = view if perspective else np.broadcast_to(F, P.shape)
        per_pixel = (view @ F / camera_values["EWA Focal Pixels"] if perspective
                     else np.full(len(P), camera_values["EWA Pixel Size"]))
        ray_n = np.sum(ray * N, 1)
        ray_n = np.where(np.abs(ray_n) > 1e-12, ray_n, 1e-12)
        dp = [(axis[None, :] - ray * (N @ axis / ray_n)[:, None]) * per_pixel[:, None]
              for axis in (R, U)]
        evaluated = obj.evaluated_get(depsgraph)
        hits.objects.append((evaluated, obj.original, faces, dp[0], dp[1]))
    return hits


def share(scene, materials):
    """The share of the frame's rays whose first hit is a face of one of ``materials``,
    or None where no rays are cast (another camera type)."""
    hits = _hits(scene)
    if hits is None:
        return None
    wanted = {m.as_pointer() for m in materials}
    count = 0
    for evaluated, original, faces, _, _ in hits.objects:
        slots = [slot.material for slot in original.material_slots]
        if not slots:
            continue
        index = np.empty(len(evaluated.data.polygons), dtype=np.int64)
        evaluated.data.polygons.foreach_get("material_index", index)
        used = np.array([slots[min(i, len(slots) - 1)] is not None and
                         slots[min(i, len(slots) - 1)].as_pointer() in wanted
                         for i in range(len(slots))], dtype=bool)
        count += int(used[np.minimum(index[faces], len(slots) - 1)].sum())
    return count / float(GRID * GRID)

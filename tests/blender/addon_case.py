# SPDX-License-Identifier: GPL-3.0-or-later
"""Add-on cases run in a fresh bpy process: ``python addon_case.py CASE ARGS.json``.

The repository's add-on is registered by hand (``ewa_texture_filter.register()``),
the case runs, and one line ``CASE-RESULT {json}`` is printed for the test to read.
Scenes are built in code so every Blender version reads them.
"""

import importlib
import json
import os
import sys
import time

import bpy

if hasattr(bpy.utils, "expose_bundled_modules"):
    bpy.utils.expose_bundled_modules()

if os.environ.get("EWA_EXTENSION_ZIP"):
    # the add-on as users install it (Blender 4.2 has none of the core's packages
    # but through the zip's wheels); BLENDER_USER_RESOURCES is the caller's folder
    bpy.ops.extensions.package_install_files(filepath=os.environ["EWA_EXTENSION_ZIP"],
                                             repo="user_default", enable_on_install=True)
    ewa_texture_filter = importlib.import_module("bl_ext.user_default.ewa_texture_filter")
    INSTALLED = True
else:
    import ewa_texture_filter  # noqa: E402  (after the bundled modules are exposed)
    INSTALLED = False
api = importlib.import_module(".api", ewa_texture_filter.__name__)
convert = importlib.import_module(".convert", ewa_texture_filter.__name__)
nodes = importlib.import_module(".nodes", ewa_texture_filter.__name__)
scan = importlib.import_module(".scan", ewa_texture_filter.__name__)
bake_paths = importlib.import_module(".bake_paths", ewa_texture_filter.__name__)
schedule = importlib.import_module(".node_path.schedule", ewa_texture_filter.__name__)
nmse = importlib.import_module(".core.metrics", ewa_texture_filter.__name__).nmse


def choose_path(scene, args):
    """The path a case asks for (``args["path"]``), chosen as a user does in the sidebar;
    without one the preset's (Production: the node path)."""
    if args.get("path"):
        api.use_path(scene, args["path"])


def scene_path():
    """The bake path of the scene's preset (``bake_paths``)."""
    return bake_paths.PATHS[bpy.context.scene.ewa_texture_filter.path]


def atlas_of(group):
    """The atlas the group renders from on the scene's path ("" before a bake)."""
    return next(iter(scene_path().files(group)), "")


def new_material(name):
    material = bpy.data.materials.new(name)
    if material.node_tree is None:
        material.use_nodes = True
    material.node_tree.nodes.clear()
    return material


def image_material(name, image_path, extension="REPEAT", interpolation="Linear",
                   alpha_linked=False, mapping=False, projection="FLAT", nested=False,
                   framed=False, roughness_path=None):
    """An emission material fed by one Image Texture node, in the many ways files have them;
    with ``roughness_path`` a lit Principled BSDF whose roughness is a Non-Color texture."""
    material = new_material(name)
    tree = material.node_tree
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    emission = tree.nodes.new("ShaderNodeEmission")
    tree.links.new(emission.outputs[0], out.inputs[0])
    host = tree
    if nested:  # the Image Texture lives inside a user node group
        group = bpy.data.node_groups.new(f"{name} group", "ShaderNodeTree")
        group.interface.new_socket("Color", in_out="OUTPUT", socket_type="NodeSocketColor")
        group_out = group.nodes.new("NodeGroupOutput")
        group_node = tree.nodes.new("ShaderNodeGroup")
        group_node.node_tree = group
        tree.links.new(group_node.outputs["Color"], emission.inputs["Color"])
        host = group
    image_node = host.nodes.new("ShaderNodeTexImage")
    image_node.name = f"{name} image"
    image_node.image = bpy.data.images.load(image_path, check_existing=True)
    image_node.extension = extension
    image_node.interpolation = interpolation
    image_node.projection = projection
    image_node.location = (-300, 120)
    if nested:
        host.links.new(image_node.outputs["Color"], group_out.inputs["Color"])
    else:
        tree.links.new(image_node.outputs["Color"], emission.inputs["Color"])
    if alpha_linked:
        mix = tree.nodes.new("ShaderNodeMixShader")
        transparent = tree.nodes.new("ShaderNodeBsdfTransparent")
        tree.links.new(image_node.outputs["Alpha"], mix.inputs["Fac"])
        tree.links.new(transparent.outputs[0], mix.inputs[1])
        tree.links.new(emission.outputs[0], mix.inputs[2])
        tree.links.new(mix.outputs[0], out.inputs[0])
    if mapping:
        coords = host.nodes.new("ShaderNodeTexCoord")
        mapper = host.nodes.new("ShaderNodeMapping")
        mapper.inputs["Scale"].default_value = (2.0, 2.0, 1.0)
        host.links.new(coords.outputs["UV"], mapper.inputs["Vector"])
        host.links.new(mapper.outputs["Vector"], image_node.inputs["Vector"])
    if framed:
        frame = host.nodes.new("NodeFrame")
        image_node.parent = frame
    if roughness_path:
        bsdf = tree.nodes.new("ShaderNodeBsdfPrincipled")
        tree.links.new(emission.inputs["Color"].links[0].from_socket, bsdf.inputs["Base Color"])
        rough = tree.nodes.new("ShaderNodeTexImage")
        rough.image = bpy.data.images.load(roughness_path, check_existing=True)
        rough.image.colorspace_settings.name = "Non-Color"
        tree.links.new(rough.outputs["Color"], bsdf.inputs["Roughness"])
        tree.links.new(bsdf.outputs[0], out.inputs[0])
        tree.nodes.remove(emission)
    return material


def quad(name, x, material):
    bpy.ops.mesh.primitive_plane_add(size=1.8, location=(x, 0.0, 0.0))
    obj = bpy.context.active_object
    obj.name = name
    obj.data.materials.append(material)
    return obj


def gallery(args):
    """Quads side by side under an orthographic camera, one material each."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = args.get("samples", 1)
    scene.cycles.use_denoising = False
    scene.cycles.max_bounces = 0
    scene.render.resolution_x = 64 * len(args["materials"])
    scene.render.resolution_y = 64
    scene.render.film_transparent = False
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "OPEN_EXR"
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 2.0 * len(args["materials"])
    cam.location = (len(args["materials"]) - 1.0, 0.0, 5.0)
    world = bpy.data.worlds.new("sky")  # lights the Principled materials evenly
    if world.node_tree is None:
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    scene.world = world
    for k, spec in enumerate(args["materials"]):
        quad(f"quad{k}", 2.0 * k, image_material(f"mat{k}", **spec))
    # saved in the test's folder, so baked files go to its own //ewa_textures
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(os.getcwd(), "scene.blend"))
    return scene


def dump_tree(tree, seen=None):
    """Every node (type, settings, inputs) and link of ``tree`` and its user groups."""
    seen = set() if seen is None else seen
    if tree.name in seen:
        return {}
    seen.add(tree.name)
    out = {"nodes": {}, "links": sorted(
        (l.from_node.name, l.from_socket.identifier, l.to_node.name, l.to_socket.identifier)
        for l in tree.links)}
    skip = {"rna_type", "select", "dimensions", "internal_links", "inputs", "outputs",
            "is_active_output", "type", "show_texture"}
    for node in tree.nodes:
        props = {}
        for prop in node.bl_rna.properties:
            if prop.identifier in skip:
                continue
            value = getattr(node, prop.identifier)
            if hasattr(value, "name") and hasattr(value, "bl_rna"):
                value = value.name
            elif hasattr(value, "__len__") and not isinstance(value, str):
                try:
                    value = [round(v, 4) if isinstance(v, float) else v for v in value]
                except TypeError:
                    continue
            elif isinstance(value, float):
                value = round(value, 4)
            elif hasattr(value, "bl_rna"):
                continue
            props[prop.identifier] = value
        props["inputs"] = [
            [s.identifier, _socket_value(s)] for s in node.inputs]
        out["nodes"][node.name] = props
        if node.bl_idname == "ShaderNodeGroup" and node.node_tree is not None:
            out.setdefault("groups", {})[node.node_tree.name] = dump_tree(node.node_tree, seen)
    return out


def _socket_value(socket):
    value = getattr(socket, "default_value", None)
    if value is None:
        return None
    if hasattr(value, "__len__"):
        return [round(v, 4) for v in value]
    return round(value, 4) if isinstance(value, float) else value


def case_roundtrip(args):
    scene = gallery(args)
    before = {m.name: dump_tree(m.node_tree) for m in bpy.data.materials}
    messages = []
    converted = api.convert_scene(scene, report=messages.append)
    after_convert = {m.name: dump_tree(m.node_tree) for m in bpy.data.materials}
    groups = [g.name for g in scan.ewa_trees(scene)]
    osl = scene.cycles.shading_system
    preset, path = scene.ewa_texture_filter.preset, scene.ewa_texture_filter.path
    switched = []  # the shading system as the user switches paths back and forth
    for choice in ("osl", "nodes", "osl"):
        api.use_path(scene, choice)
        switched.append(scene.cycles.shading_system)
    reverted = api.revert_scene(scene, report=None)
    after = {m.name: dump_tree(m.node_tree) for m in bpy.data.materials}
    return {"converted": converted, "messages": messages, "groups": groups, "osl": osl,
            "preset": preset, "path": path, "switched": switched,
            "osl_after_revert": scene.cycles.shading_system, "reverted": reverted,
            "same": before == after, "changed_by_convert": before != after_convert,
            "before": before, "after": after,
            "ewa_groups_left": [g.name for g in bpy.data.node_groups if nodes.is_ewa_tree(g)]}


def render_to(scene, path):
    scene.render.filepath = path
    start = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return time.perf_counter() - start


def case_render(args):
    """Render the gallery with Image Texture nodes, convert, bake, render with EWA."""
    scene = gallery(args)
    seconds = {"image": render_to(scene, args["out"] + "/image.exr")}
    api.convert_scene(scene, preset=args.get("preset"), report=None)
    start = time.perf_counter()
    report = api.bake_scene(scene, report=None)
    seconds["bake"] = time.perf_counter() - start
    seconds["ewa"] = render_to(scene, args["out"] + "/ewa.exr")
    return {"seconds": seconds, "baked": report.baked, "osl": scene.cycles.shading_system}


def case_bake_twice(args):
    """Bake, bake again unchanged, then again after one image file was replaced."""
    import shutil

    scene = gallery(args)
    api.convert_scene(scene, report=None)
    timings, reports = [], []
    for step in range(3):
        if step == 2:
            shutil.copyfile(args["replacement"], args["materials"][0]["image_path"])
            for image in bpy.data.images:
                image.reload()
        start = time.perf_counter()
        report = api.bake_scene(scene, report=None)
        timings.append(time.perf_counter() - start)
        reports.append({"baked": report.baked, "cached": report.cached})
    return {"timings": timings, "reports": reports}


def case_handler(args):
    """Render without baking first: the render_pre handler must bake, and switch OSL on
    for the OSL path (the user had switched it off)."""
    scene = gallery(args)
    api.convert_scene(scene, report=None)
    choose_path(scene, args)
    scene.cycles.shading_system = False
    before = [atlas_of(g) for g in scan.ewa_trees(scene)]
    render_to(scene, args["out"] + "/ewa.exr")
    after = [atlas_of(g) for g in scan.ewa_trees(scene)]
    return {"before": before, "after": after, "osl": scene.cycles.shading_system}


def case_render_values(args):
    """What the render tells the EWA nodes, with no step for the user: the scene's pixel
    filter and sample count at each render, the per-scene override, scene edits between
    renders, an animation's frames, and a save (the values a machine without the add-on
    renders with)."""
    scene = gallery(args)
    api.convert_scene(scene, report=None)
    api.bake_scene(scene, report=None)
    scene.render.resolution_x = scene.render.resolution_y = 16
    names = ("kernel", "radius", "kernel_scale", "row_order")

    def values():
        found = [nodes.input_values(g, names) for g in scan.ewa_trees(scene)]
        return {name: [entry[name] for entry in found] for name in names}

    seen = {}
    for label, samples, pixel_filter, width, override in (
            ("1 spp", 1, "BLACKMAN_HARRIS", 1.5, 0.0), ("64 spp", 64, "BLACKMAN_HARRIS", 1.5, 0.0),
            ("box", 64, "BOX", 1.0, 0.0), ("override", 64, "BOX", 1.0, 0.5)):
        scene.cycles.samples = samples
        scene.cycles.pixel_filter_type = pixel_filter
        scene.cycles.filter_width = width
        scene.ewa_texture_filter.sample_scale = override
        render_to(scene, f"{args['out']}/{label}.exr")
        seen[label] = values()
    scene.ewa_texture_filter.sample_scale = 0.0
    scene.cycles.samples = 27
    scene.render.resolution_x = 17  # a scene edit: the depsgraph handler follows it (the
    bpy.context.view_layer.update()  # message bus, which tells of samples alone, needs the UI)
    seen["edited"] = values()
    scene.cycles.samples = 16
    scene.frame_start, scene.frame_end = 1, 2
    scene.render.filepath = f"{args['out']}/frame_"
    bpy.ops.render.render(animation=True)
    seen["animation"] = values()
    scene.cycles.samples = 4
    bpy.ops.wm.save_as_mainfile(filepath=f"{args['out']}/saved.blend")
    seen["saved"] = values()
    return {"seen": seen, "version": list(bpy.app.version)}


def render_where_osl_does_not_run(scene, out):
    """The converted scene in EEVEE, then in Cycles SVM from the saved file opened as on a
    machine without the add-on (no render handler to switch OSL on): eevee-ewa, svm-ewa."""
    scene.render.engine = eevee_name()
    render_to(scene, f"{out}/eevee-ewa.exr")
    scene.render.engine = "CYCLES"
    scene.cycles.shading_system = False
    bpy.ops.wm.save_as_mainfile(filepath=f"{out}/converted.blend")
    ewa_texture_filter.unregister()
    bpy.ops.wm.open_mainfile(filepath=f"{out}/converted.blend")
    render_to(bpy.context.scene, f"{out}/svm-ewa.exr")
    ewa_texture_filter.register()


def case_fallback(args):
    """Where OSL does not run, the EWA group shows Blender's own Image Texture node of
    the same image: EEVEE, and Cycles with SVM in a file opened without the add-on (its
    handler would switch OSL on). With OSL, the EWA result."""
    import numpy as np
    import OpenImageIO as oiio

    def pixels(path):
        return oiio.ImageBuf(path).get_pixels(oiio.FLOAT)[..., :3].astype(np.float64)

    scene = gallery(args)
    out = args["out"]
    scene.render.image_settings.color_depth = "32"
    render_to(scene, f"{out}/svm-node.exr")
    scene.render.engine = eevee_name()
    start = time.perf_counter()
    render_to(scene, f"{out}/eevee-node.exr")
    eevee_seconds = time.perf_counter() - start
    scene.render.engine = "CYCLES"
    api.convert_scene(scene, report=None)
    choose_path(scene, args)
    api.bake_scene(scene, report=None)
    render_to(scene, f"{out}/osl-ewa.exr")  # with the add-on (OSL on for the OSL path)
    render_where_osl_does_not_run(scene, out)
    reference = pixels(f"{out}/svm-node.exr")

    def error(name, against):
        """The NMSE of the render ``name`` against ``against``."""
        return nmse(pixels(f"{out}/{name}.exr"), against)

    eevee = pixels(f"{out}/eevee-node.exr")
    return {"svm": error("svm-ewa", reference), "eevee": error("eevee-ewa", eevee),
            "osl": error("osl-ewa", reference), "eevee_seconds": eevee_seconds,
            "without_add_on": error("svm-ewa", pixels(f"{out}/osl-ewa.exr")),
            "groups": len([g for g in bpy.data.node_groups if nodes.is_ewa_tree(g)])}


def case_magnified(args):
    """One 8 x 8 texture over a 64 x 64 frame (8 pixels per texel), per interpolation:
    Blender's node (SVM) and the converted EWA group (OSL), the same samples and seed."""
    import numpy as np
    import OpenImageIO as oiio

    def pixels(path):
        return oiio.ImageBuf(path).get_pixels(oiio.FLOAT)[..., :3].astype(np.float64)

    out, result = args["out"], {}
    for interpolation in args["interpolations"]:
        args = dict(args, materials=[{"image_path": args["image_path"],
                                      "interpolation": interpolation}])
        scene = gallery(args)
        scene.render.image_settings.color_depth = "32"
        bpy.data.objects["quad0"].scale = (2.0 / 1.8, 2.0 / 1.8, 1.0)  # fills the frame
        scene.cycles.shading_system = False
        node_seconds = render_to(scene, f"{out}/node-{interpolation}.exr")
        api.convert_scene(scene, report=None)
        choose_path(scene, args)
        api.bake_scene(scene, report=None)
        render_to(scene, f"{out}/ewa-{interpolation}.exr")  # the handler switches OSL on
        result[interpolation] = {
            "osl": scene.cycles.shading_system, "node_seconds": node_seconds,
            "ewa_seconds": render_to(scene, f"{out}/ewa-{interpolation}.exr")}
    for interpolation in args["interpolations"]:
        ewa = pixels(f"{out}/ewa-{interpolation}.exr")
        result[interpolation]["nmse"] = {
            other: nmse(ewa, node)
            for other in args["interpolations"]
            for node in [pixels(f"{out}/node-{other}.exr")]}
    return result


def udim_scene(args):
    """One mesh of quads side by side under an orthographic camera, each quad's UVs inside
    one UDIM tile (``args["quad_tiles"]``), one material: an Image Texture node of the
    UDIM image whose tile 1001 is ``args["image_path"]``."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 1
    scene.cycles.use_denoising = False
    scene.cycles.max_bounces = 0
    scene.cycles.pixel_filter_type = "GAUSSIAN"  # sigma 0.5 px: the exact integral's pixel
    scene.cycles.filter_width = 2.0
    count = len(args["quad_tiles"])
    scene.render.resolution_x, scene.render.resolution_y = 64 * count, 64
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 2.0 * count
    cam.location = (count - 1.0, 0.0, 5.0)
    half, span, margin = 0.9, 0.9, 0.05
    verts, faces, uvs = [], [], []
    for k, (column, row) in enumerate(args["quad_tiles"]):
        base = len(verts)
        for dx, dy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            verts.append((2.0 * k + dx * half, dy * half, 0.0))
            uvs.append((column + margin + (dx + 1) / 2 * span, row + margin + (dy + 1) / 2 * span))
        faces.append((base, base + 1, base + 2, base + 3))
    mesh = bpy.data.meshes.new("quads")
    mesh.from_pydata(verts, [], faces)
    layer = mesh.uv_layers.new(name="UVMap")
    for face in mesh.polygons:
        for loop in face.loop_indices:
            layer.data[loop].uv = uvs[mesh.loops[loop].vertex_index]
    obj = bpy.data.objects.new("quads", mesh)
    scene.collection.objects.link(obj)
    material = new_material("udim")
    tree = material.node_tree
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    emission = tree.nodes.new("ShaderNodeEmission")
    tree.links.new(emission.outputs[0], out.inputs[0])
    image_node = tree.nodes.new("ShaderNodeTexImage")
    image_node.image = bpy.data.images.load(args["image_path"])
    image_node.image.source = "TILED"  # Blender finds the other tiles beside it
    image_node.extension = args.get("extension", "REPEAT")
    image_node.interpolation = "Closest"  # texel cells: what the exact integral integrates
    tree.links.new(image_node.outputs["Color"], emission.inputs["Color"])
    mesh.materials.append(material)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(os.getcwd(), "scene.blend"))
    return scene


def eevee_name():
    engines = {item.identifier for item in
               bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items}
    return "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in engines else "BLENDER_EEVEE"


def case_udim(args):
    """A UDIM image converted and baked: which tiles it baked, the EWA render with OSL,
    and (``fallback``) the converted scene in EEVEE and in Cycles SVM without the
    add-on against the unconverted one."""
    import numpy as np
    import OpenImageIO as oiio

    def pixels(name):
        return oiio.ImageBuf(f"{out}/{name}.exr").get_pixels(oiio.FLOAT)[..., :3].astype(np.float64)

    def error(name, against):
        """The NMSE of the render ``name`` against ``against``."""
        return nmse(pixels(name), against)

    scene = udim_scene(args)
    out = args["out"]
    if args.get("pack"):  # the tiles live in the .blend alone
        bpy.data.images[0].pack()
        for name in os.listdir(os.path.dirname(args["image_path"])):
            if name.endswith(".png"):
                os.remove(os.path.join(os.path.dirname(args["image_path"]), name))
    if args.get("fallback"):
        render_to(scene, f"{out}/svm-node.exr")
        scene.render.engine = eevee_name()
        render_to(scene, f"{out}/eevee-node.exr")
        scene.render.engine = "CYCLES"
    messages = []
    converted = api.convert_scene(scene, report=messages.append)
    choose_path(scene, args)
    notes = []
    report = api.bake_scene(scene, report=notes.append)
    group = scan.ewa_trees(scene)[0]
    values = nodes.input_values(group, ("atlas", "tiles", "atlas_width", "atlas_height"))
    result = {"converted": converted, "messages": messages, "notes": notes,
              "baked": report.baked, "tiles": bpy.path.abspath(values["tiles"]),
              "atlas": bpy.path.abspath(values["atlas"]),
              "atlas_size": [values["atlas_width"], values["atlas_height"]]}
    render_to(scene, f"{out}/osl-ewa.exr")
    if args.get("fallback"):
        render_where_osl_does_not_run(scene, out)
        result.update(svm=error("svm-ewa", pixels("svm-node")),
                      eevee=error("eevee-ewa", pixels("eevee-node")),
                      osl=error("osl-ewa", pixels("svm-node")))
    return result


def case_reach(args):
    """Which UDIM tiles the scan finds each converted material reading: faces by material
    slot, a face straddling tiles, a second UV map, and what it cannot know (a Mapping
    node before the texture, a UV Warp modifier)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    image = bpy.data.images.load(args["image_path"])
    image.source = "TILED"

    def material(name, mapping=False, uv_map=""):
        mat = new_material(name)
        tree = mat.node_tree
        out = tree.nodes.new("ShaderNodeOutputMaterial")
        node = tree.nodes.new("ShaderNodeTexImage")
        node.image = image
        tree.links.new(node.outputs["Color"], out.inputs[0])
        if mapping:
            mapper = tree.nodes.new("ShaderNodeMapping")
            coords = tree.nodes.new("ShaderNodeTexCoord")
            tree.links.new(coords.outputs["UV"], mapper.inputs["Vector"])
            tree.links.new(mapper.outputs["Vector"], node.inputs["Vector"])
        elif uv_map:
            uv = tree.nodes.new("ShaderNodeUVMap")
            uv.uv_map = uv_map
            tree.links.new(uv.outputs["UV"], node.inputs["Vector"])
        return mat

    def mesh_object(name, boxes, materials, second=None):
        """Quads with UV boxes ``boxes`` (lo, hi), face k on slot k % len(materials)."""
        verts, faces, corners = [], [], []
        for k, ((u0, v0), (u1, v1)) in enumerate(boxes):
            verts += [(k, 0, 0), (k + 1, 0, 0), (k + 1, 1, 0), (k, 1, 0)]
            faces.append(tuple(range(4 * k, 4 * k + 4)))
            corners += [(u0, v0), (u1, v0), (u1, v1), (u0, v1)]
        mesh = bpy.data.meshes.new(name)
        mesh.from_pydata(verts, [], faces)
        for layer_name, shift in (("UVMap", 0.0),) + ((("Second", second),) if second else ()):
            layer = mesh.uv_layers.new(name=layer_name)
            for loop in mesh.loops:
                u, v = corners[loop.index]
                layer.data[loop.index].uv = (u + shift, v)
        for face in mesh.polygons:
            face.material_index = face.index % len(materials)
        for mat in materials:
            mesh.materials.append(mat)
        obj = bpy.data.objects.new(name, mesh)
        scene.collection.objects.link(obj)
        return obj

    plain = new_material("plain")  # a second slot without the texture
    mesh_object("slots", [((0.1, 0.1), (0.9, 0.9)), ((4.1, 0.1), (4.9, 0.9))],
                [material("by slot"), plain])
    mesh_object("straddle", [((0.5, 0.5), (1.5, 1.5))], [material("straddling")])
    mesh_object("second", [((0.1, 0.1), (0.9, 0.9))], [material("second map", uv_map="Second")],
                second=2.0)
    mesh_object("mapped", [((0.1, 0.1), (0.9, 0.9))], [material("mapped", mapping=True)])
    warped = mesh_object("warped", [((0.1, 0.1), (0.9, 0.9))], [material("warped")])
    warped.modifiers.new("warp", "UV_WARP")
    smooth = mesh_object("smooth", [((1.1, 2.1), (1.9, 2.9))], [material("subdivided")])
    smooth.modifiers.new("subdivision", "SUBSURF")
    api.convert_scene(scene, report=None)
    reach = scan.tile_reach(scene)
    found = {}
    for mat in bpy.data.materials:
        for node in scan.ewa_nodes_in(mat.node_tree):
            tiles = reach.get(node.node_tree.as_pointer())
            found[mat.name] = None if tiles is None else sorted(tiles)
    return {"reach": found}


def case_memory(args):
    """Images whose pixels live in memory: a generated byte image, a generated float one
    and a painted (unsaved) file image. Bakes, re-bakes after painting (the bake and the
    render handler), the painted image saved, and the render against Blender's node."""
    import numpy as np

    exr = importlib.import_module(".core.exr", ewa_texture_filter.__name__)
    scene = gallery(args)
    byte = bpy.data.images.new("byte", 48, 32)
    byte.generated_color = args["byte_color"]
    floating = bpy.data.images.new("float", 40, 40, float_buffer=True)
    floating.generated_color = args["float_color"]
    painted = bpy.data.images.load(args["materials"][2]["image_path"], check_existing=True)
    for k, image in enumerate((byte, floating, painted)):
        node = next(n for n in bpy.data.materials[f"mat{k}"].node_tree.nodes
                    if n.bl_idname == "ShaderNodeTexImage")
        node.image = image
    render_to(scene, args["out"] + "/node.exr")
    messages = []
    converted = api.convert_scene(scene, report=messages.append)

    def paint(image, rgba):  # a block of the image, as a brush stroke would
        width, height = image.size
        pixels = np.empty(width * height * image.channels, dtype=np.float32)
        image.pixels.foreach_get(pixels)
        pixels = pixels.reshape(height, width, image.channels)
        pixels[: height // 2, : width // 3] = rgba
        image.pixels.foreach_set(pixels.ravel())
        image.update()

    def atlases():
        found = {}
        for group in scan.ewa_trees(scene):
            path = bpy.path.abspath(atlas_of(group))
            found[nodes.bound_image(group).name] = [path, exr.read_meta(path)["content_hash"]]
        return found

    bakes = []

    def bake(label):
        report = api.bake_scene(scene, report=None)
        bakes.append({"label": label, "baked": len(report.baked), "cached": len(report.cached),
                      "atlases": atlases()})

    bake("first")
    render_to(scene, args["out"] + "/ewa.exr")
    bake("again")
    paint(byte, (1.0, 0.0, 0.0, 1.0))
    paint(painted, (0.0, 0.0, 1.0, 1.0))
    dirty = painted.is_dirty
    bake("painted")
    byte.filepath_raw = args["out"] + "/byte.png"
    byte.file_format = "PNG"
    byte.save()
    painted.reload()  # its unsaved strokes dropped: the file's pixels again
    bake("saved and reloaded")
    paint(floating, (0.0, 1.0, 0.0, 1.0))
    render_to(scene, args["out"] + "/handler.exr")  # the render handler bakes the change
    bakes.append({"label": "render", "atlases": atlases()})
    return {"converted": [m for m, _ in converted], "messages": messages, "bakes": bakes,
            "dirty": dirty, "byte_source": byte.source, "memory": sorted(
                os.listdir(os.path.join(os.getcwd(), "ewa_textures", "memory")))}


def case_sequence(args):
    """An image sequence with a start frame, an offset and cyclic frames: Blender's node
    at each frame, then converted: an animation with OSL, the frame handler outside a
    render, and Cycles without OSL and without the add-on (the fallback node)."""
    import numpy as np
    import OpenImageIO as oiio

    def colour(path):
        pixels = oiio.ImageBuf(path).get_pixels(oiio.FLOAT)
        return pixels[20:44, 20:44, :3].mean(axis=(0, 1)).tolist()

    scene = gallery(args)
    node = next(n for n in bpy.data.materials["mat0"].node_tree.nodes
                if n.bl_idname == "ShaderNodeTexImage")
    node.image.source = "SEQUENCE"
    for name, value in args["frames"].items():
        setattr(node.image_user, name, value)
    out, frames = args["out"], range(1, args["last"] + 1)
    result = {"node": {}, "ewa": {}, "svm": {}, "atlas": {}}
    for frame in frames:
        scene.frame_set(frame)
        render_to(scene, f"{out}/node-{frame}.exr")
        result["node"][frame] = colour(f"{out}/node-{frame}.exr")
    api.convert_scene(scene, report=None)
    choose_path(scene, args)
    group = scan.ewa_trees(scene)[0]
    for frame in frames:  # outside a render: the frame handler bakes and binds
        scene.frame_set(frame)
        result["atlas"][frame] = atlas_of(group)
    scene.frame_start, scene.frame_end = frames[0], frames[-1]
    scene.render.filepath = f"{out}/ewa-"
    bpy.ops.render.render(animation=True)
    for frame in frames:
        result["ewa"][frame] = colour(f"{out}/ewa-{frame:04d}.exr")
    scene.cycles.shading_system = False
    bpy.ops.wm.save_as_mainfile(filepath=f"{out}/converted.blend")
    ewa_texture_filter.unregister()  # as a machine without the add-on: no handler
    bpy.ops.wm.open_mainfile(filepath=f"{out}/converted.blend")
    for frame in frames:
        bpy.context.scene.frame_set(frame)
        render_to(bpy.context.scene, f"{out}/svm-{frame}.exr")
        result["svm"][frame] = colour(f"{out}/svm-{frame}.exr")
    ewa_texture_filter.register()
    return result


def case_old_shader(args):
    """A file converted by an add-on whose shader had fewer inputs (here: none for UDIM
    tiles): the bake brings its Script nodes up to this add-on's shader first."""
    import re

    scene = gallery(args)
    api.convert_scene(scene, report=None)
    text = bpy.data.texts[nodes.TEXT_NAME]
    older = re.sub(r"\btiles\b", "tile_list", text.as_string())
    text.clear()
    text.write(older)
    group = scan.ewa_trees(scene)[0]
    nodes.compile_script(nodes.script_node(group))
    before = "tiles" in nodes.script_node(group).inputs
    report = api.bake_scene(scene, report=None)
    return {"before": before, "after": "tiles" in nodes.script_node(group).inputs,
            "baked": report.baked}


def case_fallback_cost(args):
    """Render times of a converted scene with the groups as built and with their fallback
    bypassed (the Script's outputs linked straight to the group's), in alternation."""
    scene = gallery(args)
    api.convert_scene(scene, report=None)
    api.bake_scene(scene, report=None)
    groups = [g for g in bpy.data.node_groups if nodes.is_ewa_tree(g)]

    def route(bypass):
        for group in groups:
            output = next(n for n in group.nodes if n.bl_idname == "NodeGroupOutput")
            script = nodes.script_node(group)
            for name in ("Color", "Alpha"):
                mix = group.nodes[f"EWA or Fallback {name}"]
                result = "Result_Color" if name == "Color" else "Result_Float"
                source = script.outputs[name] if bypass else next(
                    socket for socket in mix.outputs if socket.identifier == result)
                group.links.new(source, output.inputs[name])

    render_to(scene, f"{args['out']}/warm.exr")
    seconds = {"with fallback": [], "bypassed": []}
    for _ in range(args.get("rounds", 3)):
        for label, bypass in (("with fallback", False), ("bypassed", True)):
            route(bypass)
            seconds[label].append(render_to(scene, f"{args['out']}/{label}.exr"))
    route(False)
    return seconds


def case_missing(args):
    """A texture file that disappeared: bake must name it, the handler must refuse."""
    scene = gallery(args)
    api.convert_scene(scene, report=None)
    os.remove(args["materials"][0]["image_path"])
    result = {}
    try:
        api.bake_scene(scene, report=None)
        result["bake_error"] = None
    except api.EWAError as error:
        result["bake_error"] = str(error)
    return result


def case_sequence_chain(args):
    """Three textures in one material, the second's colour distorting the third's UVs:
    after convert and bake (the node path), which group each Sequence input follows,
    whether any link is invalid (a cycle), and whether a second sync changes a link."""
    scene = gallery(dict(args, materials=args["materials"][:1]))
    tree = bpy.data.materials["mat0"].node_tree
    first = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeTexImage")
    second, third = (tree.nodes.new("ShaderNodeTexImage") for _ in range(2))
    second.image = bpy.data.images.load(args["materials"][1]["image_path"])
    third.image = bpy.data.images.load(args["materials"][2]["image_path"])
    warp = tree.nodes.new("ShaderNodeVectorMath")
    tree.links.new(second.outputs["Color"], warp.inputs[0])
    tree.links.new(warp.outputs[0], third.inputs["Vector"])
    target = first.outputs["Color"].links[0].to_socket
    mix = tree.nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    tree.links.new(first.outputs["Color"], mix.inputs["A"])
    tree.links.new(third.outputs["Color"], mix.inputs["B"])
    tree.links.new(mix.outputs["Result"], target)
    api.convert_scene(scene, report=None)
    api.bake_scene(scene, report=None)

    def state():
        follows = {}
        for node in tree.nodes:
            if nodes.is_ewa_node(node):
                links = node.inputs["Sequence"].links
                follows[nodes.bound_image(node.node_tree).name] = (
                    nodes.bound_image(links[0].from_node.node_tree).name if links else None)
        return follows, sorted((l.from_node.name, l.to_node.name) for l in tree.links)

    before = state()
    render_settings = importlib.import_module(".render_settings", ewa_texture_filter.__name__)
    render_settings.sync(scene)
    return {"follows": before[0], "same_after_sync": state() == before,
            "invalid": [l.to_node.name for l in tree.links if not l.is_valid]}


def case_source_gone(args):
    """Baked, then the texture files vanish (a farm node given only the .blend and its
    ewa_textures folder): the next bake keeps the baked atlases."""
    scene = gallery(args)
    api.convert_scene(scene, report=None)
    first = api.bake_scene(scene, report=None)
    for spec in args["materials"]:
        os.remove(spec["image_path"])
    notes = []
    second = api.bake_scene(scene, report=notes.append)
    return {"first": first.baked, "second_baked": second.baked, "second_cached": second.cached,
            "notes": notes}


def case_overhead(args):
    """Render a scene without EWA nodes with the add-on registered or not (the test
    decides by ``register``); returns the render seconds, three times."""
    scene = gallery(args)
    for material in bpy.data.materials:
        material.node_tree.nodes.clear()
        out = material.node_tree.nodes.new("ShaderNodeOutputMaterial")
        emission = material.node_tree.nodes.new("ShaderNodeEmission")
        material.node_tree.links.new(emission.outputs[0], out.inputs[0])
    result = {"seconds": [render_to(scene, f"{args['out']}/plain{k}.exr") for k in range(3)]}
    if args.get("register", True):  # the handler's own cost, alone
        handler = importlib.import_module(".handlers", ewa_texture_filter.__name__).ensure_assets
        start = time.perf_counter()
        for _ in range(1000):
            handler(scene)
        result["handler_us"] = (time.perf_counter() - start) * 1000.0
    return result


def case_operators(args):
    """The operators run headless on the scene (their logic is the api's)."""
    scene = gallery(args)
    results = {"convert": list(bpy.ops.ewa_texture_filter.convert(scope="SCENE"))}
    results["groups"] = len(scan.ewa_trees(scene))
    results["bake"] = list(bpy.ops.ewa_texture_filter.bake())
    results["atlases"] = [atlas_of(g) for g in scan.ewa_trees(scene)]
    results["clean"] = list(bpy.ops.ewa_texture_filter.clean_cache())
    results["kept"] = [os.path.isfile(path) for g in scan.ewa_trees(scene)
                       for path in scene_path().files(g)]
    results["revert"] = list(bpy.ops.ewa_texture_filter.revert(scope="SCENE"))
    results["groups_after"] = len(scan.ewa_trees(scene))
    return results


class FakeLayout:
    """Stands in for a UILayout in background mode (no UI): records every call and
    checks what Blender would check — known icons, operators and properties."""

    def __init__(self, calls):
        self.calls = calls
        self.enabled = True

    def _check_icon(self, icon):
        icons = bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items.keys()
        if icon not in icons:
            raise ValueError(f"unknown icon {icon!r}")

    def __getattr__(self, name):
        def call(*args, **kwargs):
            self.calls.append([name, [str(a) for a in args], {k: str(v) for k, v in kwargs.items()}])
            self._check_icon(kwargs.get("icon", "NONE"))
            if name in ("row", "column", "box", "split"):
                return FakeLayout(self.calls)
            if name == "operator":
                module, _, op = args[0].partition(".")
                if not hasattr(getattr(bpy.ops, module), op):
                    raise ValueError(f"unknown operator {args[0]}")
                import types
                return types.SimpleNamespace()
            if name in ("prop", "template_ID"):
                data, prop = args[0], args[1]
                if prop not in data.bl_rna.properties:
                    raise ValueError(f"{data!r} has no property {prop!r}")
            return None
        return call


def case_ui(args):
    """Draw the sidebar panel and the Add-menu entry into stand-in layouts."""
    import types
    operators = importlib.import_module(".operators", ewa_texture_filter.__name__)
    panels = importlib.import_module(".panels", ewa_texture_filter.__name__)

    scene = gallery(args)
    api.convert_scene(scene, report=None)
    material = bpy.data.materials["mat0"]
    node = next(n for n in material.node_tree.nodes if nodes.is_ewa_node(n))
    calls = []
    for weight_source in ("analytic", "map"):
        scene.ewa_texture_filter.weight_source = weight_source
        context = types.SimpleNamespace(scene=scene, active_node=node, preferences=bpy.context.preferences,
                                        space_data=types.SimpleNamespace(tree_type="ShaderNodeTree"))
        panels.EWA_PT_texture_filter.draw(types.SimpleNamespace(layout=FakeLayout(calls)), context)
    operators.draw_add_menu(types.SimpleNamespace(layout=FakeLayout(calls)), bpy.context)
    menu = bpy.types.NODE_MT_category_shader_texture
    return {"calls": calls, "in_menu": operators.draw_add_menu in menu._dyn_ui_initialize()}


def _principled(tree):
    node = tree.nodes.new("ShaderNodeBsdfPrincipled")
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(node.outputs[0], out.inputs["Surface"])
    return node, out


def _through(tree, kind, socket_in, socket_out=0, **props):
    """A node of ``kind`` set by ``props``; returns (node, its input, its output)."""
    node = tree.nodes.new(kind)
    for name, value in props.items():
        setattr(node, name, value)
    inp = node.inputs[socket_in] if isinstance(socket_in, int) else next(
        s for s in node.inputs if s.enabled and (s.name == socket_in or s.identifier == socket_in))
    out = node.outputs[socket_out] if isinstance(socket_out, int) else next(
        s for s in node.outputs if s.enabled and socket_out in (s.name, s.identifier))
    return node, inp, out


def _pass_group(name, consumer=None):
    """A user group passing Color through (Group Input -> Group Output), or feeding it
    inside to ``consumer`` (a Principled input name) and passing a shader out."""
    group = bpy.data.node_groups.new(name, "ShaderNodeTree")
    if bpy.app.version >= (4, 0, 0):
        group.interface.new_socket("In", in_out="INPUT", socket_type="NodeSocketColor")
        group.interface.new_socket("Out", in_out="OUTPUT",
                                   socket_type="NodeSocketShader" if consumer else "NodeSocketColor")
    g_in, g_out = group.nodes.new("NodeGroupInput"), group.nodes.new("NodeGroupOutput")
    if consumer:
        bsdf = group.nodes.new("ShaderNodeBsdfPrincipled")
        group.links.new(g_in.outputs[0], bsdf.inputs[consumer])
        group.links.new(bsdf.outputs[0], g_out.inputs[0])
    else:
        group.links.new(g_in.outputs[0], g_out.inputs[0])
    return group


def _usage_setups():
    """name -> (wire(tree, color, alpha), expected class): at least 20 setups."""
    def to(name):
        return lambda t, c, a: t.links.new(c, _principled(t)[0].inputs[name])

    def chain(kind, inp, out=0, consumer="Base Color", **props):
        def wire(t, c, a):
            node, i, o = _through(t, kind, inp, out, **props)
            t.links.new(c, i)
            t.links.new(o, _principled(t)[0].inputs[consumer])
        return wire

    def aov(t, c, a):
        t.links.new(c, t.nodes.new("ShaderNodeOutputAOV").inputs["Color"])

    def mix_shader(t, c, a):
        mix = t.nodes.new("ShaderNodeMixShader")
        t.links.new(c, mix.inputs["Fac"])
        t.links.new(mix.outputs[0], t.nodes.new("ShaderNodeOutputMaterial").inputs["Surface"])

    def reroutes(t, c, a):
        r1, r2 = t.nodes.new("NodeReroute"), t.nodes.new("NodeReroute")
        t.links.new(c, r1.inputs[0])
        t.links.new(r1.outputs[0], r2.inputs[0])
        t.links.new(r2.outputs[0], _principled(t)[0].inputs["Base Color"])

    def separate_combine(t, c, a):
        sep = t.nodes.new("ShaderNodeSeparateColor")
        comb = t.nodes.new("ShaderNodeCombineColor")
        t.links.new(c, sep.inputs[0])
        for k in range(3):
            t.links.new(sep.outputs[k], comb.inputs[k])
        t.links.new(comb.outputs[0], _principled(t)[0].inputs["Base Color"])

    def group_pass(consumer):
        def wire(t, c, a):
            node = t.nodes.new("ShaderNodeGroup")
            node.node_tree = _pass_group(f"pass {consumer}")
            t.links.new(c, node.inputs[0])
            t.links.new(node.outputs[0], _principled(t)[0].inputs[consumer])
        return wire

    def group_inside(consumer):
        def wire(t, c, a):
            node = t.nodes.new("ShaderNodeGroup")
            node.node_tree = _pass_group(f"inside {consumer}", consumer)
            t.links.new(c, node.inputs[0])
            t.links.new(node.outputs[0], t.nodes.new("ShaderNodeOutputMaterial").inputs["Surface"])
        return wire

    def displacement(t, c, a):
        d = t.nodes.new("ShaderNodeDisplacement")
        t.links.new(c, d.inputs["Height"])
        t.links.new(d.outputs[0], _principled(t)[1].inputs["Displacement"])

    def both(t, c, a):
        bsdf = _principled(t)[0]
        t.links.new(c, bsdf.inputs["Base Color"])
        t.links.new(c, bsdf.inputs["Roughness"])

    def mix_by_texture(t, c, a):  # the texture as the factor between two other inputs
        mix = t.nodes.new("ShaderNodeMix")
        mix.data_type = "RGBA"
        checker = t.nodes.new("ShaderNodeTexChecker")
        t.links.new(c, next(s for s in mix.inputs if s.identifier.startswith("Factor") and s.enabled))
        t.links.new(checker.outputs[0], next(s for s in mix.inputs if s.enabled and s.name == "A"))
        t.links.new(next(s for s in mix.outputs if s.enabled), _principled(t)[0].inputs["Base Color"])

    return {
        "base colour": (to("Base Color"), "colour"),
        "emission colour": (to("Emission Color"), "colour"),
        "alpha": (lambda t, c, a: t.links.new(a, _principled(t)[0].inputs["Alpha"]), "colour"),
        "mix shader factor": (mix_shader, "colour"),
        "AOV": (aov, "colour"),
        "reroutes": (reroutes, "colour"),
        "separate, combine": (separate_combine, "colour"),
        "mix, constant factor": (chain("ShaderNodeMix", "A_Color", "Result_Color",
                                       data_type="RGBA"), "colour"),
        "math x 2 to emission strength": (chain("ShaderNodeMath", 0, 0, "Emission Strength",
                                                operation="MULTIPLY"), "colour"),
        "map range, linear": (chain("ShaderNodeMapRange", "Value", 0, "Emission Strength",
                                    clamp=False), "colour"),
        "user group passing through": (group_pass("Base Color"), "colour"),
        "user group to base colour inside": (group_inside("Base Color"), "colour"),
        "muted colour ramp": (chain("ShaderNodeValToRGB", 0, mute=True), "colour"),
        "roughness": (to("Roughness"), "data"),
        "metallic (the Principled BSDF mixes its metal lobe by it)": (to("Metallic"), "colour"),
        "specular": (to("Specular IOR Level"), "data"),
        "IOR": (to("IOR"), "data"),
        "anisotropic": (to("Anisotropic"), "data"),
        "normal map": (chain("ShaderNodeNormalMap", "Color", consumer="Normal"), "data"),
        "bump height": (chain("ShaderNodeBump", "Height", consumer="Normal"), "data"),
        "displacement": (displacement, "data"),
        "colour ramp to base colour": (chain("ShaderNodeValToRGB", 0, 0), "data"),
        "map range, clamped, to roughness": (chain("ShaderNodeMapRange", "Value", 0, "Roughness",
                                                   clamp=True), "data"),
        "math power to base colour": (chain("ShaderNodeMath", 0, 0, operation="POWER"), "data"),
        "user group passing to roughness": (group_pass("Roughness"), "data"),
        "user group to roughness inside": (group_inside("Roughness"), "data"),
        "base colour and roughness": (both, "data"),
        "another texture's coordinates": (chain("ShaderNodeTexChecker", "Vector"), "data"),
        "factor of a mix with a texture": (mix_by_texture, "data"),
        "nothing": (lambda t, c, a: None, "colour"),
    }


def case_usage(args):
    """Classify an EWA node of every setup of ``_usage_setups``; then an override by
    hand, the info entry, and a texture inside a user group feeding roughness."""
    usage = importlib.import_module(".usage", ewa_texture_filter.__name__)
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    image = bpy.data.images.new("tex", 8, 8)
    found = {}
    for k, (name, (wire, expected)) in enumerate(_usage_setups().items()):
        material = new_material(f"m{k}")
        tree = material.node_tree
        tex = tree.nodes.new("ShaderNodeTexImage")
        tex.image = image
        wire(tree, tex.outputs["Color"], tex.outputs["Alpha"])
        ewa = convert.convert_node(tree, tex)
        got = usage.classify(ewa.node_tree, [ewa])
        found[name] = {"expected": expected, "class": got.kind, "uses": list(got.uses)}
    # an Image Texture inside a user group whose output feeds roughness in the material
    group = bpy.data.node_groups.new("holds a texture", "ShaderNodeTree")
    group.interface.new_socket("Out", in_out="OUTPUT", socket_type="NodeSocketColor")
    inner = group.nodes.new("ShaderNodeTexImage")
    inner.image = image
    group.links.new(inner.outputs["Color"], group.nodes.new("NodeGroupOutput").inputs[0])
    material = new_material("grouped")
    holder = material.node_tree.nodes.new("ShaderNodeGroup")
    holder.node_tree = group
    material.node_tree.links.new(holder.outputs[0],
                                 _principled(material.node_tree)[0].inputs["Roughness"])
    quad("grouped", 0.0, material)
    api.convert_scene(scene, report=None)
    ewa = next(n for n in group.nodes if nodes.is_ewa_node(n))
    inside = usage.classify(ewa.node_tree, [ewa])
    info = api.scene_info(scene)["textures"]
    ewa.node_tree.ewa_usage_mode = "colour"
    overridden = usage.classify(ewa.node_tree, [ewa])
    ewa.node_tree.ewa_usage_mode = "auto"
    # base colour and roughness in one material, linked in sequence as a render links them
    material = new_material("sequenced")
    tree = material.node_tree
    pair = []
    for socket in ("Base Color", "Roughness"):
        tex = tree.nodes.new("ShaderNodeTexImage")
        tex.image = image
        tree.links.new(tex.outputs["Color"], _principled(tree)[0].inputs[socket])
        pair.append(convert.convert_node(tree, tex))
        nodes.add_sequence_input(pair[-1].node_tree)
    chain = schedule.sequence_tree(tree, nodes.is_ewa_node)
    sequenced = [usage.classify(node.node_tree, [node]).kind for node in pair]
    return {"setups": found, "inside": [inside.kind, list(inside.uses)],
            "sequenced": [sequenced, len(chain), sum(len(n.inputs[nodes.SEQUENCE_INPUT].links)
                                                     for n in pair)],
            "info": [t["usage"] for t in info],
            "overridden": [overridden.kind, overridden.overridden, overridden.describe()],
            "back": usage.classify(ewa.node_tree, [ewa]).kind}


CASES = {name[5:]: fn for name, fn in globals().items() if name.startswith("case_")}


def main():
    case = sys.argv[1]
    with open(sys.argv[2], encoding="utf-8") as handle:
        args = json.load(handle)
    register = args.get("register", True) and not INSTALLED
    if register:
        ewa_texture_filter.register()
    result = CASES[case](args)
    if register:
        ewa_texture_filter.unregister()
    print("CASE-RESULT " + json.dumps(result))


if __name__ == "__main__":
    main()

# SPDX-License-Identifier: GPL-3.0-or-later
"""Install the built extension zip into a fresh bpy and report what it leaves behind.

Run as ``python extension_job.py JOB.json`` with ``BLENDER_USER_RESOURCES`` pointing at
an empty folder (the caller's job). JOB: ``zip`` (the package), ``out_dir``, ``cycles``
(enable/disable rounds after the first disable), ``render`` (default true),
``executable_sys_path`` (order ``sys.path`` as Blender's executable does). Prints one line ``EXTENSION-REPORT {json}``; each phase records
its own traceback instead of stopping the job, so one failure does not hide the others.
The test (tests/test_extension.py) does the asserting.
"""

import importlib.machinery
import json
import os
import sys
import traceback

import bpy
import numpy as np

import addon_utils  # on sys.path once bpy is imported

EXTENSION_ID = "ewa_texture_filter"
REPOSITORY = "user_default"
MODULE = f"bl_ext.{REPOSITORY}.{EXTENSION_ID}"
OPERATOR_PREFIX = f"{EXTENSION_ID}."
#: RNA types a careless add-on hangs properties on; ours must all go with unregister().
PROPERTY_OWNERS = ("Scene", "WindowManager", "Object", "Material", "Image", "World", "Text",
                   "NodeTree", "ShaderNodeTree", "Node", "ShaderNodeGroup", "ViewLayer")
TEXTURE_SIZE = 64
CHECKER = 8  # texels per checker square
DARK, BRIGHT = 0.1, 0.9


def ours(function):
    """Whether a callable (function, bound method, functools.partial) comes from the extension."""
    target = getattr(function, "func", function)
    return (getattr(target, "__module__", None) or "").startswith(MODULE)


def registered_classes():
    """Names of RNA classes registered from our module or under our ``EWA_`` prefix.

    Registration gives a class its own ``bl_rna``; unregistering takes it away again, so
    classes kept alive by the old module object do not count."""
    found = set()
    for name in dir(bpy.types):
        cls = getattr(bpy.types, name, None)
        if name.startswith("EWA_") or (getattr(cls, "__module__", None) or "").startswith(MODULE):
            found.add(name)
    pending, seen = [bpy.types.bpy_struct], set()
    while pending:
        for sub in pending.pop().__subclasses__():
            if sub in seen:
                continue
            seen.add(sub)
            pending.append(sub)
            if "bl_rna" in sub.__dict__ and (sub.__module__.startswith(MODULE)
                                            or sub.__name__.startswith("EWA_")):
                found.add(sub.__name__)
    return sorted(found)


def registered_operators():
    category = getattr(bpy.ops, EXTENSION_ID)
    return sorted(OPERATOR_PREFIX + name for name in dir(category) if not name.startswith("_"))


def registered_handlers():
    found = []
    for name in dir(bpy.app.handlers):
        handlers = getattr(bpy.app.handlers, name)
        if isinstance(handlers, list):
            found += [f"{name}:{getattr(f, '__qualname__', repr(f))}" for f in handlers if ours(f)]
    return sorted(found)


def menu_entries():
    """Draw functions of ours appended to any menu, panel or header."""
    found = []
    for name in dir(bpy.types):
        draw = getattr(getattr(bpy.types, name, None), "draw", None)
        for function in getattr(draw, "_draw_funcs", None) or ():
            if ours(function):
                found.append(f"{name}:{function.__qualname__}")
    return sorted(found)


def preset_paths(extension_dir):
    registry = getattr(bpy.utils, "_preset_path_registry", ())
    return sorted(path for path in registry
                  if EXTENSION_ID in path or (extension_dir and path.startswith(extension_dir)))


def rna_properties():
    found = []
    for owner in PROPERTY_OWNERS:
        cls = getattr(bpy.types, owner)
        found += [f"{owner}.{name}" for name in dir(cls) if name.startswith("ewa")]
    return sorted(found)


def keymap_items():
    keyconfig = bpy.context.window_manager.keyconfigs.addon
    if keyconfig is None:
        return []
    return sorted(f"{keymap.name}:{item.idname}" for keymap in keyconfig.keymaps
                  for item in keymap.keymap_items if item.idname.startswith(OPERATOR_PREFIX))


def unpacked_wheels():
    """Our wheels' distributions unpacked in the extensions' site-packages (Blender
    removes them when the extension is disabled)."""
    site_packages = extensions_site_packages()
    if not os.path.isdir(site_packages):
        return []
    return sorted(name for name in os.listdir(site_packages)
                  if name.lower().startswith(("openexr-", "openimageio-")) and name.endswith(".dist-info"))


def footprint(extension_dir):
    """Everything the add-on has hooked into Blender right now."""
    return {"classes": registered_classes(), "operators": registered_operators(),
            "handlers": registered_handlers(), "menus": menu_entries(),
            "preset_paths": preset_paths(extension_dir), "properties": rna_properties(),
            "keymaps": keymap_items(), "wheels": unpacked_wheels(),
            "scene_property": hasattr(bpy.types.Scene, "ewa_texture_filter"),
            "enabled": MODULE in bpy.context.preferences.addons}


def phase(report, name, work):
    try:
        report[name] = work()
    except Exception:
        report[name] = {"error": traceback.format_exc()}


def extensions_site_packages():
    """Where Blender unpacks the wheels of enabled extensions (shared by all of them)."""
    return os.path.join(bpy.utils.user_resource("EXTENSIONS"), ".local", "lib",
                        f"python{sys.version_info[0]}.{sys.version_info[1]}", "site-packages")


def install(job):
    result = bpy.ops.extensions.package_install_files(
        filepath=job["zip"], repo=REPOSITORY, enable_on_install=True)
    module = sys.modules.get(MODULE)
    site_packages = extensions_site_packages()
    return {"result": sorted(result),
            "extension_dir": os.path.dirname(module.__file__) if module else None,
            "user_resources": bpy.utils.resource_path("USER"),
            "site_packages": site_packages,
            "site_packages_content": sorted(os.listdir(site_packages))
            if os.path.isdir(site_packages) else None,
            "site_packages_on_sys_path": site_packages in sys.path}


def wheel_imports(site_packages):
    """Where the wheels' modules come from once the add-on is enabled (its register()
    exposes Blender's bundled modules first on 5.x), and whether the wheels themselves
    import from the extensions' site-packages (in a venv its own packages may shadow them)."""
    import OpenEXR
    import OpenImageIO
    in_site_packages = {}
    for name in ("OpenEXR", "OpenImageIO"):
        spec = importlib.machinery.PathFinder.find_spec(name, [site_packages])
        in_site_packages[name] = spec.origin if spec else None
    return {"OpenEXR": OpenEXR.__file__, "OpenImageIO": OpenImageIO.__file__,
            "OpenImageIO_version": OpenImageIO.VERSION_STRING,
            "in_site_packages": in_site_packages,
            "blender_python": os.path.join(bpy.utils.resource_path("LOCAL"), "python") + os.sep}


def write_checker(path):
    y, x = np.mgrid[0:TEXTURE_SIZE, 0:TEXTURE_SIZE]
    value = np.where((x // CHECKER + y // CHECKER) % 2 == 0, BRIGHT, DARK).astype(np.float32)
    rgba = np.stack([value, value, value, np.ones_like(value)], axis=-1)
    image = bpy.data.images.new("ewa-checker", TEXTURE_SIZE, TEXTURE_SIZE, alpha=True)
    image.pixels.foreach_set(rgba.ravel())
    image.filepath_raw = path
    image.file_format = "PNG"
    image.save()
    bpy.data.images.remove(image)
    return bpy.data.images.load(path)


def node_group(job):
    """A fresh scene whose emission material reads a 64² checker through the EWA node."""
    module = sys.modules[MODULE]
    bpy.ops.wm.read_homefile(use_empty=True)
    texture = write_checker(os.path.join(job["out_dir"], "checker.png"))
    material = bpy.data.materials.new("EWA checker")
    if material.node_tree is None:
        material.use_nodes = True
    tree = material.node_tree
    tree.nodes.clear()
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    emission = tree.nodes.new("ShaderNodeEmission")
    ewa = module.nodes.add_ewa_node(tree, image=texture)
    tree.links.new(ewa.outputs["Color"], emission.inputs["Color"])
    tree.links.new(emission.outputs["Emission"], output.inputs["Surface"])
    group = bpy.data.node_groups.get(module.nodes.GROUP_NAME)
    scripts = [node for node in group.nodes if node.bl_idname == "ShaderNodeScript"] if group else []
    return {"group": group.name if group else None,
            "node_uses_group": ewa.node_tree == group,
            "script_nodes": [{"inputs": [s.identifier for s in node.inputs],
                              "outputs": [s.identifier for s in node.outputs]} for node in scripts]}


def render(job):
    """Put the EWA material on a plane filling an orthographic camera and render it
    (64², 1 sample, CPU); returns statistics of the written PNG."""
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.shading_system = True
    scene.cycles.samples = 1
    scene.render.resolution_x = scene.render.resolution_y = 64
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = os.path.join(job["out_dir"], "render.png")
    mesh = bpy.data.meshes.new("plane")
    mesh.from_pydata([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    for loop, coords in zip(uv.data, [(0, 0), (1, 0), (1, 1), (0, 1)]):
        loop.uv = coords
    mesh.materials.append(bpy.data.materials["EWA checker"])
    plane = bpy.data.objects.new("plane", mesh)
    scene.collection.objects.link(plane)
    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    camera.data.type = "ORTHO"
    camera.data.ortho_scale = 2.0
    camera.location = (0.0, 0.0, 2.0)
    scene.collection.objects.link(camera)
    scene.camera = camera
    # saved, so that baked assets go to //ewa_textures beside it, inside the job folder
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(job["out_dir"], "scene.blend"))
    bpy.ops.render.render(write_still=True)

    rendered = bpy.data.images.load(scene.render.filepath)
    width, height = rendered.size
    pixels = np.empty(width * height * 4, dtype=np.float32)
    rendered.pixels.foreach_get(pixels)
    rgb = pixels.reshape(height, width, 4)[:, :, :3]
    return {"render_size": [width, height], "mean": rgb.mean(axis=(0, 1)).tolist(),
            "std": float(rgb[:, :, 1].std()), "max": float(rgb.max())}


def extension_warnings():
    """Blender's own policy check (sys.path and top-level module violations)."""
    return addon_utils._extensions_warnings_get().get(MODULE, [])


def executable_sys_path(site_packages):
    """Order ``sys.path`` as Blender's own executable does at start-up: the extensions'
    site-packages (where wheels are unpacked) ahead of Blender's bundled modules, which
    ``expose_bundled_modules()`` will not move again once they are on the path."""
    expose = getattr(bpy.utils, "expose_bundled_modules", None)
    if expose is not None:
        expose()
    os.makedirs(site_packages, exist_ok=True)
    if site_packages in sys.path:
        sys.path.remove(site_packages)
    sys.path.insert(0, site_packages)


def main(job_path):
    with open(job_path, encoding="utf-8") as handle:
        job = json.load(handle)
    report = {"blender": bpy.app.version_string}
    if job.get("executable_sys_path"):
        executable_sys_path(extensions_site_packages())
    phase(report, "install", lambda: install(job))
    installed = report["install"] if "error" not in report["install"] else {}
    extension_dir = installed.get("extension_dir") or ""
    phase(report, "enabled", lambda: footprint(extension_dir))
    phase(report, "node_group", lambda: node_group(job))  # before anything else imports OpenImageIO
    phase(report, "wheels", lambda: wheel_imports(extensions_site_packages()))
    if job.get("render", True):
        phase(report, "render", lambda: render(job))
    phase(report, "warnings", extension_warnings)
    phase(report, "disable", lambda: sorted(bpy.ops.preferences.addon_disable(module=MODULE)))
    phase(report, "disabled", lambda: footprint(extension_dir))
    rounds = []
    for _ in range(job.get("cycles", 0)):
        entry = {}
        phase(entry, "enable", lambda: sorted(bpy.ops.preferences.addon_enable(module=MODULE)))
        phase(entry, "enabled", lambda: footprint(extension_dir))
        phase(entry, "disable", lambda: sorted(bpy.ops.preferences.addon_disable(module=MODULE)))
        phase(entry, "disabled", lambda: footprint(extension_dir))
        rounds.append(entry)
    report["cycles"] = rounds
    print("EXTENSION-REPORT " + json.dumps(report))


if __name__ == "__main__":
    main(sys.argv[1])

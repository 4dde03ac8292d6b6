# SPDX-License-Identifier: GPL-3.0-or-later
"""Study: the node path on the grazing brick plane beside SVM Linear (docs/math.md section 8).

No document names it; its parameters are those of docs/math.md section 8's figures in
"Samples" (128², 4 spp, K = 8 probes with the kernel scaled 0.63, against 1 spp) and
"Cost" (512², 1 spp, render seconds at K = 1, 12 and 24 beside SVM Linear; the graph the
add-on builds, bound by hand). Rerun:

    RES=128 K=8 SPP=4 SCALE=0.63 python studies/node_path_study.py svm nodes
    RES=512 K=24 SPP=1 SCALE=1 python studies/node_path_study.py svm nodes

Prints NMSE against a 2048-spp SVM Linear reference and render seconds, and the render
against the NumPy mirror fed the plane's exact footprints. Outputs in a temporary folder.
"""
import sys, os, math, time, numpy as np
import bpy
if hasattr(bpy.utils, "expose_bundled_modules"): bpy.utils.expose_bundled_modules()
import OpenImageIO as oiio
from PIL import Image
import skimage.data
from ewa_texture_filter.core import node_filter as nf, kernels, synthetic, reconstruction
from ewa_texture_filter.core import gaussian_pyramid, netlist, node_atlas, source_image
from ewa_texture_filter.node_path import binding, camera, graphs, trees
from ewa_texture_filter.core.metrics import nmse
import tempfile
D = os.path.join(tempfile.gettempdir(), "node-path-study"); os.makedirs(D, exist_ok=True)
RES = int(os.environ.get("RES", 128)); K = int(os.environ.get("K", 16)); SPP = int(os.environ.get("SPP", 1))
tex_path = os.path.join(D, "brick.png")
if not os.path.exists(tex_path): Image.fromarray(skimage.data.brick()).save(tex_path)
tex = source_image.load_texture(tex_path).pixels
W, H = tex.shape[1], tex.shape[0]
atlas_path, table_path = os.path.join(D, "atlas.exr"), os.path.join(D, "table.exr")
def write(path, arr, fmt):
    spec = oiio.ImageSpec(arr.shape[1], arr.shape[0], arr.shape[2], fmt)
    out = oiio.ImageOutput.create(path); out.open(path, spec); out.write_image(np.ascontiguousarray(arr)); out.close()
t = time.time()
levels = gaussian_pyramid.bake_levels(tex, "repeat")
atlas, table = node_atlas.build_atlas(levels, "repeat", dtype=np.float16)
write(atlas_path, np.repeat(atlas, 3, axis=2) if atlas.shape[2] == 1 else atlas, "half")
write(table_path, table[None, :, :], "float")
print("bake", time.time() - t, atlas.shape)

def build(res, spp, interp, mode):
    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"; sc.cycles.device = "CPU"; sc.cycles.samples = spp
    sc.cycles.use_denoising = False; sc.cycles.use_adaptive_sampling = False
    sc.cycles.max_bounces = 0; sc.cycles.seed = 3
    sc.render.resolution_x = sc.render.resolution_y = res
    sc.render.film_transparent = True; sc.view_settings.view_transform = "Standard"
    sc.render.image_settings.file_format = "OPEN_EXR"; sc.render.image_settings.color_depth = "32"
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam")); sc.collection.objects.link(cam); sc.camera = cam
    cam.location = (0.0, -10.5, 1.2); cam.rotation_euler = (math.radians(84), 0.0, 0.0)
    bpy.ops.mesh.primitive_plane_add(size=20); obj = bpy.context.active_object
    for loop in obj.data.uv_layers.active.data: loop.uv = (loop.uv[0] * 8, loop.uv[1] * 8)
    mat = bpy.data.materials.new("m")
    if mat.node_tree is None: mat.use_nodes = True
    nt = mat.node_tree; nt.nodes.clear()
    it = nt.nodes.new("ShaderNodeTexImage"); it.image = bpy.data.images.load(tex_path); it.interpolation = interp
    em = nt.nodes.new("ShaderNodeEmission"); out = nt.nodes.new("ShaderNodeOutputMaterial")
    uvn = nt.nodes.new("ShaderNodeUVMap"); nt.links.new(uvn.outputs[0], it.inputs["Vector"])
    if mode == "nodes":  # the filter's tree as the add-on builds it, bound by hand
        a_img = binding.load_image(atlas_path, "atlas"); t_img = binding.load_image(table_path, "table")
        kern = kernels.blackman_harris(1.5)
        shape = nf.Shape(nf.probes(kern, K), "repeat", reconstruction.variance(interp.lower()))
        tree = trees.build(netlist.lower(nf.graph(shape), nf.INPUTS), "filter", "study", graphs.SOCKET_TYPES)
        kv = kern.second_moment_px2() * float(os.environ.get("SCALE", 1.0)) ** 2
        for node in tree.nodes:
            if node.get(trees.SLOT_PROP):
                node.image = a_img if node[trees.SLOT_PROP] == nf.ATLAS_SLOT else t_img
        trees.write_values(tree, dict(camera.values(sc), **{
            "EWA Kernel Variance": kv, "EWA Width": float(W), "EWA Height": float(H),
            "EWA Atlas Width": float(atlas.shape[1]), "EWA Atlas Height": float(atlas.shape[0]),
            "EWA Levels": float(len(table))}))
        group = nt.nodes.new("ShaderNodeGroup"); group.node_tree = tree
        nt.links.new(uvn.outputs[0], group.inputs["Vector"])
        nt.links.new(it.outputs["Color"], group.inputs["Source Color"])
        nt.links.new(group.outputs["Color"], em.inputs["Color"])
    else:
        nt.links.new(it.outputs["Color"], em.inputs["Color"])
    nt.links.new(em.outputs[0], out.inputs["Surface"])
    obj.data.materials.append(mat)
    return sc
def render(sc, path):
    sc.render.filepath = path; t = time.perf_counter(); bpy.ops.render.render(write_still=True); return time.perf_counter() - t
def load(path): return oiio.ImageBuf(path).get_pixels(oiio.FLOAT)
ref_path = os.path.join(D, f"ref_{RES}.exr")
if not os.path.exists(ref_path):
    render(build(RES, 2048, "Linear", "svm"), ref_path)
ref = load(ref_path)
for mode in sys.argv[1:]:
    sc = build(RES, SPP, "Linear", mode)
    p = os.path.join(D, f"{mode}_{RES}_{SPP}.exr")
    render(sc, p); t = render(sc, p)
    img = load(p)
    print(mode, "spp", SPP, "K", K, "nmse", f"{nmse(img[:, :, :3], ref[:, :, :3], ref[:, :, 3] > 0.999):.3e}", "time", f"{t:.3f}", "nodes", len(sc.world.node_tree.nodes) if sc.world else "", len(bpy.data.materials['m'].node_tree.nodes),
          "nan", int(np.isnan(img).sum()), "neg", int((img[:, :, :3] < 0).sum()))
    if mode == "nodes":
        view = synthetic.plane_view((RES, RES), (W, H))
        cov = view.covered & (ref[::-1, :, 3] > 0.999)[:, :] if False else view.covered
        src = nf.source_read(tex, "repeat", "linear")
        kern = kernels.blackman_harris(1.5)
        mir = nf.filter_lookups(atlas.astype(np.float32), table, (W, H), view.t0[cov], view.J[cov], kern.second_moment_px2(), 1/6, nf.probes(kern, K), "repeat", source=src)
        full = np.zeros((RES, RES, 3)); full[cov] = mir[:, :1] if mir.shape[1] == 1 else mir[:, :3]
        img_flip = img[:, :, :3]
        m = cov & (ref[:, :, 3] > 0.999)
        np.save(os.path.join(D, "mirror.npy"), full)
        print("render vs mirror nmse", f"{nmse(img_flip, full, m):.3e}", "mirror vs ref", f"{nmse(full, ref[:, :, :3], m):.3e}")

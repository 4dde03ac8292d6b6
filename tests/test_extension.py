# SPDX-License-Identifier: GPL-3.0-or-later
"""The extension zip as users get it: built by tools/build_extension.py, checked by
Blender's own ``validate``, installed into a fresh bpy 5.0.1 and 4.2 LTS (temporary
``BLENDER_USER_RESOURCES``), enabled, used (node group, a tiny render), and disabled
again, three times over, without leaving anything registered behind."""

import json
import os
import subprocess
import sys
import sysconfig
import zipfile

import pytest
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import build_extension  # noqa: E402
import import_graph  # noqa: E402
from conftest import bpy42_python, bpy52_python  # noqa: E402

JOB = os.path.join(ROOT, "tests", "blender", "extension_job.py")
MODULE = "bl_ext.user_default.ewa_texture_filter"
CYCLES = 3


BLENDERS = {"5.0": lambda: sys.executable, "4.2": bpy42_python, "5.2": bpy52_python}


@pytest.fixture(scope="session", params=sorted(BLENDERS))
def blender(request):
    return request.param, BLENDERS[request.param]()


def run_job(python, folder, **job):
    """One fresh Blender (user resources in ``folder``) running extension_job.py; its report."""
    (folder / "resources").mkdir()
    (folder / "out").mkdir()
    path = folder / "job.json"
    path.write_text(json.dumps(dict(job, out_dir=str(folder / "out"))))
    result = subprocess.run([python, JOB, str(path)], capture_output=True, text=True,
                            env=dict(os.environ, BLENDER_USER_RESOURCES=str(folder / "resources")))
    lines = [line for line in result.stdout.splitlines() if line.startswith("EXTENSION-REPORT ")]
    assert result.returncode == 0 and lines, (
        f"extension job failed with {python}:\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}")
    report = json.loads(lines[0][len("EXTENSION-REPORT "):])
    log = "\n".join(line for line in result.stdout.splitlines() if not line.startswith("EXTENSION-REPORT "))
    report["log"] = log[-4000:] + result.stderr[-4000:]
    report["resources"] = str(folder / "resources")
    return report


@pytest.fixture(scope="session")
def report(package, blender, tmp_path_factory):
    """What one fresh Blender saw while installing, using and cycling the extension."""
    version, python = blender
    return run_job(python, tmp_path_factory.mktemp(f"install-{version}"), zip=package,
                   cycles=CYCLES)


def ok(report, key, phases=None):
    """A phase's result (from ``phases``, default the report), failing with the phase's
    traceback and Blender's output if it raised."""
    value = (report if phases is None else phases)[key]
    if isinstance(value, dict) and "error" in value:
        pytest.fail(f"{key} raised on Blender {report['blender']}:\n{value['error']}\n"
                    f"--- Blender output ---\n{report['log']}", pytrace=False)
    return value


def leftovers(footprint):
    return {key: footprint[key] for key in ("classes", "operators", "handlers", "menus",
                                            "preset_paths", "properties", "keymaps", "wheels")
            if footprint[key]}


# --- the build ----------------------------------------------------------------------

def test_zip_holds_the_package_at_its_root_with_its_wheels_declared(package):
    with zipfile.ZipFile(package) as archive:
        names = set(archive.namelist())
        manifest = tomllib.loads(archive.read("blender_manifest.toml").decode())
    assert {"__init__.py", "nodes.py", "core/__init__.py", "core/shader.py",
            "osl/ewa_texture.osl", "osl/ewa_constants.h", "LICENSE"} <= names
    shipped_presets = {f"presets/{name}" for name in os.listdir(os.path.join(ROOT, "presets"))}
    assert shipped_presets <= names
    assert not [name for name in names if "__pycache__" in name or name.endswith(".pyc")]
    assert manifest["platforms"] == [build_extension.host_platform()]
    wheels = [wheel.removeprefix("./") for wheel in manifest["wheels"]]
    assert set(wheels) <= names
    # numpy is Blender's own; OpenImageIO only for Python 3.11 (5.1+ bundle theirs)
    tagged = sorted((os.path.basename(wheel).split("-")[0].lower(), os.path.basename(wheel).split("-")[2])
                    for wheel in wheels)
    assert tagged == [("openexr", "cp311"), ("openexr", "cp313"), ("openimageio", "cp311")]
    pins = build_extension.pinned_versions(os.path.join(ROOT, "pyproject.toml"))
    for wheel in wheels:
        project, version = os.path.basename(wheel).split("-")[:2]
        assert pins[{"openexr": "OpenEXR", "openimageio": "OpenImageIO"}[project.lower()]] == version


def test_zip_ships_what_its_modules_import_and_no_benchmark(package):
    """bench/ and the test oracles stay in the checkout; every module the zip ships is
    imported by the add-on or its command line, and finds what it imports in the zip,
    but for the ``bench`` command, which says it needs a checkout (next test)."""
    with zipfile.ZipFile(package) as archive:
        names = set(archive.namelist())
    assert not [name for name in names if name.startswith("bench/")]
    modules = import_graph.package_modules()
    shipped = {module for module, path in modules.items()
               if os.path.relpath(path, import_graph.SOURCE).replace(os.sep, "/") in names}
    graph = import_graph.import_graph(modules)
    package_name = import_graph.PACKAGE
    missing = sorted(f"{module} -> {target}" for module in shipped
                     for target in graph[module] - shipped)
    assert missing == [f"{package_name}.cli.commands -> {package_name}.bench"]
    reached, todo = set(), [package_name, f"{package_name}.__main__"]
    while todo:
        module = todo.pop()
        if module in shipped and module not in reached:
            reached.add(module)
            parents = [module.rsplit(".", depth)[0] for depth in range(1, module.count("."))]
            todo += sorted(graph[module]) + parents
    assert shipped - reached == set(), "shipped but imported by nothing the zip runs"


def test_bench_from_the_zip_says_it_needs_a_checkout(package, tmp_path):
    """The command line of the unpacked zip refuses ``bench`` in one line. Python runs
    without site (-S) and gets site-packages from PYTHONPATH: the editable install's
    finder (a .pth) would find this checkout's bench/ for any ``ewa_texture_filter``."""
    with zipfile.ZipFile(package) as archive:
        archive.extractall(tmp_path / "ewa_texture_filter")
    site_packages = sysconfig.get_paths()
    result = subprocess.run(
        [sys.executable, "-S", "-m", "ewa_texture_filter", "bench", "--report-only",
         "--work", str(tmp_path / "work")], cwd=tmp_path, capture_output=True, text=True,
        env=dict(os.environ, PYTHONPATH=os.pathsep.join(
            dict.fromkeys((site_packages["purelib"], site_packages["platlib"])))))
    assert result.returncode == 1, result.stderr
    assert result.stderr.startswith("error: bench runs from a source checkout only")
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr


@pytest.mark.parametrize("version", sorted(BLENDERS))
def test_zip_passes_blenders_validate(package, version):
    output = build_extension.validate(package, python=BLENDERS[version]())
    assert "Success" in output


def test_validate_refuses_a_broken_manifest(package, tmp_path):
    """The check the build relies on can fail: a tagline ending in '.' is refused."""
    broken = tmp_path / "broken.zip"
    with zipfile.ZipFile(package) as source, zipfile.ZipFile(broken, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "blender_manifest.toml":
                data = data.replace(b'for Cycles"', b'for Cycles."', 1)
            target.writestr(item, data)
    with pytest.raises(build_extension.BuildError, match="tagline"):
        build_extension.validate(str(broken))


def test_cached_wheels_are_not_downloaded_again(package, tmp_path):
    """The session build filled build/wheels; a second fetch must not even start pip."""
    pins = build_extension.pinned_versions(os.path.join(ROOT, "pyproject.toml"))
    cache = os.path.join(ROOT, "build", "wheels")
    wheels = build_extension.fetch_wheels(build_extension.host_platform(), pins, cache,
                                          python=str(tmp_path / "no-such-python"))
    expected = sum(len(projects) for projects in build_extension.WHEELS_BY_PYTHON.values())
    assert len(wheels) == expected and all(os.path.isfile(wheel) for wheel in wheels)


def test_staged_manifest_adds_top_level_keys_before_the_first_table():
    text = 'id = "x"\nversion = "1.0.0"\n\n[permissions]\nfiles = "Writes files"\n'
    staged = tomllib.loads(build_extension.staged_manifest(text, ["linux-x64"], ["./wheels/a.whl"]))
    assert staged["platforms"] == ["linux-x64"] and staged["wheels"] == ["./wheels/a.whl"]
    assert staged["permissions"] == {"files": "Writes files"}


def test_a_manifest_that_lists_wheels_itself_is_refused(tmp_path):
    manifest = tmp_path / "blender_manifest.toml"
    manifest.write_text('id = "x"\nversion = "1.0.0"\nwheels = ["./wheels/a.whl"]\n')
    with pytest.raises(build_extension.BuildError, match="wheels"):
        build_extension.read_manifest(str(manifest))


# --- installed into Blender -----------------------------------------------------------

def assert_compiled_group(facts):
    assert facts["group"] == "EWA Image Texture" and facts["node_uses_group"]
    (script,) = facts["script_nodes"]
    assert "uv" in script["inputs"] and {"Color", "Alpha"} <= set(script["outputs"]), script


def test_installed_extension_enables_works_and_disables_cleanly(report, blender, subtests):
    version = blender[0]
    with subtests.test("installs and enables"):
        install = ok(report, "install")
        assert install["result"] == ["FINISHED"]
        assert install["user_resources"] == report["resources"]
        assert install["extension_dir"].startswith(report["resources"] + os.sep)
        enabled = ok(report, "enabled")
        assert enabled["enabled"], f"{MODULE} is not among the enabled add-ons"
        # what the contract has the add-on register: the later checks find these gone
        assert enabled["classes"] and enabled["operators"] and enabled["scene_property"]
        assert any(entry.startswith("NODE_MT_category_shader_texture:") for entry in enabled["menus"])
        assert any(entry.startswith("render_pre:") for entry in enabled["handlers"])
        # the wheels for this Blender's Python: OpenEXR, and OpenImageIO where none is bundled
        assert len(enabled["wheels"]) == (1 if version == "5.2" else 2), enabled["wheels"]
        assert ok(report, "warnings") == [], "Blender reports extension policy violations"
    with subtests.test("wheels come from the extension, OpenImageIO from Blender where bundled"):
        install, wheels = ok(report, "install"), ok(report, "wheels")
        contents = [name.lower() for name in install["site_packages_content"] or ()]
        assert any(name.startswith("openexr") for name in contents), contents
        if version != "5.2":
            assert any(name.startswith("openimageio") for name in contents), contents
        for name, origin in wheels["in_site_packages"].items():
            if version == "5.2" and name == "OpenImageIO":
                continue  # no wheel for Python 3.13: Blender 5.2 bundles its own
            assert origin and origin.startswith(install["site_packages"]), f"{name} wheel not importable"
        if version == "4.2":  # nothing else provides them: the wheels are what the add-on uses
            assert wheels["OpenEXR"].startswith(install["site_packages"])
            assert wheels["OpenImageIO"].startswith(install["site_packages"])
        else:  # 5.x: Blender's bundled build, so that Script nodes keep their sockets
            assert wheels["OpenImageIO"].startswith(wheels["blender_python"])
            assert not wheels["OpenImageIO"].startswith(install["site_packages"])
    with subtests.test("node group has a compiled Script node"):
        assert_compiled_group(ok(report, "node_group"))
    with subtests.test("a tiny scene renders the texture"):
        render = ok(report, "render")
        assert render["render_size"] == [64, 64]
        red, green, blue = render["mean"]
        assert 0.15 < green < 0.85, f"mean {render['mean']}: black, white or missing texture"
        assert abs(red - green) < 0.02 and abs(blue - green) < 0.02, "a grey texture rendered coloured"
        assert render["std"] > 0.1, "the checker pattern is not visible"
    with subtests.test("disable leaves nothing behind"):
        ok(report, "disable")
        disabled = ok(report, "disabled")
        assert not disabled["enabled"]
        assert leftovers(disabled) == {} and not disabled["scene_property"]
    for number, entry in enumerate(report["cycles"], start=1):
        with subtests.test(f"enable/disable cycle {number}"):
            assert ok(report, "enable", entry) == ["FINISHED"]
            again = ok(report, "enabled", entry)
            assert again["enabled"] and leftovers(again) == leftovers(ok(report, "enabled"))
            assert ok(report, "disable", entry) == ["FINISHED"]
            disabled = ok(report, "disabled", entry)
            assert not disabled["enabled"]
            assert leftovers(disabled) == {} and not disabled["scene_property"]
    assert len(report["cycles"]) == CYCLES


def test_script_nodes_keep_their_sockets_with_wheels_ahead_of_blenders_own_modules(
        package, tmp_path):
    """Blender 5.x's executable puts the extensions' site-packages (our OpenImageIO wheel)
    before its own bundled modules on ``sys.path``, and there ``expose_bundled_modules()``
    does nothing. The oslquery module that builds Script-node sockets imports
    OpenImageIO by name; if that finds the wheel's build, sockets fail ("Unable to
    convert ... OpenImageIO_v3_0::TypeDesc"). So the add-on's register() must have
    imported Blender's own OpenImageIO by then. Here bpy 5.0.1's path is ordered the
    executable's way."""
    report = run_job(sys.executable, tmp_path, zip=package, render=False,
                     executable_sys_path=True)
    assert ok(report, "install")["result"] == ["FINISHED"]
    wheels = ok(report, "wheels")
    assert wheels["in_site_packages"]["OpenImageIO"], "the wheel is not there to be avoided"
    assert_compiled_group(ok(report, "node_group"))
    assert wheels["OpenImageIO"].startswith(wheels["blender_python"]), wheels

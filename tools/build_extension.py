# SPDX-License-Identifier: GPL-3.0-or-later
"""Build the Blender extension zip and check it with Blender's own ``validate``.

Blender's builder stores paths relative to the folder holding the manifest and needs
``__init__.py`` at the zip root, while this repository keeps the manifest at its root
and the package in ``addon/``; so the extension is first staged (manifest with the
wheels it ships, the package without what only a checkout runs, ``osl/``, ``presets/``,
``wheels/``) and Blender's CLI builds the stage. Wheels are the run-time imports Blender
does not bundle (OpenEXR everywhere, OpenImageIO on 4.2), fetched once with pip into a
cache: the add-on itself never runs pip.

    python tools/build_extension.py [--platforms linux-x64 windows-x64 ...]
"""

import argparse
import importlib
import importlib.util
import os
import platform as host
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MANIFEST = "blender_manifest.toml"
# Python of each supported Blender line -> what the add-on imports at run time that
# those Blenders do not bundle (numpy is bundled by all of them and left out on
# purpose): 4.2-5.0 run Python 3.11 and 4.x bundles no OpenImageIO; 5.1+ run 3.13
# and bundle OpenImageIO, but none bundles OpenEXR's Python module.
WHEELS_BY_PYTHON = {"3.11": ("OpenEXR", "OpenImageIO"), "3.13": ("OpenEXR",)}
WHEEL_PROJECTS = ("OpenEXR", "OpenImageIO")
# Blender platform -> pip platform tags; pip widens each to the older compatible ones
# (manylinux_2_28 also takes manylinux2014, macosx_11_0 also 10.x), matching the
# oldest systems Blender 4.2 runs on (glibc 2.28, macOS 11).
PIP_PLATFORMS = {
    "linux-x64": ("manylinux_2_28_x86_64",),
    "windows-x64": ("win_amd64",),
    "macos-arm64": ("macosx_11_0_arm64",),
    "macos-x64": ("macosx_11_0_x86_64",),
}
PACKAGE_EXCLUDE = shutil.ignore_patterns("__pycache__", "*.pyc", ".*")
# What of the package only a source checkout runs, left out of the zip: the benchmark
# (`python -m ewa_texture_filter bench` says so) and the filter's test oracles, the NumPy
# mirror of the shader and the exact integral (which needs SciPy, that Blender lacks).
# No module the zip ships imports them (tests/test_extension.py).
CHECKOUT_ONLY = ("bench", os.path.join("core", "exact.py"), os.path.join("core", "reference.py"))
OSL_FILES = ("ewa_texture.osl", "ewa_constants.h")


class BuildError(Exception):
    """A build failure worth one line (plus the tool output that explains it)."""


def host_platform():
    """This machine in Blender's platform spelling (``linux-x64``, ``macos-arm64`` ...)."""
    system = {"darwin": "macos"}.get(host.system().lower(), host.system().lower())
    machine = host.machine().lower()
    machine = {"x86_64": "x64", "amd64": "x64", "aarch64": "arm64"}.get(machine, machine)
    return f"{system}-{machine}"


def read_manifest(path):
    """The repository manifest as text and as data; it must leave wheels and platforms to the build."""
    try:
        with open(path, encoding="utf-8") as handle:
            text = handle.read()
        data = tomllib.loads(text)
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise BuildError(f"{path}: {error}") from None
    for key in ("id", "version"):
        if not isinstance(data.get(key), str):
            raise BuildError(f"{path}: missing string field {key!r}")
    for key in ("wheels", "platforms"):
        if key in data:
            raise BuildError(f"{path}: {key!r} is written by the build, remove it from the manifest")
    return text, data


def pinned_versions(pyproject_path, projects=WHEEL_PROJECTS):
    """``{project: version}`` from the ``name==version`` pins in pyproject.toml, the single source of versions."""
    with open(pyproject_path, "rb") as handle:
        dependencies = tomllib.load(handle)["project"]["dependencies"]
    pins = {}
    for requirement in dependencies:
        match = re.fullmatch(r"\s*([A-Za-z0-9_.-]+)\s*==\s*([A-Za-z0-9_.+!-]+)\s*", requirement)
        if match:
            pins[_normalise(match[1])] = match[2]
    missing = [name for name in projects if _normalise(name) not in pins]
    if missing:
        raise BuildError(f"{pyproject_path}: no exact pin (name==version) for {', '.join(missing)}")
    return {name: pins[_normalise(name)] for name in projects}


def _normalise(project):
    return re.sub(r"[-_.]+", "_", project).lower()


def _cached_wheel(folder, project, version):
    """The wheel of ``project==version`` already in ``folder``, or None."""
    if not os.path.isdir(folder):
        return None
    for name in sorted(os.listdir(folder)):
        parts = name[:-len(".whl")].split("-") if name.endswith(".whl") else []
        if len(parts) >= 5 and _normalise(parts[0]) == _normalise(project) and parts[1] == version:
            return os.path.join(folder, name)
    return None


def fetch_wheels(platform, pins, cache, python=sys.executable):
    """Paths of the pinned wheels for one Blender platform (every supported Python),
    downloading only those not cached yet."""
    if platform not in PIP_PLATFORMS:
        raise BuildError(f"unknown platform {platform!r}: expected one of {', '.join(PIP_PLATFORMS)}")
    wheels = []
    for python_version, projects in WHEELS_BY_PYTHON.items():
        wanted = {name: pins[name] for name in projects}
        folder = os.path.join(cache, platform, f"py{python_version}")
        missing = [f"{name}=={version}" for name, version in wanted.items()
                   if _cached_wheel(folder, name, version) is None]
        if missing:
            os.makedirs(folder, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=folder, prefix=".download-") as download:
                command = [python, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
                           "--only-binary=:all:", "--no-deps", "--implementation", "cp",
                           "--python-version", python_version, "--dest", download]
                for tag in PIP_PLATFORMS[platform]:
                    command += ["--platform", tag]
                result = subprocess.run(command + missing, capture_output=True, text=True)
                if result.returncode != 0:
                    raise BuildError(f"pip could not download {', '.join(missing)} for {platform}, "
                                     f"Python {python_version}:\n{result.stderr.strip()}")
                for name in os.listdir(download):
                    os.replace(os.path.join(download, name), os.path.join(folder, name))
        for name, version in wanted.items():
            wheel = _cached_wheel(folder, name, version)
            if wheel is None:
                raise BuildError(f"pip downloaded no {name}=={version} wheel for {platform}, "
                                 f"Python {python_version}, into {folder}")
            wheels.append(wheel)
    return wheels


def staged_manifest(text, platforms, wheel_paths):
    """The repository manifest with ``platforms`` and ``wheels`` added as top-level keys.

    They go before the first table header, since a key written after ``[permissions]``
    would belong to that table."""
    def toml_list(items):
        return "[" + ", ".join(f'"{item}"' for item in items) + "]"
    added = f"platforms = {toml_list(platforms)}\nwheels = {toml_list(wheel_paths)}\n\n"
    lines = text.splitlines(keepends=True)
    first_table = next((i for i, line in enumerate(lines) if line.lstrip().startswith("[")),
                       len(lines))
    staged = "".join(lines[:first_table]) + added + "".join(lines[first_table:])
    expected = dict(tomllib.loads(text), platforms=list(platforms), wheels=list(wheel_paths))
    if tomllib.loads(staged) != expected:
        raise BuildError("could not add platforms and wheels to the manifest text")
    return staged


def check_osl_header(root):
    """Refuse to ship a header that no longer matches ``addon/core/constants.py``."""
    package = os.path.join(root, "addon")
    spec = importlib.util.spec_from_file_location(
        "_ewa_build_package", os.path.join(package, "__init__.py"),
        submodule_search_locations=[package])
    sys.modules[spec.name] = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sys.modules[spec.name])  # this checkout's copy, whatever is installed
    osl_header = importlib.import_module(f"{spec.name}.core.osl_header")
    path = os.path.join(root, "osl", "ewa_constants.h")
    with open(path, encoding="utf-8") as handle:
        if handle.read() != osl_header.text():
            raise BuildError(f"{path} is out of date: run `make osl-header`")


def _not_shipped(package):
    """A ``copytree`` ignore for ``package``: what the zip leaves out (caches, hidden
    files, ``CHECKOUT_ONLY``)."""
    def ignore(folder, names):
        relative = os.path.relpath(folder, package)
        checkout_only = {name for name in names
                         if os.path.normpath(os.path.join(relative, name)) in CHECKOUT_ONLY}
        return set(PACKAGE_EXCLUDE(folder, names)) | checkout_only
    return ignore


def stage(root, stage_dir, manifest_text, platforms, wheels):
    """Lay out the extension in ``stage_dir`` (emptied first) as it will sit in the zip."""
    shutil.rmtree(stage_dir, ignore_errors=True)
    package = os.path.join(root, "addon")
    shutil.copytree(package, stage_dir, ignore=_not_shipped(package))
    os.makedirs(os.path.join(stage_dir, "osl"))
    for name in OSL_FILES:
        shutil.copy2(os.path.join(root, "osl", name), os.path.join(stage_dir, "osl", name))
    presets = os.path.join(root, "presets")
    if os.path.isdir(presets):
        shutil.copytree(presets, os.path.join(stage_dir, "presets"), ignore=PACKAGE_EXCLUDE)
    shutil.copy2(os.path.join(root, "LICENSE"), os.path.join(stage_dir, "LICENSE"))
    os.makedirs(os.path.join(stage_dir, "wheels"))
    relative = []
    for wheel in wheels:
        shutil.copy2(wheel, os.path.join(stage_dir, "wheels", os.path.basename(wheel)))
        relative.append(f"./wheels/{os.path.basename(wheel)}")
    with open(os.path.join(stage_dir, MANIFEST), "w", encoding="utf-8") as handle:
        handle.write(staged_manifest(manifest_text, platforms, relative))


def blender_ext_cli(python=sys.executable):
    """Path of Blender's extension CLI (``blender_ext.py``) shipped with the bpy of ``python``."""
    probe = ("import os, bpy; print('EWA-LOCAL=' + os.path.join(bpy.utils.resource_path('LOCAL'), "
             "'scripts', 'addons_core', 'bl_pkg', 'cli', 'blender_ext.py'))")
    result = subprocess.run([python, "-c", probe], capture_output=True, text=True)
    found = [line[len("EWA-LOCAL="):] for line in result.stdout.splitlines()
             if line.startswith("EWA-LOCAL=")]
    if result.returncode != 0 or not found or not os.path.isfile(found[0]):
        raise BuildError(f"{python}: no Blender extension CLI found via bpy:\n{result.stderr.strip()}")
    return found[0]


def run_blender_ext(arguments, python=sys.executable, cli=None):
    """Run one ``blender_ext.py`` command with ``python``; returns its output, raises on failure."""
    cli = cli or blender_ext_cli(python)
    result = subprocess.run([python, cli, *arguments], capture_output=True, text=True)
    output = (result.stdout + result.stderr).strip()
    if result.returncode != 0 or "FATAL_ERROR" in output or "ERROR:" in output:
        raise BuildError(f"Blender's `{arguments[0]}` failed (exit {result.returncode}):\n{output}")
    return output


def validate(package, python=sys.executable, cli=None):
    """Blender's own ``validate`` of a built zip; returns its output, raises BuildError if refused."""
    return run_blender_ext(["validate", package], python=python, cli=cli)


def build(platforms=None, root=ROOT, dist=None, work=None, wheel_cache=None, python=sys.executable):
    """Stage, build and validate the extension; returns the zip paths written into ``dist``.

    One platform gives ``<id>-<version>.zip``; several give one zip per platform
    (Blender's ``--split-platforms``, suffix ``-<platform>``). A zip appears in ``dist``
    only once Blender has validated it."""
    platforms = list(dict.fromkeys(platforms or [host_platform()]))
    dist = dist or os.path.join(root, "dist")
    work = work or os.path.join(root, "build")
    wheel_cache = wheel_cache or os.path.join(work, "wheels")
    text, manifest = read_manifest(os.path.join(root, MANIFEST))
    check_osl_header(root)
    pins = pinned_versions(os.path.join(root, "pyproject.toml"))
    wheels = [wheel for platform in platforms for wheel in fetch_wheels(platform, pins, wheel_cache)]
    stage_dir = os.path.join(work, "stage")
    stage(root, stage_dir, text, platforms, wheels)
    cli = blender_ext_cli(python)
    os.makedirs(dist, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=dist, prefix=".build-") as scratch:
        arguments = ["build", "--source-dir", stage_dir]
        if len(platforms) > 1:
            arguments += ["--output-dir", scratch, "--split-platforms"]
        else:
            arguments += ["--output-filepath",
                          os.path.join(scratch, f"{manifest['id']}-{manifest['version']}.zip")]
        run_blender_ext(arguments, python=python, cli=cli)
        built = sorted(name for name in os.listdir(scratch) if name.endswith(".zip"))
        if len(built) != len(platforms):
            raise BuildError(f"Blender's build wrote {built}, expected one zip per platform {platforms}")
        for name in built:
            validate(os.path.join(scratch, name), python=python, cli=cli)
        written = []
        for name in built:
            os.replace(os.path.join(scratch, name), os.path.join(dist, name))
            written.append(os.path.join(dist, name))
    return written


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platforms", nargs="*", default=None, metavar="PLATFORM",
                        help=f"Blender platforms to ship wheels for (default: this machine, "
                             f"{host_platform()}); choices: {', '.join(PIP_PLATFORMS)}")
    parser.add_argument("--dist", help="output folder (default: dist/)")
    parser.add_argument("--work", help="staging and wheel-cache folder (default: build/)")
    parser.add_argument("--wheel-cache", help="wheel cache folder (default: WORK/wheels)")
    args = parser.parse_args(argv)
    try:
        written = build(args.platforms, dist=args.dist, work=args.work, wheel_cache=args.wheel_cache)
    except BuildError as error:
        print(f"build_extension: {error}", file=sys.stderr)
        return 1
    for path in written:
        print(f"wrote {os.path.relpath(path)} ({os.path.getsize(path)} bytes), validated by Blender")
    return 0


if __name__ == "__main__":
    sys.exit(main())

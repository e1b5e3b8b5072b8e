"""The add-on package without Blender: bl_info, the extension manifest and version agreement."""

from __future__ import annotations

import ctypes.util
import importlib.util
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import addon_env
import pytest

ROOT = Path(__file__).resolve().parents[1]


def load_root():
    spec = importlib.util.spec_from_file_location(
        "leopol_root_probe", ROOT / "__init__.py", submodule_search_locations=[str(ROOT)])
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def manifest() -> dict:
    with open(ROOT / "blender_manifest.toml", "rb") as fh:
        return tomllib.load(fh)


def test_root_imports_without_bpy_and_has_bl_info():
    had_bpy = "bpy" in sys.modules
    root = load_root()
    assert ("bpy" in sys.modules) == had_bpy  # registration imports bpy lazily
    assert callable(root.register) and callable(root.unregister)
    info = root.bl_info
    assert info["blender"] == (3, 4, 0) and info["name"] == "leopol"
    from leopol_addon import __version__

    assert ".".join(map(str, info["version"])) == __version__ == manifest()["version"]


def test_manifest_extension_fields():
    m = manifest()
    assert m["schema_version"] == "1.0.0" and m["id"] == "leopol" and m["type"] == "add-on"
    assert m["blender_version_min"] == "4.2.0"
    assert m["permissions"]["files"]  # with a reason
    assert m["platforms"] == ["linux-x64"]
    names = {Path(w).name.split("-")[0].lower() for w in m["wheels"]}
    assert {"sgp4", "openexr", "matplotlib", "embreex"} <= names
    for wheel in m["wheels"]:
        tags = Path(wheel).name[:-4].split("-")[-3:]
        assert tags[0] in ("cp311", "py3", "py2.py3"), wheel  # Blender 4.2-5.0: Python 3.11
        assert tags[2] == "any" or "x86_64" in tags[2] and "manylinux" in tags[2], wheel
    excluded = m["build"]["paths_exclude_pattern"]
    for folder in ("tests", "sample_scenes", "bench", "docs", "tools"):
        assert f"/{folder}/" in excluded, folder
    assert ".*" in excluded and "__pycache__/" in excluded  # .venv, .ci, .git and caches


def test_vendor_path_only_when_modules_are_missing(tmp_path, monkeypatch):
    """The legacy zip's _vendor/ goes on sys.path only if a dependency is not importable."""
    root = load_root()
    before = list(sys.path)
    assert root._ensure_dependencies() == []  # the test environment has sgp4, OpenEXR, ...
    assert sys.path == before
    fake = tmp_path / "leopol"
    (fake / "_vendor" / "leopol_fake_dep").mkdir(parents=True)
    (fake / "_vendor" / "leopol_fake_dep" / "__init__.py").write_text("")
    monkeypatch.setattr(root, "__file__", str(fake / "__init__.py"))
    monkeypatch.setitem(root._DEPENDENCIES, "leopol_fake_dep", "a test")
    try:
        assert root._ensure_dependencies() == []
        assert sys.path[-1] == str(fake / "_vendor")
    finally:
        while str(fake / "_vendor") in sys.path:
            sys.path.remove(str(fake / "_vendor"))
    assert sys.path == before


def test_missing_dependency_is_named(tmp_path, monkeypatch, capsys):
    root = load_root()
    monkeypatch.setattr(root, "__file__", str(tmp_path / "leopol" / "__init__.py"))
    monkeypatch.setitem(root._DEPENDENCIES, "leopol_absent_dep", "the absent feature")
    assert root._ensure_dependencies() == ["leopol_absent_dep"]
    out = capsys.readouterr().out
    assert "'leopol_absent_dep' is missing (the absent feature will not work)" in out


def test_zips_bundle_embree(tmp_path):
    """Both zips carry Embree: the extension the embreex wheel (Blender installs it), the
    legacy zip its modules and libraries unpacked in leopol/_vendor."""
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("tools/build_dist.py needs blender_ext.py from the bpy wheel")
    zips = addon_env.build_dist(tmp_path)
    wheel = next(w for w in manifest()["wheels"] if Path(w).name.startswith("embreex-"))
    with zipfile.ZipFile(zips["extension"]) as zf:
        assert wheel.removeprefix("./") in zf.namelist()
        with zipfile.ZipFile(zf.open(wheel.removeprefix("./"))) as wz:
            inner = wz.namelist()
    assert any(n.startswith("embreex.libs/libembree4") for n in inner)
    with zipfile.ZipFile(zips["legacy"]) as zf:
        names = zf.namelist()
    vendor = "leopol/_vendor/"
    for module in ("rtcore_scene", "mesh_construction"):
        assert f"{vendor}embreex/{module}.cpython-311-x86_64-linux-gnu.so" in names
    libs = [n for n in names if n.startswith(vendor + "embreex.libs/")]
    assert any("libembree4" in n for n in libs) and any("libtbb" in n for n in libs), libs
    assert not any(n.startswith("leopol/wheels/") for n in names)


EMBREE3_BESIDE = """
import ctypes, os, sys
import numpy as np
ctypes.CDLL(sys.argv[1], mode=os.RTLD_NOW | ctypes.RTLD_GLOBAL)  # as Blender 3.4 links it
from leopol_addon.imaging.raycast import _import_embreex
mesh_construction, rtcore_scene = _import_embreex()
scene = rtcore_scene.EmbreeScene()
mesh_construction.TriangleMesh(scene, np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], np.float32))
hits = scene.run(np.array([[0.2, 0.2, 1.0], [2.0, 2.0, 1.0]], np.float32),
                 np.array([[0, 0, -1.0], [0, 0, -1.0]], np.float32))
print([int(h) for h in hits])
"""


def test_embreex_runs_beside_embree3():
    """Debian's Blender 3.4 has libembree3 in its global symbol scope; Embree 3 and 4 export
    the same unversioned rtc* names, and embreex bound to Embree 3 crashes in its first query.
    raycast loads embreex so that it binds to its own Embree 4: the query runs."""
    lib = ctypes.util.find_library("embree3")
    if lib is None or importlib.util.find_spec("embreex") is None:
        pytest.skip("needs libembree3 (Debian's Blender 3.4 package brings it) and embreex")
    run = subprocess.run([sys.executable, "-c", EMBREE3_BESIDE, lib], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, (run.returncode, run.stderr[-2000:])
    assert run.stdout.split() == ["[0,", "-1]"]

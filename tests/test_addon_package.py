"""The add-on package without Blender: bl_info, the extension manifest and version agreement."""

from __future__ import annotations

import importlib.util
import sys
import tomllib
from pathlib import Path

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
    assert {"sgp4", "openexr", "matplotlib"} <= names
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

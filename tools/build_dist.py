#!/usr/bin/env python3
"""Build leopol's two Blender packages into ``dist/``.

* ``dist/leopol-<version>-extension.zip`` — Blender 4.2+ extension, built by Blender's own
  ``blender_ext.py build`` (which applies the manifest's ``[build] paths_exclude_pattern``),
  then checked with ``blender_ext.py validate`` and for every wheel the manifest names.
* ``dist/leopol-<version>-legacy.zip`` — Blender 3.4–4.1 add-on: folder ``leopol/`` with the
  same files (no manifest, no ``wheels/``) and the wheels' contents unpacked into
  ``leopol/_vendor/``, which the add-on's ``register()`` appends to ``sys.path`` for modules
  that Blender's Python does not have.

The wheels are the exact files listed in ``blender_manifest.toml`` (sgp4, OpenEXR, matplotlib
and its dependencies, and embreex: Embree 4 with its own libembree4/libtbb in ``embreex.libs/``,
so a Blender user gets the batched caster); missing ones are fetched
into ``wheels/`` with ``pip download --only-binary=:all: --no-deps --python-version 3.11
--platform manylinux... name==version`` (CPython 3.11, Linux x86-64, as Blender 4.2–5.0 and
Debian's Blender 3.4 run). ``blender_ext.py`` ships inside the ``bpy`` wheel and runs with plain
Python; it is looked up in the running interpreter's ``bpy`` package or given by --blender-ext.

Usage: ``python tools/build_dist.py [--blender-ext PATH] [--offline]``. Prints the two paths.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PLATFORMS = ("manylinux2014_x86_64", "manylinux_2_17_x86_64", "manylinux_2_28_x86_64",
             "manylinux1_x86_64", "manylinux_2_5_x86_64", "manylinux_2_27_x86_64")


def fail(message: str) -> None:
    print(f"build_dist: error: {message}", file=sys.stderr)
    raise SystemExit(1)


def manifest() -> dict:
    with open(ROOT / "blender_manifest.toml", "rb") as fh:
        return tomllib.load(fh)


def check_versions(data: dict) -> str:
    """The manifest, bl_info and leopol_addon.__version__ must agree."""
    version = data["version"]
    init = ast.parse((ROOT / "__init__.py").read_text(encoding="utf-8"))
    bl_info = next(ast.literal_eval(n.value) for n in init.body if isinstance(n, ast.Assign)
                   and any(getattr(t, "id", "") == "bl_info" for t in n.targets))
    core = re.search(r'__version__ = "([^"]+)"',
                     (ROOT / "leopol_addon" / "__init__.py").read_text(encoding="utf-8"))
    found = {"blender_manifest.toml": version,
             "bl_info": ".".join(map(str, bl_info["version"])),
             "leopol_addon.__version__": core.group(1) if core else "?"}
    if len(set(found.values())) != 1:
        fail(f"versions disagree: {found}")
    return version


def fetch_wheels(wheels: list[str], offline: bool) -> list[Path]:
    """Make sure every manifest wheel is in wheels/ (downloading the missing ones)."""
    paths = [ROOT / w for w in wheels]
    missing = [p for p in paths if not p.is_file()]
    if missing and offline:
        fail("missing wheels (run without --offline): " + ", ".join(p.name for p in missing))
    for path in missing:
        name, version = path.name.split("-")[:2]
        path.parent.mkdir(parents=True, exist_ok=True)
        cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--no-deps",
               "--only-binary=:all:", "--python-version", "3.11", "--implementation", "cp",
               "-d", str(path.parent), f"{name}=={version}"]
        for platform in PLATFORMS:
            cmd += ["--platform", platform]
        print("build_dist: " + " ".join(cmd[2:]), flush=True)
        subprocess.run(cmd, check=True)
        if not path.is_file():
            fail(f"pip did not produce {path.name} (got: "
                 f"{', '.join(p.name for p in path.parent.glob(name.lower() + '*'))})")
    return paths


def find_blender_ext(explicit: str | None) -> Path:
    if explicit:
        return Path(explicit)
    spec = importlib.util.find_spec("bpy")
    roots = [Path(p) for p in (spec.submodule_search_locations or [])] if spec else []
    roots.append(ROOT / ".venv")
    for root in roots:
        found = sorted(root.rglob("addons_core/bl_pkg/cli/blender_ext.py"))
        if found:
            return found[-1]
    fail("blender_ext.py not found: install the bpy wheel or pass --blender-ext")
    raise AssertionError


def build_extension(tool: Path, version: str, dist: Path, wheels: list[str]) -> Path:
    out = dist / f"leopol-{version}-extension.zip"
    out.unlink(missing_ok=True)
    subprocess.run([sys.executable, str(tool), "build", "--source-dir", str(ROOT),
                    "--output-filepath", str(out)], check=True)
    subprocess.run([sys.executable, str(tool), "validate", str(out)], check=True)
    with zipfile.ZipFile(out) as zf:
        names = set(zf.namelist())
    absent = [w for w in wheels if w.removeprefix("./") not in names]
    if absent:
        fail(f"{out.name} lacks wheels named by the manifest: {absent}")
    for forbidden in ("tests/", "sample_scenes/", "bench/", "docs/", "tools/", ".venv/"):
        if any(n.startswith(forbidden) for n in names):
            fail(f"{out.name} contains {forbidden} (paths_exclude_pattern)")
    return out


def build_legacy(extension_zip: Path, version: str, dist: Path, wheels: list[Path]) -> Path:
    """The extension's files under leopol/ (minus manifest and wheels) + unpacked wheels."""
    out = dist / f"leopol-{version}-legacy.zip"
    with tempfile.TemporaryDirectory() as tmp:
        tmp_zip = Path(tmp) / out.name
        with zipfile.ZipFile(extension_zip) as src, \
                zipfile.ZipFile(tmp_zip, "w", zipfile.ZIP_DEFLATED) as dst:
            for info in src.infolist():
                if info.filename == "blender_manifest.toml" or info.filename.startswith("wheels/"):
                    continue
                dst.writestr(f"leopol/{info.filename}", src.read(info))
            for wheel in wheels:
                with zipfile.ZipFile(wheel) as wz:
                    for info in wz.infolist():
                        if not info.is_dir():
                            dst.writestr(f"leopol/_vendor/{info.filename}", wz.read(info))
        shutil.move(tmp_zip, out)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--blender-ext", default=None, help="path of Blender's blender_ext.py")
    parser.add_argument("--offline", action="store_true", help="do not download wheels")
    parser.add_argument("--dist", default=str(ROOT / "dist"), help="output folder")
    args = parser.parse_args(argv)
    data = manifest()
    version = check_versions(data)
    wheels = list(data.get("wheels", []))
    wheel_paths = fetch_wheels(wheels, args.offline)
    dist = Path(args.dist)
    dist.mkdir(parents=True, exist_ok=True)
    ext = build_extension(find_blender_ext(args.blender_ext), version, dist, wheels)
    legacy = build_legacy(ext, version, dist, wheel_paths)
    print(ext)
    print(legacy)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Enable the leopol add-on inside the ``bpy`` module the way Blender 4.2+ loads an extension.

A temporary user repository (``preferences.extensions.repos.new``) whose directory holds the
package ``leopol/``: symlinks to the checkout's ``__init__.py``, ``operators/`` and
``leopol_addon/`` plus a copy of ``blender_manifest.toml`` without its ``wheels`` list (the
test environment has those modules already; with the list Blender would install the wheels of
a previous ``tools/build_dist.py`` run into the user's extension site-packages). The add-on is
then ``bl_ext.<repo>.leopol`` and is enabled with ``addon_utils.enable`` (what
``bpy.ops.preferences.addon_enable`` calls). Shared by the
add-on tests; the imaging and orbit operator tests can use it too.
"""

from __future__ import annotations

import os
import re
import shutil
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]
REPO = "leopol_test"
MODULE = f"bl_ext.{REPO}.leopol"


def _repo(bpy: ModuleType):
    return next((r for r in bpy.context.preferences.extensions.repos if r.module == REPO), None)


def enable(bpy: ModuleType) -> ModuleType:
    """Enable the add-on from a temporary extensions repository; returns its root module."""
    import addon_utils

    if _repo(bpy) is None:
        folder = tempfile.mkdtemp(prefix="leopol_ext_")
        package = Path(folder, "leopol")
        package.mkdir()
        for name in ("__init__.py", "operators", "leopol_addon"):
            os.symlink(ROOT / name, package / name)
        manifest = (ROOT / "blender_manifest.toml").read_text(encoding="utf-8")
        (package / "blender_manifest.toml").write_text(
            re.sub(r"(?ms)^wheels = \[.*?^\]\n", "", manifest), encoding="utf-8")
        bpy.context.preferences.extensions.repos.new(
            name=REPO, module=REPO, custom_directory=folder, source='USER')
    errors: list[BaseException] = []
    mod = addon_utils.enable(MODULE, default_set=True, handle_error=errors.append)
    if mod is None or errors:
        raise RuntimeError(f"could not enable {MODULE}: {errors}")
    return mod


def disable(bpy: ModuleType) -> None:
    import addon_utils

    addon_utils.disable(MODULE, default_set=True)


def remove_repo(bpy: ModuleType) -> None:
    repo = _repo(bpy)
    if repo is not None:
        folder = repo.custom_directory
        bpy.context.preferences.extensions.repos.remove(repo)
        shutil.rmtree(folder, ignore_errors=True)


def submodule(name: str) -> ModuleType:
    """A module of the enabled add-on, e.g. ``submodule("operators.face_ops")``."""
    return sys.modules[f"{MODULE}.{name}"]


@contextmanager
def enabled(bpy: ModuleType):
    """Enable for the duration of a block (module fixture), then disable and clean up."""
    mod = enable(bpy)
    try:
        yield mod
    finally:
        disable(bpy)
        remove_repo(bpy)


def build_dist(out_dir: Path) -> dict[str, Path]:
    """Run ``tools/build_dist.py`` into ``out_dir``; {"extension": zip, "legacy": zip}."""
    import subprocess

    run = subprocess.run([sys.executable, str(ROOT / "tools" / "build_dist.py"), "--dist",
                          str(out_dir)], capture_output=True, text=True, timeout=600)
    if run.returncode != 0:
        raise RuntimeError(f"build_dist failed:\n{run.stdout[-2000:]}\n{run.stderr[-3000:]}")
    zips = {kind: sorted(out_dir.glob(f"leopol-*-{kind}.zip")) for kind in ("extension", "legacy")}
    if any(len(z) != 1 for z in zips.values()):
        raise RuntimeError(f"build_dist produced {zips}")
    return {kind: z[0] for kind, z in zips.items()}


def open_sample_with_iss(bpy, time_utc: str | None = None, start: str | None = None,
                         end: str | None = None, step_s: float | None = None):
    """Open the sample satellite and set its Orbit settings to the ISS TLE (from a text
    datablock) over Siding Spring; with ``time_utc`` at that time, with ``start``, ``end``,
    ``step_s`` the pass ``start``..``end`` every ``step_s`` s (each left as the file has it
    when None); returns the scene."""
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_scenes" / "sample_satellite.blend"))
    sc = bpy.context.scene
    o = sc.leopol.orbit
    text = bpy.data.texts.new("iss.tle")
    text.write((ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle").read_text())
    o.tle_source, o.tle_text, o.satellite_name = 'TEXT', text, "ISS (ZARYA)"
    o.site_preset = "Siding Spring"
    if time_utc is not None:
        o.time_utc = time_utc
    if start is not None:
        o.pass_start = start
    if end is not None:
        o.pass_end = end
    if step_s is not None:
        o.pass_step_s = step_s
    return sc


def add_box(bpy, scene, name: str = "Box"):
    """A 2 m cube mesh object ``name`` (6 quads, outward normals) linked into ``scene``;
    returns (mesh, object)."""
    mesh = bpy.data.meshes.new(name)
    v = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    mesh.from_pydata(v, [], faces)
    mesh.update()
    box = bpy.data.objects.new(name, mesh)
    scene.collection.objects.link(box)
    return mesh, box


def cube_scene(bpy, out_dir: Path, sun_azimuth_rad: float = 0.0):
    """An empty file with a 2 m cube (one leopol material, Body_Al), a Sun tilted 0.3 rad from
    the camera's axis toward the front (turned by ``sun_azimuth_rad`` about Z) and a camera
    8 m away looking along +Y at it; 48 × 36 px, leopol's output folder ``out_dir``."""
    import math

    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    mesh, _box = add_box(bpy, sc)
    mat = bpy.data.materials.new("Body_Al")
    mat.leopol.enabled = True
    mesh.materials.append(mat)
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", 'SUN'))
    sc.collection.objects.link(sun)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    sc.collection.objects.link(cam)
    cam.location = (0.0, -8.0, 0.0)
    cam.rotation_euler = (math.pi / 2, 0.0, 0.0)  # looking along +Y at the cube
    sun.rotation_euler = (math.pi / 2 - 0.3, 0.0, sun_azimuth_rad)  # lights the front
    sc.camera = cam
    sc.leopol.sun = sun
    sc.leopol.output_dir = str(out_dir)
    sc.render.resolution_x, sc.render.resolution_y = 48, 36
    sc.render.resolution_percentage = 100
    bpy.context.view_layer.update()
    return sc


def observation_exr(tmp_path: Path) -> Path:
    """A 64² render EXR for the observation operator: a 24 × 32 px patch of S0 2e-3 sr⁻¹ with
    S2 8e-4 (DOP 0.4) behind a 3.45 µm detector at f = 3454 mm."""
    import numpy as np

    from leopol_addon.imaging.camera import Camera
    from leopol_addon.imaging.image import StokesImage
    from leopol_addon.io.exr import write_stokes_exr

    cam = Camera.from_detector(64, 64, 3.45, 3454.0, (0, 0, 0), np.eye(3))
    s = np.zeros((64, 64, 4), np.float32)
    s[20:44, 16:48, 0] = 2e-3
    s[20:44, 16:48, 2] = 8e-4
    path = tmp_path / "render.exr"
    write_stokes_exr(StokesImage.from_stokes(s, {"camera": cam.describe()}), path)
    return path

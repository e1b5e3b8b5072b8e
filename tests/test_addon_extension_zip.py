"""The built extension zip installed by Blender 5.0 (the ``bpy`` module) as a user would.

In a subprocess with its own ``BLENDER_USER_RESOURCES``: ``extensions.package_install_files``
installs ``dist/leopol-*-extension.zip`` into the user repository, Blender installs the wheels
the manifest names into its extension site-packages, the add-on enables, an operator runs on
the sample satellite, and the ``blender -c leopol`` handler (the function Blender registered
with ``register_cli_command``) runs a sub-command.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import addon_env
import pytest
from conftest import require

pytestmark = pytest.mark.bpy
ROOT = addon_env.ROOT

SCRIPT = r"""
import json, sys, bpy, addon_utils
zip_path, blend, out = sys.argv[1:4]
repo = next(r for r in bpy.context.preferences.extensions.repos if r.module == "user_default")
res = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                              enable_on_install=True)
report = {"install": sorted(res), "repo": repo.directory,
          "enabled": [a.module for a in bpy.context.preferences.addons if "leopol" in a.module]}
cli = sys.modules["bl_ext.user_default.leopol.operators.cli"]
report["cli_status"] = cli.execute(["faces", blend, "--csv", out])
report["cli_handles"] = len(cli._handles)
obj = bpy.context.scene.objects["Bus"]
report["attributes"] = sorted(a.name for a in obj.data.attributes if a.name.startswith("leopol"))
import glob, os
site = os.path.join(os.path.dirname(repo.directory), ".local", "lib", "python3.11",
                    "site-packages")
listing = lambda: sorted(os.path.basename(p) for p in glob.glob(site + "/*.dist-info"))
report["dist_info"] = listing()
import importlib, numpy as np
raycast = importlib.import_module("bl_ext.user_default.leopol.leopol_addon.imaging.raycast")
mesh_construction, rtcore_scene = raycast._import_embreex()
scene = rtcore_scene.EmbreeScene()
mesh_construction.TriangleMesh(scene, np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], np.float32))
report["embree"] = [raycast.embree_available(), rtcore_scene.__file__, [int(h) for h in scene.run(
    np.array([[0.2, 0.2, 1.0], [2.0, 2.0, 1.0]], np.float32),
    np.array([[0, 0, -1.0], [0, 0, -1.0]], np.float32))]]
addon_utils.disable("bl_ext.user_default.leopol", default_set=True)
report["after_disable"] = [hasattr(bpy.types.Scene, "leopol"), len(cli._handles), listing()]
json.dump(report, open(out + "/report.json", "w"))
"""


def test_extension_zip_installs_with_its_wheels(tmp_path):
    require("bpy")
    zips = addon_env.build_dist(tmp_path / "dist")
    resources, out = tmp_path / "resources", tmp_path / "out"
    out.mkdir()
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(resources))
    run = subprocess.run([sys.executable, "-c", SCRIPT, str(zips["extension"]),
                          str(ROOT / "sample_scenes" / "sample_satellite.blend"), str(out)],
                         env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    assert report["install"] == ["FINISHED"]
    assert report["enabled"] == ["bl_ext.user_default.leopol"]
    assert Path(report["repo"], "leopol", "blender_manifest.toml").is_file()
    # every wheel of the manifest was installed into Blender's extension site-packages
    with open(ROOT / "blender_manifest.toml", "rb") as fh:
        wheels = tomllib.load(fh)["wheels"]
    expected = sorted(f"{'-'.join(Path(w).name.split('-')[:2])}.dist-info" for w in wheels)
    assert [d.lower() for d in report["dist_info"]] == [d.lower() for d in expected]
    # embreex's wheel is among those installed (dist_info above); the add-on's caster imports
    # embreex and it casts (which copy is found first depends on sys.path: here the test
    # environment has one too; Debian's Blender 3.4 has none, tests/test_render_blender_binary)
    available, _module_file, hits = report["embree"]
    assert available and hits == [0, -1]
    assert report["cli_status"] == 0 and report["cli_handles"] == 1
    assert report["attributes"] == ["leopol_brdf", "leopol_dop", "leopol_dop_color"]
    rows = list(csv.DictReader(open(out / "face_polarization.csv", newline="")))
    assert len({r["object"] for r in rows}) == 9 and all(0 <= float(r["dop"]) <= 1 for r in rows)
    assert report["after_disable"] == [False, 0, []]  # disabling removes classes and wheels

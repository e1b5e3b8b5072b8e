"""The sample satellite (``sample_scenes/sample_satellite.blend``) as a ``SceneGeometry``.

:func:`load_sample` opens the .blend in the ``bpy`` module, registers the add-on from this
checkout (:func:`tools.leopol_bpy.load_addon`), turns the satellite to a named attitude with
``bpy.ops.leopol.set_attitude``, optionally subdivides every mesh (``bmesh.ops.subdivide_edges``
with a grid fill: the same planar faces, ``cuts`` more edges each — a heavier mesh of the same
shape), reads all visible meshes through :func:`operators.scene_adapter.adapt_objects` (world
space, metres) at the scene's wavelength and takes the direction to the scene's Sun
(``scene.leopol.sun``, :func:`operators.render_ops.core_light`).

The arrays are cached as an NPZ in ``$TMPDIR/leopol_bench/`` (keyed by the .blend's size and
mtime, the attitude and ``cuts``), so later runs need no ``bpy``. Without ``bpy`` and without a
cache, :func:`load_sample` raises ``ImportError``; the benchmarks then fall back to a generated
satellite and say so.

Usage as a script (fills the cache, prints the triangle counts)::

    .venv/bin/python bench/sample_geometry.py [--attitude attitude_1] [--cuts 0 8]
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from leopol_addon.imaging.scene import SceneGeometry  # noqa: E402
from leopol_addon.optics.spec import SurfaceOptics  # noqa: E402

BLEND = ROOT / "sample_scenes" / "sample_satellite.blend"
CACHE = Path(tempfile.gettempdir()) / "leopol_bench"
#: Edge cuts that turn the sample's 2,664 triangles into 262,548 (``--cuts``).
CUTS_250K = 9


@dataclass(frozen=True)
class SampleScene:
    """geometry: world-space triangles (m); to_sun: (3,) unit vector toward the Sun (world);
    to_observer: (3,) unit vector from the satellite's bounding-box centre to the scene camera;
    source: "bpy" (adapted now) or "cache" (the NPZ of an earlier adaptation)."""

    geometry: SceneGeometry
    to_sun: np.ndarray
    to_observer: np.ndarray
    wavelength_nm: float
    source: str


def _cache_path(blend: Path, attitude: str, cuts: int) -> Path:
    st = blend.stat()
    key = hashlib.sha1(f"{blend.resolve()}|{st.st_size}|{st.st_mtime_ns}|{attitude}|{cuts}"
                       .encode()).hexdigest()[:16]
    return CACHE / f"sample_{attitude}_c{cuts}_{key}.npz"


#: The sample pass the light-curve benchmarks fly (the TLE file, satellite and site).
PASS_TLE = ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle"


def open_sample_pass(start: str, end: str, step_s: float, attitude_mode: str = "SUN_POINTING"):
    """Open the sample .blend in the ``bpy`` module with the add-on from this checkout and set
    its Orbit settings to the ISS TLE over Siding Spring from ``start`` to ``end`` (UTC) every
    ``step_s`` seconds; returns (bpy, the add-on's ``operators`` package, the scene)."""
    import bpy

    from tools.leopol_bpy import load_addon

    ops = load_addon().operators
    bpy.ops.wm.open_mainfile(filepath=str(BLEND))
    scene = bpy.context.scene
    set_sample_pass(scene, start, end, step_s, attitude_mode)
    return bpy, ops, scene


def set_sample_pass(scene, start: str, end: str, step_s: float,
                    attitude_mode: str = "SUN_POINTING") -> None:
    """Set ``scene``'s Orbit settings (the add-on's, whichever Blender loaded it) to the ISS
    TLE over Siding Spring from ``start`` to ``end`` (UTC) every ``step_s`` seconds."""
    o = scene.leopol.orbit
    o.tle_source, o.tle_file = 'FILE', str(PASS_TLE)
    o.satellite_name, o.site_preset = "ISS (ZARYA)", "Siding Spring"
    o.pass_start, o.pass_end, o.pass_step_s = start, end, step_s
    o.attitude_mode = attitude_mode


@dataclass(frozen=True)
class PassInputs:
    """The core inputs of the opened sample pass, as the light-curve operator builds them:
    ``geo`` (PassGeometry), ``pl`` (placement: k_s, k_v, camera rotations in the body frame),
    ``art`` (ArticulatedGeometry in the body frame), ``angles`` (N, hinges) wing angles (rad)."""

    geo: object
    pl: object
    art: object
    angles: np.ndarray


def sample_pass_inputs(ops, scene) -> PassInputs:
    """:class:`PassInputs` of the pass :func:`open_sample_pass` set (TEME world frame)."""
    # the add-on's own copy of the core (imported as the package ``leopol``): its geometry
    # classes are not this checkout's ``leopol_addon`` ones
    from leopol.leopol_addon.orbit.placement import scene_placement

    inputs = ops.orbit_ops.gather(scene, need_sun=False, need_camera=False)
    times = ops.orbit_ops.pass_times(scene)
    geo, _ = ops.orbit_ops.pass_geometry_for_frames(inputs, times, False, scene.frame_start)
    pl = scene_placement(geo, inputs.c, "teme")
    art, _ = ops.lightcurve_ops.body_frame_geometry(scene, inputs)
    angles = np.stack([pl.wing_angle_rad - w.theta for w in inputs.wings], axis=1)
    return PassInputs(geo, pl, art, angles)


def _adapt_with_bpy(blend: Path, attitude: str, cuts: int) -> dict[str, np.ndarray]:
    """The arrays of the module docstring, computed in the ``bpy`` module."""
    import importlib

    import bpy

    from tools.leopol_bpy import load_addon

    bmesh = importlib.import_module("bmesh")  # importable only once bpy is

    bpy.ops.wm.open_mainfile(filepath=str(blend))
    addon = load_addon()
    adapter, render_ops = addon.operators.scene_adapter, addon.operators.render_ops
    if bpy.ops.leopol.set_attitude(attitude=attitude) != {"FINISHED"}:
        raise RuntimeError(f"leopol.set_attitude({attitude!r}) failed")
    scene, layer = bpy.context.scene, bpy.context.view_layer
    objects = adapter.scene_mesh_objects(scene, layer)
    if cuts > 0:
        for mesh in {o.data for o in objects}:
            bm = bmesh.new()
            bm.from_mesh(mesh)
            bmesh.ops.subdivide_edges(bm, edges=bm.edges[:], cuts=cuts, use_grid_fill=True)
            bm.to_mesh(mesh)
            bm.free()
            mesh.update()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    wavelength = float(scene.leopol.wavelength_nm)
    geo = adapter.adapt_objects(depsgraph, objects, wavelength).geometry
    light = render_ops.core_light(scene.leopol.sun, np.zeros(3))
    if not hasattr(light, "direction_to_light"):
        raise RuntimeError("the sample scene's Sun is not a SUN light")
    cam = np.array(scene.camera.matrix_world, dtype=float)[:3, 3]
    lo, hi = geo.bounds()
    to_obs = cam - 0.5 * (np.asarray(lo) + np.asarray(hi))
    mats = geo.materials
    return {
        "vertices": geo.vertices, "triangles": geo.triangles,
        "material_index": geo.material_index, "face_index": geo.face_index,
        "object_index": geo.object_index, "object_names": np.array(geo.object_names),
        "material_names": np.array([m.name for m in mats]),
        "material_nksa": np.array([[m.n, m.k, m.sigma, m.diffuse_albedo] for m in mats]),
        "to_sun": np.asarray(light.direction_to_light, float),
        "to_observer": to_obs / np.linalg.norm(to_obs),
        "wavelength_nm": np.array(wavelength),
    }


def _scene(arrays) -> SceneGeometry:
    mats = tuple(SurfaceOptics(str(name), *map(float, nksa)) for name, nksa in
                 zip(arrays["material_names"], arrays["material_nksa"], strict=True))
    return SceneGeometry(
        vertices=arrays["vertices"], triangles=arrays["triangles"],
        material_index=arrays["material_index"], materials=mats,
        face_index=arrays["face_index"], object_index=arrays["object_index"],
        object_names=tuple(str(n) for n in arrays["object_names"]))


def load_sample(attitude: str = "attitude_1", cuts: int = 0, blend: Path = BLEND,
                use_cache: bool = True) -> SampleScene:
    """The sample satellite in ``attitude`` (each edge cut ``cuts`` times), module docstring.
    Raises ImportError when neither the cache nor ``bpy`` is available."""
    path = _cache_path(blend, attitude, cuts)
    if use_cache and path.is_file():
        with np.load(path) as z:
            arrays = dict(z)
        source = "cache"
    else:
        arrays = _adapt_with_bpy(blend, attitude, cuts)
        source = "bpy"
        CACHE.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, **arrays)
        tmp.replace(path)
    return SampleScene(_scene(arrays), np.asarray(arrays["to_sun"], float),
                       np.asarray(arrays["to_observer"], float),
                       float(arrays["wavelength_nm"]), source)


def without_diffuse(scene: SceneGeometry) -> SceneGeometry:
    """The same scene with every diffuse albedo 0 and every model Priest–Meier (what leopol
    renders in ``PAPER_MODE``; the Mitsuba reference refuses diffuse terms)."""
    mats = tuple(SurfaceOptics(m.name, m.n, m.k, m.sigma, 0.0) for m in scene.materials)
    return SceneGeometry(vertices=scene.vertices, triangles=scene.triangles,
                         material_index=scene.material_index, materials=mats,
                         face_index=scene.face_index, object_index=scene.object_index,
                         object_names=scene.object_names)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--attitude", default="attitude_1")
    ap.add_argument("--cuts", type=int, nargs="*", default=[0, CUTS_250K])
    ap.add_argument("--refresh", action="store_true", help="ignore the cache")
    args = ap.parse_args()
    for cuts in args.cuts:
        s = load_sample(args.attitude, cuts, use_cache=not args.refresh)
        print(f"cuts {cuts}: {s.geometry.n_triangles:,} triangles ({s.source}), "
              f"to_sun {np.round(s.to_sun, 4).tolist()}, "
              f"to_observer {np.round(s.to_observer, 4).tolist()}, {s.wavelength_nm:g} nm")


if __name__ == "__main__":
    main()

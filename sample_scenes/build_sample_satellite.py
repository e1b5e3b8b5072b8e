"""Build ``sample_scenes/sample_satellite.blend``: a small LEO satellite with leopol materials.

Run with either Blender as a module or the Blender binary (the committed file is built with the
oldest supported Blender, 3.4, so that every later version opens it)::

    blender -b --factory-startup --python sample_scenes/build_sample_satellite.py [-- --out F]
    .venv/bin/python sample_scenes/build_sample_satellite.py [--out F]

The model (metres; body frame: +X dish side, ±Y wings, +Z zenith/mast), deterministic (no random
numbers), ~3000 triangles, under an empty ``Satellite`` that carries the attitudes:

========================  ===================  ==============================================
object                    material (preset)    notes
========================  ===================  ==============================================
Bus                       MLI_Au (Au),         1.2 × 1.2 × 1.6 m box; side faces wrapped in
                          Body_Al (Al)         gold MLI (crinkled: a ±1.5 cm deterministic
                                               ripple), aluminium top and bottom
Radiator                  Radiator_OSR         optical solar reflector tiles (fused silica)
                          (fused_silica)       on the -X face
Wing_L, Wing_R            SolarCell_Si (Si),   3.0 × 1.2 m panels, 4 × 10 cells; the cells sit
                          Panel_Back           under cover glass, modelled as the cell material
                                               itself (Si preset: the glass adds one weak
                                               reflection at n ≈ 1.46 that this omits), with
                                               σ = 0.25 (:data:`CELL_SIGMA`: textured cells,
                                               rougher than the preset's polished wafer);
                                               backs: (kapton_mli) aluminized polyimide MLI
Yoke_L, Yoke_R            Body_Al (Al)         booms from bus to wings
Dish                      Dish_Ti (Ti)         parabolic reflector, 1.0 m diameter, f/D 0.4
Mast                      Mast_White (white_paint)   1.0 m antenna mast
StarTracker               Baffle_Black (black_paint) baffle cone on the top face
========================  ===================  ==============================================

Lighting and view: a SUN light (``scene.leopol.sun``, toward azimuth 50°, elevation 40°) and a
perspective camera 2 km away toward azimuth -50°, elevation 20° (distant observer, the LEO
case; phase angle 84.5°, so the Si cells polarize strongly and the metals weakly) with an
M×N = 512×512, 6.5 µm detector behind f = 800 mm optics (≈ 8 m field at 2 km, paper
Eqs. 13–14, applied by the add-on).

Attitudes (paper Fig. 7; XYZ Euler degrees of ``Satellite``, in its custom property
``leopol_attitudes``), chosen so that the wings face the observer in all three:
``attitude_1`` pitched -35°, yawed -5° (the cells' normal 7° from the Sun-observer bisector:
bright wings), ``attitude_2`` pitched -20°, yawed 25° (wings dark in intensity, clear in DOP),
``attitude_3`` rolled 30°, pitched -10°, yawed -30° (the bus shadows part of a wing).
``leopol.set_attitude`` switches them.

The add-on is registered from this checkout while building (as package ``leopol``), so every
material's ``material.leopol`` settings are stored in the file.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import bpy
from mathutils import Vector

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "tools"))
from leopol_bpy import load_addon  # noqa: E402  (registers this checkout as ``leopol``)

ATTITUDES = {
    "attitude_1": (0.0, -35.0, -5.0),
    "attitude_2": (0.0, -20.0, 25.0),
    "attitude_3": (30.0, -10.0, -30.0),
}
#: rms slope of the solar cells (textured cells; the Si preset's 0.05 is a polished wafer,
#: whose narrow lobe leaves the wings black in every view but a glint)
CELL_SIGMA = 0.25
MATERIALS = {  # name: (leopol preset, viewport RGBA)
    "MLI_Au": ("Au", (0.85, 0.65, 0.2, 1.0)),
    "Body_Al": ("Al", (0.75, 0.75, 0.78, 1.0)),
    "Radiator_OSR": ("fused_silica", (0.8, 0.85, 0.95, 1.0)),
    "SolarCell_Si": ("Si", (0.05, 0.08, 0.25, 1.0)),
    "Panel_Back": ("kapton_mli", (0.7, 0.4, 0.1, 1.0)),
    "Dish_Ti": ("Ti", (0.55, 0.55, 0.6, 1.0)),
    "Mast_White": ("white_paint", (0.95, 0.95, 0.95, 1.0)),
    "Baffle_Black": ("black_paint", (0.02, 0.02, 0.02, 1.0)),
}


def mesh_object(name, verts, faces, mats, face_mats, parent, location=(0, 0, 0)):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(map(float, v)) for v in verts], [], [tuple(f) for f in faces])
    for m in mats:
        mesh.materials.append(bpy.data.materials[m])
    mesh.polygons.foreach_set("material_index", list(face_mats))
    mesh.validate()
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.parent = parent
    obj.location = location
    return obj


def grid_face(origin, u, v, nu, nv, ripple=0.0, normal=(0, 0, 0)):
    """Vertices and quads of a parallelogram origin + i/nu u + j/nv v, rippled along normal."""
    verts, faces = [], []
    for j in range(nv + 1):
        for i in range(nu + 1):
            a, b = i / nu, j / nv
            bump = ripple * math.sin(7.0 * a * math.pi) * math.sin(5.0 * b * math.pi)
            verts.append([origin[k] + a * u[k] + b * v[k] + bump * normal[k] for k in range(3)])
    for j in range(nv):
        for i in range(nu):
            p = j * (nu + 1) + i
            faces.append((p, p + 1, p + nu + 2, p + nu + 1))
    return verts, faces


def merge(parts):
    verts, faces, mats = [], [], []
    for pv, pf, m in parts:
        off = len(verts)
        verts += pv
        faces += [tuple(i + off for i in f) for f in pf]
        mats += [m] * len(pf)
    return verts, faces, mats


def box_parts(size, center, mat_sides, mat_top_bottom, n=1, ripple=0.0):
    """Six outward-facing grid faces of a box; sides (±X, ±Y) and ends (±Z) materials."""
    hx, hy, hz = (s / 2 for s in size)
    cx, cy, cz = center
    specs = [  # origin, u, v, normal, material (u × v = outward normal)
        ((cx + hx, cy - hy, cz - hz), (0, 2 * hy, 0), (0, 0, 2 * hz), (1, 0, 0), mat_sides),
        ((cx - hx, cy + hy, cz - hz), (0, -2 * hy, 0), (0, 0, 2 * hz), (-1, 0, 0), mat_sides),
        ((cx + hx, cy + hy, cz - hz), (-2 * hx, 0, 0), (0, 0, 2 * hz), (0, 1, 0), mat_sides),
        ((cx - hx, cy - hy, cz - hz), (2 * hx, 0, 0), (0, 0, 2 * hz), (0, -1, 0), mat_sides),
        ((cx - hx, cy - hy, cz + hz), (2 * hx, 0, 0), (0, 2 * hy, 0), (0, 0, 1), mat_top_bottom),
        ((cx - hx, cy + hy, cz - hz), (2 * hx, 0, 0), (0, -2 * hy, 0), (0, 0, -1),
         mat_top_bottom),
    ]
    parts = []
    for origin, u, v, nrm, mat in specs:
        pv, pf = grid_face(origin, u, v, n, n, ripple if mat == 0 else 0.0, nrm)
        parts.append((pv, pf, mat))
    return parts


def cylinder(radius0, radius1, z0, z1, segments, cap=True):
    """Open-top cone/cylinder along +Z (outward quads), optional bottom cap; (verts, faces)."""
    verts, faces = [], []
    for z, r in ((z0, radius0), (z1, radius1)):
        for s in range(segments):
            t = 2 * math.pi * s / segments
            verts.append((r * math.cos(t), r * math.sin(t), z))
    for s in range(segments):
        a, b = s, (s + 1) % segments
        faces.append((a, b, b + segments, a + segments))
    if cap:
        faces.append(tuple(reversed(range(segments))))
        faces.append(tuple(range(segments, 2 * segments)))
    return verts, faces


def unit(azimuth_deg: float, elevation_deg: float) -> tuple[float, float, float]:
    """Unit vector at an azimuth (from +X toward +Y) and elevation (toward +Z), degrees."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    return (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))


def build(out: Path) -> Path:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    load_addon()
    scene = bpy.context.scene
    scene.name = "Satellite"
    for name, (preset, color) in MATERIALS.items():
        mat = bpy.data.materials.new(name)
        mat.diffuse_color = color
        mat.leopol.enabled = True
        mat.leopol.preset = preset
    bpy.data.materials["SolarCell_Si"].leopol.sigma = CELL_SIGMA

    root = satellite_root(scene, ATTITUDES)

    v, f, m = merge(box_parts((1.2, 1.2, 1.6), (0, 0, 0), 0, 1, n=10, ripple=0.015))
    bus = mesh_object("Bus", v, f, ["MLI_Au", "Body_Al"], m, root)
    v, f, m = merge(box_parts((0.02, 0.9, 1.2), (-0.62, 0, 0), 0, 0, n=3))
    mesh_object("Radiator", v, f, ["Radiator_OSR"], m, root)
    for side, sign in (("L", 1.0), ("R", -1.0)):
        parts = []
        for ci in range(10):  # 10 × 4 cells with 1 cm gaps, on the panel's +X face
            for cj in range(4):
                y0 = 0.3 * ci + 0.005
                z0 = -0.6 + 0.3 * cj + 0.005
                pv, pf = grid_face((0.016, y0, z0), (0, 0.29, 0), (0, 0, 0.29), 1, 1)
                parts.append((pv, pf, 0))
        panel = box_parts((0.03, 3.0, 1.2), (0, 1.5, 0), 1, 1, n=1)
        v, f, m = merge(parts + panel)
        if sign < 0:  # mirror to -Y, keeping faces outward
            v = [(x, -y, z) for x, y, z in v]
            f = [tuple(reversed(face)) for face in f]
        mesh_object(f"Wing_{side}", v, f, ["SolarCell_Si", "Panel_Back"], m, root,
                    location=(0, sign * 1.4, 0))
        v, f = cylinder(0.025, 0.025, 0.0, 0.8, 8)
        yoke = mesh_object(f"Yoke_{side}", v, f, ["Body_Al"], [0] * len(f), root,
                           location=(0, sign * 0.6, 0))
        yoke.rotation_euler = (-sign * math.pi / 2, 0, 0)

    # parabolic dish, axis +X: x = r² / (4 F), F = 0.4 m, D = 1.0 m
    rings, segs, focal = 8, 32, 0.4
    verts = [(0.0, 0.0, 0.0)]
    for i in range(1, rings + 1):
        r = 0.5 * i / rings
        for s in range(segs):
            t = 2 * math.pi * s / segs
            verts.append((r * r / (4 * focal), r * math.cos(t), r * math.sin(t)))
    # wound so that the concave (+X) side's normals point out of it, toward +X
    faces = [(0, 1 + s, 1 + (s + 1) % segs) for s in range(segs)]
    for i in range(rings - 1):
        a0, b0 = 1 + i * segs, 1 + (i + 1) * segs
        faces += [(a0 + s, b0 + s, b0 + (s + 1) % segs, a0 + (s + 1) % segs)
                  for s in range(segs)]
    back = len(verts)  # a thin back shell so the dish is closed (seen from behind too)
    verts += [(x - 0.01, y, z) for x, y, z in verts]
    faces += [tuple(reversed([i + back for i in face])) for face in faces]
    rim0, rim1 = 1 + (rings - 1) * segs, back + 1 + (rings - 1) * segs
    faces += [(rim0 + s, rim1 + s, rim1 + (s + 1) % segs, rim0 + (s + 1) % segs)
              for s in range(segs)]
    mesh_object("Dish", verts, faces, ["Dish_Ti"], [0] * len(faces), root,
                location=(0.75, 0.0, 0.2))
    v, f = cylinder(0.03, 0.03, 0.8, 1.8, 12)
    mesh_object("Mast", v, f, ["Mast_White"], [0] * len(f), root)
    v, f = cylinder(0.06, 0.12, 0.8, 1.05, 16, cap=False)
    v += [(0.0, 0.0, 0.8)]
    f += [tuple([len(v) - 1, (s + 1) % 16, s]) for s in range(16)]
    mesh_object("StarTracker", v, f, ["Baffle_Black"], [0] * len(f), root,
                location=(0.35, 0.35, 0.0))

    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", 'SUN'))
    scene.collection.objects.link(sun)
    sun.data.energy = 5.0
    sun.rotation_mode = 'QUATERNION'  # +Z axis (toward the Sun) at azimuth 50°, elevation 40°
    sun.rotation_quaternion = Vector(unit(50.0, 40.0)).to_track_quat('Z', 'Y')
    cam = bpy.data.objects.new("Observer", bpy.data.cameras.new("Observer"))
    scene.collection.objects.link(cam)
    cam.data.clip_start, cam.data.clip_end = 10.0, 10000.0
    cam.location = tuple(2000.0 * c for c in unit(-50.0, 20.0))  # phase angle 84.5°
    track = cam.constraints.new('TRACK_TO')
    track.target = root
    track.track_axis, track.up_axis = 'TRACK_NEGATIVE_Z', 'UP_Y'
    scene.camera = cam
    s = scene.leopol
    s.sun, s.observer = sun, cam
    s.pixels_x = s.pixels_y = 512
    s.pixel_pitch_um, s.focal_length_mm = 6.5, 800.0  # drives the camera (Eqs. 13-14)
    s.output_dir = "//leopol_out/"
    s.contrast_reference = bpy.data.materials["Body_Al"]
    return finish_scene(scene, bus, out, "build_sample_satellite")


def satellite_root(scene, attitudes: dict) -> bpy.types.Object:
    """The "Satellite" empty every part hangs from, with the named ``attitudes`` (the
    ``leopol_attitudes`` property that ``leopol.set_attitude`` reads)."""
    root = bpy.data.objects.new("Satellite", None)
    scene.collection.objects.link(root)
    root.empty_display_size = 1.0
    root["leopol_attitudes"] = {k: list(v) for k, v in attitudes.items()}
    return root


def finish_scene(scene, bus, out: Path, label: str) -> Path:
    """The end of a sample-scene build: attitude 1 set, the bus selected and active, the file
    saved (compressed) to ``out``; prints its triangle and material counts."""
    sys.modules["leopol"].operators.attitude_ops.set_attitude(scene, "attitude_1")
    for obj in scene.objects:
        obj.select_set(obj is bus)
    bpy.context.view_layer.objects.active = bus
    bpy.context.view_layer.update()
    tris = sum(sum(len(p.vertices) - 2 for p in o.data.polygons)
               for o in scene.objects if o.type == 'MESH')
    out.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(out), compress=True)
    print(f"{label}: {out} ({tris} triangles, "
          f"{len(bpy.data.materials)} materials, Blender {bpy.app.version_string})")
    return out


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description="Build the sample satellite .blend")
    parser.add_argument("--out", default=str(HERE / "sample_satellite.blend"))
    build(Path(parser.parse_args(argv).out).resolve())


def script_args() -> list[str]:
    """Arguments after ``--`` (blender -b --python), or after the builder script run by Python
    with the bpy module (this one or another that imports it)."""
    if "--" in sys.argv:
        return sys.argv[sys.argv.index("--") + 1:]
    return sys.argv[1:] if Path(sys.argv[0]).suffix == ".py" else []


if __name__ == "__main__":
    main(script_args())

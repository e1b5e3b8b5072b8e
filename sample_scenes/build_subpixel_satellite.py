"""Build ``sample_scenes/subpixel_satellite.blend``: a satellite with parts thinner than a pixel.

The second benchmark model (issue 11): the renderer was not tuned on it, and several of its
parts are narrower than one pixel at the default framing, so no pixel centre may hit them —
what adaptive sampling and the S0 accuracy of few samples per pixel are tested against. Run like
``build_sample_satellite.py`` (the committed file is built with Blender 3.4, which every later
version opens)::

    blender -b --factory-startup --python sample_scenes/build_subpixel_satellite.py [-- --out F]
    .venv/bin/python sample_scenes/build_subpixel_satellite.py [--out F]

View: an orthographic camera (``ortho_scale`` 8 m over 512 px: one pixel is 15.6 mm) 100 m away
toward azimuth -50°, elevation 20°; a SUN toward azimuth 50°, elevation 40° (phase angle 84.5°).
The model (metres; body frame +X mesh-reflector side, ±Y wings, +Z antenna), deterministic,
≈ 2800 triangles, under the empty ``Satellite`` (attitude ``attitude_1``: XYZ Euler (0, -35, -5)°,
the wings' cells 7° from the Sun-observer bisector, as the sample satellite):

=================  ===================  ====================================================
object             material (preset)    size against the 15.6 mm pixel
=================  ===================  ====================================================
Bus                MLI_Au (Au),         1.0 × 1.0 × 1.4 m box, rippled MLI sides (±1 cm),
                   Body_Al (Al)         aluminium top and bottom
Wing_L, Wing_R     SolarCell_Si (Si,    3.5 × 1.1 m panels, 12 × 4 cells; the 1 cm gaps
                   σ 0.25), Panel_Back  between cells are 0.64 px
                   (Kapton)
Truss_L, Truss_R   Strut_Ti (Ti)        bus-to-wing trusses of 12 mm square struts (0.77 px),
                                        four longerons and four diagonals each
Antenna            Antenna_Al (Al)      2.0 m whip, 8 mm across (0.51 px), and two 1.2 m
                                        dipole arms of 6 mm (0.38 px)
Mesh               Mesh_Au (Au, σ 0.1)  1.6 × 1.6 m wire-mesh reflector on the +X side: a
                                        21 × 21 grid of 5 mm bars (0.32 px) at 8 cm pitch
MeshBoom           Strut_Ti (Ti)        four 12 mm struts from the bus to the mesh frame
Magnetometer       Body_Al (Al)         2.5 m boom of 10 mm with a 6 cm sensor cube
=================  ===================  ====================================================

Every material is specular (no diffuse albedo), so Mitsuba's ``roughconductor`` renders the same
materials (``bench/bench_e2e.py``).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import bpy
from mathutils import Vector

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from build_sample_satellite import (  # noqa: E402  (also registers this checkout as leopol)
    box_parts,
    finish_scene,
    grid_face,
    load_addon,
    merge,
    mesh_object,
    satellite_root,
    script_args,
    unit,
)

ATTITUDES = {"attitude_1": (0.0, -35.0, -5.0)}
CELL_SIGMA = 0.25
ORTHO_SCALE_M = 8.0
MATERIALS = {  # name: (leopol preset, sigma override or None, viewport RGBA)
    "MLI_Au": ("Au", None, (0.85, 0.65, 0.2, 1.0)),
    "Body_Al": ("Al", None, (0.75, 0.75, 0.78, 1.0)),
    "SolarCell_Si": ("Si", CELL_SIGMA, (0.05, 0.08, 0.25, 1.0)),
    "Panel_Back": ("Kapton", None, (0.7, 0.4, 0.1, 1.0)),
    "Strut_Ti": ("Ti", None, (0.55, 0.55, 0.6, 1.0)),
    "Antenna_Al": ("Al", 0.1, (0.9, 0.9, 0.9, 1.0)),
    "Mesh_Au": ("Au", 0.1, (0.95, 0.8, 0.3, 1.0)),
}


def _frame(axis: Vector) -> tuple[Vector, Vector]:
    """Two unit vectors u, v with (u, v, axis) right-handed and orthonormal."""
    helper = Vector((0, 0, 1)) if abs(axis.z) < 0.9 else Vector((1, 0, 0))
    u = helper.cross(axis).normalized()
    return u, axis.cross(u).normalized()


def prism(p0, p1, radius: float, sides: int = 4, cap: bool = True):
    """A closed prism of ``sides`` faces from p0 to p1 (circumradius ``radius``), outward
    quads and end caps; (verts, faces)."""
    a, b = Vector(p0), Vector(p1)
    axis = (b - a).normalized()
    u, v = _frame(axis)
    verts = []
    for end in (a, b):
        for s in range(sides):
            t = 2 * math.pi * (s + 0.5) / sides
            verts.append(tuple(end + radius * (math.cos(t) * u + math.sin(t) * v)))
    faces = [(s, (s + 1) % sides, (s + 1) % sides + sides, s + sides) for s in range(sides)]
    if cap:
        faces.append(tuple(reversed(range(sides))))
        faces.append(tuple(range(sides, 2 * sides)))
    return verts, faces


def bars(segments, radius: float, sides: int = 4):
    """merge() parts of prisms along (p0, p1) segments, material slot 0."""
    return [(*prism(p0, p1, radius, sides), 0) for p0, p1 in segments]


def square_half(width: float) -> float:
    """Circumradius of a square prism ``width`` across its faces."""
    return width / math.sqrt(2.0)


def build(out: Path) -> Path:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    load_addon()
    scene = bpy.context.scene
    scene.name = "SubpixelSatellite"
    for name, (preset, sigma, color) in MATERIALS.items():
        mat = bpy.data.materials.new(name)
        mat.diffuse_color = color
        mat.leopol.enabled = True
        mat.leopol.preset = preset
        if sigma is not None:
            mat.leopol.sigma = sigma

    root = satellite_root(scene, ATTITUDES)

    v, f, m = merge(box_parts((1.0, 1.0, 1.4), (0, 0, 0), 0, 1, n=12, ripple=0.01))
    bus = mesh_object("Bus", v, f, ["MLI_Au", "Body_Al"], m, root)

    strut = square_half(0.012)
    for side, sign in (("L", 1.0), ("R", -1.0)):
        parts = []
        for ci in range(12):  # 12 × 4 cells with 1 cm gaps on the panel's +X face
            for cj in range(4):
                y0 = 3.5 / 12 * ci + 0.005
                z0 = -0.55 + 1.1 / 4 * cj + 0.005
                pv, pf = grid_face((0.016, y0, z0), (0, 3.5 / 12 - 0.01, 0),
                                   (0, 0, 1.1 / 4 - 0.01), 1, 1)
                parts.append((pv, pf, 0))
        v, f, m = merge(parts + box_parts((0.03, 3.5, 1.1), (0, 1.75, 0), 1, 1, n=1))
        if sign < 0:  # mirror to -Y, keeping faces outward
            v = [(x, -y, z) for x, y, z in v]
            f = [tuple(reversed(face)) for face in f]
        mesh_object(f"Wing_{side}", v, f, ["SolarCell_Si", "Panel_Back"], m, root,
                    location=(0, sign * 0.9, 0))
        # truss from the bus side (y = ±0.5) to the wing root (y = ±0.9): four longerons at
        # the corners of a 0.3 × 0.6 m frame and four diagonals
        y0, y1 = 0.5 * sign, 0.9 * sign
        corners = [(x, z) for x in (-0.15, 0.15) for z in (-0.3, 0.3)]
        segs = [((x, y0, z), (x, y1, z)) for x, z in corners]
        segs += [((-0.15, y0, -0.3), (0.15, y1, 0.3)), ((0.15, y0, -0.3), (-0.15, y1, 0.3)),
                 ((-0.15, y0, 0.3), (-0.15, y1, -0.3)), ((0.15, y0, 0.3), (0.15, y1, -0.3))]
        v, f, m = merge(bars(segs, strut))
        mesh_object(f"Truss_{side}", v, f, ["Strut_Ti"], m, root)

    # whip antenna on the top face and two dipole arms under the bus
    segs = [((0.2, 0.2, 0.7), (0.2, 0.2, 2.7))]
    v, f, m = merge(bars(segs, 0.004, sides=6)
                    + bars([((-0.2, -0.2, -0.7), (-0.2 + 0.85, -0.2 - 0.85, -1.1)),
                            ((-0.2, -0.2, -0.7), (-0.2 - 0.85, -0.2 + 0.85, -1.1))],
                           0.003, sides=6))
    mesh_object("Antenna", v, f, ["Antenna_Al"], m, root)

    # wire-mesh reflector: a 1.6 m square frame of 21 × 21 bars in the plane x = 1.3, on a
    # boom of four struts from the bus's +X face
    x_mesh, half, n_bars = 1.3, 0.8, 21
    bar_r = square_half(0.005)
    segs = []
    for i in range(n_bars):
        c = -half + 2 * half * i / (n_bars - 1)
        segs.append(((x_mesh, c, -half), (x_mesh, c, half)))  # vertical bars
        segs.append(((x_mesh + 0.006, -half, c), (x_mesh + 0.006, half, c)))  # horizontal
    v, f, m = merge(bars(segs, bar_r))
    mesh_object("Mesh", v, f, ["Mesh_Au"], m, root)
    segs = [((0.5, y, z), (x_mesh - 0.01, 1.6 * y, 1.6 * z))
            for y in (-0.3, 0.3) for z in (-0.3, 0.3)]
    v, f, m = merge(bars(segs, strut))
    mesh_object("MeshBoom", v, f, ["Strut_Ti"], m, root)

    # magnetometer boom toward -X from the top edge, with its sensor cube
    v, f, m = merge(bars([((-0.5, 0.0, 0.6), (-3.0, 0.0, 1.2))], 0.005, sides=6)
                    + box_parts((0.06, 0.06, 0.06), (-3.03, 0.0, 1.21), 0, 0))
    mesh_object("Magnetometer", v, f, ["Body_Al"], m, root)

    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", 'SUN'))
    scene.collection.objects.link(sun)
    sun.data.energy = 5.0
    sun.rotation_mode = 'QUATERNION'
    sun.rotation_quaternion = Vector(unit(50.0, 40.0)).to_track_quat('Z', 'Y')
    cam = bpy.data.objects.new("Observer", bpy.data.cameras.new("Observer"))
    scene.collection.objects.link(cam)
    cam.data.type = 'ORTHO'
    cam.data.ortho_scale = ORTHO_SCALE_M
    cam.data.clip_start, cam.data.clip_end = 1.0, 1000.0
    cam.location = tuple(100.0 * c for c in unit(-50.0, 20.0))
    track = cam.constraints.new('TRACK_TO')
    track.target = root
    track.track_axis, track.up_axis = 'TRACK_NEGATIVE_Z', 'UP_Y'
    scene.camera = cam
    s = scene.leopol
    s.sun, s.observer = sun, cam
    s.pixels_x = s.pixels_y = 512
    scene.render.resolution_x = scene.render.resolution_y = 512
    scene.render.resolution_percentage = 100
    s.output_dir = "//leopol_out/"
    s.contrast_reference = bpy.data.materials["Body_Al"]
    return finish_scene(scene, bus, out, "build_subpixel_satellite")


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description="Build the sub-pixel satellite .blend")
    parser.add_argument("--out", default=str(HERE / "subpixel_satellite.blend"))
    build(Path(parser.parse_args(argv).out).resolve())


if __name__ == "__main__":
    main(script_args())

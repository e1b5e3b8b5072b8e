"""A small articulated satellite as a portable scene, and campaign specs around it (tests).

Bus: a 1 m Al cube (preset "Al") centred on the origin; two 1 m × 2 m solar wings along body
±Y (cells "Si" facing body −Z, i.e. zenith for a nadir-pointing bus, Kapton behind), hinged
about body +Y through the bus centre, exported at wing angle 0. 28 triangles.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from leopol_addon.campaign.scene_file import MaterialEntry, PortableScene, save_scene
from leopol_addon.imaging.lightcurve import ArticulatedGeometry, Hinge
from leopol_addon.imaging.scene import SceneGeometry
from leopol_addon.optics.materials import get_material
from leopol_addon.optics.spec import SurfaceOptics
from leopol_addon.orbit.passes import get_observatory

ROOT = Path(__file__).resolve().parents[1]
TLE_FILE = ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle"


def _box(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[lo[0] if i & 1 == 0 else hi[0], lo[1] if i & 2 == 0 else hi[1],
                   lo[2] if i & 4 == 0 else hi[2]] for i in range(8)])
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    t = []
    for a, b, c, d in quads:
        t += [(a, b, c), (a, c, d)]
    return v, np.array(t)


def _optics(name: str, preset: str, wavelength_nm: float = 550.0) -> MaterialEntry:
    m = get_material(preset)
    n, k = m.nk(wavelength_nm)
    return MaterialEntry(SurfaceOptics(name, float(n), float(k), 0.2 if preset == "Al" else 0.1,
                                       0.0), preset, {"preset": preset, "enabled": True})


def small_satellite() -> PortableScene:
    verts, tris, mats = [], [], []
    v, t = _box([-0.5, -0.5, -0.5], [0.5, 0.5, 0.5])
    verts.append(v)
    tris.append(t)
    mats.append(np.zeros(len(t), int))
    hinges = []
    offset = len(v)
    for side in (+1, -1):
        y0, y1 = sorted((side * 0.6, side * 2.6))
        z = -0.05
        quad = np.array([[-0.5, y0, z], [0.5, y0, z], [0.5, y1, z], [-0.5, y1, z]])
        front = np.array([[0, 2, 1], [0, 3, 2]])  # normal -Z (cells toward zenith)
        back = front[:, ::-1]
        q2 = quad + [0, 0, 0.1]
        verts += [quad, q2]
        tris += [front + offset, back + offset + 4]
        mats += [np.full(2, 1), np.full(2, 2)]
        hinges.append(Hinge(f"Wing{'+' if side > 0 else '-'}",
                            np.arange(offset, offset + 8), [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
        offset += 8
    base = SceneGeometry(np.concatenate(verts), np.concatenate(tris), np.concatenate(mats),
                         (_optics("Bus", "Al").optics, _optics("Cells", "Si").optics,
                          _optics("Kapton", "Kapton").optics),
                         object_index=np.concatenate([np.zeros(12, int), np.full(8, 1)]),
                         object_names=("Bus", "Wings"))
    mats_e = (_optics("Bus", "Al"), _optics("Cells", "Si"), _optics("Kapton", "Kapton"))
    lines = TLE_FILE.read_text().splitlines()
    i = lines.index("ISS (ZARYA)")
    return PortableScene(ArticulatedGeometry(base, tuple(hinges)), mats_e,
                         hinge_theta0_rad=(0.0, 0.0), model_to_body=np.eye(3),
                         wavelength_nm=550.0, tles=(("ISS (ZARYA)", lines[i + 1],
                                                     lines[i + 2]),),
                         observatories=(get_observatory("Siding Spring"),),
                         source="tests/campaign_scenes.py")


SPEC = """\
version = 1
name = "test"
scene = "sat.leopol-scene.npz"
output = "out"
wavelengths_nm = [550.0]

[window]
start = "2024-10-07T00:00:00Z"
end = "2024-10-09T00:00:00Z"
step_s = {step_s}
min_el_deg = 10.0
visible_only = false

[[satellites]]
tle = "{tle}"
names = ["ISS (ZARYA)"]

[[sites]]
preset = "Siding Spring"

[[sites]]
name = "Equator"
lat_deg = 0.0
lon_deg = 150.0
height_m = 0.0

[[attitudes]]
name = "nadir"
mode = "nadir"

[[attitudes]]
name = "tracking"
mode = "sun_pointing"

[lightcurve]
pixels_across = 16
"""


def write_campaign(folder: Path, step_s: float = 90.0, extra: str = "",
                   spec_text: str | None = None) -> Path:
    """The small satellite and a spec (2 days, 2 sites, 2 attitudes) in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    save_scene(small_satellite(), folder / "sat.leopol-scene.npz")
    text = spec_text if spec_text is not None else SPEC.format(step_s=step_s, tle=TLE_FILE)
    path = folder / "spec.toml"
    path.write_text(text + extra)
    return path

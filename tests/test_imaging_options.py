"""RenderOptions (one set of defaults, validation naming the parameter) and the RenderRecord
of a render (its flat JSON-able form, the counts it reports against what was cast)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.imaging import meshes
from leopol_addon.imaging.camera import Camera, rotation_from_view
from leopol_addon.imaging.lights import DirectionalLight
from leopol_addon.imaging.options import RenderOptions, option_default
from leopol_addon.imaging.raycast import NumpyCaster
from leopol_addon.imaging.record import STAGES, RenderRecord
from leopol_addon.imaging.render import render_stokes
from leopol_addon.optics.spec import SurfaceOptics

AL = SurfaceOptics("Al", 1.015, 6.627, 0.3)


def test_option_default_is_the_dataclass_default():
    opts = RenderOptions()
    for f in dataclasses.fields(RenderOptions):
        assert option_default(f.name) == getattr(opts, f.name)
    with pytest.raises(LeopolError, match="no option 'spp'"):
        option_default("spp")


@pytest.mark.parametrize("kwargs,name", [
    ({"samples": 0}, "samples"), ({"samples": 1.5}, "samples"), ({"samples": 65}, "samples"),
    ({"fidelity": "exact"}, "fidelity"), ({"fidelity_tolerance_deg": -1}, "fidelity_tolerance"),
    ({"backend": "optix"}, "backend"), ({"pbrdf": "smith"}, "pbrdf"),
    ({"memory_limit_mb": 0}, "memory_limit_mb"), ({"chunk_rays": 100}, "chunk_rays"),
    ({"threads": 3}, "threads"), ({"smooth_shading": True, "fidelity": "per_face"},
                                  "smooth_shading"),
])
def test_bad_options_name_the_parameter(kwargs, name):
    with pytest.raises(LeopolError, match=name):
        RenderOptions(**kwargs)


def test_record_counts_what_the_caster_was_asked_and_serialises_flat():
    """The record's ray counts equal the rays the caster received (a counting wrapper), its
    timings have one entry per stage, and to_dict() is flat and JSON-able."""
    scene = meshes.merge([meshes.box((0, 0, 0), (1.0, 0.6, 0.4))], [AL])
    caster = NumpyCaster(scene)
    seen = {"primary": 0, "shadow": 0}

    class Counting:
        def __getattr__(self, name):
            return getattr(caster, name)

        def cast_raw(self, o, d, need_t=True):
            seen["primary"] += len(o)
            return caster.cast_raw(o, d, need_t)

        def occluded_raw(self, o, d, t_max=np.inf):
            seen["shadow"] += len(o)
            return caster.occluded_raw(o, d, t_max)

    kv = np.array([0.6, -0.5, 0.62]) / np.linalg.norm([0.6, -0.5, 0.62])
    cam = Camera(5 * kv, rotation_from_view(kv), 48, 40, projection="orthographic",
                 ortho_scale=2.0)
    light = DirectionalLight([-0.3, 0.4, 0.85])
    first = render_stokes(scene, cam, light, RenderOptions(samples=3), caster=caster)
    assert first.stats.timings["build"] > 0  # the per-scene tables
    img = render_stokes(scene, cam, light, RenderOptions(samples=3), caster=Counting())
    rec = img.stats
    assert isinstance(rec, RenderRecord) and img.record is rec
    # Primary rays = first pass + refined pixels × 9 (adaptive 3×3); every other query of
    # the caster is a shadow ray (shading or the adaptive pass's shadow boundaries).
    assert rec.rays_primary == rec.pixels_cast + 9 * rec.refined_pixels
    assert rec.rays_primary + rec.rays_shadow == seen["primary"] + seen["shadow"]
    assert seen["shadow"] > 0 and 0 < rec.refined_pixels < rec.pixels_cast
    assert tuple(rec.timings) == STAGES and rec.timings["build"] == 0.0  # both ready
    d = rec.to_dict()
    assert d == img.metadata["render"]
    assert json.loads(json.dumps(d)) == d
    for key, value in d.items():
        assert isinstance(value, str | int | float | bool | list | None), key
        if isinstance(value, list):
            assert all(not isinstance(x, dict) for x in value), key
    assert d["option_samples"] == 3 and d["option_adaptive"] is True
    assert d["caster"] == "numpy" and d["fidelity"] == "per_face"
    assert d["rays_total"] == rec.rays_total

"""The polarized-diffuse base (``pplastic_mueller``) against Mitsuba 3's ``pplastic`` (issue 17).

Same frame mapping as tests/test_optics_mitsuba.py: Mitsuba (``scalar_spectral_polarized``,
constant spectra) evaluates ``bsdf.eval`` in the local frame (z = normal) with ``si.wi`` toward
the observer (leopol's k_v) and ``wo`` toward the light (k_s); its Mueller matrix maps the
incident Stokes vector in the basis with x = ``stokes_basis(-wo)`` to the reflected one in the
basis x = ``stokes_basis(wi)``; leopol evaluates in a randomly rotated world frame with those bases.

Mitsuba's value contains the foreshortening cos θ_s and, in its specular component, Smith's G in
its rational Beckmann fit (:func:`bench.mitsuba_ref.mitsuba_smith_g1`, not leopol's exact
erfcx form): the two components are asked for separately (``ctx.component`` 0 = glossy,
1 = diffuse); the specular is compared with leopol's paper-mode specular times Mitsuba's G, the
diffuse with leopol's diffuse term, and the sum through S0, DOP and AoP of unpolarized input.
Mitsuba's ``eta`` is the binder index n (k = 0), ``alpha = √2 σ``, ``diffuse_reflectance`` ρd.

Tolerances: float32 (Mitsuba's precision): S0 and every element to 2e-5 relative to M00, DOP
to 2e-5 absolute, AoP to 0.01° where DOP > 1e-3.
"""

from __future__ import annotations

import numpy as np
import pytest
from mitsuba_cases import LOBE_LIMIT, direction, mi_fixture, random_rotation  # noqa: F401

from bench.mitsuba_ref import mitsuba_smith_g1
from leopol_addon.optics.models import pplastic_mueller
from leopol_addon.optics.pbrdf import PAPER_MODE, PBRDFOptions, facet_geometry, pbrdf_mueller
from leopol_addon.optics.stokes import aop_deg, dolp

pytestmark = pytest.mark.mitsuba

N_CASES = 40
RTOL = 2e-5
DIFFUSE_ONLY = PBRDFOptions(shadowing="none", diffuse=True)




def _cases():
    rng = np.random.default_rng(20261220)
    cases = []
    while len(cases) < N_CASES:
        th_i, th_r = np.radians(rng.uniform(0.0, 85.0, size=2))
        ph_i, ph_r = rng.uniform(0.0, 2 * np.pi, size=2)
        sigma = float(rng.uniform(0.05, 0.5))
        n = float(rng.uniform(1.2, 2.2))
        rho = float(rng.uniform(0.05, 1.0))
        wo, wi = direction(th_i, ph_i), direction(th_r, ph_r)
        c2 = float(facet_geometry(wo, wi, np.array([0.0, 0.0, 1.0])).cos_alpha) ** 2
        if (1.0 - c2) / c2 / (2 * sigma ** 2) > LOBE_LIMIT:
            continue
        cases.append((n, sigma, rho, wo, wi, random_rotation(rng)))
    return cases


CASES = _cases()



def _mitsuba(mi, n, sigma, rho, wo, wi, component):
    bsdf = mi.load_dict({"type": "pplastic", "distribution": "beckmann",
                         "alpha": float(np.sqrt(2.0) * sigma), "eta": n,
                         "diffuse_reflectance": rho, "sample_visible": False})
    si = mi.SurfaceInteraction3f()
    si.p = mi.Point3f(0.0, 0.0, 0.0)
    si.n = mi.Normal3f(0.0, 0.0, 1.0)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0.0, 0.0, 1.0))
    si.wavelengths = [550.0, 550.0, 550.0, 550.0]
    si.wi = mi.Vector3f(*wi)
    ctx = mi.BSDFContext(mi.TransportMode.Radiance)
    ctx.component = component
    m = np.array(bsdf.eval(ctx, si, mi.Vector3f(*wo)), dtype=float)
    assert np.ptp(m, axis=-1).max() == 0.0
    x_in = np.array(mi.mueller.stokes_basis(mi.Vector3f(*(-wo))), dtype=float)
    x_out = np.array(mi.mueller.stokes_basis(mi.Vector3f(*wi)), dtype=float)
    return m[..., 0] / wo[2], x_in / np.linalg.norm(x_in), x_out / np.linalg.norm(x_out)


@pytest.mark.parametrize("case", range(N_CASES))
def test_pplastic_matches_mitsuba(mi, case):
    n, sigma, rho, wo, wi, q = CASES[case]
    spec_mi, x_in, x_out = _mitsuba(mi, n, sigma, rho, wo, wi, 0)
    diff_mi, _, _ = _mitsuba(mi, n, sigma, rho, wo, wi, 1)
    bases = {"in_basis": (q @ x_in, q @ np.cross(-wo, x_in)),
             "out_basis": (q @ x_out, q @ np.cross(wi, x_out))}
    geo = (q @ wo, q @ wi, q @ np.array([0.0, 0.0, 1.0]), n, 0.0, sigma)
    spec = pbrdf_mueller(*geo, options=PAPER_MODE, **bases)
    diff = pplastic_mueller(*geo, diffuse_albedo=rho, options=DIFFUSE_ONLY, **bases) - spec
    g = mitsuba_smith_g1(wo[2], sigma) * mitsuba_smith_g1(wi[2], sigma)
    scale = diff_mi[0, 0]
    assert scale > 0 and diff[0, 0] == pytest.approx(scale, rel=RTOL)
    np.testing.assert_allclose(diff, diff_mi, rtol=0, atol=RTOL * scale)
    np.testing.assert_allclose(spec * g, spec_mi, rtol=0, atol=RTOL * spec_mi[0, 0] + 1e-30)
    total_leo = (spec * g + diff)[:, 0]
    total_mi = (spec_mi + diff_mi)[:, 0]
    assert total_leo[0] == pytest.approx(total_mi[0], rel=RTOL)
    assert float(dolp(total_leo)) == pytest.approx(float(dolp(total_mi)), abs=RTOL)
    if dolp(total_mi) > 1e-3:
        d = (float(aop_deg(total_leo)) - float(aop_deg(total_mi)) + 90.0) % 180.0 - 90.0
        assert abs(d) < 0.01


def test_pplastic_cases_cover_grazing_and_every_side():
    th_i = np.degrees([np.arccos(c[3][2]) for c in CASES])
    th_r = np.degrees([np.arccos(c[4][2]) for c in CASES])
    assert th_i.max() > 70 and th_r.max() > 70 and min(th_i.min(), th_r.min()) < 15

"""Cross-check of leopol's pBRDF against Mitsuba 3's polarized ``roughconductor`` (issue 2).

Mitsuba (``scalar_spectral_polarized``, constant η, k so every wavelength is the same) evaluates
``bsdf.eval(ctx, si, wo)`` in the local shading frame (z = macro normal). With
``TransportMode::Radiance`` its ``si.wi`` points toward the observer (leopol's ``k_v``) and ``wo``
toward the light (leopol's ``k_s``). The returned Mueller matrix maps a Stokes vector of the
incident beam (propagating along ``-wo``) expressed in the basis with x-axis
``mueller.stokes_basis(-wo)`` to the reflected beam (propagating along ``wi``) in the basis with
x-axis ``mueller.stokes_basis(wi)``; Mitsuba's bases are right-handed with the propagation
direction (``y = forward × x``, ``x × y = forward``), as leopol's are.

Frame mapping used here: draw k_s, k_v in the local frame, ask Mitsuba for its two basis x-axes,
then rotate everything by a random proper rotation Q into a "world" frame for leopol:
``k_s = Q·wo``, ``k_v = Q·wi``, ``normal = Q·ẑ``, ``in_basis = (Q·x_in, Q·((-wo) × x_in))``,
``out_basis = (Q·x_out, Q·(wi × x_out))``. Then both Mueller matrices act between the same
physical bases and must agree element by element.

Mitsuba's value is ``D·G·M_F/(4 cos θ_v)`` = ``f · G · cos θ_s`` (its eval includes the
foreshortening cosine of the light direction and Smith's G = G1(k_s)·G1(k_v) in its rational
Beckmann fit, :func:`bench.mitsuba_ref.mitsuba_smith_g1`); we divide both out.

Tolerances (Mitsuba computes in float32): M00 to 1e-5 relative, every M_ij/M00 to 1e-5
absolute. Geometries are random with θi, θr up to 80° and any azimuth; those far down the lobe
(``tan²α/2σ² > 12``, i.e. D < 6e-6 of its peak) are redrawn, because there float32's rounding of
the exponent alone exceeds the tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
from mitsuba_cases import LOBE_LIMIT, direction, mi_fixture, random_rotation  # noqa: F401

from bench.mitsuba_ref import mitsuba_smith_g1
from leopol_addon.optics.pbrdf import facet_geometry, pbrdf_mueller

pytestmark = pytest.mark.mitsuba

#: n + ik at 550 nm (physics.md §8): metals incl. n < 1 (Au, Mg, Al), semiconductors, dielectrics.
MATERIALS = {
    "Al": (1.015, 6.627),
    "Mg": (0.806, 4.933),
    "Au": (0.424, 2.472),
    "Ti": (2.542, 3.435),
    "Si": (4.077, 0.0280),
    "GaAs": (4.061, 0.300),
    "fused_silica": (1.45991, 0.0),
    "Kapton": (1.830, 0.0),
    "glass": (1.5, 0.0),
}
N_CASES = 48
RTOL_M00 = 1e-5
ATOL_NORMALISED = 1e-5




def _cases():
    rng = np.random.default_rng(20240611)
    names = list(MATERIALS)
    cases = []
    while len(cases) < N_CASES:
        th_i, th_r = np.radians(rng.uniform(0.0, 80.0, size=2))
        ph_i, ph_r = rng.uniform(0.0, 2 * np.pi, size=2)
        sigma = float(rng.uniform(0.05, 0.5))
        wo, wi = direction(th_i, ph_i), direction(th_r, ph_r)
        g = facet_geometry(wo, wi, np.array([0.0, 0.0, 1.0]))
        c2 = float(g.cos_alpha) ** 2
        if (1.0 - c2) / c2 / (2 * sigma ** 2) > LOBE_LIMIT:
            continue
        name = names[len(cases) % len(names)]
        cases.append((name, sigma, wo, wi, random_rotation(rng)))
    return cases


CASES = _cases()



def _mitsuba_eval(mi, n, k, sigma, wo, wi):
    """(Mueller (4, 4), x_in, x_out) of Mitsuba's roughconductor in its implicit local bases."""
    bsdf = mi.load_dict({"type": "roughconductor", "distribution": "beckmann",
                         "alpha": float(np.sqrt(2.0) * sigma), "eta": n, "k": k,
                         "sample_visible": False})
    si = mi.SurfaceInteraction3f()
    si.p = mi.Point3f(0.0, 0.0, 0.0)
    si.n = mi.Normal3f(0.0, 0.0, 1.0)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0.0, 0.0, 1.0))
    si.wavelengths = [550.0, 550.0, 550.0, 550.0]
    si.wi = mi.Vector3f(*wi)
    ctx = mi.BSDFContext(mi.TransportMode.Radiance)
    m = np.array(bsdf.eval(ctx, si, mi.Vector3f(*wo)), dtype=float)  # (row, col, wavelength)
    assert np.ptp(m, axis=-1).max() == 0.0  # constant spectra: all wavelengths identical
    x_in = np.array(mi.mueller.stokes_basis(mi.Vector3f(*(-wo))), dtype=float)
    x_out = np.array(mi.mueller.stokes_basis(mi.Vector3f(*wi)), dtype=float)
    return m[..., 0], x_in, x_out


@pytest.mark.parametrize("case", range(N_CASES))
def test_pbrdf_matches_mitsuba_roughconductor(mi, case):
    name, sigma, wo, wi, q = CASES[case]
    n, k = MATERIALS[name]
    m_mi, x_in, x_out = _mitsuba_eval(mi, n, k, sigma, wo, wi)
    x_in, x_out = x_in / np.linalg.norm(x_in), x_out / np.linalg.norm(x_out)
    # Mitsuba's bases are ⟂ to their beams and right-handed (y = forward × x).
    assert abs(x_in @ wo) < 1e-6 and abs(x_out @ wi) < 1e-6
    y_in, y_out = np.cross(-wo, x_in), np.cross(wi, x_out)

    g = mitsuba_smith_g1(wo[2], sigma) * mitsuba_smith_g1(wi[2], sigma)
    expected = m_mi / (g * wo[2])

    m_leo = pbrdf_mueller(q @ wo, q @ wi, q @ np.array([0.0, 0.0, 1.0]), n, k, sigma,
                          in_basis=(q @ x_in, q @ y_in), out_basis=(q @ x_out, q @ y_out))
    assert m_leo[0, 0] > 0
    assert m_leo[0, 0] == pytest.approx(expected[0, 0], rel=RTOL_M00), (name, sigma)
    np.testing.assert_allclose(m_leo / m_leo[0, 0], expected / expected[0, 0], rtol=0,
                               atol=ATOL_NORMALISED, err_msg=f"{name} σ={sigma:.3f}")


def test_cases_cover_the_brief():
    """The random set spans grazing angles, every material and near-specular and far-lobe cases."""
    th_i = np.degrees([np.arccos(c[2][2]) for c in CASES])
    th_r = np.degrees([np.arccos(c[3][2]) for c in CASES])
    assert th_i.max() > 70 and th_r.max() > 70 and min(th_i.min(), th_r.min()) < 15
    assert {c[0] for c in CASES} == set(MATERIALS)

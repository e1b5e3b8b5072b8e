"""Where the model breaks (physics.md §7): outputs stay finite and honest; bad input is named."""

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.optics.fresnel import fresnel_reflectance
from leopol_addon.optics.pbrdf import (
    COS_FLOOR,
    PBRDFOptions,
    pbrdf_angles,
    pbrdf_mueller,
    pbrdf_stokes_unpolarized,
)
from leopol_addon.optics.spec import SIGMA_FLOOR, SurfaceOptics
from leopol_addon.optics.stokes import aop_deg, dolp

R = np.radians
AL = (1.015, 6.627)
Z = np.array([0.0, 0.0, 1.0])
ALL_OPTIONS = [PBRDFOptions(), PBRDFOptions("smith"), PBRDFOptions("smith", diffuse=True)]


@pytest.mark.parametrize("opts", ALL_OPTIONS)
def test_grazing_angles_finite(opts):
    th = R(np.array([89.0, 89.9, 89.9999, 90.0 - 1e-9, 90.0]))
    ti, tr = np.meshgrid(th, th)
    m = pbrdf_angles(ti, 0.0, tr, R(180), *AL, 0.2, diffuse_albedo=0.1, options=opts)
    assert np.all(np.isfinite(m))
    # The 1/cos factor is capped by COS_FLOOR, so f stays below D_max/(4 COS_FLOOR²) + ρ/π.
    assert np.all(np.abs(m) <= 1 / (2 * np.pi * 0.2**2) / (4 * COS_FLOOR**2) + 1)
    # Exactly 90° (cos evaluates to 6e-17) is on the horizon: masked to exactly 0.
    assert np.all(m[-1] == 0) and np.all(m[:, -1] == 0)
    assert np.all(np.isfinite(dolp(m[..., :, 0])))


def test_below_horizon_is_exactly_zero():
    k_s = np.array([0.0, 0.6, -0.8])
    m = pbrdf_mueller(k_s, [0.0, 0.0, 1.0], Z, *AL, 0.2)
    assert np.all(m == 0)
    s = pbrdf_stokes_unpolarized([0.3, 0.0, 0.95], [0.0, 0.9, -0.43], Z, *AL, 0.2,
                                 diffuse_albedo=0.5, options=PBRDFOptions(diffuse=True))
    assert np.all(s == 0)
    assert dolp(s) == 0.0 and np.isnan(aop_deg(s))


@pytest.mark.parametrize("theta", [0.0, 20.0, 70.0])
def test_exact_backscatter(theta):
    k = np.array([np.sin(R(theta)), 0.0, np.cos(R(theta))])
    m = pbrdf_mueller(k, k, Z, *AL, 0.3)
    assert np.all(np.isfinite(m))
    assert m[0, 0] > 0
    assert dolp(m[:, 0]) == pytest.approx(0.0, abs=1e-12)
    # E_out = a·E_in as 3-vectors: the result does not depend on the arbitrary facet s-vector.
    m2 = pbrdf_mueller(k + [0, 1e-13, 0], k, Z, *AL, 0.3)
    np.testing.assert_allclose(m, m2, rtol=1e-6, atol=1e-9 * m[0, 0])


def test_normal_incidence_theta_zero():
    m = pbrdf_angles(0.0, R(37), 0.0, R(123), *AL, 0.2)
    assert np.all(np.isfinite(m))
    m_vec = pbrdf_mueller(Z, Z, Z, *AL, 0.2)  # vector API falls back to the facet basis
    assert np.all(np.isfinite(m_vec))
    assert m_vec[0, 0] == pytest.approx(m[0, 0])


@pytest.mark.parametrize("sigma", [1e-12, 1e-6, SIGMA_FLOOR, 10.0, 100.0])
def test_sigma_extremes(sigma):
    geo = (R(30), 0.0, R(30), R(180))  # specular: the delta lobe's peak
    m = pbrdf_angles(*geo, *AL, sigma)
    assert np.all(np.isfinite(m)) and m[0, 0] > 0
    off = pbrdf_angles(R(30), 0.0, R(60), R(90), *AL, sigma)
    assert np.all(np.isfinite(off))
    if sigma <= SIGMA_FLOOR:  # clamped to the floor: identical to σ = floor
        np.testing.assert_allclose(m, pbrdf_angles(*geo, *AL, SIGMA_FLOOR))


def test_brewster_k_zero():
    b = np.arctan(1.5)
    m = pbrdf_angles(b, 0.0, b, R(180), 1.5, 0.0, 0.1)
    assert np.all(np.isfinite(m))
    assert dolp(m[:, 0]) == pytest.approx(1.0, abs=1e-9)
    rs, rp = fresnel_reflectance(np.cos(b), 1.5, 0.0)
    assert rp < 1e-20 < rs


def test_s0_to_zero_masked():
    s = np.array([[0.0, 0.0, 0.0, 0.0], [1e-300, 1e-300, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    d = dolp(s, threshold=1e-200)
    assert np.all(np.isfinite(d)) and d[0] == 0 and d[1] == 0
    a = aop_deg(s, threshold=1e-200)
    assert np.isnan(a[0]) and np.isnan(a[1]) and np.isnan(a[2])  # unpolarized: no angle


def test_never_nan_in_dop_random_valid_input():
    rng = np.random.default_rng(0)
    n = 20000
    ti, tr = rng.uniform(0, np.pi / 2, (2, n))
    pi, pr = rng.uniform(-10, 10, (2, n))
    sig = 10 ** rng.uniform(-8, 1.5, n)
    kk = rng.uniform(0, 10, n)
    nn = rng.uniform(0.01, 5, n)
    for opts in ALL_OPTIONS:
        m = pbrdf_angles(ti, pi, tr, pr, nn, kk, sig, diffuse_albedo=0.2, options=opts)
        assert np.all(np.isfinite(m))
        d = dolp(m[..., :, 0])
        assert np.all(np.isfinite(d)) and np.all(d <= 1 + 1e-9)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"k": -0.1}, "k"), ({"sigma": 0.0}, "sigma"), ({"sigma": -1.0}, "sigma"),
     ({"n": 0.0}, "n"), ({"n": float("nan")}, "n"), ({"diffuse_albedo": 1.5}, "diffuse_albedo")],
)
def test_invalid_constants_raise_naming_parameter(kwargs, name):
    args = {"n": 1.5, "k": 0.0, "sigma": 0.2, "diffuse_albedo": 0.0} | kwargs
    with pytest.raises(LeopolError, match=name):
        pbrdf_angles(R(30), 0.0, R(30), R(180), args["n"], args["k"], args["sigma"],
                     diffuse_albedo=args["diffuse_albedo"])
    with pytest.raises(LeopolError, match=name):
        SurfaceOptics("x", args["n"], args["k"], args["sigma"], args["diffuse_albedo"])


@pytest.mark.parametrize(
    ("angles", "name"),
    [((R(91), 0, R(30), 0), "theta_i"), ((R(-1), 0, R(30), 0), "theta_i"),
     ((R(30), 0, R(95), 0), "theta_r"), ((R(30), np.inf, R(30), 0), "phi_i"),
     ((R(30), 0, R(30), np.nan), "phi_r")],
)
def test_invalid_angles_raise(angles, name):
    with pytest.raises(LeopolError, match=name):
        pbrdf_angles(*angles, 1.5, 0.0, 0.2)


def test_invalid_vectors_and_options():
    with pytest.raises(LeopolError, match="k_s"):
        pbrdf_mueller([0.0, 0.0, 0.0], Z, Z, 1.5, 0.0, 0.2)
    with pytest.raises(LeopolError, match="normal"):
        pbrdf_mueller(Z, Z, [1.0, 2.0], 1.5, 0.0, 0.2)
    with pytest.raises(LeopolError, match="shadowing"):
        PBRDFOptions(shadowing="walter")
    with pytest.raises(LeopolError, match="out_basis"):
        x = np.array([1.0, 0, 0])
        pbrdf_mueller(Z, Z, Z, 1.5, 0, 0.2, out_basis=(x, np.array([0, -1.0, 0])))

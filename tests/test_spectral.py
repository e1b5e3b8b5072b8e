"""Band integration (issue 13 item 1): bands, the solar spectrum, the automatic wavelength count
against a brute-force 1 nm quadrature of the full pBRDF for every library material."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.optics.materials import get_material, list_materials
from leopol_addon.optics.pbrdf import PBRDFOptions, pbrdf_stokes_unpolarized
from leopol_addon.optics.spectral import (
    Band,
    brute_force_average,
    choose_wavelengths,
    get_band,
    load_band_file,
    solar_spectrum,
)

MATERIALS = [get_material(m) for m in list_materials()]


def _geometry(n: int = 24, seed: int = 3, sigma: float = 0.3):
    """(k_s, k_v) about a +Z normal, lit and seen, inside the specular lobe of rms slope
    ``sigma`` (k_v mirrors k_s about a facet tilted by ~sigma), and a camera basis per row."""
    rng = np.random.default_rng(seed)
    th = np.radians(rng.uniform(5.0, 70.0, n))
    ph = rng.uniform(0.0, 2 * np.pi, n)
    ks = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=1)
    h = np.column_stack([rng.normal(0.0, sigma, (n, 2)), np.ones(n)])
    h /= np.linalg.norm(h, axis=1)[:, None]
    kv = 2.0 * np.einsum("ij,ij->i", ks, h)[:, None] * h - ks
    kv[:, 2] = np.abs(kv[:, 2]) + 0.02
    kv /= np.linalg.norm(kv, axis=1)[:, None]
    x = np.cross([0.3, 0.2, 1.0], kv)
    x /= np.linalg.norm(x, axis=1)[:, None]
    y = np.cross(kv, x)
    return ks, kv, np.broadcast_to([0.0, 0.0, 1.0], (n, 3)), (x, y)


def _stokes_fn(mat, ks, kv, nrm, basis, opts):
    def evaluate(n, k):
        return pbrdf_stokes_unpolarized(ks, kv, nrm, n[0], k[0], mat.sigma,
                                        diffuse_albedo=mat.diffuse_albedo, options=opts,
                                        out_basis=basis)
    return evaluate


def _dop_aop(s):
    dop = np.hypot(s[..., 1], s[..., 2]) / s[..., 0]
    aop = 0.5 * np.degrees(np.arctan2(s[..., 2], s[..., 1]))
    return dop, aop


@pytest.mark.parametrize("band", ["V", "clear"])
@pytest.mark.parametrize("mat", MATERIALS, ids=[m.name for m in MATERIALS])
def test_band_integration_matches_1nm_quadrature(band, mat):
    """Auto-chosen wavelengths reproduce the 1 nm photon-weighted band average of the full
    pBRDF Stokes (S0 relative, DOP absolute within the tolerance; AoP within 0.05 deg)."""
    ks, kv, nrm, basis = _geometry(sigma=mat.sigma)
    opts = PBRDFOptions(shadowing="smith", diffuse=True)
    fn = _stokes_fn(mat, ks, kv, nrm, basis, opts)
    b = get_band(band)
    # the β of each row: the facet bisects k_s and k_v
    cos_beta = np.sqrt(np.clip((1.0 + np.einsum("ij,ij->i", ks, kv)) / 2.0, 0.0, 1.0))
    tol = 1e-3
    samp = choose_wavelengths(b, [mat], cos_beta, tolerance=tol)
    got = samp.integrate(fn)
    ref = brute_force_average(b, [mat], fn)
    assert np.all(np.abs(got[:, 0] - ref[:, 0]) <= tol * ref[:, 0] + 1e-300)
    seen = ref[:, 0] > 1e-9 * ref[:, 0].max()  # rows far outside a narrow lobe are 0
    assert seen.sum() >= 12
    dop_g, aop_g = _dop_aop(got[seen])
    dop_r, aop_r = _dop_aop(ref[seen])
    assert np.max(np.abs(dop_g - dop_r)) <= tol
    pol = dop_r > 1e-3
    d = (aop_g - aop_r + 90.0) % 180.0 - 90.0
    assert np.all(np.abs(d[pol]) < 0.05)
    assert samp.error[0] <= tol


def test_one_wavelength_is_not_enough_for_gold_in_the_clear_band():
    """The check above can fail: gold's reflectance changes strongly across 400–1000 nm, so
    one wavelength (the photon-weighted mean) misses the 1 nm band average by > 1 %, and the
    automatic choice takes more."""
    au = get_material("Au")
    ks, kv, nrm, basis = _geometry()
    fn = _stokes_fn(au, ks, kv, nrm, basis, PBRDFOptions())
    one = choose_wavelengths("clear", [au], count=1).integrate(fn)
    ref = brute_force_average(get_band("clear"), [au], fn)
    assert np.max(np.abs(one[:, 0] / ref[:, 0] - 1.0)) > 0.01
    assert choose_wavelengths("clear", [au]).count > 1


def test_constant_material_needs_one_wavelength():
    m = get_material("white_paint")  # a flat table
    assert choose_wavelengths("V", [m]).count == 1


def test_interface_free_material_needs_one_wavelength_without_nan():
    """n = 1, k = 0 reflects nothing at any β: the quadrature is exact with one wavelength
    (its relative error was 0/0 = NaN, which chose the largest count with a warning)."""
    import warnings

    from leopol_addon.optics.materials import Material

    m = Material.from_nk("interface-free", 1.0, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        samp = choose_wavelengths("V", [m, get_material("white_paint")])
    assert samp.count == 1


def test_sun_v_magnitude_from_e490_and_bessell_v():
    """The Sun's V magnitude from the shipped E-490 spectrum, Bessell's V and the Bessell et al.
    (1998) zero point is Willmer (2018)'s -26.76 within 0.02 mag."""
    assert abs(get_band("V").sun_magnitude() - (-26.76)) < 0.02


def test_solar_spectrum_integral_is_e490():
    """∫ F dλ over the shipped E-490 table (119.5 nm – 1000 µm) is E-490's solar constant,
    1366.1 W m⁻² (NREL, rredc.nrel.gov/solar/spectra/am0/), within 0.1 %."""
    sun = solar_spectrum()
    assert sun.wavelength_nm[0] == 119.5 and sun.wavelength_nm[-1] == 1.0e6
    assert sun.total() == pytest.approx(1366.1, rel=1e-3)


def test_radiometry_550nm_constant_is_e490():
    """The instrument's monochromatic 1.86 W m⁻² nm⁻¹ at 550 nm is the mean of the shipped
    E-490 1 nm bins over 540–560 nm (1.856) within 0.5 %."""
    from leopol_addon.imaging.instrument.radiometry import SOLAR_SPECTRAL_IRRADIANCE_550
    sun = solar_spectrum()
    m = (sun.wavelength_nm > 540.0) & (sun.wavelength_nm < 560.0)
    assert np.count_nonzero(m) == 20
    assert SOLAR_SPECTRAL_IRRADIANCE_550 == pytest.approx(sun.irradiance[m].mean(), rel=5e-3)


def test_photon_irradiance_matches_direct_sum():
    """photon_irradiance_sun = Σ F λ/(hc) · filter · QE over the grid (independent form)."""
    b = get_band("V")
    wl = b.wavelength_nm
    e_photon = 6.62607015e-34 * 299792458.0 / (wl * 1e-9)
    direct = np.sum(b.solar * b.filter * b.qe / e_photon)
    assert b.photon_irradiance_sun() == pytest.approx(direct, rel=1e-12)
    assert b.photon_irradiance_sun(2.0) == pytest.approx(direct / 4.0, rel=1e-12)


def test_quadrature_weights_and_nodes():
    b = get_band("R")
    nodes, w = b.quadrature(5)
    assert w.sum() == pytest.approx(1.0)
    assert np.allclose(w, 0.2)
    assert np.all(np.diff(nodes) > 0)
    n1, _ = b.quadrature(1)
    assert n1[0] == pytest.approx(b.effective_wavelength_nm)


def test_band_outside_material_table_is_refused():
    with pytest.raises(LeopolError, match="outside the data of material 'Al'"):
        choose_wavelengths("U", [get_material("Al")])


@pytest.mark.parametrize("body, match", [
    ("wavelength_nm,filter\n500,0.5\n510,-0.1\n520,0.2\n", "filter must be >= 0"),
    ("wavelength_nm,filter\n500,0.5\n490,0.4\n520,0.2\n", "strictly increasing"),
    ("wavelength_nm,filter\n500,50\n510,60\n", "fractions, not percent"),
    ("wavelength,filter\n500,0.5\n510,0.6\n", "column line"),
])
def test_bad_filter_files_are_refused(tmp_path, body, match):
    p = tmp_path / "mine.csv"
    p.write_text("# name: mine\n" + body)
    with pytest.raises(LeopolError, match=match) as err:
        load_band_file(p)
    assert str(p) in str(err.value)


def test_user_band_from_file(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text("# name: green\n# earth_albedo: 0.25\nwavelength_nm,filter,qe\n"
                 "500,0,0.5\n510,1,0.5\n540,1,0.5\n550,0,0.5\n")
    b = load_band_file(p)
    assert b.name == "green" and b.earth_albedo == 0.25 and b.zero_point == "AB"
    assert b.range_nm == (500.0, 550.0)
    assert 520 < b.effective_wavelength_nm < 530


def test_bad_albedo_refused():
    b = get_band("V")
    with pytest.raises(LeopolError, match="earth_albedo"):
        Band(b.name, b.wavelength_nm, b.filter, b.qe, b.solar, earth_albedo=1.5)


@pytest.mark.parametrize("shadowing,diffuse", [("smith", True), ("none", False)])
def test_wavelength_axis_equals_the_sum_over_wavelengths(shadowing, diffuse):
    """surface_stokes_unpolarized(spectral=...) (geometry once, Fresnel per wavelength) equals
    the weighted sum of one call per wavelength with each material's n, k at that node, for
    every model (Priest–Meier, pplastic, Maxwell–Beard) mixed in one call, with several k_s
    and k_v (per-row β) and with one k_s and k_v (one β: Fresnel once per material)."""
    from leopol_addon.optics.models import surface_stokes_unpolarized, with_constants

    names = ["Au", "cover_glass", "kapton_mli", "Si", "white_paint"]
    lib = [get_material(m) for m in names]
    mats = [m.optics(550.0) for m in lib]
    samp = choose_wavelengths("clear", lib, count=5)
    opts = PBRDFOptions(shadowing=shadowing, diffuse=diffuse)
    ks, kv, nrm, basis = _geometry(40, seed=7)
    rng = np.random.default_rng(1)
    nrm = nrm + rng.normal(0.0, 0.2, (40, 3))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    mixed = rng.integers(0, len(mats), 40)
    # mixed materials; and white paint alone (its n, k the same at every wavelength: the
    # sub-surface term evaluated once, times the weights' sum)
    for mi, (k_s, k_v, b) in itertools.product(
            (mixed, np.full(40, 4)),
            ((ks, kv, basis), (ks[0], kv[0], (basis[0][0], basis[1][0])))):
        got = surface_stokes_unpolarized(k_s, k_v, nrm, mats, mi, options=opts, out_basis=b,
                                         spectral=samp)
        want = sum(w * surface_stokes_unpolarized(k_s, k_v, nrm,
                                                  with_constants(mats, samp.n[j], samp.k[j]),
                                                  mi, options=opts, out_basis=b)
                   for j, w in enumerate(samp.weights))
        assert got.shape == (40, 4)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    s1 = choose_wavelengths("clear", lib[:1], count=3)  # one material, no material_index
    one = surface_stokes_unpolarized(ks, kv, nrm[:1], mats[0], options=opts, spectral=s1)
    want = sum(w * surface_stokes_unpolarized(ks, kv, nrm[:1],
                                              with_constants(mats[:1], s1.n[j], s1.k[j])[0],
                                              options=opts) for j, w in enumerate(s1.weights))
    assert one.shape == (40, 4)
    np.testing.assert_allclose(one, want, rtol=1e-12, atol=1e-15)


def test_wavelength_choice_is_cached_by_content():
    """The same band, materials (new but equal objects) and β give the same sampling object
    without recomputing; another tolerance or β set gives a new one."""
    a = choose_wavelengths("V", [get_material("Au"), get_material("Si")], [0.9, 0.5])
    b = choose_wavelengths(get_band("V"), [get_material("Au"), get_material("Si")], [0.5, 0.9])
    assert a is b
    c = choose_wavelengths("V", [get_material("Au"), get_material("Si")], [0.9, 0.4])
    d = choose_wavelengths("V", [get_material("Au"), get_material("Si")], [0.9, 0.5],
                           tolerance=1e-4)
    assert c is not a and d is not a and d.count >= a.count
    with pytest.raises(ValueError):
        a.n[0, 0] = 2.0  # shared through the cache: read-only

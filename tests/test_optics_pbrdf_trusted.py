"""The renderer's trusted pBRDF entry point gives bitwise the public function's values."""

import numpy as np

from leopol_addon.optics.pbrdf import (
    PBRDFOptions,
    _stokes_unpolarized_trusted,
    pbrdf_stokes_unpolarized,
)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_trusted_matches_public_bitwise():
    rng = np.random.default_rng(4)
    m = 500
    normal = _unit(rng.normal(size=(m, 3)))
    ks = _unit(np.array([[0.3, -0.2, 0.9]]))
    kv = _unit(np.array([[-0.1, 0.4, 0.8]]))
    x = _unit(np.cross([0.0, 1.0, 0.0], kv))
    basis = (x, np.cross(kv, x))
    n, k = rng.uniform(0.5, 3, m), rng.uniform(0, 8, m)
    sigma, rho = rng.uniform(1e-4, 0.5, m), rng.uniform(0, 1, m)
    for opt in (PBRDFOptions(), PBRDFOptions(shadowing="smith", diffuse=True)):
        a = pbrdf_stokes_unpolarized(ks, kv, normal, n, k, sigma, diffuse_albedo=rho,
                                     options=opt, out_basis=basis)
        b = _stokes_unpolarized_trusted(ks, kv, normal, n, k, sigma, rho, opt, basis)
        assert a.tobytes() == b.tobytes()


def test_trusted_per_material_matches_public_bitwise():
    """nk_index (n, k per material) with a common k_s/k_v row: the renderer's call. Covers the
    one-β fast path (several row blocks, grazing and below-horizon rows, k = 0, σ below its
    floor, scalar σ and albedo) and its fallbacks (backscatter, forward scatter)."""
    from leopol_addon.optics import pbrdf

    rng = np.random.default_rng(11)
    opts = [PBRDFOptions(), PBRDFOptions(shadowing="smith"), PBRDFOptions(diffuse=True),
            PBRDFOptions(shadowing="smith", diffuse=True)]
    fast = 0
    for case in range(240):
        rows = int(rng.choice([1, 5, 300, 2 * pbrdf._BLOCK + 7]) if case % 12 == 0
                   else rng.choice([1, 5, 300]))
        mats = int(rng.integers(1, 12))
        ks = _unit(rng.normal(size=3))
        kv = [_unit(rng.normal(size=3)), ks.copy(), -ks, _unit(ks + 1e-7 * rng.normal(size=3))][
            case % 8 if case % 8 < 4 else 0]
        x = _unit(np.cross(_unit(rng.normal(size=3)), kv))
        basis = (x[None], np.cross(kv, x)[None])
        normal = rng.normal(size=(rows, 3))
        half = ks + kv
        if np.linalg.norm(half) > 1e-6 and case % 3 == 0:  # rows near the specular facet
            normal[: rows // 2] = half + rng.choice([1e-9, 1e-3, 0.3]) * normal[: rows // 2]
        if case % 5 == 0:  # rows on the incidence horizon
            normal[: rows // 3] = np.cross(normal[: rows // 3], ks)
        normal = _unit(normal)
        n, k = rng.uniform(0.2, 4, mats), rng.uniform(0, 8, mats)
        k[rng.random(mats) < 0.3] = 0.0
        idx = rng.integers(0, mats, rows)
        sigma = rng.choice([1e-4, 0.01, 0.3, 1.0], rows) * rng.uniform(0.5, 2, rows)
        rho = rng.uniform(0, 1, rows)
        if case % 7 == 0:
            sigma, rho = np.array(0.02), np.array(0.4)
        if case % 2:
            ks_in, kv_in = ks[None], kv[None]
        else:
            ks_in, kv_in = ks, kv
        opt = opts[case % 4]
        a = pbrdf_stokes_unpolarized(ks_in, kv_in, normal, n[idx], k[idx], sigma,
                                     diffuse_albedo=rho, options=opt, out_basis=basis)
        b = _stokes_unpolarized_trusted(ks_in, kv_in, normal, n, k, sigma, rho, opt, basis,
                                        nk_index=idx)
        fast += pbrdf._stokes_one_beta(ks_in, kv_in, normal, n, k, sigma, rho, opt, basis,
                                       idx) is not None
        assert a.shape == b.shape and a.tobytes() == b.tobytes(), case
    assert 100 < fast < 240  # both paths exercised

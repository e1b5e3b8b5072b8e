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

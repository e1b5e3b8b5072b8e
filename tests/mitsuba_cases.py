"""Shared helpers of the BSDF comparisons against Mitsuba 3 (test_optics_mitsuba.py,
test_optics_models_mitsuba.py): random geometries and frames, and the variant fixture."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import require

#: Largest tan²α / 2σ² of a drawn geometry (deeper in the lobe's tail both sides underflow).
LOBE_LIMIT = 12.0


def direction(theta: float, phi: float) -> np.ndarray:
    """Unit vector at zenith θ, azimuth φ (radians) in the local frame (z = normal)."""
    return np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random proper rotation (3, 3)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


@pytest.fixture(scope="module", name="mi")
def mi_fixture():
    """``mi``: Mitsuba 3 in its ``scalar_spectral_polarized`` variant (import this into a test
    module to use the fixture)."""
    mitsuba = require("mitsuba")
    mitsuba.set_variant("scalar_spectral_polarized")
    return mitsuba

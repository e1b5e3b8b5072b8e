"""Light sources: the Sun (distant, unpolarized) and a near-field lamp.

Both are unpolarized. ``illumination(points)`` gives, at world points (R, 3), the unit direction
``k_s`` toward the light (physics.md §1), the irradiance ``E`` on a surface facing the light
(W m⁻², or relative units) and the distance to the light (shadow rays stop there).
With ``E = 1`` a rendered image is radiance per unit irradiance, sr⁻¹ (physics.md §6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError


def _unit3(name: str, v: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise LeopolError(f"{name} must be 3 finite numbers (got {v!r})")
    norm = float(np.linalg.norm(a))
    if norm == 0:
        raise LeopolError(f"{name} must be a non-zero vector")
    return a / norm


@dataclass(frozen=True)
class DirectionalLight:
    """The Sun: parallel unpolarized light. ``direction_to_light``: (3,) world vector from the
    scene toward the Sun (normalised here; Blender: the Sun object's +Z axis, as it shines
    along its −Z); ``irradiance``: E on a surface facing the Sun (1 → images in sr⁻¹)."""

    direction_to_light: NDArray[np.float64]
    irradiance: float = 1.0

    is_distant = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "direction_to_light",
                           _unit3("direction_to_light", self.direction_to_light))
        if not (math.isfinite(self.irradiance) and self.irradiance > 0):
            raise LeopolError(f"irradiance must be > 0 (got {self.irradiance})")

    @classmethod
    def from_matrix_world(cls, matrix_world: ArrayLike, irradiance: float = 1.0
                          ) -> DirectionalLight:
        """From a Blender Sun's 4×4 ``matrix_world`` (it shines along its local −Z)."""
        m = np.asarray(matrix_world, dtype=float)
        return cls(m[:3, 2], irradiance)

    def illumination(self, points: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """(k_s (R, 3), E (R,), distance (R,) = inf) at points (R, 3) (read-only broadcasts)."""
        n = np.asarray(points).shape[0]
        return (np.broadcast_to(self.direction_to_light, (n, 3)),
                np.broadcast_to(np.float64(self.irradiance), (n,)),
                np.broadcast_to(np.float64(np.inf), (n,)))

    def angular_spread(self, center: ArrayLike, radius: float) -> float:
        """Half-angle (rad) over which k_s varies across a sphere: 0 for parallel light."""
        return 0.0

    def describe(self) -> dict:
        return {"type": "directional", "direction_to_light": self.direction_to_light.tolist(),
                "irradiance": self.irradiance}


@dataclass(frozen=True)
class PointLight:
    """An isotropic unpolarized lamp (the paper's laboratory scale-model case).
    ``position``: (3,) world metres; ``intensity``: I (W sr⁻¹ or relative), so the irradiance
    on a surface facing the lamp at distance r is ``I/r²``."""

    position: NDArray[np.float64]
    intensity: float = 1.0

    is_distant = False

    def __post_init__(self) -> None:
        p = np.asarray(self.position, dtype=float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise LeopolError(f"light position must be 3 finite numbers (got {self.position!r})")
        object.__setattr__(self, "position", p)
        if not (math.isfinite(self.intensity) and self.intensity > 0):
            raise LeopolError(f"intensity must be > 0 (got {self.intensity})")

    def illumination(self, points: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """(k_s (R, 3), E = I/r² (R,), r (R,)) at points (R, 3)."""
        d = self.position - np.asarray(points, dtype=float)
        r2 = np.einsum("ij,ij->i", d, d)
        r = np.sqrt(r2)
        safe = np.where(r > 0, r, 1.0)
        return d / safe[:, None], self.intensity / np.where(r2 > 0, r2, np.inf), r

    def angular_spread(self, center: ArrayLike, radius: float) -> float:
        """Half-angle (rad) of a sphere (centre, radius) seen from the lamp; π inside it."""
        dist = float(np.linalg.norm(np.asarray(center, dtype=float) - self.position))
        if dist <= radius:
            return math.pi
        return math.asin(radius / dist)

    def describe(self) -> dict:
        return {"type": "point", "position_m": self.position.tolist(),
                "intensity": self.intensity}


Light = DirectionalLight | PointLight

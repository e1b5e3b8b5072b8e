"""The Stokes image and its derived products (physics.md §6).

``S`` (H, W, 4): Stokes vector of the light reaching each pixel, in the camera basis (x = image
right, y = image up, propagation toward the camera), radiance per unit irradiance (sr⁻¹) when
the light's irradiance is 1. Array row 0 is the top of the image.

Thresholds: where ``S0 <= s0_threshold`` (background or unlit) DOP and DoCP are 0 and AoP is
NaN. The default threshold is relative: ``S0_THRESHOLD_REL`` × the image's largest S0 (0 for an
all-dark image), so it does not depend on the irradiance units; pass an absolute value to
override.

Fusion image (the paper's Fig. 8(c) idea): HSV with hue = AoP mapped from (−90°, 90°] onto
[0, 1) (cyclic: −90° and 90° are the same orientation), saturation = DOP clipped to [0, 1],
value = S0 / (the ``value_percentile``-th percentile of S0 over pixels above the threshold),
clipped to [0, 1] (default 99.5 %, so a few glints do not darken the rest). Pixels without
signal are black; pixels with undefined AoP are grey (saturation 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import LeopolError
from ..optics import stokes as st

#: Default S0 threshold relative to the image's maximum S0.
S0_THRESHOLD_REL = 1e-6


@dataclass
class StokesImage:
    """A rendered (or measured) Stokes image.

    S: (H, W, 4) float32/float64 Stokes in the camera basis; mask: (H, W) float32, fraction of
    the pixel's samples that hit the target (lit or not); material_index, face_index: (H, W)
    int32 of the sample nearest the pixel centre (−1 for background); metadata: JSON-able dict
    (camera, light, materials, model options; ``metadata["render"]`` = ``stats.to_dict()``);
    stats: the renderer's :class:`~leopol_addon.imaging.record.RenderRecord` (None for images
    not rendered here); S_earth: (H, W, 4) the earthshine part of S when the render had
    earthshine (S − S_earth is the Sun's), else None.
    """

    S: NDArray
    mask: NDArray
    material_index: NDArray
    face_index: NDArray
    metadata: dict[str, Any] = field(default_factory=dict)
    stats: Any = None
    S_earth: NDArray | None = None
    #: Derived products (threshold, DOP, AoP, ...) computed once per threshold: the writers of
    #: one render (EXR, previews, report) ask for the same ones. Cleared when ``S`` is
    #: assigned (``image.S *= k`` too); an image's ``S`` is not to be changed in place
    #: through a view after its products were asked for.
    _memo: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "S" and "_memo" in self.__dict__:
            self._memo.clear()
        object.__setattr__(self, name, value)

    def _cached(self, key: tuple, compute):
        if key not in self._memo:
            value = compute()
            if isinstance(value, np.ndarray):
                value.setflags(write=False)  # shared by every caller: read-only
            self._memo[key] = value
        return self._memo[key]

    def __post_init__(self) -> None:
        s = np.asarray(self.S)
        if s.ndim != 3 or s.shape[2] != 4:
            raise LeopolError(f"S must be (H, W, 4) (got {s.shape})")
        for label in ("mask", "material_index", "face_index"):
            a = np.asarray(getattr(self, label))
            if a.shape != s.shape[:2]:
                raise LeopolError(f"{label} must be (H, W) = {s.shape[:2]} (got {a.shape})")

    @classmethod
    def from_stokes(cls, S: NDArray, metadata: dict | None = None) -> StokesImage:
        """Wrap a bare (H, W, 4) Stokes array (mask 1 where S0 > 0, indices −1)."""
        s = np.asarray(S)
        if s.ndim != 3 or s.shape[2] != 4:
            raise LeopolError(f"S must be (H, W, 4) (got {s.shape})")
        h, w = s.shape[:2]
        return cls(s, (s[..., 0] > 0).astype(np.float32), np.full((h, w), -1, np.int32),
                   np.full((h, w), -1, np.int32), dict(metadata or {}))

    # ------------------------------------------------------------------ basics
    @property
    def record(self) -> Any:
        """The :class:`~leopol_addon.imaging.record.RenderRecord` (``stats``)."""
        return self.stats

    @property
    def height(self) -> int:
        return self.S.shape[0]

    @property
    def width(self) -> int:
        return self.S.shape[1]

    @property
    def s0(self) -> NDArray:
        return self.S[..., 0]

    def threshold(self, s0_threshold: float | None = None) -> float:
        """The S0 threshold in use (module docstring)."""
        if s0_threshold is not None:
            return float(s0_threshold)

        def relative() -> float:
            peak = float(np.max(self.S[..., 0])) if self.S.size else 0.0
            return S0_THRESHOLD_REL * peak if peak > 0 else 0.0

        return self._cached(("threshold",), relative)

    def signal(self, s0_threshold: float | None = None) -> NDArray[np.bool_]:
        """(H, W) True where S0 > threshold."""
        t = self.threshold(s0_threshold)
        return self._cached(("signal", t), lambda: self.S[..., 0] > t)

    # ------------------------------------------------------------------ polarization products
    def dop(self, s0_threshold: float | None = None) -> NDArray[np.float64]:
        """Degree of (linear) polarization sqrt(S1² + S2²)/S0 (the paper's DOP); 0 below the
        threshold."""
        t = self.threshold(s0_threshold)
        return self._cached(("dop", t), lambda: st.dolp(self.S, t))

    def docp(self, s0_threshold: float | None = None) -> NDArray[np.float64]:
        """Degree of circular polarization |S3|/S0; 0 below the threshold."""
        t = self.threshold(s0_threshold)
        return self._cached(("docp", t), lambda: st.docp(self.S, t))

    def aop_deg(self, s0_threshold: float | None = None) -> NDArray[np.float64]:
        """Angle of polarization, degrees in (−90, 90], counter-clockwise from image right
        toward image up; NaN below the threshold or where the light is unpolarized."""
        t = self.threshold(s0_threshold)
        return self._cached(("aop", t), lambda: st.aop_deg(self.S, t))

    def polarizer(self, angle_deg: float) -> NDArray[np.float64]:
        """Intensity behind an ideal linear polarizer at ``angle_deg`` from image right:
        ``½ (S0 + S1 cos 2θ + S2 sin 2θ)``."""
        return st.polarizer_image(self.S, angle_deg)

    def polarizer_images(self) -> dict[float, NDArray[np.float64]]:
        """{0: I0, 45: I45, 90: I90, 135: I135}."""
        return st.polarizer_images(self.S)

    def fusion_rgb(self, value_percentile: float = 99.5,
                   s0_threshold: float | None = None) -> NDArray[np.float64]:
        """(H, W, 3) RGB in [0, 1] of the HSV fusion image (module docstring)."""
        if not 0 < value_percentile <= 100:
            raise LeopolError(f"value_percentile must be in (0, 100] (got {value_percentile})")
        thr = self.threshold(s0_threshold)
        s0 = self.S[..., 0].astype(float)
        sig = s0 > thr
        aop = self.aop_deg(thr)
        hue = np.where(np.isnan(aop), 0.0, (np.nan_to_num(aop) + 90.0) / 180.0) % 1.0
        sat = np.where(np.isnan(aop), 0.0, np.clip(self.dop(thr), 0.0, 1.0))
        if np.any(sig):
            scale = float(np.percentile(s0[sig], value_percentile))
            val = np.clip(s0 / scale, 0.0, 1.0) if scale > 0 else np.zeros_like(s0)
        else:
            val = np.zeros_like(s0)
        val = np.where(sig, val, 0.0)
        return hsv_to_rgb(hue, sat, val)

    def fusion_value_scale(self, value_percentile: float = 99.5,
                           s0_threshold: float | None = None) -> float:
        """The S0 that maps to value 1 in :meth:`fusion_rgb` (0 for an image without signal)."""
        sig = self.signal(s0_threshold)
        return float(np.percentile(self.S[..., 0][sig], value_percentile)) if np.any(sig) \
            else 0.0


def hsv_to_rgb(h: NDArray, s: NDArray, v: NDArray) -> NDArray[np.float64]:
    """Vectorised HSV → RGB, all in [0, 1]; returns (..., 3)."""
    h = np.asarray(h, dtype=float) % 1.0
    s = np.asarray(s, dtype=float)
    v = np.asarray(v, dtype=float)
    i = np.floor(h * 6.0)
    f = h * 6.0 - i
    p = v * (1.0 - s)
    q = v * (1.0 - s * f)
    t = v * (1.0 - s * (1.0 - f))
    i = i.astype(int) % 6
    r = np.choose(i, [v, q, p, p, t, v])
    g = np.choose(i, [t, v, v, q, p, p])
    b = np.choose(i, [p, p, t, v, v, q])
    return np.stack([r, g, b], axis=-1)

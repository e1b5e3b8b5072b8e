"""The detector: electrons → raw ADU and back (bias- and dark-subtracted frames in ADU).

Signal chain per pixel and exposure (``t`` s): photo-electrons ``N = QE · photons`` (the QE is
the band's, :class:`~.radiometry.Radiometry`) plus dark electrons ``D = dark_current · t``;
Poisson shot noise on ``N + D``, Gaussian read noise (``read_noise_e`` rms), capped at
``full_well_e``; then ``ADU = round(e / gain + bias)`` clipped to ``[0, 2^adc_bits − 1]`` (the
bias keeps the read noise of dark pixels on the scale, so their mean is not pushed up).
:meth:`Detector.reduce` subtracts bias and the mean dark (``D / gain``) and returns float ADU
with the saturated pixels flagged; :meth:`Detector.sensor_model` is the matching noise model of
:mod:`~leopol_addon.imaging.measured` (shot + read + dark + quantisation, saturation level).
``noise=False`` gives the expected value (no Poisson, no read noise, no quantisation), for
truth comparisons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ...errors import LeopolError
from ..measured import SensorModel


@dataclass(frozen=True)
class Detector:
    """A CMOS/CCD detector.

    pixel_pitch_um: pixel size, µm; gain_e_per_adu: electrons per ADU; full_well_e: electrons;
    read_noise_e: rms electrons; dark_current_e_s: electrons per pixel per second; bias_adu:
    offset, ADU; adc_bits: ADC depth; exposure_s: exposure per frame, s; qe: None → the band's
    QE (:class:`~.radiometry.Radiometry.qe`), else this value in (0, 1]; name: label.
    """

    pixel_pitch_um: float = 3.45
    gain_e_per_adu: float = 1.0
    full_well_e: float = 10500.0
    read_noise_e: float = 2.3
    dark_current_e_s: float = 3.0
    bias_adu: float = 240.0
    adc_bits: int = 12
    exposure_s: float = 0.01
    qe: float | None = None
    name: str = "detector"

    def __post_init__(self) -> None:
        for label, value in (("pixel_pitch_um", self.pixel_pitch_um),
                             ("gain_e_per_adu", self.gain_e_per_adu),
                             ("full_well_e", self.full_well_e),
                             ("exposure_s", self.exposure_s)):
            if not (math.isfinite(value) and value > 0):
                raise LeopolError(f"detector {label} must be > 0 (got {value})")
        for label, value in (("read_noise_e", self.read_noise_e),
                             ("dark_current_e_s", self.dark_current_e_s),
                             ("bias_adu", self.bias_adu)):
            if not (math.isfinite(value) and value >= 0):
                raise LeopolError(f"detector {label} must be >= 0 (got {value})")
        if int(self.adc_bits) != self.adc_bits or not 1 <= self.adc_bits <= 32:
            raise LeopolError(f"detector adc_bits must be a whole number in [1, 32] "
                              f"(got {self.adc_bits})")
        if self.qe is not None and not (math.isfinite(self.qe) and 0 < self.qe <= 1):
            raise LeopolError(f"detector qe must be in (0, 1] (got {self.qe})")
        if self.bias_adu >= self.adc_max:
            raise LeopolError(f"detector bias_adu ({self.bias_adu:g}) must be below the ADC "
                              f"maximum {self.adc_max} ({self.adc_bits} bits)")
        if self.full_well_e <= self.dark_e + self.gain_e_per_adu:
            raise LeopolError(f"detector full_well_e ({self.full_well_e:g} e-) must exceed the "
                              f"dark charge per exposure ({self.dark_e:g} e-) by at least one "
                              f"ADU ({self.gain_e_per_adu:g} e-)")
        if self.saturation_reduced_adu <= 0:
            raise LeopolError(f"detector saturation level ({self.saturation_raw_adu:g} ADU: full "
                              f"well {self.full_well_e:g} e- or the {self.adc_bits}-bit ADC) is "
                              f"not above the bias ({self.bias_adu:g} ADU) plus dark")

    @property
    def adc_max(self) -> int:
        return 2 ** int(self.adc_bits) - 1

    @property
    def dark_e(self) -> float:
        """Dark electrons per pixel per exposure."""
        return self.dark_current_e_s * self.exposure_s

    @property
    def saturation_raw_adu(self) -> float:
        """The raw level at which a pixel saturates: full well or ADC, whichever comes first."""
        return min(float(self.adc_max), math.floor(self.full_well_e / self.gain_e_per_adu
                                                   + self.bias_adu))

    @property
    def saturation_reduced_adu(self) -> float:
        """Saturation in reduced (bias- and dark-subtracted) ADU."""
        return self.saturation_raw_adu - self.bias_adu - self.dark_e / self.gain_e_per_adu

    def effective_qe(self, band_qe: float) -> float:
        return band_qe if self.qe is None else self.qe

    def expose(self, electrons: NDArray, rng: np.random.Generator | None = None,
               noise: bool = True) -> NDArray:
        """Raw frame (ADU; uint16/uint32 with noise, float64 without) from the expected
        photo-electrons per pixel of one exposure."""
        e = np.maximum(np.asarray(electrons, dtype=float), 0.0) + self.dark_e
        if not noise:
            return np.minimum(np.minimum(e, self.full_well_e) / self.gain_e_per_adu
                              + self.bias_adu, float(self.adc_max))
        rng = np.random.default_rng() if rng is None else rng
        counts = rng.poisson(e).astype(np.float64)
        if self.read_noise_e > 0:
            counts += rng.normal(0.0, self.read_noise_e, counts.shape)
        np.minimum(counts, self.full_well_e, out=counts)   # no floor: the bias keeps
        # read noise of dark pixels on the ADC's scale, as on a real sensor
        adu = np.rint(counts / self.gain_e_per_adu + self.bias_adu)
        np.clip(adu, 0.0, float(self.adc_max), out=adu)
        return adu.astype(np.uint16 if self.adc_bits <= 16 else np.uint32)

    def reduce(self, raw: NDArray) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """(bias- and dark-subtracted frame in ADU, saturated mask) of a raw frame."""
        r = np.asarray(raw, dtype=np.float64)
        saturated = r >= self.saturation_raw_adu
        return r - self.bias_adu - self.dark_e / self.gain_e_per_adu, saturated

    def sensor_model(self, noise: bool = True) -> SensorModel | None:
        """The noise model of the reduced frames for :func:`~..measured.analyse_frames`
        (None without noise)."""
        if not noise:
            return None
        return SensorModel(gain=self.gain_e_per_adu, read_noise_e=self.read_noise_e,
                           full_well_adu=self.saturation_reduced_adu, dark_e=self.dark_e,
                           quantisation=True)

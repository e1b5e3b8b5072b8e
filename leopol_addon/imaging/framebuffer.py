"""The output planes of a render and how batches of samples land in them.

A pixel's Stokes value is the mean over its samples (misses and unlit samples count as 0), its
mask the fraction of its samples that hit the target, and its material and face index those of
the sample nearest the pixel centre (−1 for background). Batches cover disjoint pixels, so
they may be written from several threads.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .image import StokesImage


def centre_sample(n: int) -> int:
    """Index of the sample nearest the pixel centre in the n×n pattern (the centre for odd
    n; for even n the one just right of and below it)."""
    return (n // 2) * n + n // 2


class Framebuffer:
    """Full-size planes (H, W): ``S`` (…, 4) float32 camera-basis Stokes, ``mask`` float32,
    ``material_index`` and ``face_index`` int32 (background 0, 0, −1, −1)."""

    def __init__(self, height: int, width: int) -> None:
        self.S = np.zeros((height, width, 4), np.float32)
        self.mask = np.zeros((height, width), np.float32)
        self.material_index = np.full((height, width), -1, np.int32)
        self.face_index = np.full((height, width), -1, np.int32)

    def write(self, rows: NDArray, cols: NDArray, stokes: NDArray, coverage: NDArray) -> None:
        """Pixels (rows, cols) (P,): Stokes (P, 4) and the hit fraction (P,)."""
        flat = rows * self.S.shape[1] + cols
        self.S.reshape(-1, 4)[flat] = stokes
        self.mask.reshape(-1)[flat] = coverage

    def write_indices(self, rows: NDArray, cols: NDArray, material: NDArray,
                      face: NDArray) -> None:
        """Material and face index (P,) of pixels (rows, cols)."""
        flat = rows * self.S.shape[1] + cols
        self.material_index.reshape(-1)[flat] = material
        self.face_index.reshape(-1)[flat] = face

    def image(self, metadata: dict, record: object) -> StokesImage:
        return StokesImage(self.S, self.mask, self.material_index, self.face_index, metadata,
                           record)

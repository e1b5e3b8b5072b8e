"""Multilayer EXR of a Stokes image (architecture.md "Outputs"), with the OpenEXR 3.x API.

Channels (all FLOAT, single part, scanline, ZIP; array row 0 = the top scanline): exactly
:data:`CHANNELS` — ``Stokes.S0..S3`` (camera basis, physics.md §6), ``DOP.V``, ``AoP.V``
(degrees, NaN where undefined), ``DoCP.V``, ``Mask.V``, ``MaterialIndex.V``, ``FaceIndex.V``
(−1 for background; exact up to 2²⁴), ``Polarizer.I0/I45/I90/I135``; with earthshine also
:data:`SOURCE_CHANNELS` (``Sun.S0..S3``, ``Earthshine.S0..S3``). Blender loads the file as a
multilayer image (layers Stokes, DOP, ...); Nuke reads the layer.channel names.

Header: string attributes ``leopol.version``, ``leopol.fidelity``, ``leopol.wavelength_nm``
("unknown" when the caller gave none), ``leopol.camera``, ``leopol.light``, ``leopol.model``,
``leopol.render``, ``leopol.stokes_basis``, one ``leopol.<key>`` per other metadata key (JSON
or plain text), and ``leopol.metadata``: the whole record as one JSON string — all from
:func:`.metadata.serialise_metadata`, the one serialiser of the JSON report and the Blender
image's properties too.

Writes are atomic (:func:`leopol_addon.io.atomic.atomic_write`): a failed write leaves no file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import LeopolError
from ..imaging.image import StokesImage
from ..optics import stokes as st
from .atomic import atomic_write
from .metadata import image_record, serialise_metadata

#: The channel names, in this order.
CHANNELS = (
    "Stokes.S0", "Stokes.S1", "Stokes.S2", "Stokes.S3",
    "DOP.V", "AoP.V", "DoCP.V", "Mask.V", "MaterialIndex.V", "FaceIndex.V",
    "Polarizer.I0", "Polarizer.I45", "Polarizer.I90", "Polarizer.I135",
)
#: Extra layers of a render with earthshine (``image.S_earth``): the Sun's part and the
#: Earth's part of the Stokes vector (``Stokes.*`` is their sum).
SOURCE_CHANNELS = ("Sun.S0", "Sun.S1", "Sun.S2", "Sun.S3",
                   "Earthshine.S0", "Earthshine.S1", "Earthshine.S2", "Earthshine.S3")


def _openexr():
    try:
        import OpenEXR
    except ImportError as err:
        raise LeopolError(f"writing EXR needs the OpenEXR package: {err}") from None
    return OpenEXR


def stokes_channels(image: StokesImage, s0_threshold: float | None = None
                    ) -> dict[str, NDArray[np.float32]]:
    """The EXR channel arrays (H, W) float32 of an image, keyed by :data:`CHANNELS`.

    DOP, AoP and DoCP are evaluated (float64) only where S0 is above the threshold — the
    same values as :meth:`StokesImage.dop` etc., which are 0 / NaN / 0 elsewhere; the
    polarizer images use the exact 0/45/90/135° forms ``½(S0 ± S1)``, ``½(S0 ± S2)``."""
    S = np.asarray(image.S)
    f32 = np.float32
    h, w = S.shape[:2]
    s0, s1, s2, s3 = (np.ascontiguousarray(S[..., i], dtype=f32) for i in range(4))
    thr = image.threshold(s0_threshold)
    idx = np.flatnonzero(s0.reshape(-1) > thr)
    sub = S.reshape(-1, 4)[idx].astype(float)
    dop = np.zeros(h * w, f32)
    aop = np.full(h * w, np.nan, f32)
    docp = np.zeros(h * w, f32)
    dop[idx] = st.dolp(sub, thr)
    aop[idx] = st.aop_deg(sub, thr)
    docp[idx] = st.docp(sub, thr)
    half = f32(0.5)
    ch = {
        "Stokes.S0": s0, "Stokes.S1": s1, "Stokes.S2": s2, "Stokes.S3": s3,
        "DOP.V": dop.reshape(h, w), "AoP.V": aop.reshape(h, w), "DoCP.V": docp.reshape(h, w),
        "Mask.V": image.mask, "MaterialIndex.V": image.material_index,
        "FaceIndex.V": image.face_index,
        "Polarizer.I0": half * (s0 + s1), "Polarizer.I45": half * (s0 + s2),
        "Polarizer.I90": half * (s0 - s1), "Polarizer.I135": half * (s0 - s2),
    }
    out = {name: np.ascontiguousarray(ch[name], dtype=f32) for name in CHANNELS}
    earth = getattr(image, "S_earth", None)
    if earth is not None:
        for i in range(4):
            out[f"Earthshine.S{i}"] = np.ascontiguousarray(earth[..., i], dtype=f32)
            out[f"Sun.S{i}"] = np.ascontiguousarray(S[..., i] - earth[..., i], dtype=f32)
    return out


def header_attributes(image: StokesImage, s0_threshold: float | None = None
                      ) -> dict[str, str]:
    """The leopol string attributes of the EXR header (module docstring): the serialised
    :func:`~.metadata.image_record` of the image's metadata (:mod:`.metadata`)."""
    md = dict(image.metadata)
    md.setdefault("s0_threshold", image.threshold(s0_threshold))
    return serialise_metadata(image_record(md, _version())).exr_header


def _version() -> str:
    from .. import __version__
    return __version__


#: Lossless compressions every Blender version reads, by name.
COMPRESSIONS = {"zip": "ZIP_COMPRESSION", "zips": "ZIPS_COMPRESSION", "piz": "PIZ_COMPRESSION",
                "rle": "RLE_COMPRESSION", "none": "NO_COMPRESSION"}


def _available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@contextmanager
def _compression_threads(OpenEXR, threads: int):
    """OpenEXR's process-wide thread pool at least ``threads`` wide while writing (chunks are
    compressed in parallel), set back to what it was afterwards. No-op for OpenEXR builds
    without ``set_global_thread_count``."""
    get = getattr(OpenEXR, "global_thread_count", None)
    put = getattr(OpenEXR, "set_global_thread_count", None)
    before = get() if get and put else None
    if before is None or threads <= 1 or before >= threads:
        yield
        return
    put(threads)
    try:
        yield
    finally:
        put(before)


def write_stokes_exr(image: StokesImage, path: str | os.PathLike[str],
                     s0_threshold: float | None = None, compression: str = "zip",
                     threads: int | None = None,
                     attributes: Mapping[str, str] | None = None,
                     channels: Mapping[str, NDArray] | None = None) -> Path:
    """Write ``image`` as a multilayer EXR at ``path`` (atomically); return the path.

    ``compression``: "zip" (default: smallest files, and with threads the fastest of the
    compressed ones), "zips", "piz", "rle" or "none" (~56 bytes per pixel). ``threads``:
    OpenEXR compression threads (default: the cores this process may use; the library's
    process-wide pool is widened for the write only). ``attributes``: the leopol header
    attributes (default :func:`header_attributes`; a job passes its serialised record's
    ``exr_header``, :func:`.metadata.serialise_metadata`); ``channels``: the image's
    :func:`stokes_channels` (at ``s0_threshold``) when the caller already computed them.
    Raises :class:`LeopolError` if the file cannot be written (no file is left behind)."""
    if compression not in COMPRESSIONS:
        raise LeopolError(f"compression must be one of {', '.join(COMPRESSIONS)} "
                          f"(got {compression!r})")
    if threads is not None and threads < 1:
        raise LeopolError(f"threads must be >= 1 (got {threads})")
    OpenEXR = _openexr()
    target = Path(path)
    if channels is None:
        channels = stokes_channels(image, s0_threshold)
    header = {"compression": getattr(OpenEXR, COMPRESSIONS[compression]),
              "type": OpenEXR.scanlineimage}
    header.update(header_attributes(image, s0_threshold) if attributes is None
                  else attributes)
    try:
        # The pool first: a File takes its thread count when it is constructed.
        with atomic_write(target) as tmp, \
                _compression_threads(OpenEXR, threads or _available_cores()), \
                OpenEXR.File(header, dict(channels)) as f:  # (the binding turns the
                # dict's arrays into its Channel objects: a caller's dict stays as it is)
            f.write(str(tmp))
    except OSError as err:
        raise LeopolError(f"cannot write the EXR file {str(target)!r}: {err}") from None
    except RuntimeError as err:  # OpenEXR reports I/O failures as RuntimeError
        raise LeopolError(f"cannot write the EXR file {str(target)!r}: {err}") from None
    return target


def read_stokes_exr(path: str | os.PathLike[str]) -> tuple[dict[str, NDArray], dict[str, Any]]:
    """(channels, header) of an EXR: channels {name: (H, W) array} (every channel in the
    file), header {name: value} with ``leopol.metadata`` decoded from JSON into
    ``header["metadata"]`` when present."""
    OpenEXR = _openexr()
    p = Path(path)
    if not p.is_file():
        raise LeopolError(f"no such EXR file: {str(p)!r}")
    try:
        with OpenEXR.File(str(p), separate_channels=True) as f:
            header = dict(f.header())
            channels = {name: np.array(ch.pixels) for name, ch in f.channels().items()}
    except RuntimeError as err:
        raise LeopolError(f"cannot read the EXR file {str(p)!r}: {err}") from None
    if "leopol.metadata" in header:
        header["metadata"] = json.loads(header["leopol.metadata"])
    return channels, header


def image_from_exr(path: str | os.PathLike[str]) -> StokesImage:
    """A :class:`StokesImage` back from a leopol EXR (S, mask, indices, metadata)."""
    ch, header = read_stokes_exr(path)
    missing = [c for c in CHANNELS[:4] + ("Mask.V", "MaterialIndex.V", "FaceIndex.V")
               if c not in ch]
    if missing:
        raise LeopolError(f"{str(path)!r} is not a leopol Stokes EXR (missing {missing})")
    S = np.stack([ch[f"Stokes.S{i}"] for i in range(4)], axis=-1)
    return StokesImage(S, ch["Mask.V"], ch["MaterialIndex.V"].astype(np.int32),
                       ch["FaceIndex.V"].astype(np.int32), header.get("metadata", {}))

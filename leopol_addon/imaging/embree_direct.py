"""Embree 4 called directly, for the compiled kernels (:mod:`.kernels`).

``embreex`` (PyPI) ships the Embree 4 shared library next to its Cython wrapper, whose
``EmbreeScene.run`` takes numpy arrays of rays and returns arrays of hits: each batch is a
round trip through Python. When numba is installed leopol builds its own Embree scene from
that same library (this module, through ``ctypes``: device, robust scene, one triangle
geometry with the caster's float32 vertices) and the kernels call ``rtcIntersect1`` /
``rtcOccluded1`` on it ray by ray, with the rays set up as ``embreex`` sets them (robust scene,
t from 0 to 1e37, mask all ones, no flags): the same hits and the same t, bit for bit, at the
wrapper's speed per ray — but the renderer's per-face batches then run compiled from ray
origins to output planes, without numpy arrays between the steps.

Nothing here is needed: without the library (no ``embreex``, or a wheel laid out otherwise)
:func:`library_path` is None and the caster uses ``embreex``'s wrapper.

Layouts (``embree4/rtcore_ray.h``, 32-bit words): ``RTCRay`` = org xyz, tnear, dir xyz, time,
tfar, mask, id, flags (12 words); ``RTCRayHit`` = ``RTCRay`` then ``RTCHit`` = Ng xyz, u, v,
primID (word 17), geomID (18), instID (19) and, in builds with instance arrays, instPrimID —
the kernels give each query a 32-word, 16-byte-aligned buffer, so either layout fits.
"""

from __future__ import annotations

import ctypes
import glob
import importlib.util
import os
import weakref
from functools import cache

import numpy as np
from numpy.typing import NDArray

from ..errors import LeopolError

#: Word offsets in the ray buffers (module docstring).
RAY_WORDS = 32
PRIM_ID, GEOM_ID, TFAR = 17, 18, 8
#: ``RTC_INVALID_GEOMETRY_ID`` as the kernels' uint32 / int32.
INVALID_ID = 0xFFFFFFFF

_RTC_GEOMETRY_TYPE_TRIANGLE = 0
_RTC_BUFFER_TYPE_INDEX, _RTC_BUFFER_TYPE_VERTEX = 0, 1
_RTC_FORMAT_UINT3, _RTC_FORMAT_FLOAT3 = 0x5003, 0x9003
#: ``RTC_SCENE_FLAG_ROBUST``: watertight traversal and intersection, as embreex's scenes
#: (``EmbreeScene(robust=True)``, its default) — rays through shared edges do not slip through.
_RTC_SCENE_FLAG_ROBUST = 1 << 2


@cache
def library_path() -> str | None:
    """The Embree 4 shared library bundled with ``embreex`` (``embreex.libs/libembree4*``),
    or None."""
    try:
        spec = importlib.util.find_spec("embreex")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    for where in spec.submodule_search_locations:
        found = sorted(glob.glob(os.path.join(os.path.dirname(where), "embreex.libs",
                                              "libembree4*.so*")))
        if found:
            return found[0]
    return None


@cache
def _lib() -> ctypes.CDLL:
    path = library_path()
    if path is None:
        raise LeopolError("no Embree library found next to embreex")
    lib = ctypes.CDLL(path)
    ptr = ctypes.c_void_p
    for name, res, args in (
            ("rtcNewDevice", ptr, [ctypes.c_char_p]),
            ("rtcReleaseDevice", None, [ptr]),
            ("rtcGetDeviceError", ctypes.c_int, [ptr]),
            ("rtcNewScene", ptr, [ptr]),
            ("rtcReleaseScene", None, [ptr]),
            ("rtcCommitScene", None, [ptr]),
            ("rtcSetSceneFlags", None, [ptr, ctypes.c_int]),
            ("rtcNewGeometry", ptr, [ptr, ctypes.c_int]),
            ("rtcSetNewGeometryBuffer", ptr, [ptr, ctypes.c_int, ctypes.c_uint, ctypes.c_int,
                                              ctypes.c_size_t, ctypes.c_size_t]),
            ("rtcCommitGeometry", None, [ptr]),
            ("rtcAttachGeometry", ctypes.c_uint, [ptr, ptr]),
            ("rtcReleaseGeometry", None, [ptr]),
            ("rtcIntersect1", None, [ptr, ptr, ptr]),
            ("rtcOccluded1", None, [ptr, ptr, ptr])):
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    return lib


def function_address(name: str) -> int:
    """The address of ``name`` in the bundled library (:func:`library_path`)."""
    return ctypes.cast(getattr(_lib(), name), ctypes.c_void_p).value or 0


def _release(device: int, scene: int) -> None:
    lib = _lib()
    lib.rtcReleaseScene(scene)
    lib.rtcReleaseDevice(device)


class DirectScene:
    """One committed Embree scene of a triangle mesh (float32 vertices in the caster's frame,
    (T, 3) vertex indices); ``handle`` is its ``RTCScene`` address for the kernels. Released
    with the object."""

    def __init__(self, vertices: NDArray, triangles: NDArray) -> None:
        lib = _lib()
        v = np.ascontiguousarray(vertices, dtype=np.float32)
        t = np.ascontiguousarray(triangles, dtype=np.uint32)
        device = lib.rtcNewDevice(None)
        if not device:
            raise LeopolError(f"Embree: no device (error {lib.rtcGetDeviceError(None)})")
        scene = lib.rtcNewScene(device)
        self._finalizer = weakref.finalize(self, _release, device, scene)
        lib.rtcSetSceneFlags(scene, _RTC_SCENE_FLAG_ROBUST)
        geom = lib.rtcNewGeometry(device, _RTC_GEOMETRY_TYPE_TRIANGLE)
        # Vertices padded to 16 bytes, as embreex gives them (Embree reads 16 at a time).
        vb = lib.rtcSetNewGeometryBuffer(geom, _RTC_BUFFER_TYPE_VERTEX, 0, _RTC_FORMAT_FLOAT3,
                                         16, len(v))
        ib = lib.rtcSetNewGeometryBuffer(geom, _RTC_BUFFER_TYPE_INDEX, 0, _RTC_FORMAT_UINT3,
                                         12, len(t))
        if not (vb and ib):
            lib.rtcReleaseGeometry(geom)
            raise LeopolError(f"Embree: no geometry buffers (error "
                              f"{lib.rtcGetDeviceError(device)})")
        vbuf = np.ctypeslib.as_array((ctypes.c_float * (4 * len(v))).from_address(vb))
        vbuf = vbuf.reshape(-1, 4)
        vbuf[:, :3] = v
        vbuf[:, 3] = 0.0
        np.ctypeslib.as_array((ctypes.c_uint * (3 * len(t))).from_address(ib))[:] = t.ravel()
        lib.rtcCommitGeometry(geom)
        lib.rtcAttachGeometry(scene, geom)
        lib.rtcReleaseGeometry(geom)
        lib.rtcCommitScene(scene)
        err = lib.rtcGetDeviceError(device)
        if err:
            self._finalizer()
            raise LeopolError(f"Embree: building the scene failed (error {err})")
        self.handle = int(scene)

"""Optional compiled kernels for the renderer's per-face hot path (numba).

The per-face renderer (:mod:`.render`) does a handful of gathers and float32 operations per
ray between the caster's calls: the ray origins, the ray's table code, whether its face can
be lit, the shadow-ray origin, then the four output planes; and per render a few passes over
the scene's groups and bounds. In numpy each of those is a pass of its own (~15 per batch);
with the batched embree caster they cost ~25 % of the casting time. When the PyPI ``numba``
package is installed these kernels do the same work in one compiled pass each (``nogil``, so
the renderer's two threads run them side by side):

- coverage: the bounds' projection and boxes (:func:`project_bounds`, orthographic;
  :func:`box_bounds`, perspective) and the tile painting (:func:`paint_tiles`);
- per render: the exact-group columns cos θi, −n·z and the candidate flags
  (:func:`group_setup`) and the per-face table rows — the pBRDF's per-row steps at one k_s and
  one k_v (:func:`table_rows`, mirroring ``optics.pbrdf._stokes_one_beta``);
- per batch: orthographic ray origins (:func:`ortho_luts`, :func:`tile_origins`), codes and
  shadow-ray origins (:func:`shadow_prep`), the output planes of whole tiles
  (:func:`write_tiles`, :func:`write_values`);
- casting, where the Embree library embreex ships can be called (:func:`embree_enabled`,
  :mod:`.embree_direct`): nearest and any hits ray by ray (:func:`nearest`,
  :func:`occluded`, the embree caster's queries) and a per-face batch in three calls
  (:func:`cast_tiles`: origins and primary hits; :func:`shade_tiles`: codes and shadow
  rays; :func:`finish_tiles`: the rows wanted, the planes), each stage timed inside
  (CLOCK_MONOTONIC, perf_counter's clock).

Each uses the same float operations in the same order as the numpy path, so the results are
bitwise those of numpy; the one place where they may differ is ``exp`` in the table rows
(libm's against numpy's own, both within an ulp), which tests/test_imaging_kernels.py bounds
to 1 float32 ulp per row (its render comparisons, bit for bit, have not seen a difference).
Without numba (inside Blender, by default) nothing changes: :data:`AVAILABLE` is False and
the renderer uses numpy.

Set the environment variable ``LEOPOL_NUMBA=0`` to turn the kernels off. The first use in a
process compiles them (~2.5 s; the Embree ones ~1.2 s for the caster's queries, at its first
build, and ~2 s for the renderer's batches, at the first render using them) or loads them from
numba's on-disk cache (~0.3 s in all) where the package directory is writable and the module
has its own name (:data:`_CACHE`; the Embree calls go by symbol name, so they cache too).
"""

from __future__ import annotations

import importlib.util
import math
import os
import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..optics.pbrdf import COS_FLOOR as _COS_FLOOR
from ..optics.pbrdf import HORIZON_COS as _HORIZON_COS
from ..optics.pbrdf import OneBetaTerms
from ..optics.spec import SIGMA_FLOOR as _SIGMA_FLOOR
from .embree_direct import GEOM_ID as _GEOM_ID
from .embree_direct import INVALID_ID as _INVALID
from .embree_direct import PRIM_ID as _PRIM_ID
from .embree_direct import RAY_WORDS as _RAY_WORDS
from .embree_direct import TFAR as _TFAR

_MASK_ALL = 0xFFFFFFFF

# Constants as numpy's path computes them (np.sqrt(2.0), 2.0 * np.pi, np.sqrt(np.pi)).
_SQRT2 = math.sqrt(2.0)
_TWO_PI = 2.0 * math.pi
_SQRT_PI = math.sqrt(math.pi)

#: Whether the compiled kernels can be used: numba installed and not disabled (it is
#: imported at the first use, not with leopol: importing numba takes ~0.3 s).
AVAILABLE = (os.environ.get("LEOPOL_NUMBA", "1") != "0"
             and importlib.util.find_spec("numba") is not None)

_compiled: dict[str, Any] = {}


#: Why the kernels were switched off at their first use ("" while they work).
FAILURE = ""
_ready = False


def enabled() -> bool:
    """Whether the renderer should use the kernels: numba importable, not switched off
    (:data:`AVAILABLE`, e.g. by tests comparing both paths) and every kernel compiled (or
    loaded from the cache) on tiny inputs of the renderer's types at the first call — if
    that fails the kernels stay off for the process (:data:`FAILURE` says why) and the
    renderer uses numpy."""
    global AVAILABLE, FAILURE, _ready
    if not AVAILABLE or _ready:
        return AVAILABLE
    try:
        _warm_up()
        _ready = True
    except Exception as err:  # a broken numba install or cache: numpy instead
        AVAILABLE, FAILURE = False, f"{type(err).__name__}: {err}"
        warnings.warn(f"leopol: numba kernels switched off ({FAILURE})", RuntimeWarning,
                      stacklevel=2)
    return AVAILABLE


def _warm_up() -> None:
    """Each kernel once on tiny inputs with the renderer's dtypes and layouts."""
    i32, f32 = np.zeros(1, np.int32), np.zeros(1, np.float32)
    tiles = np.zeros(1, np.int64)
    shadow_prep(np.full(1, -1, np.int32), i32, np.zeros(1, bool), np.zeros((1, 3), np.float32),
                np.zeros((1, 8), np.float32), f32, np.zeros(3, np.float32))
    out = {"S": np.zeros((1, 1, 4), np.float32), "mask": np.zeros((1, 1), np.float32),
           "mat": np.zeros((1, 1), np.int32), "face": np.zeros((1, 1), np.int32)}
    write_tiles(tiles, tiles, np.full(1, -1, np.int32), np.full(1, -1, np.int32),
                np.zeros((1, 4), np.float32), i32, i32, out, 0, 0, 1, True)
    write_values(tiles, tiles, np.full(1, -1, np.int32), np.zeros((1, 4), np.float32), i32,
                 i32, out, 0, 0, 1)
    paint_tiles(box_bounds(np.zeros((1, 3)), np.zeros((1, 3))), 0, 8, 0, 8, 1, 1, 1e-6, 8)
    project_bounds(np.zeros((1, 3, 3)), np.eye(3), 0.0, 0.0)
    ortho_luts(0, 0, 1, 1, 1, 1, (1.0, 0.0, 0.0), (0.5, 0.5), np.zeros(3), np.zeros(3),
               np.zeros(3))
    group_setup(np.zeros((1, 3)), np.zeros(3), np.zeros(3))
    tile_origins(tiles, tiles, np.zeros((1, 3), np.float32), np.zeros((1, 3), np.float32), 1)
    terms = OneBetaTerms((0.0, 0.0, 1.0), (0.0, 0.6, 0.8), 1.0, 1.0, 0.0, np.zeros((2, 1)))
    table_rows(np.zeros(1, np.int64), np.array([[0.0, 0.0, 1.0]]), np.zeros(1, np.int64),
               np.ones(1), np.zeros(1), terms, True, True, np.ones(1), 1.0,
               np.zeros((2, 4), np.float32), np.zeros(1, bool))


def describe() -> str:
    """One line for reports and benchmarks: whether the kernels run, and which numba."""
    if not AVAILABLE:
        return "numba kernels off (numpy path)"
    import numba

    how = "; Embree called from them" if embree_batches_enabled() else \
        f"; Embree through embreex ({EMBREE_FAILURE})" if EMBREE_FAILURE else ""
    return f"numba {numba.__version__} kernels on{how}"


#: numba's on-disk cache refers to this module by name: only where it is imported as
#: ``leopol_addon.imaging.kernels`` (tests, command line, bpy-module tools) is it cached; the
#: add-on inside Blender imports it under its extension's package, compiles it once per
#: session and leaves the cache alone (loading a cache written under the other name fails).
_CACHE = __name__ == "leopol_addon.imaging.kernels"


def _jit(fn):
    import numba

    return numba.njit(cache=_CACHE, nogil=True, boundscheck=False)(fn)


def _shadow_prep_py(tri, code_of, cand_ext, o, geo, ndot_code, d0, d1, d2):
    """Codes of a batch's hits, the indices of the candidate hits (face toward camera and
    light) and their shadow-ray origins: the hit point on the face's plane (orthographic:
    one direction ``d``) moved along the normal (``geo`` rows: normal, plane offset,
    eps·normal, pad)."""
    n = tri.shape[0]
    code = np.empty(n, np.int32)
    idx = np.empty(n, np.int64)
    k = 0
    g_last = cand_ext.shape[0] - 1
    for i in range(n):
        t = tri[i]
        c = code_of[t] if t >= 0 else code_of[code_of.shape[0] - 1]
        code[i] = c
        if cand_ext[c if c >= 0 else g_last]:
            idx[k] = i
            k += 1
    idx = idx[:k]
    so = np.empty((k, 3), np.float32)
    for j in range(k):
        i = idx[j]
        t = tri[i]
        g = geo[t]
        dot = g[0] * o[i, 0]
        dot += g[1] * o[i, 1]
        dot += g[2] * o[i, 2]
        tt = g[3] - dot
        tt /= ndot_code[code[i]]
        c0 = tt * d0
        c0 += o[i, 0]
        c0 += g[4]
        c1 = tt * d1
        c1 += o[i, 1]
        c1 += g[5]
        c2 = tt * d2
        c2 += o[i, 2]
        c2 += g[6]
        so[j, 0] = c0
        so[j, 1] = c1
        so[j, 2] = c2
    return code, idx, so


def _write_tiles_py(tr, tc, tri, code, table_c, fidx_ext, midx_ext, s_c, mask, mat, face,
                    r0, c0, tile, values, planes):
    """The batch's pixels (whole tiles, tile-major, row-major inside a tile) into the
    output planes at window offset (r0, c0): the Stokes row of the code (``values``; code −1:
    the table's last row), and (``planes``) hit fraction, material and face of the triangle
    (−1: a miss, the tables' last entries). ``table_c`` (G + 1,) and ``s_c`` (H, W) are the
    float32 table and Stokes plane seen as complex128, one element per Stokes quadruple (a
    row is copied as one 16-byte element, its bits unchanged)."""
    nt = tr.shape[0]
    last = fidx_ext.shape[0] - 1
    t_last = table_c.shape[0] - 1
    n = tile * tile
    for b in range(nt):
        rb = r0 + tr[b] * tile
        cb = c0 + tc[b] * tile
        base = b * n
        if values:
            for dy in range(tile):
                row = s_c[rb + dy]
                i = base + dy * tile
                for dx in range(tile):
                    k = code[i + dx]
                    row[cb + dx] = table_c[k if k >= 0 else t_last]
        if planes:
            for dy in range(tile):
                r = rb + dy
                i = base + dy * tile
                for dx in range(tile):
                    t = tri[i + dx]
                    if t < 0:
                        t = last
                    c = cb + dx
                    mask[r, c] = 1.0 if t != last else 0.0
                    mat[r, c] = midx_ext[t]
                    face[r, c] = fidx_ext[t]


def _ndot_py(normals, r, a0, a1, a2):
    """normals[r]·a summed ((n0 a0 + n1 a1) + n2 a2), as numpy's column-by-column sums
    (render._dot3, pbrdf._stokes_one_beta)."""
    d = normals[r, 0] * a0
    d += normals[r, 1] * a1
    d += normals[r, 2] * a2
    return d


def _erf_py(x):
    """pbrdf._erf on one float (the Numerical Recipes erfc fit), operation for operation."""
    z = abs(x)
    t = 1.0 / (1.0 + 0.5 * z)
    poly = -z * z - 1.26551223 + t * (1.00002368 + t * (0.37409196 + t * (0.09678418 + t * (
        -0.18628806 + t * (0.27886807 + t * (-1.13520398 + t * (1.48851587 + t * (
            -0.82215223 + t * 0.17087277))))))))
    erfc = t * math.exp(poly)
    return 1.0 - erfc if x >= 0 else erfc - 1.0


def _smith_g1_py(cos_theta, sigma):
    """pbrdf.smith_g1 on one cos θ and one (floored) σ, operation for operation."""
    c = min(max(cos_theta, -1.0), 1.0)
    if not c > 0:
        return 0.0
    sin = math.sqrt(max(1.0 - c * c, 0.0))
    if not sin > 0:
        return 1.0  # a = inf: Λ = 0
    a = c / (_SQRT2 * sigma * sin)
    if not (math.isfinite(a) and a > 0):
        if not math.isfinite(a):
            return 1.0
        a_safe = 1.0
    else:
        a_safe = a
    lam = 0.5 * (_erf(a_safe) - 1.0) + math.exp(-a_safe * a_safe) / (2.0 * a_safe * _SQRT_PI)
    return 1.0 / (1.0 + max(lam, 0.0))


def _table_rows_py(new, normals, row_mat, sigma_m, rho_m, half, p, smith, diffuse, cosi,
                   table, known):
    """The renderer's per-face table rows ``new``: the pBRDF Stokes vector of each row's
    normal and material at one k_s, one k_v (pbrdf._stokes_one_beta's per-row steps in the
    same order, with its one-row terms: ``p`` = (k_s, k_v, hnorm, c_out, s_out, E), ``half``
    (2, M)), times cos θi · E (``cosi`` per row), rounded to float32 into ``table``; each row
    then marked ``known``."""
    ks0, ks1, ks2, kv0, kv1, kv2 = p[0], p[1], p[2], p[3], p[4], p[5]
    hnorm, c_out, s_out, e = p[6], p[7], p[8], p[9]
    for j in range(new.shape[0]):
        r = new[j]
        ci = _ndot(normals, r, ks0, ks1, ks2)
        cr = _ndot(normals, r, kv0, kv1, kv2)
        m = row_mat[r]
        valid = ci > _HORIZON_COS and cr > _HORIZON_COS
        scale = 0.0
        if valid:
            ca = ci + cr
            ca /= hnorm
            ca = min(ca, 1.0)
            c2 = ca * ca
            sg = max(sigma_m[m], _SIGMA_FLOOR)
            s2 = sg * sg
            d = max(1.0 - c2, 0.0)
            d /= c2
            d = -d
            d /= 2.0 * s2
            d = math.exp(d)
            den = _TWO_PI * s2
            den *= c2
            den *= c2
            d /= den
            den = 4.0 * max(ci, _COS_FLOOR)
            den *= max(cr, _COS_FLOOR)
            d /= den
            if smith:
                d *= _smith_g1(ci, sg)
                d *= _smith_g1(cr, sg)
            scale = d
        a = half[0, m] * scale
        b = half[1, m] * scale
        s2_ = b * -s_out
        b *= c_out
        if diffuse:
            a += rho_m[m] / math.pi if valid else 0.0
        f = cosi[r] * e
        table[r, 0] = np.float32(a * f)
        table[r, 1] = np.float32(b * f)
        table[r, 2] = np.float32(s2_ * f)
        table[r, 3] = np.float32(0.0 * f)
        known[r] = True


def _project_bounds_py(pts, a, off_u, off_v, box):
    """The orthographic coverage test's projection and bounds in one pass: for each point set
    k of ``pts`` (K, P, 3), u = x a00 + y a10 + z a20 + off_u and v likewise (a's columns 0
    and 1; summed in that order, as the renderer's numpy path), their box into ``box``
    (4, K): u min, u max, v min, v max; returns the least x a02 + y a12 + z a22 (depth)."""
    a00, a10, a20 = a[0, 0], a[1, 0], a[2, 0]
    a01, a11, a21 = a[0, 1], a[1, 1], a[2, 1]
    a02, a12, a22 = a[0, 2], a[1, 2], a[2, 2]
    dmin = np.inf
    for k in range(pts.shape[0]):
        for p in range(pts.shape[1]):
            x = pts[k, p, 0]
            y = pts[k, p, 1]
            z = pts[k, p, 2]
            u = x * a00
            u += y * a10
            u += z * a20
            u += off_u
            v = x * a01
            v += y * a11
            v += z * a21
            v += off_v
            d = x * a02
            d += y * a12
            d += z * a22
            dmin = min(dmin, d)
            if p == 0:
                ulo = uhi = u
                vlo = vhi = v
            else:
                ulo = min(ulo, u)
                uhi = max(uhi, u)
                vlo = min(vlo, v)
                vhi = max(vhi, v)
        box[0, k] = ulo
        box[1, k] = uhi
        box[2, k] = vlo
        box[3, k] = vhi
    return dmin


def _group_setup_py(normals, z0, z1, z2, k0, k1, k2, cosi, ndot, cand_ext):
    """Per-render columns of the exact-group tables (orthographic camera, distant light) in
    one pass over the (G, 3) normals: cos θi = n·k_s into ``cosi`` (G,) float64, −n·z as
    float32 into ``ndot`` (G,), and ``cand_ext`` (G + 1,): n·z > 0 and n·k_s > 0, then False.
    Dot products summed ((n0 a0 + n1 a1) + n2 a2), as the renderer's numpy path."""
    for r in range(normals.shape[0]):
        cv = _ndot(normals, r, z0, z1, z2)
        ci = _ndot(normals, r, k0, k1, k2)
        cosi[r] = ci
        ndot[r] = np.float32(-cv)
        cand_ext[r] = cv > 0 and ci > 0
    cand_ext[normals.shape[0]] = False


def _tile_origins_py(tr, tc, xl, yl, tile, o):
    """Orthographic ray origins of whole tiles into ``o`` (Nt·tile², 3) float32, tile-major,
    row-major inside a tile: the row part ``yl`` (th·tile, 3) plus the column part ``xl``
    (tw·tile, 3) of each pixel (one float32 sum, as the renderer's numpy path)."""
    for b in range(tr.shape[0]):
        rb = tr[b] * tile
        cb = tc[b] * tile
        base = b * tile * tile
        for dy in range(tile):
            y0 = yl[rb + dy, 0]
            y1 = yl[rb + dy, 1]
            y2 = yl[rb + dy, 2]
            for dx in range(tile):
                i = base + dy * tile + dx
                o[i, 0] = y0 + xl[cb + dx, 0]
                o[i, 1] = y1 + xl[cb + dx, 1]
                o[i, 2] = y2 + xl[cb + dx, 2]


def _box_bounds_py(u, v, box):
    """Rows u min, u max, v min, v max (into ``box`` (4, K)) of the K point sets (K, P)."""
    for k in range(u.shape[0]):
        ulo = uhi = u[k, 0]
        vlo = vhi = v[k, 0]
        for p in range(1, u.shape[1]):
            ulo = min(ulo, u[k, p])
            uhi = max(uhi, u[k, p])
            vlo = min(vlo, v[k, p])
            vhi = max(vhi, v[k, p])
        box[0, k] = ulo
        box[1, k] = uhi
        box[2, k] = vlo
        box[3, k] = vhi


def _tile_index_py(x, inv, top):
    """floor(x · inv) clipped to [0, top], as an int."""
    q = np.floor(x * inv)
    if q < 0.0:
        q = 0.0
    if q > top:
        q = top
    return int(q)


def _paint_tiles_py(box, c0, c1, r0, r1, th, tw, slack, tile, count):
    """The renderer's coverage test (render.py, _window_and_coverage) for boxes (4, K):
    tile ranges of the boxes overlapping the window, painted on a (th + 1, tw + 1) difference
    array ``count`` (int64, zero) and summed up; the same float operations in the same order."""
    inv = 1.0 / tile
    for k in range(box.shape[1]):
        if not (box[1, k] >= c0 - slack and box[0, k] < c1 + slack
                and box[3, k] >= r0 - slack and box[2, k] < r1 + slack):
            continue
        x0 = _tile_index(box[0, k] + (-slack - c0), inv, tw - 1)
        x1 = _tile_index(box[1, k] + (slack - c0), inv, tw - 1) + 1
        y0 = _tile_index(box[2, k] + (-slack - r0), inv, th - 1)
        y1 = _tile_index(box[3, k] + (slack - r0), inv, th - 1) + 1
        count[y0, x0] += 1
        count[y1, x1] += 1
        count[y0, x1] -= 1
        count[y1, x0] -= 1
    for y in range(1, th + 1):
        for x in range(tw + 1):
            count[y, x] += count[y - 1, x]
    for y in range(th + 1):
        for x in range(1, tw + 1):
            count[y, x] += count[y, x - 1]


def _ortho_luts_py(c0, r0, w, h, half_w, half_h, sx, sy, pix, off_x, off_y, x_cam, y_cam,
                   base, xl, yl):
    """The orthographic rays' per-column and per-row origin parts (the renderer's ``_luts``
    at one sample per pixel, the same float operations): column c's x = ((c0 + c + off_x −
    W/2) + sx)·pix, xl[c] = float32(x·x_cam); row r's y = ((H/2 − (r0 + r + off_y)) + sy)·pix,
    yl[r] = float32(base + y·y_cam) (``camera.plane_coordinates``)."""
    for c in range(w):
        u = float(c0 + c) + off_x
        x = u - half_w
        x += sx
        x *= pix
        for j in range(3):
            xl[c, j] = np.float32(x * x_cam[j])
    for r in range(h):
        v = float(r0 + r) + off_y
        y = half_h - v
        y += sy
        y *= pix
        for j in range(3):
            yl[r, j] = np.float32(base[j] + y * y_cam[j])


# --------------------------------------------------------------------------- Embree
# Kernels that call Embree (embree_direct): compiled only, never plain Python. The ray buffer
# is set up as embreex sets it: t in [0, 1e37], mask all ones, time 0, no flags.
_TFAR0 = np.float32(1e37)


def _ray_buffer_py():
    """A RAY_WORDS-word float32 buffer, 16-byte aligned, and its uint32 view."""
    raw = np.zeros(_RAY_WORDS + 4, np.float32)
    k = ((16 - raw.ctypes.data % 16) % 16) // 4
    rh = raw[k:k + _RAY_WORDS]
    return rh, rh.view(np.uint32)


def _set_ray_py(rh, ri, o, i, d, j, tfar):
    """Ray i of origins ``o`` and j of directions ``d`` into the buffer (``ri``: uint32)."""
    rh[0] = o[i, 0]
    rh[1] = o[i, 1]
    rh[2] = o[i, 2]
    rh[3] = 0.0
    rh[4] = d[j, 0]
    rh[5] = d[j, 1]
    rh[6] = d[j, 2]
    rh[7] = 0.0
    rh[8] = tfar
    ri[9] = _MASK_ALL
    ri[10] = 0
    ri[11] = 0


def _nearest_py(scene, o, ostep, d, dstep, tm, tstep, tri, tfar, need_t):
    """Nearest hits of rays ``o[i·ostep]``, ``d[i·dstep]`` with t up to ``tm[i·tstep]``
    (float32; 1e37: none): triangle (−1: none) into ``tri`` (R,) int32, t into ``tfar`` (R,)
    float32 when ``need_t`` (1e37 on a miss, as embreex)."""
    rh, ri = _ray_buffer()
    addr = rh.ctypes.data
    for i in range(tri.shape[0]):
        _set_ray(rh, ri, o, i * ostep, d, i * dstep, tm[i * tstep])
        ri[_PRIM_ID] = _INVALID
        ri[_GEOM_ID] = _INVALID
        ri[_GEOM_ID + 1] = _INVALID  # instID
        _rtc_intersect1(scene, addr, 0)
        tri[i] = np.int32(ri[_PRIM_ID]) if ri[_GEOM_ID] != _INVALID else -1
        if need_t:
            tfar[i] = rh[_TFAR]


def _occluded_py(scene, o, ostep, d, dstep, tm, tstep, out):
    """Whether anything lies on rays ``o[i·ostep]``, ``d[i·dstep]`` up to ``tm[i·tstep]``
    (Embree sets t_far to −inf then) into ``out`` (R,) bool."""
    rh, ri = _ray_buffer()
    addr = rh.ctypes.data
    for i in range(out.shape[0]):
        _set_ray(rh, ri, o, i * ostep, d, i * dstep, tm[i * tstep])
        _rtc_occluded1(scene, addr, 0)
        out[i] = rh[_TFAR] < 0


def _now_py():
    """CLOCK_MONOTONIC in seconds (time.perf_counter's clock)."""
    ts = np.zeros(2, np.int64)
    _clock_gettime(1, ts.ctypes.data)
    return ts[0] + 1e-9 * ts[1]


def _cast_tiles_py(scene, tr, tc, xl, yl, tile, d, times):
    """Stage 1 of a per-face batch: the origins of whole tiles (:func:`_tile_origins_py`) and
    their nearest hits along ``d`` (1, 3); returns (origins, triangles). Seconds spent are
    added to ``times`` [0] (ray generation) and [1] (casting)."""
    t0 = _now()
    n = tr.shape[0] * tile * tile
    o = np.empty((n, 3), np.float32)
    _tile_origins(tr, tc, xl, yl, tile, o)
    t1 = _now()
    tri = np.empty(n, np.int32)
    tm = np.full(1, _TFAR0, np.float32)
    _nearest(scene, o, 1, d, 0, tm, 0, tri, tm, False)
    times[0] += t1 - t0
    times[1] += _now() - t1
    return o, tri


def _shade_tiles_py(scene, tri, o, code_of, cand_ext, geo, ndot_code, d, ks, times):
    """Stage 2 of a per-face batch (orthographic camera ``d``, distant light ``ks``, both
    (1, 3) float32; it needs the codes and candidate flags only): the codes and shadow-ray
    origins (:func:`_shadow_prep_py`), the shadow rays, code −1 for the blocked ones.
    Returns (codes, shadow origins); seconds added to ``times`` [2] (shading) and [3]
    (casting)."""
    t0 = _now()
    code, idx, so = _shadow_prep(tri, code_of, cand_ext, o, geo, ndot_code, d[0, 0], d[0, 1],
                                 d[0, 2])
    t1 = _now()
    k = idx.shape[0]
    blocked = np.empty(k, np.bool_)
    tm = np.full(1, _TFAR0, np.float32)
    _occluded(scene, so, 1, ks, 0, tm, 0, blocked)
    t2 = _now()
    for j in range(k):
        if blocked[j]:
            code[idx[j]] = -1
    times[2] += (_now() - t2) + (t1 - t0)
    times[3] += t2 - t1
    return code, so


def _finish_tiles_py(tri, code, cand_ext, defer, wanted, table_c, fidx_ext, midx_ext, s_c,
                     mask, mat, face, r0, c0, tr, tc, tile, with_values, times):
    """Stage 3 of a per-face batch (once the table and the outputs exist): ``defer``: the
    codes of lit candidate hits (code >= 0 and a candidate) marked in ``wanted``; then the
    tiles' planes (:func:`_write_tiles_py`, the Stokes values ``with_values``). Seconds added
    to ``times`` [2] (shading)."""
    t0 = _now()
    if defer:
        for i in range(code.shape[0]):
            c = code[i]
            if c >= 0 and cand_ext[c]:
                wanted[c] = True
    _write_tiles(tr, tc, tri, code, table_c, fidx_ext, midx_ext, s_c, mask, mat, face, r0, c0,
                 tile, with_values, True)
    times[2] += _now() - t0


_rtc_intersect1: Any = None
_rtc_occluded1: Any = None
_clock_gettime: Any = None
#: Whether the Embree kernels may be used (set by :func:`embree_enabled`), and why not.
_embree_state: bool | None = None
EMBREE_FAILURE = ""


def _bind_embree() -> None:
    """Load the Embree library for numba's linker and declare its two query functions and
    libc's clock_gettime as external functions (called by symbol name: the compiled kernels
    can be cached)."""
    global _rtc_intersect1, _rtc_occluded1, _clock_gettime
    from llvmlite import binding
    from numba import types

    from .embree_direct import function_address, library_path

    path = library_path()
    if path is None:
        raise RuntimeError("no Embree library next to embreex")
    binding.load_library_permanently(path)
    # The kernels call these by name: the name must lead to this library's functions (another
    # Embree in the process — the bpy module ships one — must not answer for it).
    for name in ("rtcIntersect1", "rtcOccluded1"):
        if binding.address_of_symbol(name) != function_address(name):
            raise RuntimeError(f"{name} resolves to another Embree library in this process")
    query = types.void(types.uintp, types.uintp, types.uintp)
    _rtc_intersect1 = types.ExternalFunction("rtcIntersect1", query)
    _rtc_occluded1 = types.ExternalFunction("rtcOccluded1", query)
    _clock_gettime = types.ExternalFunction("clock_gettime",
                                            types.int32(types.int32, types.uintp))


def embree_enabled() -> bool:
    """Whether casters may call Embree from compiled loops: numba importable and not switched
    off (:data:`AVAILABLE`), the library found and bound, and the two query kernels compiled
    (or loaded from the cache) and checked on a one-triangle scene at the first call; else
    False (:data:`EMBREE_FAILURE` says why) and the embree caster uses embreex's wrapper.
    (The renderer's batch kernels are compiled only when a render needs them:
    :func:`embree_batches_enabled`.)"""
    global _embree_state, EMBREE_FAILURE
    if not AVAILABLE:
        return False
    if _embree_state is None:
        try:
            _bind_embree()
            one = _one_triangle()
            o = np.array([[0.0, 0.0, 1.0], [5.0, 5.0, 1.0]], np.float32)
            d = np.array([[0.0, 0.0, -1.0]], np.float32)
            tri, t = nearest(one.handle, o, d, True)
            hit = occluded(one.handle, o, d, np.inf)
            if tri.tolist() != [0, -1] or abs(float(t[0]) - 1.0) > 1e-6 or \
                    hit.tolist() != [True, False]:
                raise RuntimeError(f"wrong hits from the one-triangle check ({tri}, {t}, "
                                   f"{hit})")
            _embree_state = True
        except Exception as err:  # no library, a broken build: embreex's wrapper instead
            _embree_state, EMBREE_FAILURE = False, f"{type(err).__name__}: {err}"
    return _embree_state


_batches_state: bool | None = None


def embree_batches_enabled() -> bool:
    """Whether the renderer may run per-face batches through :func:`cast_tiles`,
    :func:`shade_tiles` and :func:`finish_tiles`: :func:`enabled`, :func:`embree_enabled`, and
    the three compiled (or loaded from the cache) on tiny inputs at the first call; else False
    (the renderer then casts through the caster's queries)."""
    global _batches_state, EMBREE_FAILURE
    if not (enabled() and embree_enabled()):
        return False
    if _batches_state is None:
        try:
            one = _one_triangle()  # (kept alive while the kernels use its handle)
            _warm_up_embree(one.handle)
            _batches_state = True
        except Exception as err:
            _batches_state, EMBREE_FAILURE = False, f"{type(err).__name__}: {err}"
    return _batches_state


def _one_triangle():
    from .embree_direct import DirectScene

    return DirectScene(np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]),
                       np.array([[0, 1, 2]]))


def _warm_up_embree(scene: int) -> None:
    """The batch kernels once on tiny inputs of the renderer's types."""
    i32 = np.zeros(1, np.int32)
    tiles = np.zeros(1, np.int64)
    xyz = np.zeros((1, 3), np.float32)
    times = np.zeros(4)
    o, tri = cast_tiles(scene, tiles, tiles, xyz, xyz, 1, xyz, times)
    out = {"S": np.zeros((1, 1, 4), np.float32), "mask": np.zeros((1, 1), np.float32),
           "mat": np.zeros((1, 1), np.int32), "face": np.zeros((1, 1), np.int32)}
    code, _ = shade_tiles(scene, tri, o, np.zeros(2, np.int32), np.zeros(2, bool),
                          np.zeros((1, 8), np.float32), np.ones(1, np.float32), xyz, xyz,
                          times)
    finish_tiles(tri, code, np.zeros(2, bool), False, np.zeros(1, bool),
                 np.zeros((2, 4), np.float32), i32, i32, out, 0, 0, tiles, tiles, 1, True, times)


def _row_step(a: NDArray) -> tuple[NDArray, int]:
    """An (R, 3) float32 ray array as (rows, step): one row and step 0 for a stride-0
    broadcast of one row, else the contiguous rows and step 1."""
    if len(a) and a.strides[0] == 0:
        # (A copy: the row of a read-only broadcast would compile a second signature.)
        return np.array(a[:1], dtype=np.float32), 0
    return np.ascontiguousarray(a, dtype=np.float32), 1


def _tmax32(t_max: NDArray | float) -> tuple[NDArray, int]:
    """t_max as embreex passes it: float32, at most 1e30 (1e37 for none), one value (step 0)
    or one per ray."""
    if isinstance(t_max, np.ndarray) and t_max.ndim:
        return np.ascontiguousarray(np.minimum(t_max, 1e30), dtype=np.float32), 1
    t = float(t_max)
    return np.full(1, 1e37 if not math.isfinite(t) else t, np.float32), 0


def nearest(scene: int, o: NDArray, d: NDArray, need_t: bool,
            t_max: NDArray | float = math.inf) -> tuple[NDArray, NDArray | None]:
    """Compiled :func:`_nearest_py` on scene handle ``scene``: (triangle (R,) int32, −1 on a
    miss; t (R,) float32 or None)."""
    oo, ostep = _row_step(o)
    dd, dstep = _row_step(d)
    tm, tstep = _tmax32(t_max)
    tri = np.empty(len(o), np.int32)
    tfar = np.empty(len(o) if need_t else 0, np.float32)
    _get("nearest")(scene, oo, ostep, dd, dstep, tm, tstep, tri, tfar, need_t)
    return tri, (tfar if need_t else None)


def occluded(scene: int, o: NDArray, d: NDArray, t_max: NDArray | float = math.inf
             ) -> NDArray[np.bool_]:
    """Compiled :func:`_occluded_py`: (R,) bool."""
    oo, ostep = _row_step(o)
    dd, dstep = _row_step(d)
    tm, tstep = _tmax32(t_max)
    out = np.empty(len(o), bool)
    _get("occluded")(scene, oo, ostep, dd, dstep, tm, tstep, out)
    return out


def cast_tiles(scene: int, tr: NDArray, tc: NDArray, xl: NDArray, yl: NDArray, tile: int,
               d: NDArray, times: NDArray) -> tuple[NDArray, NDArray]:
    """Compiled :func:`_cast_tiles_py`: (origins (Nt·tile², 3) float32, triangles int32)."""
    return _get("cast_tiles")(scene, tr, tc, xl, yl, tile, d.reshape(1, 3), times)


def shade_tiles(scene: int, tri: NDArray, o: NDArray, code_of: NDArray, cand_ext: NDArray,
                geo: NDArray, ndot_code: NDArray, d: NDArray, ks: NDArray, times: NDArray
                ) -> tuple[NDArray, NDArray]:
    """Compiled :func:`_shade_tiles_py`: (codes (R,) int32, shadow origins (k, 3))."""
    return _get("shade_tiles")(scene, tri, o, code_of, cand_ext, geo, ndot_code,
                               d.reshape(1, 3), ks.reshape(1, 3), times)


def finish_tiles(tri: NDArray, code: NDArray, cand_ext: NDArray, defer: bool,
                 wanted: NDArray, table: NDArray, fidx_ext: NDArray, midx_ext: NDArray,
                 out: dict[str, NDArray], r0: int, c0: int, tr: NDArray, tc: NDArray,
                 tile: int, with_values: bool, times: NDArray) -> None:
    """Compiled :func:`_finish_tiles_py` into ``out``."""
    _get("finish_tiles")(tri, code, cand_ext, defer, wanted, _rows_c(table), fidx_ext,
                         midx_ext, _plane_c(out), out["mask"], out["mat"], out["face"], r0, c0,
                         tr, tc, tile, with_values, times)


# Helpers called from inside kernels: the Python ones until the kernels are compiled (so that
# the sources run as plain Python in the tests), then the compiled ones (_get), in this order
# (a helper may call those before it).
_HELPERS = ("erf", "smith_g1", "tile_index", "ndot", "tile_origins", "shadow_prep",
            "write_tiles", "ray_buffer", "set_ray", "now", "nearest", "occluded")
_ndot = _ndot_py
_erf = _erf_py
_smith_g1 = _smith_g1_py
_tile_index = _tile_index_py
_tile_origins = _tile_origins_py
_shadow_prep = _shadow_prep_py
_write_tiles = _write_tiles_py
_ray_buffer = _ray_buffer_py
_set_ray = _set_ray_py
_now = _now_py
_nearest = _nearest_py
_occluded = _occluded_py


def _get(name: str):
    fn = _compiled.get(name)
    if fn is None:
        g = globals()
        for helper in _HELPERS:
            if g[f"_{helper}"] is g[f"_{helper}_py"]:
                g[f"_{helper}"] = _jit(g[f"_{helper}_py"])
        # A kernel that is also a helper: the one compiled function.
        fn = _compiled[name] = g[f"_{name}"] if name in _HELPERS else _jit(g[f"_{name}_py"])
    return fn


def shadow_prep(tri: NDArray, code_of: NDArray, cand_ext: NDArray, o: NDArray, geo: NDArray,
                ndot_code: NDArray, d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Compiled :func:`_shadow_prep_py`: (code (R,) int32, idx (k,) int64, origins (k, 3)
    float32). ``code_of``: (T + 1,) int32 code of each triangle, then the miss code;
    ``cand_ext`` (G + 1,) bool, last False; ``o`` (R, 3) float32 ray origins; ``geo`` (T, 8)
    float32; ``ndot_code`` (G,) float32; ``d`` (3,) float32 ray direction."""
    return _get("shadow_prep")(tri, code_of, cand_ext, o, geo, ndot_code,
                               d[0], d[1], d[2])


def _rows_c(table: NDArray) -> NDArray:
    """A (G + 1, 4) float32 table as (G + 1,) complex128 (the same memory)."""
    return table.view(np.complex128).reshape(-1)


def _plane_c(out: dict[str, NDArray]) -> NDArray:
    """The (H, W, 4) float32 Stokes plane as (H, W) complex128 (the same memory)."""
    return out["S"].view(np.complex128).reshape(out["S"].shape[:2])


def write_tiles(tr: NDArray, tc: NDArray, tri: NDArray, code: NDArray, table: NDArray,
                fidx_ext: NDArray, midx_ext: NDArray, out: dict[str, NDArray], r0: int, c0: int,
                tile: int, with_values: bool) -> None:
    """Compiled :func:`_write_tiles_py` into ``out`` (``S``, ``mask``, ``mat``, ``face``):
    every plane, the Stokes values only ``with_values``."""
    _get("write_tiles")(tr, tc, tri, code, _rows_c(table), fidx_ext, midx_ext, _plane_c(out),
                        out["mask"], out["mat"], out["face"], r0, c0, tile, with_values, True)


def write_values(tr: NDArray, tc: NDArray, code: NDArray, table: NDArray, fidx_ext: NDArray,
                 midx_ext: NDArray, out: dict[str, NDArray], r0: int, c0: int,
                 tile: int) -> None:
    """Compiled :func:`_write_tiles_py`: the Stokes values of whole tiles only."""
    _get("write_tiles")(tr, tc, code, code, _rows_c(table), fidx_ext, midx_ext, _plane_c(out),
                        out["mask"], out["mat"], out["face"], r0, c0, tile, True, False)


def ortho_luts(c0: int, r0: int, w: int, h: int, width: int, height: int, plane: tuple,
               off: tuple[float, float], x_cam: NDArray, y_cam: NDArray, base: NDArray
               ) -> tuple[NDArray, NDArray]:
    """Compiled :func:`_ortho_luts_py`: (xl (w, 3), yl (h, 3)) float32; ``plane`` the
    camera's (pixel size, shift x, shift y)."""
    xl, yl = np.empty((w, 3), np.float32), np.empty((h, 3), np.float32)
    pix, sx, sy = plane
    c = np.ascontiguousarray
    _get("ortho_luts")(c0, r0, w, h, 0.5 * width, 0.5 * height, float(sx), float(sy),
                       float(pix), float(off[0]), float(off[1]), c(x_cam, dtype=np.float64),
                       c(y_cam, dtype=np.float64), c(base, dtype=np.float64), xl, yl)
    return xl, yl


def table_rows(new: NDArray, normals: NDArray, row_mat: NDArray, sigma_m: NDArray,
               rho_m: NDArray, terms: OneBetaTerms, smith: bool, diffuse: bool,
               cosi: NDArray, e: float, table: NDArray, known: NDArray) -> None:
    """Compiled :func:`_table_rows_py`: rows ``new`` (k,) int64 of ``table`` (G + 1, 4)
    float32 from the (G, 3) float64 ``normals``, (G,) int64 materials ``row_mat``, per-material
    σ and diffuse albedo ``sigma_m``, ``rho_m`` (M,) float64, the call's
    :class:`~leopol_addon.optics.pbrdf.OneBetaTerms`, the options (Smith shadowing, diffuse
    term), (G,) float64 cos θi ``cosi`` and the irradiance ``e``; ``known`` (G,) bool."""
    p = np.array([*terms.k_s, *terms.k_v, terms.hnorm, terms.c_out, terms.s_out, e])
    _get("table_rows")(new, normals, row_mat, sigma_m, rho_m, terms.half, p, smith, diffuse,
                       cosi, table, known)


def tile_origins(tr: NDArray, tc: NDArray, xl: NDArray, yl: NDArray, tile: int) -> NDArray:
    """Compiled :func:`_tile_origins_py`: (Nt·tile², 3) float32 origins."""
    o = np.empty((len(tr) * tile * tile, 3), np.float32)
    _get("tile_origins")(tr, tc, xl, yl, tile, o)
    return o


def group_setup(normals: NDArray, z: NDArray, ks: NDArray
                ) -> tuple[NDArray, NDArray, NDArray]:
    """Compiled :func:`_group_setup_py`: (cos θi (G,) float64, −n·z (G,) float32, candidates
    (G + 1,) bool) of the (G, 3) float64 group normals, the camera axis ``z`` and k_s."""
    g = normals.shape[0]
    cosi, ndot, cand_ext = np.empty(g), np.empty(g, np.float32), np.empty(g + 1, bool)
    _get("group_setup")(normals, *np.asarray(z, dtype=float).reshape(3).tolist(),
                        *np.asarray(ks, dtype=float).reshape(3).tolist(), cosi, ndot, cand_ext)
    return cosi, ndot, cand_ext


def project_bounds(pts: NDArray, a: NDArray, off_u: float, off_v: float
                   ) -> tuple[NDArray, float]:
    """Compiled :func:`_project_bounds_py`: (box (4, K) float64, least depth term)."""
    box = np.empty((4, pts.shape[0]))
    dmin = _get("project_bounds")(pts, np.ascontiguousarray(a, dtype=np.float64),
                                  float(off_u), float(off_v), box)
    return box, float(dmin)


def box_bounds(u: NDArray, v: NDArray) -> NDArray:
    """Compiled :func:`_box_bounds_py`: (4, K) float64."""
    box = np.empty((4, u.shape[0]))
    _get("box_bounds")(np.ascontiguousarray(u), np.ascontiguousarray(v), box)
    return box


def paint_tiles(box: NDArray, c0: int, c1: int, r0: int, r1: int, th: int, tw: int,
                slack: float, tile: int) -> NDArray:
    """Compiled :func:`_paint_tiles_py`: the (th, tw) bool coverage of the window's tiles."""
    count = np.zeros((th + 1, tw + 1), np.int64)
    _get("paint_tiles")(box, c0, c1, r0, r1, th, tw, slack, tile, count)
    return count[:th, :tw] > 0

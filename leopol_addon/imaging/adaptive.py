"""Adaptive refinement: which pixels get the full n×n pattern after a one-sample first pass.

A pixel is refined when its footprint (its box in the image) meets

* a projected *feature edge* — an edge across which the shading may jump: a boundary or
  non-manifold edge, a silhouette (its two faces face the camera differently), a crease (the
  normals differ) or a material border, seen from the front on at least one side. The edges are
  rasterised conservatively (every pixel box a projected segment crosses), so parts thinner
  than a pixel, which no centre sample may hit, are refined all along;
* or a *shadow boundary*, found two ways: (1) the shadows of the *light-silhouette* edges
  (boundary edges and edges whose two faces face the light differently): points along each
  edge, spaced half a pixel footprint, are traced away from the light onto the surface behind
  (:func:`shadow_segments`), and the segments between consecutive shadow points on one
  triangle (the exact image of the edge's shadow on a plane) are rasterised — so the shadow of
  a part thinner than a pixel is refined too; (2) pixels whose centre sample and a
  neighbour's (8-neighbourhood) differ in lit/unlit. The pixels around both are refined too.

Everywhere else the shading is smooth across the pixel (per-face: constant), so its centre
sample stands for its n×n mean.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from .camera import Camera
from .lights import DirectionalLight, PointLight
from .tables import SceneTables

#: ``trace(origins (k, 3), directions (k, 3))`` (world m, unit) -> (triangle (k,) with −1 for
#: a miss, hit points (k, 3) world m): the nearest hits, through the renderer's caster.
Trace = Callable[[NDArray, NDArray], tuple[NDArray, NDArray]]

#: Normals differing by more than this (any component) make an edge a crease.
CREASE_TOLERANCE = 1e-9
_SLACK = 1e-6


def feature_edges(tables: SceneTables, camera: Camera) -> tuple[NDArray, NDArray]:
    """(a, b) vertex indices (E',) of the edges across which the shading may jump, seen by
    ``camera`` (module docstring)."""
    e = tables.edges
    normals = tables.normals
    if camera.is_orthographic:
        facing = normals @ camera.axes[2]
    else:
        facing = np.einsum("ij,ij->i", normals, camera.direction_to_camera(tables.centroids))
    front = np.append(facing > 0, False)  # index −1 (no second face): not front-facing
    f0, f1 = e.face0, e.face1
    boundary = e.count != 2
    silhouette = front[f0] != front[f1]
    visible = front[f0] | front[f1]
    mat = tables.scene.material_index
    crease = visible & ~boundary & (
        (np.abs(normals[f0] - normals[f1]).max(axis=1) > CREASE_TOLERANCE)
        | (mat[f0] != mat[f1]))
    keep = boundary | silhouette | crease
    return e.a[keep], e.b[keep]


def light_silhouette_edges(tables: SceneTables, light: DirectionalLight | PointLight
                           ) -> tuple[NDArray, NDArray]:
    """(a, b) vertex indices of the edges whose shadows bound lit regions: boundary and
    non-manifold edges, and edges whose two faces face the light differently (k_s at the
    edge's midpoint)."""
    e = tables.edges
    v = tables.scene.vertices
    k_s, _, _ = light.illumination(0.5 * (v[e.a] + v[e.b]))
    normals = np.vstack([tables.normals, np.zeros(3)])  # index −1: no second face
    lit0 = np.einsum("ij,ij->i", normals[e.face0], k_s) > 0
    lit1 = np.einsum("ij,ij->i", normals[e.face1], k_s) > 0
    keep = (e.count != 2) | (lit0 != lit1)
    return e.a[keep], e.b[keep]


def shadow_segments(tables: SceneTables, camera: Camera, light: DirectionalLight | PointLight,
                    trace: Trace) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Image segments (ua, va, ub, vb) of the shadows of the light-silhouette edges, and the
    number of rays traced: points along each edge (spaced at most half a pixel footprint)
    traced away from the light; consecutive shadow points on one triangle give a segment
    (a point whose neighbour lands elsewhere gives a zero-length one)."""
    a, b = light_silhouette_edges(tables, light)
    empty = np.zeros(0)
    if not len(a):
        return empty, empty, empty, empty, np.zeros(1, np.int64)
    v = tables.scene.vertices
    pa, pb = v[a], v[b]
    length = np.linalg.norm(pb - pa, axis=1)
    if camera.is_orthographic:
        footprint = np.full(len(a), camera.pixel_size)
    else:
        depth = (camera.position - 0.5 * (pa + pb)) @ camera.axes[2]
        footprint = camera.pixel_size * np.maximum(depth, 1e-12 * tables.radius)
    n = np.ceil(length / (0.5 * footprint)).astype(np.int64) + 1
    seg = np.repeat(np.arange(len(a)), n)
    start = np.cumsum(n) - n
    f = (np.arange(len(seg)) - start[seg]) / np.maximum(n[seg] - 1, 1)
    p = pa[seg] + f[:, None] * (pb - pa)[seg]
    k_s, _, _ = light.illumination(p)
    tri, q = trace(p - 2.0 * tables.eps * k_s, -k_s)
    ok = tri >= 0
    u, vv = np.full(len(p), np.nan), np.full(len(p), np.nan)
    u[ok], vv[ok], _ = camera.project(q[ok])
    # Pairs of consecutive points of one edge, both on one triangle: the segment between;
    # every other hit: the point itself.
    same = (seg[1:] == seg[:-1]) & ok[1:] & ok[:-1] & (tri[1:] == tri[:-1])
    i = np.flatnonzero(same)
    alone = np.flatnonzero(ok)
    ua = np.concatenate([u[i], u[alone]])
    va = np.concatenate([vv[i], vv[alone]])
    ub = np.concatenate([u[i + 1], u[alone]])
    vb = np.concatenate([vv[i + 1], vv[alone]])
    fin = np.isfinite(ua) & np.isfinite(va) & np.isfinite(ub) & np.isfinite(vb)
    return ua[fin], va[fin], ub[fin], vb[fin], np.array([len(p)])


def rasterise(ua: NDArray, va: NDArray, ub: NDArray, vb: NDArray,
              window: tuple[int, int, int, int]) -> NDArray[np.bool_]:
    """(h, w) mask over ``window`` (r0, r1, c0, c1) of the pixels whose box
    [c, c + 1) × [r, r + 1) the 2-D segments (ua, va)–(ub, vb) (pixel coordinates, u right,
    v down) cross or touch (1e-6 px slack). Vectorised: per segment, each unit step along its
    major axis crosses at most 2 (3 with the slack) pixels of the minor axis."""
    r0, r1, c0, c1 = window
    h, w = r1 - r0, c1 - c0
    mask = np.zeros((h, w), bool)
    ua, ub = np.asarray(ua, float) - c0, np.asarray(ub, float) - c0
    va, vb = np.asarray(va, float) - r0, np.asarray(vb, float) - r0
    steep = np.abs(vb - va) > np.abs(ub - ua)
    x0, x1 = np.where(steep, va, ua), np.where(steep, vb, ub)
    y0, y1 = np.where(steep, ua, va), np.where(steep, ub, vb)
    swap = x1 < x0
    x0, x1 = np.where(swap, x1, x0), np.where(swap, x0, x1)
    y0, y1 = np.where(swap, y1, y0), np.where(swap, y0, y1)
    xlim = np.where(steep, h, w)
    ylim = np.where(steep, w, h)
    k0 = np.maximum(np.floor(x0 - _SLACK), 0).astype(np.int64)
    k1 = np.minimum(np.floor(x1 + _SLACK), xlim - 1).astype(np.int64)
    n = np.maximum(k1 - k0 + 1, 0)
    seg = np.repeat(np.arange(len(n)), n)
    if not len(seg):
        return mask
    start = np.cumsum(n) - n
    k = k0[seg] + (np.arange(len(seg)) - start[seg])
    dx = x1 - x0
    slope = np.where(dx > 0, (y1 - y0) / np.where(dx > 0, dx, 1.0), 0.0)[seg]
    xa = np.maximum(k, x0[seg])
    xb = np.minimum(k + 1.0, x1[seg])
    ya = y0[seg] + slope * (xa - x0[seg])
    yb = y0[seg] + slope * (xb - x0[seg])
    ylo = np.floor(np.minimum(ya, yb) - _SLACK).astype(np.int64)
    yhi = np.floor(np.maximum(ya, yb) + _SLACK).astype(np.int64)
    st, yl = steep[seg], ylim[seg]
    for j in range(3):
        y = ylo + j
        ok = (y <= yhi) & (y >= 0) & (y < yl)
        rows = np.where(st, k, y)[ok]
        cols = np.where(st, y, k)[ok]
        mask[rows, cols] = True
    return mask


def boundary_pixels(lit: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """(h, w) pixels whose flag differs from one of their 8 neighbours' (outside counts as
    False), and the pixels around those."""
    h, w = lit.shape
    k = np.pad(lit, 1)
    diff = np.zeros((h + 2, w + 2), bool)
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = k[1:h + 1, 1:w + 1]
        b = k[1 + dr:h + 1 + dr, 1 + dc:w + 1 + dc]
        d = a != b
        diff[1:h + 1, 1:w + 1] |= d
        diff[1 + dr:h + 1 + dr, 1 + dc:w + 1 + dc] |= d
    return dilate(diff[1:-1, 1:-1])


def dilate(m: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """3×3 dilation of a 2-D mask."""
    h, w = m.shape
    k = np.pad(m, 1)
    out = np.zeros_like(m)
    for dr in range(3):
        for dc in range(3):
            out |= k[dr:dr + h, dc:dc + w]
    return out


def refine_mask(tables: SceneTables, camera: Camera, window: tuple[int, int, int, int],
                u: NDArray | None, v: NDArray | None, lit: NDArray[np.bool_],
                cast: NDArray[np.bool_], light: DirectionalLight | PointLight,
                trace: Trace | None) -> tuple[NDArray[np.bool_], int]:
    """((h, w) pixels of ``window`` to refine, rays traced for the shadow boundaries) (module
    docstring): ``u``, ``v`` (V,) projected vertices (None: no projection — every cast pixel
    is refined); ``lit`` (h, w): the first pass's centre samples lit; ``cast`` (h, w):
    pixels the first pass cast; ``trace``: the caster's nearest hits (None: no shadows)."""
    if u is None or v is None:
        return cast.copy(), 0
    a, b = feature_edges(tables, camera)
    mask = rasterise(u[a], v[a], u[b], v[b], window)
    shadow = boundary_pixels(lit)
    rays = 0
    if trace is not None:
        ua, va, ub, vb, n = shadow_segments(tables, camera, light, trace)
        shadow |= dilate(rasterise(ua, va, ub, vb, window))
        rays = int(n[0])
    return (mask | shadow) & cast, rays

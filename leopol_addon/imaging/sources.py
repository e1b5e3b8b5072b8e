"""The light a light curve integrates: the band (spectral sampling), earthshine, magnitudes.

* **Band** (:mod:`..optics.spectral`): the scene's materials are matched to the library by name
  (a :class:`~..optics.spec.SurfaceOptics` named like a library material takes that material's
  n, k(λ); any other keeps its constant n, k, reported); the wavelengths are chosen once per
  scene from the Fresnel terms at the curve's β (and, with earthshine, at all β) and every
  face's Stokes vector is integrated over them once.
* **Earthshine** (:mod:`..orbit.earthshine`): per epoch, the cap quadrature in the body frame;
  per face the unobstructed earthshine Stokes through the full pBRDF, times the face's visible
  fraction (the same face samples as the Sun's); self-shadowing toward the Earth from rays
  drawn from the visible samples in proportion to each one's share of the unshadowed
  earthshine S0, directions from the face's irradiance weights over the cap (so a face's
  shadowed fraction is its irradiance-weighted unblocked fraction of the cap, applied to its
  Stokes vector; directions from a rule twice as fine as the start): the blocked Stokes
  vector is estimated without bias, exactly 0 where nothing blocks, in rounds (the first
  planned for ~1.6 % of the earthshine blocked, each next one for the blocked share
  estimated so far) until its standard error is within ``earthshine_ray_error`` (default
  half of ``earthshine_error``) × the epoch's S0 or ``earthshine_rays`` per sample are cast
  (:class:`~.earth_shadows.ShadowRays`). Faces
  of one (normal, material) are one group (a distant observer: one Stokes vector; normals
  equal to :data:`GROUP_DECIMALS` decimals). Error (reported per epoch): the cap
  quadrature — the sum over groups of area × |rule − half rule| in S0 (conservative;
  tests/test_earthshine_lightcurve.py checks it against a much finer rule) — plus the shadow
  rays' binomial standard error. The cap starts
  at the fewest nodes (``earthshine_nodes``, default 4 × 8 over the sunlit arcs,
  :func:`~..orbit.earthshine.earth_cap`); while the estimate exceeds ``earthshine_error`` ×
  the epoch's unshadowed S0, the groups with the largest estimates (the fewest leaving at
  most half of that in the others: narrow specular lobes) are evaluated again with n_theta,
  n_phi doubled (the previous rule its half rule), round after round, up to
  :data:`MAX_EARTH_N_THETA` (a round for all the block's epochs that need one in one call:
  one doubling per round costs no more calls than two, and stops at the first rule that
  meets the target).
  ``"auto"``: an epoch's earthshine is skipped when its unshadowed share of S0 from the half
  rule of the start — shadows only lower it — is below ``earthshine_tolerance``. Epochs in
  the Earth's umbra are not computed (S = 0, as for the Sun). A light curve hands the
  epochs to this stage in blocks (:data:`EARTH_BLOCK_EPOCHS`) after their Sun passes: the
  caps of a block are one evaluation per rule, and its optics one call per stage (half
  rule, start rule, each refinement round) over all its epochs, each epoch's faces with its
  own observer and caps (:func:`~..orbit.earthshine.earthshine_stokes_views`); the shadow
  rays are drawn per epoch (its random stream) and cast with its pose's caster, so each
  epoch's numbers are the ones it has alone (tested).
* **Magnitudes** (:mod:`..orbit.magnitudes`): per source, exo-atmospheric, and with the air mass
  of the target's elevation the extincted total.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError
from ..optics.materials import Material, get_material, list_materials
from ..optics.spec import SurfaceOptics
from ..optics.spectral import Band, SpectralSampling, choose_wavelengths, get_band
from ..orbit import earthshine as es
from ..orbit import magnitudes as mags
from .earth_shadows import ShadowRays, by_caster, cast_round, shadow_rays

EARTHSHINE_MODES = ("off", "on", "auto")
#: Largest n_theta the automatic refinement of the cap goes to (n_phi = 2 n_theta).
MAX_EARTH_N_THETA = 64
#: The cap's nodes (n_theta, n_phi) the automatic choice starts from (light curves, renders).
EARTH_START_NODES = (4, 8)
#: Faces whose normals agree to this many decimals (and share a material) are one group of
#: a light curve's earthshine, evaluated once at their visible-area-weighted mean normal:
#: coplanar triangles of float32 vertices differ by ~1e-7-1e-6 in their normals (the
#: sample satellite: 599 groups at 12 decimals, 350 at 3 to 5), and the mean makes the error
#: second order in that spread (~1e-12).
GROUP_DECIMALS = 5
#: A light curve's earthshine is evaluated for blocks of up to this many epochs at once (one
#: optics call and one cap evaluation per stage of the block instead of per epoch,
#: :func:`earthshine_epochs`: each costs ~1 ms whatever its size; bench_spectral's
#: generated satellite, 20 epochs at 64 px: 1.47× its Sun-only curve in one block, 1.58× in
#: blocks of 16, two interleaved A/B runs; the operator hands its light curve over in pieces
#: of 16 epochs, its checkpoints) ...
EARTH_BLOCK_EPOCHS = 32
#: ... or fewer when their face samples (kept until the block is evaluated) reach this many
#: points (~33 bytes each) ...
EARTH_BLOCK_POINTS = 1 << 21
#: ... or the triangles of the casters they keep alive (one per pose of an articulated
#: target: the shadow rays toward the Earth are cast with the epoch's own) this many.
EARTH_BLOCK_TRIANGLES = 1 << 22


def cap_error(area: NDArray, rule: NDArray, half: NDArray) -> NDArray:
    """The cap quadrature's error estimate per group of faces (one normal and material):
    ``area × |S0(rule) − S0(half rule)|`` (m² sr⁻¹ per unit solar irradiance), from the
    groups' (G,) projected areas and (G, 4) Stokes vectors with the two rules; summed over the
    groups (no cancellation between them) it is the estimate of a light curve or a render."""
    return np.asarray(area, float) * np.abs(np.asarray(rule)[:, 0] - np.asarray(half)[:, 0])


def check_source_options(opt: Any) -> None:
    """Validate the band and earthshine fields of a LightCurveOptions (LeopolError)."""
    if opt.band is not None:
        get_band(opt.band)
    if not (math.isfinite(opt.spectral_tolerance) and opt.spectral_tolerance > 0):
        raise LeopolError(f"spectral_tolerance must be > 0 (got {opt.spectral_tolerance})")
    if opt.wavelengths is not None and (int(opt.wavelengths) != opt.wavelengths
                                        or opt.wavelengths < 1):
        raise LeopolError(f"wavelengths must be a whole number >= 1 or None (auto) "
                          f"(got {opt.wavelengths})")
    if opt.earthshine not in EARTHSHINE_MODES:
        raise LeopolError(f"earthshine must be 'off', 'on' or 'auto' (got {opt.earthshine!r})")
    if opt.earthshine != "off" and opt.method != "faces":
        raise LeopolError("earthshine needs the light-curve method 'faces'")
    if not (math.isfinite(opt.earthshine_tolerance) and opt.earthshine_tolerance >= 0):
        raise LeopolError(f"earthshine_tolerance must be >= 0 (got {opt.earthshine_tolerance})")
    if opt.earthshine_albedo is not None:
        es.check_albedo(opt.earthshine_albedo)
    try:
        nt, nph = opt.earthshine_nodes
    except (TypeError, ValueError):
        raise LeopolError(f"earthshine_nodes must be (n_theta, n_phi), the cap's starting "
                          f"nodes (got {opt.earthshine_nodes!r})") from None
    for name, v in (("n_theta", nt), ("n_phi", nph)):
        if int(v) != v or v < 4:
            raise LeopolError(f"earthshine_nodes {name} must be a whole number >= 4 (got {v})")
    if opt.extinction is not None and not (math.isfinite(opt.extinction)
                                           and opt.extinction >= 0):
        raise LeopolError(f"extinction must be >= 0 mag per airmass (got {opt.extinction})")
    if not (math.isfinite(opt.earthshine_error) and opt.earthshine_error > 0):
        raise LeopolError(f"earthshine_error must be > 0 (got {opt.earthshine_error})")
    ray_error = getattr(opt, "earthshine_ray_error", None)
    if ray_error is not None and not (math.isfinite(ray_error) and ray_error >= 0):
        raise LeopolError(f"earthshine_ray_error must be >= 0 or None (got {ray_error})")
    if int(opt.earthshine_rays) != opt.earthshine_rays or opt.earthshine_rays < 1:
        raise LeopolError(f"earthshine_rays must be a whole number >= 1 "
                          f"(got {opt.earthshine_rays})")


# --------------------------------------------------------------------------- band
def library_materials(materials: Sequence[SurfaceOptics],
                      given: Sequence[Material] | None = None) -> list[Material]:
    """The :class:`Material` (n, k(λ)) of each surface: ``given`` (one per surface, e.g. the
    Blender presets), else the library material of the same name (case-insensitive), else a
    constant-n, k material (the surface's own constants)."""
    if given is not None:
        mats = list(given)
        if len(mats) != len(materials) or not all(isinstance(m, Material) for m in mats):
            raise LeopolError(f"spectral_materials must be {len(materials)} Material(s), one "
                              "per scene material")
        return mats
    known = {m.lower() for m in list_materials()}
    return [get_material(o.name) if o.name.strip().lower() in known
            else Material.from_nk(o.name, o.n, o.k, sigma=o.sigma,
                                  diffuse_albedo=o.diffuse_albedo, source="constant (scene)")
            for o in materials]


def sampling_for(band: Band, materials: Sequence[SurfaceOptics], k_s: NDArray, k_v: NDArray,
                 opt: Any, given: Sequence[Material] | None = None) -> SpectralSampling:
    """The wavelengths of a light curve: β from each epoch's facet bisector (all β with
    earthshine, whose light comes from a wide cone)."""
    mats = library_materials(materials, given)
    cos_beta = None
    if opt.earthshine == "off":
        cos_beta = np.sqrt(np.clip((1.0 + np.einsum("ij,ij->i", k_s, k_v)) / 2.0, 0.0, 1.0))
    return choose_wavelengths(band, mats, cos_beta, tolerance=opt.spectral_tolerance,
                              count=opt.wavelengths)


def render_sampling(opt: Any, scene: Any, camera: Any, light: Any, fidelity: str,
                    given: Sequence[Material] | None = None) -> SpectralSampling | None:
    """The wavelengths of a render with ``opt.band`` (None without): one β (the facet
    bisector of the light and the view) for a per-face render under a distant light and an
    orthographic camera, else the default spread of β."""
    if opt.band is None:
        return None
    cos_beta = None
    if fidelity == "per_face" and light.is_distant and camera.is_orthographic:
        c = float(np.dot(light.direction_to_light, camera.axes[2]))
        cos_beta = [math.sqrt(max(0.0, (1.0 + c) / 2.0))]
    return choose_wavelengths(get_band(opt.band), library_materials(scene.materials, given),
                              cos_beta, tolerance=opt.spectral_tolerance,
                              count=opt.wavelengths)


# --------------------------------------------------------------------------- earthshine
@dataclass(frozen=True)
class EarthGeometry:
    """Per epoch: ``nadir`` (N, 3) body-frame unit vectors toward the Earth's centre and
    ``distance_km`` (N,) geocentric distance of the satellite."""

    nadir: NDArray[np.float64]
    distance_km: NDArray[np.float64]


def earth_geometry(geo: Any) -> EarthGeometry:
    """Body-frame nadir and geocentric distance of a :class:`~..orbit.passes.PassGeometry`."""
    r = np.asarray(geo.r_sat_teme, dtype=float)
    d = np.linalg.norm(r, axis=1)
    nadir_teme = -r / d[:, None]
    nadir = np.einsum("nji,nj->ni", np.asarray(geo.body_to_teme, dtype=float), nadir_teme)
    return EarthGeometry(nadir, d)


def check_earth_inputs(opt: Any, n: int, nadir: ArrayLike | None,
                       distance_km: ArrayLike | None) -> EarthGeometry | None:
    if opt.earthshine == "off":
        return None
    if nadir is None or distance_km is None:
        raise LeopolError("earthshine needs nadir (N, 3) and distance_km (N,) per epoch "
                          "(sources.earth_geometry(pass_geometry) gives both)")
    v = np.asarray(nadir, dtype=float).reshape(-1, 3)
    d = np.asarray(distance_km, dtype=float).reshape(-1)
    if len(v) != n or len(d) != n:
        raise LeopolError(f"nadir and distance_km need one value per epoch ({n})")
    norm = np.linalg.norm(v, axis=1)
    if not np.all(np.isfinite(norm)) or np.any(norm == 0):
        raise LeopolError("nadir must be finite non-zero vectors")
    if not np.all(d > es.R_EARTH_KM):
        raise LeopolError(f"distance_km must exceed the Earth's radius {es.R_EARTH_KM:g} km")
    return EarthGeometry(v / norm[:, None], d)


def check_observer_inputs(n: int, range_km: ArrayLike | None, elevation_deg: ArrayLike | None
                          ) -> tuple[NDArray | None, NDArray | None]:
    out: list[NDArray | None] = []
    for name, a in (("range_km", range_km), ("elevation_deg", elevation_deg)):
        if a is None:
            out.append(None)
            continue
        v = np.asarray(a, dtype=float).reshape(-1)
        if len(v) != n or not np.all(np.isfinite(v)):
            raise LeopolError(f"{name} needs one finite value per epoch ({n})")
        out.append(v)
    if out[0] is not None and np.any(out[0] <= 0):
        raise LeopolError("range_km must be > 0")
    return out[0], out[1]


@dataclass
class EarthEpoch:
    """One epoch's earthshine: its geometry (body frame: ``nadir``, ``k_s``; ``distance_km``
    geocentric; ``albedo``), the cap in use (``cap``: the half rule of the start, then the
    start rule once computed; None before), and after :func:`earthshine_epochs` its Stokes
    ``S`` (4,), estimated S0 ``error``, unshadowed ``share`` of S0, ``skipped``, ``rays``,
    and ``total_s0`` (Sun + earthshine, for the error's share). ``refine(n_theta, n_phi)``:
    the epoch's cap at those nodes (built once each; :func:`build_caps` builds a block's)."""

    nadir: NDArray[np.float64]
    distance_km: float
    k_s: NDArray[np.float64]
    albedo: float
    sun_scale: float
    cap: es.EarthCap | None = None
    S: NDArray[np.float64] = field(default_factory=lambda: np.zeros(4))
    error: float = 0.0
    share: float = 0.0
    skipped: bool = False
    rays: int = 0
    total_s0: float = 0.0
    error_parts: tuple[float, float] = (0.0, 0.0)
    nodes: tuple[int, int] = (0, 0)
    nodes_start: tuple[int, int] = (0, 0)
    groups_refined: int = 0
    shadow_rays: float = 0.0  # shadow rays toward the Earth cast per visible sample
    shadow_rounds: int = 0
    built: dict[tuple[int, int], es.EarthCap] = field(default_factory=dict, repr=False)
    # the block's cap frames and this epoch's row (shared by the caps of every rule)
    frames: tuple[es.CapFrames, int] | None = field(default=None, repr=False)

    @classmethod
    def make(cls, geo: EarthGeometry, i: int, k_s: NDArray, band: Band | None, opt: Any,
             sunlit_fraction: float) -> EarthEpoch:
        albedo = (opt.earthshine_albedo if opt.earthshine_albedo is not None
                  else band.earth_albedo if band is not None else es.DEFAULT_ALBEDO)
        nodes = tuple(int(v) for v in opt.earthshine_nodes)
        return cls(geo.nadir[i], float(geo.distance_km[i]), np.asarray(k_s, dtype=float),
                   float(albedo), float(sunlit_fraction), nodes=nodes, nodes_start=nodes)

    @property
    def nodes_half(self) -> tuple[int, int]:
        """The half rule of the start: the nodes of the skip test."""
        return max(2, self.nodes_start[0] // 2), max(2, self.nodes_start[1] // 2)

    def refine(self, n_theta: int, n_phi: int) -> es.EarthCap:
        key = (int(n_theta), int(n_phi))
        if key not in self.built:
            build_caps([self], key)
        return self.built[key]


def build_caps(epochs: Sequence[EarthEpoch], nodes: tuple[int, int]) -> list[es.EarthCap]:
    """Each epoch's cap at ``nodes`` (n_theta, n_phi): those not built yet in one
    :func:`~..orbit.earthshine.earth_caps` evaluation per albedo for all of them."""
    key = (int(nodes[0]), int(nodes[1]))
    todo = [e for e in epochs if key not in e.built]
    for albedo in sorted({e.albedo for e in todo}):
        these = [e for e in todo if e.albedo == albedo]
        frames = None
        if these[0].frames is not None and all(e.frames is not None
                                               and e.frames[0] is these[0].frames[0]
                                               for e in these):
            frames = these[0].frames[0].take([e.frames[1] for e in these])
        caps = es.earth_caps(np.stack([e.nadir for e in these]),
                             [e.distance_km for e in these], np.stack([e.k_s for e in these]),
                             albedo, n_theta=key[0], n_phi=key[1], with_error=False,
                             frames=frames)
        for e, cap in zip(these, caps, strict=True):
            e.built[key] = cap
    return [e.built[key] for e in epochs]


def unique_rows(key: NDArray) -> tuple[NDArray, NDArray]:
    """(first, group) of the distinct rows of ``key`` (R, C) in lexicographic order: the index
    of each one's first occurrence and each row's group — as ``np.unique(key, axis=0,
    return_index=True, return_inverse=True)``, by a stable lexsort (several times faster)."""
    if not len(key):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    order = np.lexsort(key.T[::-1])
    ks = key[order]
    new = np.ones(len(ks), bool)
    new[1:] = np.any(ks[1:] != ks[:-1], axis=1)
    group = np.empty(len(ks), np.int64)
    group[order] = np.cumsum(new) - 1
    return order[new], group


def normal_groups(normals: NDArray, mi: NDArray, decimals: int | None = None,
                  block: NDArray | None = None) -> tuple[NDArray, NDArray]:
    """(first, group) of the distinct (normal rounded to ``decimals``, material) of faces
    with unit ``normals`` (F, 3) and material indices ``mi`` (F,) (``decimals`` None:
    :data:`GROUP_DECIMALS`; ``block`` (F,) integers >= 0, e.g. each face's epoch, a first
    column): :func:`unique_rows` of ``[block, np.round(normals, decimals), mi]`` — the same
    groups in the same order, from one integer key per face (the rounded components as the
    integers ``rint(n × 10^decimals)`` that ``np.round`` divides back, the block and the
    material, packed in lexicographic order; three times faster) where it fits in 63 bits,
    else by :func:`unique_rows`."""
    decimals = GROUP_DECIMALS if decimals is None else int(decimals)
    m_count = int(mi.max(initial=0)) + 1
    b_count = 1 if block is None else int(block.max(initial=0)) + 1
    span = 2 * 10 ** decimals + 1  # rint(n × 10^d) of |n| <= 1: [-10^d, 10^d]
    if (not len(mi) or b_count * span ** 3 * m_count >= 1 << 63
            or not np.all(np.abs(normals) <= 1.0)):
        cols = [np.round(normals, decimals), mi]
        return unique_rows(np.column_stack(cols if block is None else [block, *cols]))
    q = np.rint(normals * 10.0 ** decimals).astype(np.int64) + 10 ** decimals
    key = ((q[:, 0] * span + q[:, 1]) * span + q[:, 2]) * m_count + mi
    if block is not None:
        key += block.astype(np.int64) * (span ** 3 * m_count)
    _, first, group = np.unique(key, return_index=True, return_inverse=True)
    return first, group.reshape(-1)


@dataclass(frozen=True)
class EarthFaces:
    """What the Sun pass of one epoch hands to its earthshine (:func:`earthshine_epochs`):
    the visible ``faces`` (F,) (ascending), their unit ``normals`` (F, 3), material indices
    ``mi`` (F,) and projected visible areas ``weight`` (F,) m²; the face samples ``points``
    (P, 3), each visible face's ``first`` sample (F,) (its samples are consecutive) and
    ``n_seen`` (F,) seen samples, and ``seen`` (P,) (unoccluded toward the observer); ``kv``
    (3,) toward the observer and ``rot`` the body-from-camera rotation (3, 3); the epoch's
    ``caster`` and ``rng`` (the shadow rays toward the Earth continue its draws, so a block
    of epochs gives the numbers of one epoch at a time); ``sun_s0``: the Sun's S0 of the
    epoch (m² sr⁻¹, before the sunlit fraction)."""

    faces: NDArray[np.int64]
    normals: NDArray[np.float64]
    mi: NDArray[np.int64]
    weight: NDArray[np.float64]
    points: NDArray[np.float64]
    first: NDArray[np.int64]
    n_seen: NDArray[np.int64]
    seen: NDArray[np.bool_]
    kv: NDArray[np.float64]
    rot: NDArray[np.float64]
    caster: Any
    rng: np.random.Generator | None
    sun_s0: float


@dataclass
class _Groups:
    """One epoch's faces as (normal, material) groups (a distant observer: one Stokes vector
    per group), with the evaluation's running state."""

    earth: EarthEpoch
    x: EarthFaces
    group: NDArray[np.int64]  # (F,) each face's group
    mi: NDArray[np.int64]  # (G,) material
    weight: NDArray[np.float64]  # (G,) projected visible area, m²
    normals: NDArray[np.float64]  # (G, 3) area-weighted mean normal, unit
    per_group: NDArray[np.float64] | None = None  # (G, 4) at the current rule
    err: NDArray[np.float64] | None = None  # (G,) quadrature error estimates

    @classmethod
    def of(cls, earths: Sequence[EarthEpoch], inputs: Sequence[EarthFaces]) -> list[_Groups]:
        """The groups of each epoch with visible faces, all the epochs' in one grouping: faces
        of one (normal, material) have the same earthshine Stokes vector (the cap is one for
        the whole target), so each group is evaluated once, at its faces' visible-area-
        weighted mean normal (normals that agree to GROUP_DECIMALS). The faces of one pose
        are grouped once (:func:`normal_groups` of the union of its epochs' visible faces):
        each epoch's groups are consecutive and numbered, and summed, as its own grouping
        would number and sum them."""
        pairs = [(e, x) for e, x in zip(earths, inputs, strict=True) if len(x.faces)]
        if not pairs:
            return []
        sizes = np.array([len(x.faces) for _, x in pairs])
        normals = np.concatenate([x.normals for _, x in pairs])
        weight = np.concatenate([x.weight for _, x in pairs])
        f_start = np.concatenate([[0], np.cumsum(sizes)])
        # one grouping per pose (its caster: the faces of one pose keep their normals) of the
        # union of its epochs' visible faces, its groups in key order; each epoch's groups
        # are those its faces use, numbered in that order (as its own grouping numbers them)
        mi = np.concatenate([x.mi for _, x in pairs])
        local = np.empty(len(normals), np.int64)
        g_first: list[NDArray] = [np.zeros(0, np.int64)] * len(pairs)  # a face row per group
        for members in by_caster([x for _, x in pairs]):
            faces = np.concatenate([pairs[i][1].faces for i in members])
            rows = np.concatenate([np.arange(f_start[i], f_start[i + 1]) for i in members])
            table = np.full(int(faces.max()) + 1, -1, np.int64)
            table[faces] = rows  # a row of each face of the union
            union = np.flatnonzero(table >= 0)
            u_rows = table[union]
            table[union] = np.arange(len(union))  # each face's place in the union
            u_first, u_group = normal_groups(normals[u_rows], mi[u_rows])
            for i in members:
                gid = u_group[table[pairs[i][1].faces]]
                present = np.bincount(gid, minlength=len(u_first)) > 0
                local[f_start[i]:f_start[i + 1]] = (np.cumsum(present) - 1)[gid]
                g_first[i] = u_rows[u_first[np.flatnonzero(present)]]
        g_count = np.array([len(r) for r in g_first])
        g_start = np.concatenate([[0], np.cumsum(g_count)])
        first = np.concatenate(g_first)
        group = local + np.repeat(g_start[:-1], sizes)
        g_weight = np.bincount(group, weights=weight, minlength=len(first))
        g_normals = np.stack([np.bincount(group, weights=weight * normals[:, c],
                                          minlength=len(first)) for c in range(3)], axis=1)
        norm = np.linalg.norm(g_normals, axis=1)
        g_normals = np.where((norm > 0)[:, None],
                             g_normals / np.where(norm > 0, norm, 1.0)[:, None],
                             normals[first])
        out = []
        for i, (earth, x) in enumerate(pairs):
            g = slice(g_start[i], g_start[i + 1])
            out.append(cls(earth, x, local[f_start[i]:f_start[i + 1]], mi[first[g]],
                           g_weight[g], g_normals[g]))
        return out

    def budget(self, share: float) -> float:
        """``share`` × the epoch's unshadowed total S0 (Sun + earthshine at the current rule)."""
        return share * (float(self.weight @ self.per_group[:, 0])
                        + self.x.sun_s0 * self.earth.sun_scale)


def _stokes_of(work: list[_Groups], caps: list[list[es.EarthCap]], rows: list[NDArray],
               materials: Any, opt: Any, spectral: SpectralSampling | None,
               s0_only: bool = False) -> list[NDArray]:
    """The unobstructed Stokes vectors (len(caps[i]), len(rows[i]), 4) of the groups
    ``rows[i]`` of epoch ``work[i]`` under each of its ``caps[i]``: all epochs in one optics
    call (each material with its own model, band-integrated with ``spectral``; ``s0_only``:
    S0 alone, S1..S3 0)."""
    if not work:
        return []
    sizes = [len(r) for r in rows]
    out = es.earthshine_stokes_views(
        caps, np.concatenate([w.normals[r] for w, r in zip(work, rows, strict=True)]),
        np.repeat(np.arange(len(work)), sizes), np.stack([w.x.kv for w in work]), materials,
        np.concatenate([w.mi[r] for w, r in zip(work, rows, strict=True)]),
        options=opt.pbrdf, out_basis=(np.stack([w.x.rot[:, 0] for w in work]),
                                      np.stack([w.x.rot[:, 1] for w in work])),
        spectral=spectral, s0_only=s0_only)
    ends = np.cumsum(sizes)
    return [out[:len(c), e - s:e] for c, s, e in zip(caps, sizes, ends, strict=True)]


def earthshine_epochs(epochs: Sequence[EarthEpoch], inputs: Sequence[EarthFaces],
                      materials: Any, opt: Any, spectral: SpectralSampling | None) -> None:
    """Fill each of ``epochs`` (:class:`EarthEpoch`: S, error, share, skipped, rays, …) from
    its Sun pass's :class:`EarthFaces` (module docstring for the method). The optics of all
    the epochs are evaluated together, stage by stage — the half rule of the start, the start
    rule, each refinement — one call per stage, not per epoch; the shadow rays toward the
    Earth drawn per epoch (its own random stream) and cast per caster. The result of each
    epoch is the one it would have alone."""
    work = _Groups.of(epochs, inputs)
    if not work:
        return
    frames = es.cap_frames(np.stack([w.earth.nadir for w in work]),
                           [w.earth.distance_km for w in work],
                           np.stack([w.earth.k_s for w in work]))
    for i, w in enumerate(work):
        w.earth.frames = (frames, i)

    def every(ws: list[_Groups]) -> list[NDArray]:  # all the groups of each epoch
        return [np.arange(len(w.mi)) for w in ws]

    for w, cap in zip(work, build_caps([w.earth for w in work], work[0].earth.nodes_half),
                      strict=True):
        w.earth.cap = cap
    # the half rule serves the skip test and the start rule's error estimate: S0 alone
    halves = _stokes_of(work, [[w.earth.cap] for w in work], every(work), materials, opt,
                        spectral, s0_only=True)
    computing = []
    for w, half in zip(work, halves, strict=True):
        earth = w.earth
        earth.share = es.share_upper_bound(float(w.weight @ half[0][:, 0]),
                                           w.x.sun_s0 * earth.sun_scale)
        if opt.earthshine == "auto" and earth.share < opt.earthshine_tolerance:
            earth.skipped = True
            continue
        w.per_group = half[0]  # the half rule until the start rule replaces it
        computing.append(w)
    if not computing:
        return
    for w, cap in zip(computing, build_caps([w.earth for w in computing],
                                            computing[0].earth.nodes_start), strict=True):
        w.earth.cap = cap
    starts = _stokes_of(computing, [[w.earth.cap] for w in computing], every(computing),
                        materials, opt, spectral)
    for w, start in zip(computing, starts, strict=True):
        # each group's share of the estimate: its |rule − half rule| (summed as absolute
        # values: no cancellation between groups)
        w.err = cap_error(w.weight, start[0], w.per_group)
        w.per_group = start[0]
    if opt.shadows:  # the shadow rays' cap, which the first refinement round uses too
        build_caps([w.earth for w in computing], _shade_nodes(computing[0].earth))
    _refine_caps(computing, materials, opt, spectral)
    _shadow_rays(computing, opt)


def _shade_nodes(earth: EarthEpoch) -> tuple[int, int]:
    """The cap the shadow rays toward the Earth draw their directions from: twice as fine as
    the start (refinement concerns a few glossy groups' lobes, not where the cap is
    blocked)."""
    return 2 * earth.nodes_start[0], 2 * earth.nodes_start[1]


def _refine_caps(work: list[_Groups], materials: Any, opt: Any,
                 spectral: SpectralSampling | None) -> None:
    """Refine the cap for the groups with the largest estimates — narrow specular lobes
    reflecting the Earth — until each epoch's sum is within ``earthshine_error`` of its
    unshadowed total S0 (or n_theta is :data:`MAX_EARTH_N_THETA`): the fewest groups whose
    refinement leaves at most half of that in the others, n_theta and n_phi doubled (the
    previous rule the new one's half rule). All epochs that need a round in one optics
    call."""
    tol = opt.earthshine_error
    while True:
        todo, rows_of = [], []
        for w in work:
            if 2 * w.earth.nodes[0] > MAX_EARTH_N_THETA:
                continue
            budget = w.budget(tol)
            if w.err.sum() <= budget:
                continue
            order = np.argsort(-w.err)
            rest = w.err.sum() - np.cumsum(w.err[order])
            rows_of.append(order[:int(np.searchsorted(-rest, -0.5 * budget)) + 1])
            todo.append(w)
        if not todo:
            break
        finer_nodes = [(2 * w.earth.nodes[0], 2 * w.earth.nodes[1]) for w in todo]
        for key in sorted(set(finer_nodes)):  # each rule's caps in one evaluation
            build_caps([w.earth for w, k in zip(todo, finer_nodes, strict=True) if k == key],
                       key)
        caps = [[w.earth.refine(*k)] for w, k in zip(todo, finer_nodes, strict=True)]
        for w, rows, nodes, got in zip(todo, rows_of, finer_nodes,
                                       _stokes_of(todo, caps, rows_of, materials, opt, spectral),
                                       strict=True):
            w.err[rows] = cap_error(w.weight[rows], got[0], w.per_group[rows])
            w.per_group[rows] = got[0]
            w.earth.nodes = nodes
            w.earth.groups_refined = max(w.earth.groups_refined, len(rows))


def _shadow_rays(work: list[_Groups], opt: Any) -> None:
    """The self-shadowing toward the Earth of a block's epochs (a
    :class:`~.earth_shadows.ShadowRays` each),
    then their S, error and rays. Each round of the epochs that need one is drawn epoch by
    epoch (each from its own random stream) and cast together
    (:func:`~.earth_shadows.cast_round`: one ray cast per caster)."""
    shadows: list[ShadowRays | None] = [None] * len(work)
    if opt.shadows:
        plans = []
        shadows[:] = shadow_rays(build_caps([w.earth for w in work], _shade_nodes(work[0].earth)),
                                 [w.normals for w in work], [w.per_group for w in work],
                                 [w.group for w in work], [w.x for w in work])
        for w, sh in zip(work, shadows, strict=True):
            budget = w.budget(0.5 * opt.earthshine_error if opt.earthshine_ray_error is None
                              else opt.earthshine_ray_error)
            limit = int(opt.earthshine_rays) * sh.units
            plans.append((budget, limit))
        todo = list(range(len(work)))
        while todo:  # rounds planned from the estimate so far, until the target or the limit
            cast_round([shadows[i] for i in todo],
                       [shadows[i].next_round(*plans[i]) for i in todo])
            todo = [i for i in todo if not shadows[i].done(*plans[i])]
    for w, sh in zip(work, shadows, strict=True):
        earth, x = w.earth, w.x
        quad_err = float(w.err.sum())
        blocked, samp_err = (np.zeros(4), 0.0) if sh is None else sh.estimate()
        if sh is not None:
            earth.shadow_rays = sh.rays / max(sh.units, 1)
            earth.shadow_rounds = sh.rounds
            earth.rays = sh.cast_rays
        earth.S = w.weight @ w.per_group - blocked  # unshadowed − blocked
        earth.error = quad_err + samp_err
        earth.error_parts = (quad_err, samp_err)
        earth.total_s0 = float(earth.S[0]) + x.sun_s0 * earth.sun_scale


def earth_summary(log: list[EarthEpoch], opt: Any) -> dict[str, Any]:
    """What the light curve reports about earthshine."""
    done = [e for e in log if not e.skipped]
    return {
        "mode": opt.earthshine, "tolerance": opt.earthshine_tolerance,
        "error_target": opt.earthshine_error,
        "model": next((e.cap.describe() for e in log if e.cap is not None), {}),
        "nodes": list(opt.earthshine_nodes), "shadow_rays_per_sample": opt.earthshine_rays,
        "max_shadow_rays_per_sample_cast": max((e.shadow_rays for e in done), default=0.0),
        "max_shadow_rounds": max((e.shadow_rounds for e in done), default=0),
        "epochs_computed": len(done), "epochs_skipped": len(log) - len(done),
        "max_share_of_skipped": max((e.share for e in log if e.skipped), default=0.0),
        "max_error_of_total_s0": max((e.error / e.total_s0 for e in done
                                      if e.total_s0 > 0), default=0.0),
        "max_quadrature_error_of_total_s0": max((e.error_parts[0] / e.total_s0 for e in done
                                                 if e.total_s0 > 0), default=0.0),
        "max_shadow_ray_error_of_total_s0": max((e.error_parts[1] / e.total_s0 for e in done
                                                 if e.total_s0 > 0), default=0.0),
        "rays": int(sum(e.rays for e in log)),
        "max_nodes_used": list(max((e.nodes for e in done), default=(0, 0))),
        "max_groups_refined": max((e.groups_refined for e in done), default=0),
        "choice": ("computed in every epoch" if opt.earthshine == "on" else
                   f"auto: skipped in {len(log) - len(done)} of {len(log)} epochs where its "
                   f"unshadowed share of S0 was below {opt.earthshine_tolerance:g}"),
    }


def merge_earth_summaries(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """One :func:`earth_summary` of consecutive light-curve pieces."""
    out = dict(parts[0])
    for key in ("epochs_computed", "epochs_skipped", "rays"):
        out[key] = sum(p[key] for p in parts)
    for key in ("max_share_of_skipped", "max_error_of_total_s0",
                "max_quadrature_error_of_total_s0", "max_shadow_ray_error_of_total_s0",
                "max_nodes_used", "max_groups_refined", "max_shadow_rays_per_sample_cast",
                "max_shadow_rounds"):
        out[key] = max(p[key] for p in parts)
    n = out["epochs_computed"] + out["epochs_skipped"]
    if out["mode"] == "auto":
        out["choice"] = (f"auto: skipped in {out['epochs_skipped']} of {n} epochs where its "
                         f"unshadowed share of S0 was below {out['tolerance']:g}")
    return out


# --------------------------------------------------------------------------- columns
def source_columns(lc: Any) -> dict[str, NDArray]:
    """Per-source Stokes columns of a light curve with earthshine, and the magnitude columns
    when it has ``range_km``."""
    if lc.S_earth is None:
        return magnitude_columns(lc) if lc.range_km is not None else {}
    sun = lc.S - lc.S_earth
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(lc.S[:, 0] > 0, lc.S_earth[:, 0] / lc.S[:, 0], 0.0)
    cols = {f"S{i}_sun_m2_sr": sun[:, i] for i in range(4)}
    cols.update({f"S{i}_earth_m2_sr": lc.S_earth[:, i] for i in range(4)})
    cols["earth_share"] = share
    cols["earth_S0_error_m2_sr"] = lc.earth_error
    cols["earth_skipped"] = lc.earth_skipped
    if lc.range_km is not None:
        cols.update(magnitude_columns(lc))
    return cols


def magnitude_columns(lc: Any) -> dict[str, NDArray]:
    """``mag_<band>`` (total, exo-atmospheric), ``mag_<band>_sun``, ``mag_<band>_earth`` (with
    earthshine), and with ``elevation_deg``: ``airmass``, ``extinction_mag``,
    ``mag_<band>_observed``. The band: the light curve's, else V (then the single-wavelength
    pBRDF stands for the V band: an approximation)."""
    if lc.range_km is None:
        raise LeopolError("magnitudes need range_km per epoch")
    band, tag = mags.magnitude_band(lc.info.get("band"))
    out = {f"mag_{tag}": mags.apparent_magnitude(lc.S[:, 0], lc.range_km, band)}
    if lc.S_earth is not None:
        out[f"mag_{tag}_sun"] = mags.apparent_magnitude(lc.S[:, 0] - lc.S_earth[:, 0],
                                                        lc.range_km, band)
        out[f"mag_{tag}_earth"] = mags.apparent_magnitude(lc.S_earth[:, 0], lc.range_km, band)
    if lc.elevation_deg is not None:
        x = mags.airmass_kasten_young(lc.elevation_deg)
        ext = lc.info.get("extinction_mag_per_airmass", band.extinction) * x
        out["airmass"] = x
        out["extinction_mag"] = ext
        out[f"mag_{tag}_observed"] = out[f"mag_{tag}"] + ext
    return out

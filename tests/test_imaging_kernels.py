"""The optional compiled kernels (leopol_addon/imaging/kernels.py) against the numpy path.

The kernels must change speed only: every render below is compared bit for bit (S, mask,
material and face planes, rays, rows evaluated) with the same render through numpy (and,
where the kernels call Embree themselves, through embreex's wrapper). Their
Python sources are also checked directly against the numpy formulas, so the logic is tested
even where numba is missing (locally; CI requires it)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import require

from leopol_addon.imaging import kernels, meshes
from leopol_addon.imaging import render as render_module
from leopol_addon.imaging.camera import Camera, look_at_rotation, rotation_from_view
from leopol_addon.imaging.lights import DirectionalLight
from leopol_addon.imaging.raycast import make_caster
from leopol_addon.imaging.render import TILE, RenderOptions, render_stokes
from leopol_addon.optics import pbrdf
from leopol_addon.optics.pbrdf import PBRDFOptions


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _ortho(kv, size, scale):
    rot = rotation_from_view(_unit(kv))
    return Camera(30.0 * rot[:, 2], rot, size[0], size[1], projection="orthographic",
                  ortho_scale=scale)


def _planes(img):
    return img.S, img.mask, img.material_index, img.face_index


def _render_both(monkeypatch, scene, cam, light, **opts):
    """(with kernels, through numpy, the renderer's kernel flags of the first)."""
    flags = {}
    run = render_module._Renderer.run

    def spy(self):
        image = run(self)
        if not flags:  # the first render (with kernels)
            flags.update(prep=self.kernel_prep, write=self.kernel_write, rows=self.kernel_rows,
                         fused=self.kernel_fused)
        return image

    monkeypatch.setattr(render_module._Renderer, "run", spy)
    fast = render_stokes(scene, cam, light, RenderOptions(**opts))
    monkeypatch.setattr(kernels, "AVAILABLE", False)
    slow = render_stokes(scene, cam, light, RenderOptions(**opts))
    monkeypatch.setattr(kernels, "AVAILABLE", True)
    return fast, slow, flags


def _jittered(subdivisions, seed=2):
    """The test satellite with its vertices moved by up to 0.2 mm and diffuse albedos: (nearly)
    every triangle has a normal of its own, so the renderer keeps tables of exact (normal,
    material) groups (more than T/4 groups) and evaluates their rows as the hits need them."""
    s = meshes.satellite(subdivisions=subdivisions)
    rng = np.random.default_rng(seed)
    mats = tuple(dataclasses.replace(m, diffuse_albedo=0.1 + 0.2 * i)
                 for i, m in enumerate(s.materials))
    moved = s.vertices + rng.uniform(-2e-4, 2e-4, s.vertices.shape)
    return dataclasses.replace(s, vertices=moved, materials=mats)


SMITH_DIFFUSE = PBRDFOptions(shadowing="smith", diffuse=True)
CASES = [
    # (mesh subdivisions (negative: jittered), camera, options, kernel passes expected
    # (prep, write, rows, fused: Embree called from the kernels, a batch in three calls))
    ("group tables, 1 thread", 6, "ortho", {"pipeline": False}, (True, True, False, True)),
    ("group tables, 2 threads", 6, "ortho", {"chunk_rays": 2048}, (True, True, False, True)),
    ("tiles over the border", 6, "ortho_odd", {"pipeline": False}, (True, False, False, False)),
    ("adaptive 3x3", 6, "ortho", {"samples": 3, "adaptive": True},
     (False, False, False, False)),
    ("uniform 2x2", 6, "ortho", {"samples": 2, "chunk_rays": 4096}, (True, False, False, False)),
    ("no shadows", 6, "ortho", {"shadows": False}, (False, True, False, False)),
    ("per-triangle rows, deferred", 40, "far", {"fidelity": "per_face", "chunk_rays": 8192},
     (False, True, False, False)),
    ("per-sample", 6, "ortho", {"fidelity": "per_sample"}, (False, False, False, False)),
    ("exact groups, rows at once", -6, "ortho", {"pipeline": False}, (True, True, True, True)),
    ("exact groups, deferred rows, 2 threads", -24, "ortho", {}, (True, True, True, True)),
    # One batch: the numpy path evaluates the rows as the batch needs them, the fused one
    # collects them and writes the values afterwards.
    ("exact groups, rows after one batch", -24, "ortho", {"pipeline": False,
                                                         "chunk_rays": 1 << 20},
     (True, True, True, True)),
    ("exact groups, lazy rows, Smith + diffuse, 2x2", -24, "ortho",
     {"samples": 2, "chunk_rays": 1 << 16, "pbrdf": SMITH_DIFFUSE}, (True, False, True, False)),
    ("exact groups, adaptive, Smith + diffuse", -24, "ortho",
     {"samples": 2, "adaptive": True, "pbrdf": SMITH_DIFFUSE}, (False, False, True, False)),
]


@pytest.mark.parametrize("label,subdiv,camera,opts,expect", CASES, ids=[c[0] for c in CASES])
def test_kernels_give_the_numpy_image_bit_for_bit(monkeypatch, label, subdiv, camera, opts,
                                                  expect):
    require("numba")
    require("embreex")
    assert kernels.AVAILABLE
    scene = meshes.satellite(subdivisions=subdiv) if subdiv > 0 else _jittered(-subdiv)
    kv = [0.9, -0.6, 0.5]
    light = DirectionalLight([-0.7, 0.5, 0.5])
    if camera == "far":
        pos = 40e3 * _unit(kv)
        cam = Camera.from_detector(512, 384, 6.5, 25000.0, pos, look_at_rotation(pos, [0, 0, 0]))
    else:
        # ortho_odd: the satellite overfills a 301 × 203 frame, so tiles overhang its border.
        cam = _ortho(kv, (301, 203), 6.0) if camera == "ortho_odd" else \
            _ortho(kv, (320, 256), 11.0)
    fast, slow, flags = _render_both(monkeypatch, scene, cam, light, backend="embree", **opts)
    fused = expect[3] and kernels.embree_batches_enabled()  # (no library: unfused)
    assert (flags["prep"], flags["write"], flags["rows"], flags["fused"]) == expect[:3] + (fused,)
    assert fast.S[..., 0].max() > 0
    for a, b in zip(_planes(fast), _planes(slow), strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    for key in ("rays_primary", "rays_shadow", "pixels_cast", "faces_evaluated"):
        assert getattr(fast.stats, key) == getattr(slow.stats, key), key


def test_shadow_prep_source_matches_the_numpy_formulas():
    """The kernel's Python source (as numba compiles it) against the renderer's numpy
    shadow-origin code on one real batch, without numba."""
    scene = meshes.satellite(subdivisions=6)
    cam = _ortho([0.9, -0.6, 0.5], (256, 192), 11.0)
    light = DirectionalLight([-0.7, 0.5, 0.5])
    caster = make_caster(scene, "numpy")
    r = render_module._Renderer(scene, cam, light, RenderOptions(pipeline=False), caster)
    r._prepare_tables()
    assert r.code_of is not None
    th, tw = r.cover.shape
    luts = r._tile_luts(np.array([[0.5, 0.5]]), th, tw)
    tr, tc = np.nonzero(r.cover)
    o, d = r._tile_rays(tr, tc, luts)
    tri, _ = caster.cast_raw(o, d, need_t=False)
    tri = tri.astype(np.int32)
    geo = r.tab.geo_rows.view(np.float32).reshape(-1, 8)
    code, idx, so = kernels._shadow_prep_py(tri, r.code_of, r.cand_ext, o, geo, r.ndot_code,
                                            *r.dir32)
    ref_code = np.take(r.code_of, tri)
    ref_idx = np.flatnonzero(np.take(r.cand_ext, ref_code))
    assert len(ref_idx) > 1000
    assert np.array_equal(code, ref_code) and np.array_equal(idx, ref_idx)
    ref_so = r._shadow_origins(o, d, ref_idx, np.take(tri, ref_idx), ref_code)
    assert so.dtype == np.float32 and np.array_equal(so, ref_so)


def test_write_sources_match_the_tile_views():
    """The plane-writing kernels' Python sources put each tile's pixels where the renderer's
    tile views do (random tiles, codes and triangles, misses and unlit samples included)."""
    rng = np.random.default_rng(3)
    H, W, r0, c0 = 64, 80, 8, 16
    th, tw = 5, 7
    cells = rng.choice(th * tw, 20, replace=False)
    tr, tc = (cells // tw).astype(np.intp), (cells % tw).astype(np.intp)
    P = len(tr) * TILE * TILE
    T, G = 50, 12
    tri = rng.integers(-1, T, P).astype(np.int32)
    code = rng.integers(-1, G, P).astype(np.int32)
    table = rng.random((G + 1, 4)).astype(np.float32)
    table[G] = 0.0
    fidx = np.append(rng.integers(0, 9, T), -1).astype(np.int32)
    midx = np.append(rng.integers(0, 3, T), -1).astype(np.int32)

    def blank():
        return {"S": np.zeros((H, W, 4), np.float32), "mask": np.zeros((H, W), np.float32),
                "mat": np.full((H, W), -1, np.int32), "face": np.full((H, W), -1, np.int32)}

    got = blank()
    kernels._write_tiles_py(tr, tc, tri, code, kernels._rows_c(table), fidx, midx,
                            kernels._plane_c(got), got["mask"],
                            got["mat"], got["face"], r0, c0, TILE, True, True)
    ref = blank()
    window = (r0, r0 + th * TILE, c0, c0 + tw * TILE)
    views = {k: render_module._tile_view(ref[k] if k != "S" else
                                         ref["S"].view(np.complex128)[..., 0], window)
             for k in ("S", "mask", "mat", "face")}
    shape = (len(tr), TILE, TILE)
    values = table.view(np.complex128).reshape(-1)[code]
    views["S"][tr, :, tc] = values.reshape(shape)
    views["mask"][tr, :, tc] = (tri >= 0).astype(np.float32).reshape(shape)
    views["mat"][tr, :, tc] = midx[tri].reshape(shape)
    views["face"][tr, :, tc] = fidx[tri].reshape(shape)
    for k in ref:
        assert np.array_equal(got[k], ref[k]), k
    later = blank()
    kernels._write_tiles_py(tr, tc, tri, code, kernels._rows_c(table), fidx, midx,
                            kernels._plane_c(later), later["mask"],
                            later["mat"], later["face"], r0, c0, TILE, False, True)
    assert not later["S"].any() and np.array_equal(later["face"], ref["face"])
    kernels._write_tiles_py(tr, tc, code, code, kernels._rows_c(table), fidx, midx,
                            kernels._plane_c(later), later["mask"],
                            later["mat"], later["face"], r0, c0, TILE, True, False)
    for k in ref:
        assert np.array_equal(later[k], ref[k]), k


def test_coverage_kernels_give_the_numpy_window_and_tiles(monkeypatch):
    """The coverage test's box and painting kernels against its numpy path on random
    cameras (orthographic and perspective, framed, clipped by the image, odd sizes), for
    per-triangle bounds (P = 3) and cluster bounds (P = 8, above 4096 triangles)."""
    require("numba")
    rng = np.random.default_rng(11)
    cases = 0
    for subdiv in (4, 40):
        scene = meshes.satellite(subdivisions=subdiv)
        caster = make_caster(scene, "numpy")
        for i in range(25):
            kv = _unit(rng.normal(size=3))
            size = (int(rng.integers(9, 700)), int(rng.integers(9, 500)))
            if i % 2:
                pos = float(rng.uniform(15.0, 80.0)) * kv
                cam = Camera(pos, look_at_rotation(pos, rng.normal(size=3)), *size,
                             focal_length_mm=float(rng.uniform(20, 200)))
            else:
                cam = _ortho(kv, size, float(rng.uniform(3.0, 16.0)))
            light = DirectionalLight([-0.7, 0.5, 0.5])
            got = {}
            for on in (True, False):
                monkeypatch.setattr(kernels, "AVAILABLE", on)
                try:
                    r = render_module._Renderer(scene, cam, light, RenderOptions(), caster)
                    got[on] = (r.window, r.cover)
                except render_module.LeopolError as err:
                    got[on] = str(err)
            monkeypatch.setattr(kernels, "AVAILABLE", True)
            if isinstance(got[True], str):
                assert got[True] == got[False]
                continue
            (w1, c1), (w0, c0) = got[True], got[False]
            assert w1 == w0
            assert (c1 is None and c0 is None) or np.array_equal(c1, c0)
            cases += c1 is not None and c1.any()
    assert cases >= 30


def test_coverage_sources_match_numpy_without_numba():
    """The coverage kernels' Python sources against the numpy formulas, without numba."""
    rng = np.random.default_rng(5)
    # Small triangles (a few pixels) scattered over and beyond a 104 × 80 pixel window.
    u = rng.uniform(-20, 120, (300, 1)) + rng.uniform(0, 6, (300, 3))
    v = rng.uniform(-10, 100, (300, 1)) + rng.uniform(0, 6, (300, 3))
    box = np.empty((4, 300))
    kernels._box_bounds_py(u, v, box)
    assert np.array_equal(box, np.stack([u.min(1), u.max(1), v.min(1), v.max(1)]))
    c0, c1, r0, r1, th, tw, slack = 0, 104, 8, 88, 10, 13, 1e-6
    count = np.zeros((th + 1, tw + 1), np.int64)
    kernels._paint_tiles_py(box, c0, c1, r0, r1, th, tw, slack, TILE, count)
    ref = np.zeros((th, tw), bool)
    for k in range(300):
        if not (box[1, k] >= c0 - slack and box[0, k] < c1 + slack
                and box[3, k] >= r0 - slack and box[2, k] < r1 + slack):
            continue
        x0 = int(np.clip(np.floor((box[0, k] - slack - c0) / TILE), 0, tw - 1))
        x1 = int(np.clip(np.floor((box[1, k] + slack - c0) / TILE), 0, tw - 1))
        y0 = int(np.clip(np.floor((box[2, k] - slack - r0) / TILE), 0, th - 1))
        y1 = int(np.clip(np.floor((box[3, k] + slack - r0) / TILE), 0, th - 1))
        ref[y0:y1 + 1, x0:x1 + 1] = True
    assert ref.any() and not ref.all()
    assert np.array_equal(count[:th, :tw] > 0, ref)


def test_a_failing_kernel_build_falls_back_to_numpy(monkeypatch):
    """If the kernels cannot be compiled or loaded (a broken numba install or cache), the
    first render switches them off with a warning saying why and renders through numpy."""
    scene = meshes.satellite(subdivisions=4)
    cam = _ortho([0.9, -0.6, 0.5], (128, 96), 11.0)
    light = DirectionalLight([-0.7, 0.5, 0.5])
    monkeypatch.setattr(kernels, "AVAILABLE", False)
    ref = render_stokes(scene, cam, light, RenderOptions(backend="numpy"))

    def broken():
        raise RuntimeError("cannot load the cache")

    monkeypatch.setattr(kernels, "AVAILABLE", True)
    monkeypatch.setattr(kernels, "_ready", False)
    monkeypatch.setattr(kernels, "FAILURE", "")
    monkeypatch.setattr(kernels, "_warm_up", broken)
    with pytest.warns(RuntimeWarning, match="cannot load the cache"):
        img = render_stokes(scene, cam, light, RenderOptions(backend="numpy"))
    assert not kernels.AVAILABLE and "cannot load the cache" in kernels.FAILURE
    assert img.metadata["render"]["compiled_kernels"] is False
    for a, b in zip(_planes(img), _planes(ref), strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("shadowing,diffuse", [("none", False), ("smith", False),
                                               ("none", True), ("smith", True)])
def test_table_rows_kernel_gives_the_pbrdf_rows(shadowing, diffuse):
    """The per-face row kernel (its Python source and, with numba, the compiled one) against
    the pBRDF's trusted entry times cos θi · E, rounded to float32 like the renderer's numpy
    path: normals over the whole sphere (about half of them facing away: exactly zero rows),
    grazing ones (cos θ of 1e-13, 1e-7, 1e-3) and σ below the model's floor. The float64
    steps are the same; only exp may round differently (libm against numpy's own), so the
    float32 rows agree to 1 ulp, and where the pBRDF masks they are exactly zero."""
    rng = np.random.default_rng(17)
    ks, kv = _unit([0.3, -0.5, 0.8]), _unit([-0.2, 0.1, 0.97])
    x_out = _unit(np.cross([0.0, 1.0, 0.0], kv))
    normals = rng.normal(size=(400, 3)) + 0.6 * (ks + kv)  # about half face both
    # Grazing: normals at cos θ = 1e-13, 1e-7, 1e-3 to k_s and to k_v.
    for j, c in enumerate((1e-13, 1e-7, 1e-3)):
        for k, tag in enumerate((ks, kv)):
            perp = _unit(np.cross(tag, rng.normal(size=3)))
            normals[6 * j + 2 * k] = c * tag + np.sqrt(1 - c * c) * perp
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    mat_n, mat_k = np.array([1.2, 0.9, 2.6]), np.array([7.0, 0.0, 3.1])
    sigma, rho = np.array([0.001, 0.12, 0.4]), np.array([0.0, 0.3, 0.8])
    mi = rng.integers(0, 3, len(normals))
    opts = PBRDFOptions(shadowing=shadowing, diffuse=diffuse)
    terms = pbrdf.one_beta_terms(ks, kv, x_out, mat_n, mat_k)
    s = pbrdf._stokes_one_beta(ks, kv, normals, mat_n, mat_k, sigma[mi], rho[mi], opts,
                               (x_out, np.cross(kv, x_out)), mi)
    cosi, e = normals @ ks, 1361.0
    ref = np.multiply(s, (cosi * e)[:, None]).astype(np.float32)
    assert (ref[:, 0] == 0).sum() > 100 and (ref[:, 0] > 0).sum() > 100
    new = rng.permutation(len(normals))[:350]  # rows in any order; the others untouched
    runs = [kernels._table_rows_py]
    if kernels.AVAILABLE:
        runs.append(lambda *a: kernels.table_rows(
            a[0], a[1], a[2], a[3], a[4], terms, a[7], a[8], a[9], e, a[10], a[11]))
    for fn in runs:
        table = np.full((len(normals) + 1, 4), 7.0, np.float32)
        known = np.zeros(len(normals), bool)
        p = np.array([*terms.k_s, *terms.k_v, terms.hnorm, terms.c_out, terms.s_out, e])
        fn(new, normals, mi, sigma, rho, terms.half, p, shadowing == "smith", diffuse, cosi,
           table, known)
        assert np.array_equal(known, np.isin(np.arange(len(normals)), new))
        assert np.all(table[:-1][~known] == 7.0) and np.all(table[-1] == 7.0)
        got = table[:-1][known]
        want = ref[known]
        np.testing.assert_array_max_ulp(got, want, maxulp=1)
        assert np.array_equal(got == 0, want == 0)


def test_project_bounds_source_matches_the_numpy_path():
    """The coverage test's projection kernel (Python source) against the renderer's numpy
    path: the same explicit sums, so the same boxes and least depth, bit for bit."""
    rng = np.random.default_rng(8)
    pts = rng.normal(size=(500, 8, 3)) * 5.0
    a = rng.normal(size=(3, 3))
    off_u, off_v = 123.4, -56.7
    box = np.empty((4, 500))
    dmin = kernels._project_bounds_py(pts, a, off_u, off_v, box)
    x, y, z = pts[..., 0], pts[..., 1], pts[..., 2]
    u, v, d = (x * a[0, j] + y * a[1, j] + z * a[2, j] for j in range(3))
    u += off_u
    v += off_v
    assert dmin == d.min()
    assert np.array_equal(box, render_module._box_bounds(u, v))
    if kernels.AVAILABLE:
        got, got_min = kernels.project_bounds(pts, a, off_u, off_v)
        assert got_min == dmin and np.array_equal(got, box)


def test_tile_origins_source_matches_the_tile_rays():
    """The orthographic ray-origin kernel (Python source, and compiled with numba) against
    the renderer's numpy tile rays, bit for bit, on the tiles of a real window."""
    scene = meshes.satellite(subdivisions=6)
    cam = _ortho([0.9, -0.6, 0.5], (256, 192), 11.0)
    light = DirectionalLight([-0.7, 0.5, 0.5])
    r = render_module._Renderer(scene, cam, light, RenderOptions(pipeline=False),
                                make_caster(scene, "numpy"))
    th, tw = r.cover.shape
    off = np.array([[0.5, 0.5]])
    tr, tc = np.nonzero(r.cover)
    ref, _ = r._tile_rays(tr, tc, r._tile_luts(off, th, tw))
    xl, yl, _ = r._luts(off, (th * TILE, tw * TILE))
    xl, yl = xl.reshape(-1, 3), yl.reshape(-1, 3)
    got = np.empty_like(ref)
    kernels._tile_origins_py(tr, tc, xl, yl, TILE, got)
    assert len(tr) > 50 and np.array_equal(got, ref)
    if kernels.AVAILABLE:
        assert np.array_equal(kernels.tile_origins(tr, tc, xl, yl, TILE), ref)


def test_ortho_luts_source_matches_the_numpy_luts():
    """The per-column and per-row origin parts (Python source, and compiled) against the
    renderer's numpy ``_luts`` bit for bit, for cameras with a sensor shift and an odd
    window (the window offsets, the half-size and the shifts all enter the sums)."""
    scene = meshes.satellite(subdivisions=6)
    light = DirectionalLight([-0.7, 0.5, 0.5])
    off = np.array([[0.5, 0.5]])
    for kv, size, scale, shift in (([0.9, -0.6, 0.5], (256, 192), 11.0, (0.0, 0.0)),
                                   ([0.2, 0.7, -0.4], (301, 203), 6.0, (0.13, -0.27))):
        rot = rotation_from_view(_unit(kv))
        cam = Camera(30.0 * rot[:, 2], rot, size[0], size[1], projection="orthographic",
                     ortho_scale=scale, shift_x=shift[0], shift_y=shift[1])
        r = render_module._Renderer(scene, cam, light, RenderOptions(pipeline=False),
                                    make_caster(scene, "numpy"))
        r0, _, c0, _ = r.window
        th, tw = r.cover.shape
        xl, yl, _ = r._luts(off, (th * TILE, tw * TILE))
        xl, yl = xl.reshape(-1, 3), yl.reshape(-1, 3)
        got_x, got_y = np.empty_like(xl), np.empty_like(yl)
        pix, sx, sy = cam._plane
        kernels._ortho_luts_py(c0, r0, tw * TILE, th * TILE, 0.5 * cam.width,
                               0.5 * cam.height, sx, sy, pix, 0.5, 0.5, r.x_cam, r.y_cam,
                               r.base, got_x, got_y)
        assert (c0, r0) != (0, 0) and np.array_equal(got_x, xl) and np.array_equal(got_y, yl)
        if kernels.AVAILABLE:
            kx, ky = kernels.ortho_luts(c0, r0, tw * TILE, th * TILE, cam.width, cam.height,
                                        cam._plane, (0.5, 0.5), r.x_cam, r.y_cam, r.base)
            assert np.array_equal(kx, xl) and np.array_equal(ky, yl)


def test_fused_batches_show_the_rays_they_cast():
    """With Embree called from the kernels the renderer hands each batch's rays to a
    caster wrapper's ``record`` hook (the benchmark's floor casts them again): they are the
    rays the unfused kernel path casts through ``cast_raw`` / ``occluded_raw``, in the same
    order, and replayed they give the image's hits and shadows."""
    require("numba")
    require("embreex")
    assert kernels.embree_batches_enabled(), kernels.EMBREE_FAILURE
    scene = meshes.satellite(subdivisions=6)
    cam = _ortho([0.9, -0.6, 0.5], (320, 256), 11.0)
    light = DirectionalLight([-0.7, 0.5, 0.5])
    caster = make_caster(scene, "embree")

    class Watch:
        def __init__(self, hide_direct):
            self.rays = {"primary": [], "shadow": []}
            if hide_direct:
                self.direct = None

        def __getattr__(self, name):
            return getattr(caster, name)

        def cast_raw(self, o, d, need_t=True):
            self.rays["primary"].append((o.copy(), d[:1].copy()))
            return caster.cast_raw(o, d, need_t)

        def occluded_raw(self, o, d, t_max=np.inf):
            self.rays["shadow"].append((o.copy(), d[:1].copy()))
            return caster.occluded_raw(o, d, t_max)

        def record(self, kind, o, d, t):
            assert d.strides[0] == 0  # one direction, as the renderer passes it
            self.rays[kind].append((o.copy(), d[:1].copy()))

    opts = RenderOptions(pipeline=False, chunk_rays=4096)
    fused, unfused = Watch(False), Watch(True)
    img = render_stokes(scene, cam, light, opts, caster=fused)
    ref = render_stokes(scene, cam, light, opts, caster=unfused)
    for a, b in zip(_planes(img), _planes(ref), strict=True):
        assert np.array_equal(a, b)
    for kind in ("primary", "shadow"):
        assert len(fused.rays[kind]) == len(unfused.rays[kind]) > 1
        for (o1, d1), (o2, d2) in zip(fused.rays[kind], unfused.rays[kind], strict=True):
            assert np.array_equal(o1, o2) and np.array_equal(d1, d2)
    primary = np.concatenate([caster.cast_raw(o, np.broadcast_to(d, o.shape), False)[0]
                              for o, d in fused.rays["primary"]])
    assert (primary >= 0).sum() == int(img.mask.sum())
    blocked = np.concatenate([caster.occluded_raw(o, np.broadcast_to(d, o.shape))
                              for o, d in fused.rays["shadow"]])
    assert len(blocked) == img.stats.rays_shadow and blocked.sum() > 0
    lit = int(((img.mask > 0) & (img.S[..., 0] > 0)).sum())
    assert 0 < lit <= len(blocked) - blocked.sum()

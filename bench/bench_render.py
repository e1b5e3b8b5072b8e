"""Time ``render_stokes`` per backend against the bare cost of its caster (the floor) and
against Mitsuba 3 rendering the same image (issue 4, "Speed").

Scenes: the sample satellite ``sample_scenes/sample_satellite.blend`` in ``attitude_1``, read
through the add-on's adapter in the ``bpy`` module (:mod:`bench.sample_geometry`; 2,664
triangles; cached as an NPZ so later runs need no bpy) at 256², 1024² and 2048², and the same
model with every edge cut 9 times (262,548 triangles, same shape) at 1024². Orthographic camera
along the scene camera's direction framing the satellite, distant Sun from the scene's Sun
light, 1 sample per pixel, self-shadowing on, pure Priest–Meier (fidelity auto → per_face;
rendered with ``pbrdf=PAPER_MODE``, which ignores the materials' diffuse albedo, so the
Mitsuba scene gets none).
Without bpy and without the cache the generated satellite of
:func:`leopol_addon.imaging.meshes.satellite` is used instead, and the output says so.

For each backend (embree, Blender's BVHTree):

* ``build``: caster build + the renderer's per-scene tables (once per scene, cached on the
  caster; the timed renders reuse them);
* ``raygen``, ``cast`` (primary + shadow, inside the caster), ``shade``, ``output``: the
  renderer's own split (``StokesImage.stats.timings``), medians over the repeats;
* ``render``: wall time of ``render_stokes`` (median);
* ``floor``: the same rays — recorded while rendering — cast again by the same caster alone
  (``cast_raw`` / ``occluded_raw`` on the identical arrays), median; for BVHTree also the
  bare ``ray_cast`` loop over ready-made Python lists (``bare loop``: what is left once
  numpy → list conversion is excluded);
* ``floor, 2 threads``: for the two-thread embree rows, the same recorded calls cast by the
  caster alone in two threads (each taking the next call from a shared queue): the fair
  floor for a render that uses two threads;
* ``ratio`` = render / floor; for pipelined rows also render / floor, 2 threads; ``EXR``:
  writing the 14-channel EXR (separate from the render);
* ``Mitsuba``: :func:`bench.mitsuba_ref.render_scene_geometry` of the same mesh, camera and
  light (``llvm_ad_mono_polarized`` when it loads, ``stokes(aov(direct))`` with the depth /
  primitive / shape AOVs that give its hit mask and faces, stratified sampler without jitter:
  1 sample at each pixel centre), scene built beforehand, ``mi.render`` + evaluation only,
  median of the repeats after the first (which compiles kernels); one figure per image, shown
  on each backend's row with ``render / Mitsuba``; ``mask =`` the fraction of pixels whose hit
  state agrees between leopol and Mitsuba (a check that it is the same image).

embree runs twice: as leopol uses it by default (``pipeline``: two threads, the caller's and a
worker, each generating, casting, shading and writing whole batches; embree and numpy's array
operations release the GIL) and in the calling thread only ("1 thread"). *floor* is the
caster alone in one thread, *floor, 2 threads* in two. BVHTree holds the GIL, so it always runs
in one thread. Mitsuba's LLVM backend uses every core (2 here).

Usage: ``.venv/bin/python bench/bench_render.py [--repeats 3] [--quick]`` (``--quick``: 256²
and 1024² only, 1 repeat, for development). Writes ``bench/results/render.md`` and
``render.csv``.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import os
import platform
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.mitsuba_ref import OrthoView, pick_variant, render_scene_geometry  # noqa: E402
from bench.sample_geometry import CUTS_250K, load_sample, without_diffuse  # noqa: E402
from leopol_addon.imaging import meshes  # noqa: E402
from leopol_addon.imaging.camera import Camera, rotation_from_view  # noqa: E402
from leopol_addon.imaging.lights import DirectionalLight  # noqa: E402
from leopol_addon.imaging.raycast import embree_available, make_caster  # noqa: E402
from leopol_addon.imaging.render import RenderOptions, render_stokes  # noqa: E402
from leopol_addon.imaging.tables import SceneTables  # noqa: E402
from leopol_addon.io.exr import write_stokes_exr  # noqa: E402
from leopol_addon.optics.pbrdf import PAPER_MODE  # noqa: E402

RESULTS = ROOT / "bench" / "results"
K_V = np.array([0.9, -0.6, 0.5]) / np.linalg.norm([0.9, -0.6, 0.5])
K_S = np.array([-0.7, 0.5, 0.5]) / np.linalg.norm([-0.7, 0.5, 0.5])


class RecordingCaster:
    """Wraps a caster and keeps a copy of every batch the renderer casts."""

    def __init__(self, caster):
        self._c = caster
        self.primary: list[tuple] = []
        self.shadow: list[tuple] = []

    def __getattr__(self, name):
        return getattr(self._c, name)

    def cast_raw(self, o, d, need_t=True):
        self.primary.append((_keep(o), _keep(d), need_t))
        return self._c.cast_raw(o, d, need_t)

    def occluded_raw(self, o, d, t_max=np.inf):
        self.shadow.append((_keep(o), _keep(d), t_max))
        return self._c.occluded_raw(o, d, t_max)


def _keep(a: np.ndarray) -> np.ndarray:
    """A copy with the same layout (stride-0 broadcasts of one row stay broadcasts)."""
    return a if a.strides[0] == 0 else np.ascontiguousarray(a).copy()


def floor_seconds(caster, rec: RecordingCaster) -> float:
    t0 = time.perf_counter()
    for o, d, need_t in rec.primary:
        caster.cast_raw(o, d, need_t)
    for o, d, tm in rec.shadow:
        caster.occluded_raw(o, d, tm)
    return time.perf_counter() - t0


def floor_two_threads_seconds(caster, rec: RecordingCaster, pool: ThreadPoolExecutor) -> float:
    """The recorded calls cast by the caster alone in two threads, each taking the next call
    from a shared queue (as the render's two threads take batches)."""
    calls = iter([(caster.cast_raw, b) for b in rec.primary]
                 + [(caster.occluded_raw, b) for b in rec.shadow])
    lock = threading.Lock()

    def run():
        while True:
            with lock:
                call = next(calls, None)
            if call is None:
                return
            call[0](*call[1])

    t0 = time.perf_counter()
    for f in [pool.submit(run), pool.submit(run)]:
        f.result()
    return time.perf_counter() - t0


def bare_bvh_loop_seconds(caster, rec: RecordingCaster) -> float:
    """The BVHTree.ray_cast loop alone, over Python lists prepared beforehand."""
    rc = caster._tree.ray_cast
    batches = []
    for o, d, _ in rec.primary + [(o, d, tm) for o, d, tm in rec.shadow]:
        ol = o.tolist() if o.strides[0] else itertools.repeat(tuple(o[0].tolist()), len(o))
        dl = d.tolist() if d.strides[0] else itertools.repeat(tuple(d[0].tolist()), len(d))
        batches.append((list(ol), list(dl)))
    t0 = time.perf_counter()
    for ol, dl in batches:
        list(map(rc, ol, dl, itertools.repeat(1e30)))
    return time.perf_counter() - t0


def camera(scene, k_v: np.ndarray, size: int, margin: float = 1.05) -> Camera:
    """Orthographic camera looking along −k_v, centred on the satellite's projected extent,
    ``ortho_scale`` = its larger side × ``margin``."""
    rot = rotation_from_view(k_v)
    lo, hi = scene.bounds()
    centre = 0.5 * (np.asarray(lo) + np.asarray(hi))
    p = (scene.vertices - centre) @ rot[:, :2]
    mid = 0.5 * (p.min(axis=0) + p.max(axis=0))
    extent = float(np.max(p.max(axis=0) - p.min(axis=0)))
    radius = float(np.max(np.linalg.norm(scene.vertices - centre, axis=1)))
    pos = centre + rot[:, :2] @ mid + (2.0 * radius + 1.0) * rot[:, 2]
    return Camera(pos, rot, size, size, projection="orthographic", ortho_scale=margin * extent)


def mitsuba_case(scene, cam: Camera, light: DirectionalLight, repeats: int,
                 leopol_hit: np.ndarray | None) -> dict:
    """Mitsuba's render time of the same image (module docstring), ms, and mask agreement."""
    img = render_scene_geometry(without_diffuse(scene), OrthoView.from_camera(cam),
                                light.direction_to_light, spp=1, jitter=False,
                                repeats=max(3, repeats) + 1)
    agree = float(np.mean(img.hit == leopol_hit)) if leopol_hit is not None else float("nan")
    return {"mitsuba_ms": 1e3 * img.render_seconds, "mitsuba_build_ms": 1e3 * img.build_seconds,
            "mitsuba_variant": img.variant, "mask_agree": agree}


def run_case(label: str, scene, cam: Camera, light: DirectionalLight, backend: str,
             repeats: int, tmp: Path, pipeline: bool = True,
             numpy_only: bool = False) -> tuple[dict, np.ndarray]:
    """One row (``numpy_only`` is kept for the callers: the numpy path is the only one)."""
    return _run_case(label, scene, cam, light, backend, repeats, tmp, pipeline, numpy_only)


#: Most repeats of one row (the 256² rows; a 2048² row takes its minimum).
MAX_REPEATS = 41


def _run_case(label, scene, cam, light, backend, repeats, tmp, pipeline, numpy_only):
    size = cam.width
    options = RenderOptions(samples=1, threads=2 if pipeline else 1, pbrdf=PAPER_MODE)
    t0 = time.perf_counter()
    caster = make_caster(scene, backend)
    SceneTables.of(scene)
    build = time.perf_counter() - t0
    rec = RecordingCaster(caster)
    t0 = time.perf_counter()
    img = render_stokes(scene, cam, light, options, caster=rec)  # warm-up + record
    # Enough repeats for ~1 s per case, at most MAX_REPEATS (the machine is shared: medians
    # of interleaved runs; the small images, whose ratios move most, get the most).
    n = int(min(MAX_REPEATS, max(repeats, np.ceil(1.0 / max(time.perf_counter() - t0, 1e-3)))))
    walls, splits, floors, floors2, bare = [], [], [], [], []
    two = img.stats.pipelined
    with ThreadPoolExecutor(max_workers=2) as pool:
        for _ in range(n):
            t0 = time.perf_counter()
            img = render_stokes(scene, cam, light, options, caster=caster)
            walls.append(time.perf_counter() - t0)
            splits.append(img.stats.timings)
            floors.append(floor_seconds(caster, rec))
            if two:
                floors2.append(floor_two_threads_seconds(caster, rec, pool))
            if backend == "bvh":
                bare.append(bare_bvh_loop_seconds(caster, rec))
    t0 = time.perf_counter()
    write_stokes_exr(img, tmp / f"{label}_{size}_{backend}.exr")
    exr = time.perf_counter() - t0
    med = {k: float(np.median([s[k] for s in splits])) for k in splits[0]}
    st = img.stats
    row = {
        "scene": label, "triangles": scene.n_triangles, "size": f"{size}x{size}",
        "backend": backend + ("" if backend != "embree" else
                              " (embreex)"
                              + (", 2 threads" if pipeline else ", 1 thread"))
        + (", numpy path" if numpy_only else ""),
        "rays_primary": st.rays_primary, "rays_shadow": st.rays_shadow,
        "build_ms": 1e3 * build, "raygen_ms": 1e3 * med["raygen"],
        "cast_ms": 1e3 * (med["cast_primary"] + med["cast_shadow"]),
        "shade_ms": 1e3 * med["shade"], "output_ms": 1e3 * med["output"],
        "render_ms": 1e3 * float(np.median(walls)), "floor_ms": 1e3 * float(np.median(floors)),
        "floor2_ms": 1e3 * float(np.median(floors2)) if floors2 else float("nan"),
        "bare_loop_ms": 1e3 * float(np.median(bare)) if bare else float("nan"),
        "exr_ms": 1e3 * exr, "repeats": n,
    }
    row["ratio"] = row["render_ms"] / row["floor_ms"]
    row["ratio_floor2"] = row["render_ms"] / row["floor2_ms"]
    row["ratio_with_build"] = (row["render_ms"] + row["build_ms"]) / (
        row["floor_ms"] + row["build_ms"])
    row["mrays_per_s"] = (st.rays_total / 1e6) / (row["render_ms"] / 1e3)
    return row, np.asarray(img.mask) > 0


COLUMNS = ["scene", "triangles", "size", "backend", "rays_primary", "rays_shadow", "build_ms",
           "raygen_ms", "cast_ms", "shade_ms", "output_ms", "render_ms", "floor_ms",
           "floor2_ms", "bare_loop_ms", "ratio", "ratio_floor2", "ratio_with_build",
           "mrays_per_s", "exr_ms", "mitsuba_ms", "ratio_mitsuba", "mask_agree",
           "mitsuba_build_ms", "mitsuba_variant", "repeats"]


def _fmt(v) -> str:
    if isinstance(v, float):
        return "–" if np.isnan(v) else (f"{v:.2f}" if v < 100 else f"{v:.0f}")
    return str(v)


def write_results(rows: list[dict], repeats: int, load: str = "", source: str = "") -> str:
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "render.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in COLUMNS})
    head = ["scene (triangles)", "image", "backend", "rays (primary + shadow)", "build",
            "raygen", "cast", "shade", "output", "**render**", "floor", "floor, 2 threads",
            "bare loop", "**render / floor**", "render / floor, 2 threads", "(+ build)",
            "M rays/s", "EXR write", "**Mitsuba**", "**render / Mitsuba**", "mask ="]
    variants = sorted({r["mitsuba_variant"] for r in rows if r["mitsuba_variant"]})
    lines = [
        "# leopol render timings (bench/bench_render.py)",
        "",
        f"Machine: {platform.machine()}, CPython {platform.python_version()}, numpy "
        f"{np.__version__}; numpy + embreex (no compiled kernels); 2 cores shared with "
        "other work. Times in ms, "
        "medians of "
        f"{min(r['repeats'] for r in rows)}–{max(r['repeats'] for r in rows)} interleaved "
        f"repeats (render, then floor) in one run. Scene: {source}. "
        "Orthographic camera along the scene camera's direction framing the satellite, "
        "distant Sun from the scene's Sun light, 1 sample per pixel, shadow rays "
        "on, fidelity auto (per_face)." + (f" Load average (1 min) {load}." if load else ""),
        "",
        "*floor* = the identical rays (recorded during the render) cast again by the same "
        "caster alone; *bare loop* = BVHTree.ray_cast over ready-made Python lists (no numpy "
        "conversion). *render* excludes *build* (caster + per-scene tables, cached on the "
        "caster) and the EXR write. *embree*: leopol's default (two threads, each generating, "
        "casting, shading and writing whole batches), compared with the 1-thread floor and "
        "with *floor, 2 threads* (the same calls cast by the caster alone in two threads "
        "taking them from one queue); *1 thread*: everything in the calling thread, the "
        "like-for-like comparison with the 1-thread floor; *(embreex)*: through embreex's "
        "EmbreeScene.run. Stage columns are per-stage sums "
        "over the threads (more than the wall time with two); "
        "*output* is mostly allocating and initialising the full-size planes (28 bytes per "
        "pixel).",
        "",
        f"*Mitsuba* = Mitsuba 3 ({', '.join(variants) or 'not run'}, "
        "`stokes(aov(direct))` with depth/primitive/shape AOVs, stratified sampler without "
        "jitter, 1 sample at each pixel centre, all cores) rendering the same mesh, camera "
        "and light: `mi.render` + evaluation only (scene built beforehand), median of the "
        "repeats after the first (kernel compilation); one figure per image, repeated on each "
        "backend's row. *mask =*: fraction of pixels whose hit state agrees between leopol "
        "and Mitsuba.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for r in rows:
        lines.append("| " + " | ".join([
            f"{r['scene']} ({r['triangles']:,})", r["size"], r["backend"],
            f"{r['rays_primary']:,} + {r['rays_shadow']:,}", _fmt(r["build_ms"]),
            _fmt(r["raygen_ms"]), _fmt(r["cast_ms"]), _fmt(r["shade_ms"]),
            _fmt(r["output_ms"]), f"**{_fmt(r['render_ms'])}**", _fmt(r["floor_ms"]),
            _fmt(r["floor2_ms"]), _fmt(r["bare_loop_ms"]), f"**{r['ratio']:.2f}**",
            "–" if np.isnan(r["ratio_floor2"]) else f"{r['ratio_floor2']:.2f}",
            f"{r['ratio_with_build']:.2f}",
            f"{r['mrays_per_s']:.2f}", _fmt(r["exr_ms"]), f"**{_fmt(r['mitsuba_ms'])}**",
            "–" if np.isnan(r["ratio_mitsuba"]) else f"**{r['ratio_mitsuba']:.2f}**",
            "–" if np.isnan(r["mask_agree"]) else f"{r['mask_agree']:.5f}"]) + " |")
    text = "\n".join(lines) + "\n"
    (RESULTS / "render.md").write_text(text)
    return text


def scenes(quick: bool) -> tuple[list[tuple], str]:
    """[(label, scene, size, k_s, k_v)], and a description of where the scenes came from."""
    sizes = (256, 1024) if quick else (256, 1024, 2048)
    try:
        small, big = load_sample(), (None if quick else load_sample(cuts=CUTS_250K))
    except ImportError as err:
        print(f"bpy not importable ({err}) and no cached sample geometry: FALLING BACK to the "
              "generated satellite (leopol_addon.imaging.meshes.satellite)", flush=True)
        gen = meshes.satellite(subdivisions=6)
        cases = [("generated satellite", gen, n, K_S, K_V) for n in sizes]
        if not quick:
            cases.append(("generated satellite 250k", meshes.satellite(subdivisions=59), 1024,
                          K_S, K_V))
        return cases, ("FALLBACK: the generated satellite of leopol_addon.imaging.meshes "
                       "(bpy not available, no cached sample geometry)")
    cases = [("sample satellite", small.geometry, n, small.to_sun, small.to_observer)
             for n in sizes]
    if big is not None:
        cases.append(("sample satellite, edges cut 9x", big.geometry, 1024, big.to_sun,
                      big.to_observer))
    how = "via bpy now" if small.source == "bpy" else "from the NPZ cache of an earlier run"
    return cases, ("the sample satellite sample_scenes/sample_satellite.blend, attitude_1, "
                   f"adapted by operators/scene_adapter.py ({how}; bench/sample_geometry.py)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-mitsuba", action="store_true")
    args = ap.parse_args()
    repeats = 1 if args.quick else args.repeats
    cases, source = scenes(args.quick)
    print(f"scene: {source}", flush=True)
    backends = ["embree"] if embree_available() else []
    try:
        import bpy  # noqa: F401  (registers mathutils for the BVHTree backend)

        backends.append("bvh")
    except ImportError:
        print("bpy not importable: BVHTree backend skipped")
    mitsuba = not args.no_mitsuba
    if mitsuba:
        try:
            pick_variant()
            import mitsuba as _  # noqa: F401
        except ImportError:
            print("mitsuba not importable: Mitsuba column skipped")
            mitsuba = False
    rows = []
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        for label, scene, size, k_s, k_v in cases:
            cam, light = camera(scene, k_v, size), DirectionalLight(k_s)
            case_rows, hit = [], None
            for b in backends:
                # embree: 2 threads and 1 thread.
                variants = [(False, False)] if b != "embree" else \
                    [(True, False), (False, False)]
                for pipeline, numpy_only in variants:
                    row, hit = run_case(label, scene, cam, light, b, repeats, Path(tmp),
                                        pipeline, numpy_only)
                    print(f"{label:15s} {size:5d}² {row['backend']:17s} render "
                          f"{row['render_ms']:8.1f} ms  floor {row['floor_ms']:8.1f} ms  "
                          f"ratio {row['ratio']:.2f}", flush=True)
                    case_rows.append(row)
            mit = (mitsuba_case(scene, cam, light, repeats, hit) if mitsuba else
                   {"mitsuba_ms": float("nan"), "mitsuba_build_ms": float("nan"),
                    "mitsuba_variant": "", "mask_agree": float("nan")})
            if mitsuba:
                print(f"{label:15s} {size:5d}² Mitsuba ({mit['mitsuba_variant']}) "
                      f"{mit['mitsuba_ms']:8.1f} ms, mask agreement {mit['mask_agree']:.5f}",
                      flush=True)
            for row in case_rows:
                row.update(mit)
                row["ratio_mitsuba"] = row["render_ms"] / mit["mitsuba_ms"]
            rows += case_rows
    load = f"{load0:.2f} before the run, {os.getloadavg()[0]:.2f} after"
    print(write_results(rows, repeats, load, source))


if __name__ == "__main__":
    main()

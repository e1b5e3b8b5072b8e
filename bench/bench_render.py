"""Time ``render_stokes`` per backend against the bare cost of its caster (the floor).

Scenes: the generated satellite of :func:`leopol_addon.imaging.meshes.satellite` (bus, two
wings on booms, an antenna box) with 6×6 cells per box side (2,592 triangles, about the
sample satellite's ~3,000) at 256², 1024² and 2048², and the same shape with 59×59 cells
(250,632 triangles) at 1024²; orthographic camera framing the satellite, distant Sun, 1 sample
per pixel, self-shadowing on, pure Priest–Meier (fidelity auto → per_face).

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
* ``floor, 2 threads``: for the pipelined embree rows, the same recorded batches cast by the
  caster alone in two threads (each thread every other batch): the fair floor for a render
  that uses two threads;
* ``ratio`` = render / floor; for pipelined rows also render / floor, 2 threads; ``EXR``:
  writing the 14-channel EXR (separate from the render).

embree runs twice: as leopol uses it by default (``pipeline``: rays of the next batch are
generated and cast in a worker thread while the current batch is shaded — 2 threads; embree
releases the GIL) and in the calling thread only ("1 thread"). The floor is always the caster
alone in one thread. BVHTree holds the GIL, so it always runs in one thread.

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
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from leopol_addon.imaging import meshes  # noqa: E402
from leopol_addon.imaging.camera import Camera, rotation_from_view  # noqa: E402
from leopol_addon.imaging.lights import DirectionalLight  # noqa: E402
from leopol_addon.imaging.raycast import embree_available, make_caster  # noqa: E402
from leopol_addon.imaging.render import RenderOptions, SceneTables, render_stokes  # noqa: E402
from leopol_addon.io.exr import write_stokes_exr  # noqa: E402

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
    """The recorded batches cast by the caster alone in two threads (even / odd batches)."""
    calls = [(caster.cast_raw, b) for b in rec.primary] + \
        [(caster.occluded_raw, b) for b in rec.shadow]

    def run(part):
        for f, args in part:
            f(*args)

    t0 = time.perf_counter()
    for f in [pool.submit(run, calls[0::2]), pool.submit(run, calls[1::2])]:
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


def camera(size: int) -> Camera:
    return Camera(20 * K_V, rotation_from_view(K_V), size, size, projection="orthographic",
                  ortho_scale=11.0)


def run_case(label: str, scene, size: int, backend: str, repeats: int, tmp: Path,
             pipeline: bool = True) -> dict:
    cam, light = camera(size), DirectionalLight(K_S)
    options = RenderOptions(pipeline=pipeline)
    t0 = time.perf_counter()
    caster = make_caster(scene, backend)
    SceneTables.of(scene, caster)
    build = time.perf_counter() - t0
    rec = RecordingCaster(caster)
    t0 = time.perf_counter()
    img = render_stokes(scene, cam, light, options, caster=rec)  # warm-up + record
    # Enough repeats for ~1 s per case (the machine is shared: medians of interleaved runs).
    n = int(min(15, max(repeats, np.ceil(1.0 / max(time.perf_counter() - t0, 1e-3)))))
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
        "backend": backend + ("" if backend != "embree" or pipeline else ", 1 thread"),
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
    return row


COLUMNS = ["scene", "triangles", "size", "backend", "rays_primary", "rays_shadow", "build_ms",
           "raygen_ms", "cast_ms", "shade_ms", "output_ms", "render_ms", "floor_ms",
           "floor2_ms", "bare_loop_ms", "ratio", "ratio_floor2", "ratio_with_build",
           "mrays_per_s", "exr_ms", "repeats"]


def _fmt(v) -> str:
    if isinstance(v, float):
        return "–" if np.isnan(v) else (f"{v:.2f}" if v < 100 else f"{v:.0f}")
    return str(v)


def write_results(rows: list[dict], repeats: int, load: str = "") -> str:
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "render.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in COLUMNS})
    head = ["scene (triangles)", "image", "backend", "rays (primary + shadow)", "build",
            "raygen", "cast", "shade", "output", "**render**", "floor", "floor, 2 threads",
            "bare loop", "**render / floor**", "render / floor, 2 threads", "(+ build)",
            "M rays/s", "EXR write"]
    lines = [
        "# leopol render timings (bench/bench_render.py)",
        "",
        f"Machine: {platform.machine()}, CPython {platform.python_version()}, numpy "
        f"{np.__version__}; 2 cores shared with other work. Times in ms, medians of "
        f"{repeats}–15 interleaved repeats (render, then floor) in one run. Orthographic "
        "camera framing the generated satellite, distant Sun, 1 sample per pixel, shadow rays "
        "on, fidelity auto (per_face)." + (f" Load average (1 min) {load}." if load else ""),
        "",
        "*floor* = the identical rays (recorded during the render) cast again by the same "
        "caster alone; *bare loop* = BVHTree.ray_cast over ready-made Python lists (no numpy "
        "conversion). *render* excludes *build* (caster + per-scene tables, cached on the "
        "caster) and the EXR write. *embree*: leopol's default pipeline (the next batches "
        "cast in a worker thread while this one is shaded: 2 threads), compared with the "
        "1-thread floor and with *floor, 2 threads* (the same batches cast by the caster "
        "alone in two threads); *1 thread*: no pipeline, the like-for-like comparison with "
        "the 1-thread floor. Stage columns are per-stage sums (they overlap when pipelined); "
        "*output* is mostly allocating and initialising the full-size planes (28 bytes per "
        "pixel).",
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
            f"{r['mrays_per_s']:.2f}", _fmt(r["exr_ms"])]) + " |")
    text = "\n".join(lines) + "\n"
    (RESULTS / "render.md").write_text(text)
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    repeats = 1 if args.quick else args.repeats
    backends = ["embree"] if embree_available() else []
    try:
        import bpy  # noqa: F401  (registers mathutils for the BVHTree backend)

        backends.append("bvh")
    except ImportError:
        print("bpy not importable: BVHTree backend skipped")
    small = meshes.satellite(subdivisions=6)
    cases = [("satellite", small, 256), ("satellite", small, 1024)]
    if not args.quick:
        cases.append(("satellite", small, 2048))
        cases.append(("satellite 250k", meshes.satellite(subdivisions=59), 1024))
    rows = []
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        for label, scene, size in cases:
            for b in backends:
                for pipeline in ((True, False) if b == "embree" else (False,)):
                    row = run_case(label, scene, size, b, repeats, Path(tmp), pipeline)
                    print(f"{label:15s} {size:5d}² {row['backend']:17s} render "
                          f"{row['render_ms']:8.1f} ms  floor {row['floor_ms']:8.1f} ms  "
                          f"ratio {row['ratio']:.2f}", flush=True)
                    rows.append(row)
    load = f"{load0:.2f} before the run, {os.getloadavg()[0]:.2f} after"
    print(write_results(rows, repeats, load))


if __name__ == "__main__":
    main()

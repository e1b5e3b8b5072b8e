"""Time ``write_stokes_exr`` (14-channel EXR) per compression and thread count, with file sizes.

Image: the sample satellite (:mod:`bench.sample_geometry`, attitude_1; the generated satellite
if neither bpy nor the cache is there) rendered by embree at 1024² and 2048² with the camera of
``bench_render.py``. Per case: ``channels`` = :func:`leopol_addon.io.exr.stokes_channels`
(derived planes), ``write`` = the whole :func:`write_stokes_exr` call (channels + header +
compression + file), medians of the repeats; file size in MB. Only lossless compressions
(DWAA/DWAB/B44 are lossy, not for data).

Usage: ``.venv/bin/python bench/bench_exr.py [--repeats 3]``; writes ``bench/results/exr.md``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.bench_render import K_S, K_V, camera  # noqa: E402
from bench.sample_geometry import load_sample  # noqa: E402
from leopol_addon.imaging import meshes  # noqa: E402
from leopol_addon.imaging.lights import DirectionalLight  # noqa: E402
from leopol_addon.imaging.render import RenderOptions, render_stokes  # noqa: E402
from leopol_addon.io.exr import COMPRESSIONS, stokes_channels, write_stokes_exr  # noqa: E402

RESULTS = ROOT / "bench" / "results"


def _median_ms(f, n: int) -> float:
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="*", default=[1024, 2048])
    args = ap.parse_args()
    try:
        s = load_sample()
        scene, k_s, k_v, what = s.geometry, s.to_sun, s.to_observer, "sample satellite"
    except ImportError:
        scene, k_s, k_v = meshes.satellite(subdivisions=6), K_S, K_V
        what = "FALLBACK: generated satellite (no bpy, no cached sample geometry)"
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    lines = ["# EXR write timings (bench/bench_exr.py)", "",
             f"Machine: {platform.machine()}, CPython {platform.python_version()}, {cores} "
             f"cores shared with other work; {what}; load average (1 min) "
             f"{os.getloadavg()[0]:.2f}. Medians of {args.repeats} writes, ms; whole "
             "`write_stokes_exr` call (channels + header + compression + file).", "",
             "| image | covered | channels | compression | threads | write | MB |",
             "|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for size in args.sizes:
            img = render_stokes(scene, camera(scene, k_v, size), DirectionalLight(k_s),
                                RenderOptions())
            cov = float(np.mean(np.asarray(img.mask) > 0))
            ch_ms = _median_ms(lambda img=img: stokes_channels(img), args.repeats)
            for comp in COMPRESSIONS:
                for threads in (1, cores):
                    path = Path(tmp) / f"{size}_{comp}_{threads}.exr"
                    ms = _median_ms(lambda img=img, path=path, comp=comp, threads=threads:
                                    write_stokes_exr(img, path, compression=comp,
                                                     threads=threads), args.repeats)
                    mb = path.stat().st_size / 1e6
                    row = (f"| {size}² | {cov:.1%} | {ch_ms:.1f} | {comp} | {threads} | "
                           f"{ms:.1f} | {mb:.2f} |")
                    print(row, flush=True)
                    lines.append(row)
                    if cores == 1:
                        break
    text = "\n".join(lines) + "\n"
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "exr.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()

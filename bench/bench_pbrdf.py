"""Throughput of the pBRDF on 10⁶ random geometries (one core).

Prints Mueller matrices per second (median of repeats) for the full 4×4 evaluation, the
unpolarized-input Stokes column, and, for scale, the literal ``A (J⊗J*) A⁻¹`` construction;
writes the figures to ``bench/results/pbrdf.md`` when run at the full size (N = 10⁶, the
default; a smaller N only prints).  Usage: ``python bench/bench_pbrdf.py [N]``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from leopol_addon.optics.mueller import jones_to_mueller_kron  # noqa: E402
from leopol_addon.optics.pbrdf import (  # noqa: E402
    PBRDFOptions,
    pbrdf_mueller,
    pbrdf_stokes_unpolarized,
)

REPEATS = 7
FULL_N = 1_000_000


def _hemisphere(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v[:, 2] = np.abs(v[:, 2])
    return v


def _median_time(fn, repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(n: int = FULL_N) -> list[tuple[str, float]]:
    rng = np.random.default_rng(0)
    k_s, k_v, normal = _hemisphere(rng, n), _hemisphere(rng, n), _hemisphere(rng, n)
    nn = rng.uniform(0.2, 4.0, n)
    kk = rng.uniform(0.0, 8.0, n)
    sig = rng.uniform(0.05, 0.5, n)
    smith = PBRDFOptions("smith")
    cases = [
        ("pbrdf_mueller, paper mode (4×4)",
         lambda: pbrdf_mueller(k_s, k_v, normal, nn, kk, sig)),
        ("pbrdf_mueller, Smith shadowing (4×4)",
         lambda: pbrdf_mueller(k_s, k_v, normal, nn, kk, sig, options=smith)),
        ("pbrdf_stokes_unpolarized (column 0)",
         lambda: pbrdf_stokes_unpolarized(k_s, k_v, normal, nn, kk, sig)),
    ]
    jones = rng.normal(size=(n, 2, 2)) + 1j * rng.normal(size=(n, 2, 2))
    cases.append(("literal A(J⊗J*)A⁻¹ of given J (reference path)",
                  lambda: jones_to_mueller_kron(jones)))
    rows = []
    for label, fn in cases:
        fn()  # warm-up
        rows.append((label, n / _median_time(fn)))
    base = rows[0][1]
    lines = [
        f"# pBRDF throughput ({n:,} random geometries, one core, median of {REPEATS})",
        "",
        f"Machine: {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}, numpy {np.__version__}. "
        "Target (issue 2): ≥ 2·10⁶ Mueller matrices/s.",
        "",
        "| evaluation | matrices/s | ratio to paper-mode 4×4 |",
        "|---|---:|---:|",
    ]
    lines += [f"| {label} | {rate / 1e6:.2f} M | {rate / base:.2f} |" for label, rate in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    if n == FULL_N:
        out = Path(__file__).resolve().parent / "results" / "pbrdf.md"
        out.parent.mkdir(exist_ok=True)
        out.write_text(text, encoding="utf-8")
    return rows


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else FULL_N)

"""Speed–accuracy charts for leopol's Stokes renderer and Mitsuba 3 (issue 4).

(a) ``speed_accuracy.{png,csv}``: the generated satellite (``bench/satellite.py``) under a
    distant Sun, orthographic camera, SIZE² pixels (default 512). For each leopol caster backend
    (embree, BVHTree), uniform n×n supersampling (n = 1, 2, 4 → 1, 4, 16 samples), adaptive
    supersampling (centre sample, 4×4 in edge pixels), and per-face versus per-sample
    evaluation: render time (median of repeats, prebuilt caster) and the errors against leopol's
    converged image (16×16 samples per pixel, embree, per-face):
      * S0: RMS over hit pixels (either image's mask > 0, edges included) / mean reference S0
        over the same pixels;
      * DOP: RMS over pixels with signal in both; and max |DOP − closed form| on interior
        pixels (3×3 neighbourhood of the reference sees one face, fully covered and lit), the
        closed form being |Rs − Rp|/(Rs + Rp) at the material's β (physics.md §5);
      * AoP: RMS of the wrapped difference (degrees) on pixels with reference DOP > 1e-3.
    Mitsuba 3 (``llvm_ad_mono_polarized`` when it loads, ``stokes(direct)``, stratified sampler
    with jitter) at 1, 4, 16, 64 spp against its own converged image (1024 spp); same metrics
    (Mitsuba's DOP also equals the closed form: its Smith factor is a scalar).
    "Equal accuracy": the fastest leopol setting whose S0 error is ≤ Mitsuba's at 16 spp and
    whose interior DOP is within 1e-4 of the closed form, timed against Mitsuba at 16 spp and
    against Mitsuba's time interpolated (log–log) to leopol's S0 error.
(b) ``range_fidelity.{png,csv}``: the same satellite seen by a perspective camera from 20 m to
    1000 km (field of view scaled so the target always spans the same pixels), lit by the Sun,
    and by a point lamp beside the camera (the laboratory case); error of per-face against
    per-sample evaluation (both 1 sample per pixel centre) versus range, with the range where
    the renderer's automatic choice switches to per-face.

Writes ``bench/results/speed_accuracy.md`` with the tables. Usage:
``python bench/bench_speed_accuracy.py [--size 512] [--repeats 3] [--quick]``.
Timings share the machine's cores with whatever else runs; ratios come from one run.
"""

from __future__ import annotations

import argparse
import csv
import math
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.mitsuba_ref import (  # noqa: E402
    OrthoView,
    neighbourhood_constant,
    pick_variant,
    render_scene_geometry,
)
from bench.satellite import satellite_scene  # noqa: E402
from leopol_addon.imaging.camera import Camera, look_at_rotation  # noqa: E402
from leopol_addon.imaging.lights import DirectionalLight, PointLight  # noqa: E402
from leopol_addon.imaging.raycast import embree_available, make_caster  # noqa: E402
from leopol_addon.imaging.render import RenderOptions, render_stokes  # noqa: E402
from leopol_addon.optics.fresnel import fresnel_reflectance  # noqa: E402
from leopol_addon.optics.pbrdf import PAPER_MODE  # noqa: E402

RESULTS = ROOT / "bench" / "results"
K_V = np.array([0.6, -0.6, 0.53]) / np.linalg.norm([0.6, -0.6, 0.53])  # toward the camera
K_S = np.array([0.8, 0.3, 0.5]) / np.linalg.norm([0.8, 0.3, 0.5])  # toward the Sun
ORTHO_SCALE = 8.0  # m across the image
MITSUBA_SPP = (1, 4, 16, 64)
MITSUBA_REF_SPP = 1024
DOP_CLOSED_TOL = 1e-4
SIGNAL_REL = 1e-6  # S0 above this fraction of the image maximum counts as signal


# --------------------------------------------------------------------------- metrics
def _dop(s: np.ndarray) -> np.ndarray:
    s0 = s[..., 0]
    return np.where(s0 > 0, np.hypot(s[..., 1], s[..., 2]) / np.where(s0 > 0, s0, 1.0), 0.0)


def _aop(s: np.ndarray) -> np.ndarray:
    return np.degrees(0.5 * np.arctan2(s[..., 2], s[..., 1]))


@dataclass
class Reference:
    """A converged image with the masks the metrics need."""

    S: np.ndarray  # (H, W, 4)
    hit: np.ndarray  # (H, W) bool: any sample hit
    interior: np.ndarray  # (H, W) bool
    dop_closed: np.ndarray  # (H, W) closed-form DOP of the pixel's material (NaN elsewhere)


def errors(S: np.ndarray, hit: np.ndarray, ref: Reference) -> dict[str, float]:
    """The metrics of the module docstring for one image against its reference."""
    s0, r0 = S[..., 0], ref.S[..., 0]
    union = hit | ref.hit
    s0_rms = float(np.sqrt(np.mean((s0[union] - r0[union]) ** 2)) / np.mean(r0[union]))
    peak = float(r0.max())
    sig = (s0 > SIGNAL_REL * peak) & (r0 > SIGNAL_REL * peak)
    dop, dop_r = _dop(S), _dop(ref.S)
    dop_rms = float(np.sqrt(np.mean((dop[sig] - dop_r[sig]) ** 2)))
    pol = sig & (dop_r > 1e-3)
    d_aop = (_aop(S) - _aop(ref.S) + 90.0) % 180.0 - 90.0
    aop_rms = float(np.sqrt(np.mean(d_aop[pol] ** 2)))
    inner = ref.interior & (s0 > SIGNAL_REL * peak)
    dop_closed = float(np.max(np.abs(dop[inner] - ref.dop_closed[inner]))) if inner.any() \
        else float("nan")
    return {"s0_rms_rel": s0_rms, "dop_rms": dop_rms, "aop_rms_deg": aop_rms,
            "dop_closed_max": dop_closed}


# --------------------------------------------------------------------------- scene set-up
def ortho_setup(size: int):
    scene = satellite_scene()
    pos = 40.0 * K_V
    cam = Camera(pos, look_at_rotation(pos, [0.0, 0.0, 0.0]), size, size,
                 projection="orthographic", ortho_scale=ORTHO_SCALE)
    return scene, cam, DirectionalLight(K_S)


def closed_form_dop(scene, k_s: np.ndarray, k_v: np.ndarray) -> np.ndarray:
    """(n_materials,) |Rs − Rp|/(Rs + Rp) at β = ½ angle(k_s, k_v)."""
    cos_beta = math.sqrt(0.5 * (1.0 + float(k_s @ k_v)))
    out = []
    for m in scene.materials:
        rs, rp = fresnel_reflectance(cos_beta, m.n, m.k)
        out.append(abs(rs - rp) / (rs + rp))
    return np.array(out, dtype=float)


def make_reference(img, scene, k_s, k_v) -> Reference:
    face = np.asarray(img.face_index)
    full = np.asarray(img.mask) >= 1.0
    s = np.asarray(img.S, dtype=float)
    lit = s[..., 0] > SIGNAL_REL * s[..., 0].max()
    interior = (neighbourhood_constant(face) & neighbourhood_constant(full)
                & neighbourhood_constant(lit) & full & lit & (face >= 0))
    dop_c = closed_form_dop(scene, k_s, k_v)
    mat = np.asarray(img.material_index)
    closed = np.where(mat >= 0, dop_c[np.maximum(mat, 0)], np.nan)
    return Reference(s, np.asarray(img.mask) > 0, interior, closed)


# --------------------------------------------------------------------------- (a) speed–accuracy
def time_leopol(scene, cam, light, options, caster, repeats):
    times, img = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        img = render_stokes(scene, cam, light, options, caster=caster)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), img


def chart_a(size: int, repeats: int, quick: bool) -> tuple[list[dict], dict]:
    scene, cam, light = ortho_setup(size)
    backends = ["embree"] if embree_available() else []
    try:
        import bpy  # noqa: F401  (registers mathutils for the BVHTree backend)

        backends.append("bvh")
    except ImportError:
        print("bpy not importable: BVHTree backend skipped")
    casters = {}
    for b in backends:
        t0 = time.perf_counter()
        casters[b] = make_caster(scene, b)
        casters[b].build_s = time.perf_counter() - t0  # type: ignore[attr-defined]

    print(f"[a] leopol reference: 16x16 samples per pixel at {size}^2 ...", flush=True)
    ref_n = 4 if quick else 16
    t_ref, ref_img = time_leopol(scene, cam, light,
                                 RenderOptions(samples=ref_n, adaptive=False, fidelity="per_face",
                                               pbrdf=PAPER_MODE),
                                 casters[backends[0]], 1)
    ref = make_reference(ref_img, scene, K_S, K_V)
    print(f"    {t_ref:.2f} s; interior pixels {int(ref.interior.sum())}", flush=True)

    rows: list[dict] = []
    settings = [("uniform", 1), ("uniform", 2), ("uniform", 4), ("adaptive", 4)]
    for b in backends:
        for fid in ("per_face", "per_sample"):
            for mode, n in settings:
                opt = RenderOptions(samples=n, adaptive=(mode == "adaptive"), fidelity=fid,
                                    pbrdf=PAPER_MODE)
                reps = repeats if (b == "embree" or n == 1 or mode == "adaptive") else \
                    max(1, repeats // 2)
                t, img = time_leopol(scene, cam, light, opt, casters[b], reps)
                e = errors(np.asarray(img.S, float), np.asarray(img.mask) > 0, ref)
                st = img.stats
                spp = n * n
                label = f"{mode} {spp} spp" if mode == "uniform" else f"adaptive (1+{spp})"
                row = {"renderer": "leopol", "backend": b, "fidelity": fid, "sampling": label,
                       "spp": spp, "time_s": t, "cast_s": st.cast_seconds,
                       "rays": st.rays_total, "edge_pixels": st.edge_pixels,
                       "build_s": casters[b].build_s, **e}  # type: ignore[attr-defined]
                rows.append(row)
                print(f"    leopol {b:6s} {fid:10s} {label:18s} {t * 1e3:8.1f} ms  "
                      f"S0 {e['s0_rms_rel']:.4f}  DOP {e['dop_rms']:.2e} "
                      f"(closed {e['dop_closed_max']:.1e})  AoP {e['aop_rms_deg']:.3f} deg",
                      flush=True)

    # Mitsuba.
    variant = pick_variant()
    view = OrthoView.from_camera(cam)
    ref_spp = 64 if quick else MITSUBA_REF_SPP
    print(f"[a] Mitsuba {variant}: reference {ref_spp} spp ...", flush=True)
    m_ref = render_scene_geometry(scene, view, K_S, spp=ref_spp, jitter=True, seed=1)
    m_reference = Reference(m_ref.stokes, m_ref.hit, ref.interior, ref.dop_closed)
    for spp in MITSUBA_SPP:
        img = render_scene_geometry(scene, view, K_S, spp=spp, jitter=True, seed=7,
                                    repeats=repeats + 2)
        e = errors(img.stokes, img.hit, m_reference)
        rows.append({"renderer": "mitsuba", "backend": variant, "fidelity": "per_sample",
                     "sampling": f"stratified {spp} spp", "spp": spp,
                     "time_s": img.render_seconds, "cast_s": float("nan"),
                     "rays": float("nan"), "edge_pixels": float("nan"),
                     "build_s": img.build_seconds, **e})
        print(f"    mitsuba {spp:3d} spp {img.render_seconds * 1e3:8.1f} ms  "
              f"S0 {e['s0_rms_rel']:.4f}  DOP {e['dop_rms']:.2e} "
              f"(closed {e['dop_closed_max']:.1e})  AoP {e['aop_rms_deg']:.3f} deg", flush=True)
    meta = {"size": size, "variant": variant, "leopol_ref_samples": ref_n * ref_n,
            "leopol_ref_seconds": t_ref, "mitsuba_ref_spp": ref_spp,
            "interior_pixels": int(ref.interior.sum()), "hit_pixels": int(ref.hit.sum()),
            "backends": backends, "n_triangles": scene.n_triangles}
    return rows, meta


def equal_accuracy(rows: list[dict]) -> dict:
    mits = sorted((r for r in rows if r["renderer"] == "mitsuba"), key=lambda r: r["spp"])
    m16 = next(r for r in mits if r["spp"] == 16)
    ok = [r for r in rows if r["renderer"] == "leopol" and r["s0_rms_rel"] <= m16["s0_rms_rel"]
          and r["dop_closed_max"] <= DOP_CLOSED_TOL]
    out = {"mitsuba16": m16, "leopol": None}
    if not ok:
        return out
    best = min(ok, key=lambda r: r["time_s"])
    # Mitsuba's time at leopol's S0 error: log-log interpolation along its spp curve.
    e = np.log([r["s0_rms_rel"] for r in mits])
    t = np.log([r["time_s"] for r in mits])
    order = np.argsort(e)
    t_at = float(np.exp(np.interp(np.log(best["s0_rms_rel"]), e[order], t[order])))
    extrapolated = best["s0_rms_rel"] < min(r["s0_rms_rel"] for r in mits)
    if extrapolated:  # beyond 64 spp: extend the last segment's slope
        i, j = order[0], order[1]
        slope = (t[i] - t[j]) / (e[i] - e[j])
        t_at = float(np.exp(t[i] + slope * (np.log(best["s0_rms_rel"]) - e[i])))
    out.update(leopol=best, mitsuba_time_at_leopol_error=t_at, extrapolated=extrapolated)
    return out


def plot_a(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = [("s0_rms_rel", "S0 RMS error / mean S0"), ("dop_rms", "DOP RMS error"),
               ("aop_rms_deg", "AoP RMS error (deg)")]
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2))
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        key = (r["renderer"], r["backend"], r["fidelity"],
               "adaptive" if r["sampling"].startswith("adaptive") else "uniform")
        groups.setdefault(key, []).append(r)
    markers = {"embree": "o", "bvh": "s"}
    colours = {"per_face": "tab:blue", "per_sample": "tab:orange"}
    for ax, (key, label) in zip(axes, metrics, strict=True):
        for (ren, be, fid, mode), rs in groups.items():
            rs = sorted(rs, key=lambda r: r["time_s"])
            x = [r["time_s"] for r in rs]
            y = [max(r[key], 1e-12) for r in rs]
            if ren == "mitsuba":
                ax.plot(x, y, "k^-", label=f"Mitsuba ({be})")
                for r in rs:
                    ax.annotate(f"{r['spp']}", (r["time_s"], max(r[key], 1e-12)),
                                textcoords="offset points", xytext=(4, 4), fontsize=7)
            elif mode == "adaptive":
                ax.plot(x, y, markers.get(be, "o"), color=colours[fid], mfc="none", ms=10,
                        label=f"leopol {be} {fid} adaptive")
            else:
                ax.plot(x, y, markers.get(be, "o") + "-", color=colours[fid],
                        alpha=1.0 if be == "embree" else 0.55,
                        label=f"leopol {be} {fid} uniform 1/4/16")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("render time (s, median of repeats)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Speed vs accuracy: leopol (vs its 16×16-spp image) and Mitsuba 3 "
                 "(vs its 1024-spp image)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- (b) range
RANGES_M = (20.0, 50.0, 100.0, 300.0, 1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6)
TARGET_SPAN_M = 9.0  # field of view across the image at the target


def range_camera(r: float, size: int) -> Camera:
    pos = r * K_V
    # Perspective: sensor 36 mm, focal length so that TARGET_SPAN_M fills the width at r.
    f = 36.0 * r / TARGET_SPAN_M
    return Camera(pos, look_at_rotation(pos, [0.0, 0.0, 0.0]), size, size,
                  projection="perspective", focal_length_mm=f, sensor_width_mm=36.0,
                  sensor_height_mm=36.0)


def chart_b(size: int) -> tuple[list[dict], dict]:
    scene = satellite_scene()
    caster = make_caster(scene, "auto")
    rows = []
    lo, hi = scene.bounds()
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    tol = RenderOptions().fidelity_tolerance_deg
    r_auto = radius / math.sin(math.radians(tol))
    for light_kind in ("sun", "lamp"):
        for r in RANGES_M:
            cam = range_camera(r, size)
            if light_kind == "sun":
                light = DirectionalLight(K_S)
            else:  # a lamp at the same range, in the Sun's direction (phase angle kept)
                light = PointLight(r * K_S, intensity=r * r)
            imgs, times = {}, {}
            for fid in ("per_face", "per_sample"):
                t0 = time.perf_counter()
                imgs[fid] = render_stokes(scene, cam, light,
                                          RenderOptions(samples=1, fidelity=fid),
                                          caster=caster)
                times[fid] = time.perf_counter() - t0
            auto = render_stokes(scene, cam, light, RenderOptions(samples=1), caster=caster)
            a = np.asarray(imgs["per_face"].S, float)
            b = np.asarray(imgs["per_sample"].S, float)
            hit = np.asarray(imgs["per_sample"].mask) > 0
            s0_rms = float(np.sqrt(np.mean((a[..., 0][hit] - b[..., 0][hit]) ** 2))
                           / np.mean(b[..., 0][hit]))
            peak = b[..., 0].max()
            sig = (a[..., 0] > SIGNAL_REL * peak) & (b[..., 0] > SIGNAL_REL * peak)
            d_dop = np.abs(_dop(a) - _dop(b))[sig]
            pol = sig & (_dop(b) > 1e-3)
            d_aop = np.abs((_aop(a) - _aop(b) + 90.0) % 180.0 - 90.0)[pol]
            s0_rel_max = float(np.max(np.abs(a[..., 0][sig] / b[..., 0][sig] - 1.0)))
            row = {"light": light_kind, "range_m": r, "kv_spread_deg": auto.stats.k_v_spread_deg,
                   "ks_spread_deg": auto.stats.k_s_spread_deg, "auto": auto.stats.fidelity,
                   "s0_rms_rel": s0_rms, "s0_rel_max": s0_rel_max,
                   "dop_max": float(d_dop.max()), "dop_rms": float(np.sqrt(np.mean(d_dop ** 2))),
                   "aop_max_deg": float(d_aop.max()) if d_aop.size else 0.0,
                   "t_per_face_s": times["per_face"], "t_per_sample_s": times["per_sample"]}
            rows.append(row)
            print(f"    {light_kind:4s} {r:10.0f} m  auto={row['auto']:10s} "
                  f"S0 rms {s0_rms:.2e}  DOP max {row['dop_max']:.2e}  "
                  f"AoP max {row['aop_max_deg']:.2e} deg", flush=True)
    return rows, {"r_auto_m": r_auto, "radius_m": radius, "tolerance_deg": tol, "size": size}


def crossover_range(rows: list[dict], key: str, limit: float) -> float:
    """Range (m) beyond which ``key`` stays below ``limit`` (log–log interpolation)."""
    rs = sorted(rows, key=lambda r: r["range_m"])
    r = np.array([x["range_m"] for x in rs])
    e = np.array([max(x[key], 1e-300) for x in rs])
    above = np.flatnonzero(e >= limit)
    if not len(above):
        return float(r[0])
    i = int(above[-1])
    if i == len(r) - 1:
        return float("inf")
    t = (math.log(limit) - math.log(e[i])) / (math.log(e[i + 1]) - math.log(e[i]))
    return float(math.exp(math.log(r[i]) + t * (math.log(r[i + 1]) - math.log(r[i]))))


def plot_b(rows: list[dict], meta: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16, 5))
    for ax, (key, label) in zip(axes, [("s0_rms_rel", "S0 RMS error / mean S0"),
                                       ("dop_max", "max |ΔDOP|"),
                                       ("aop_max_deg", "max |ΔAoP| (deg)")], strict=True):
        for kind, style in (("sun", "o-"), ("lamp", "s--")):
            rs = [r for r in rows if r["light"] == kind]
            ax.plot([r["range_m"] for r in rs], [max(r[key], 1e-16) for r in rs], style,
                    label="Sun" if kind == "sun" else "lamp at the same range")
        ax.axvline(meta["r_auto_m"], color="grey", ls=":",
                   label=f"auto → per-face beyond {meta['r_auto_m'] / 1e3:.0f} km")
        ax.axhline(1e-4 if key != "aop_max_deg" else 1e-2, color="red", lw=0.8, alpha=0.5)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("range (m)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Per-face vs per-sample evaluation against range (perspective camera, "
                 "1 sample per pixel centre)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- output
def write_csv(rows: list[dict], path: Path) -> None:
    keys = list(rows[0])
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def write_md(rows_a, meta_a, eq, rows_b, meta_b, path: Path) -> str:
    lines = ["# Speed and accuracy of leopol's Stokes renderer (bench/bench_speed_accuracy.py)",
             "",
             f"Machine: {platform.machine()}, {platform.python_implementation()} "
             f"{platform.python_version()}; numpy + embreex (no compiled kernels); 2 cores "
             "shared; times are "
             "medians of repeats in "
             "one run, renders only (caster / Mitsuba scene built beforehand).", "",
             f"## (a) Satellite at {meta_a['size']}², orthographic camera, distant Sun",
             "",
             f"{meta_a['n_triangles']} triangles, {meta_a['hit_pixels']} hit pixels, "
             f"{meta_a['interior_pixels']} interior pixels. leopol errors are against its own "
             f"{meta_a['leopol_ref_samples']}-samples-per-pixel image, Mitsuba's "
             f"({meta_a['variant']}) against its own {meta_a['mitsuba_ref_spp']}-spp image. "
             "S0 error: RMS over hit pixels (edges included) / mean S0; DOP vs closed form: "
             "max over interior pixels.", "",
             "| renderer | backend | fidelity | sampling | time (ms) | S0 RMS rel | DOP RMS | "
             "DOP vs closed form (max) | AoP RMS (deg) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows_a:
        lines.append(f"| {r['renderer']} | {r['backend']} | {r['fidelity']} | {r['sampling']} | "
                     f"{r['time_s'] * 1e3:.1f} | {r['s0_rms_rel']:.4f} | {r['dop_rms']:.2e} | "
                     f"{r['dop_closed_max']:.1e} | {r['aop_rms_deg']:.1e} |")
    m16 = eq["mitsuba16"]
    lines += ["", "### Equal accuracy", ""]
    mits = {r["spp"]: r for r in rows_a if r["renderer"] == "mitsuba"}
    lines.append("Mitsuba S0 RMS error: " + ", ".join(
        f"{mits[s]['s0_rms_rel']:.3f} at {s} spp" for s in sorted(mits))
        + " (the issue measured ≈ 0.28 / 0.10 / 0.04 at 1 / 4 / 16 on its scene).")
    if eq["leopol"] is None:
        lines.append("No leopol setting reached Mitsuba's 16-spp S0 error with DOP within "
                     f"{DOP_CLOSED_TOL:g} of the closed form.")
    else:
        b = eq["leopol"]
        lines += [
            f"- Mitsuba at 16 spp: S0 error {m16['s0_rms_rel']:.4f} in "
            f"{m16['time_s'] * 1e3:.1f} ms.",
            f"- Fastest leopol setting at least as accurate (and DOP within "
            f"{DOP_CLOSED_TOL:g} of the closed form, measured {b['dop_closed_max']:.1e}): "
            f"{b['backend']} {b['fidelity']} {b['sampling']}, S0 error {b['s0_rms_rel']:.4f} "
            f"in {b['time_s'] * 1e3:.1f} ms → {b['time_s'] / m16['time_s']:.2f}× Mitsuba's "
            "16-spp time.",
            f"- Mitsuba's time at leopol's S0 error ({b['s0_rms_rel']:.4f}, "
            f"{'extrapolated beyond 64 spp' if eq['extrapolated'] else 'interpolated'}): "
            f"{eq['mitsuba_time_at_leopol_error'] * 1e3:.1f} ms → leopol takes "
            f"{b['time_s'] / eq['mitsuba_time_at_leopol_error']:.2f}× that."]
    lines += ["", "![speed-accuracy](speed_accuracy.png)", "",
              "## (b) Per-face vs per-sample evaluation against range", "",
              f"Perspective camera at range r, field of view {TARGET_SPAN_M:g} m at the target, "
              f"{meta_b['size']}², 1 sample per pixel centre; target radius "
              f"{meta_b['radius_m']:.2f} m; the automatic choice takes per-face where the "
              f"k_v and k_s spreads are ≤ {meta_b['tolerance_deg']:g}°, i.e. beyond "
              f"{meta_b['r_auto_m'] / 1e3:.0f} km.", "",
              "| light | range (m) | k_v spread (deg) | auto | S0 RMS rel | S0 max rel | "
              "DOP max | AoP max (deg) |", "|---|---|---|---|---|---|---|---|"]
    for r in rows_b:
        lines.append(f"| {r['light']} | {r['range_m']:.0f} | {r['kv_spread_deg']:.3g} | "
                     f"{r['auto']} | {r['s0_rms_rel']:.2e} | {r['s0_rel_max']:.2e} | "
                     f"{r['dop_max']:.2e} | {r['aop_max_deg']:.2e} |")
    lines += [""]
    for kind in ("sun", "lamp"):
        rs = [r for r in rows_b if r["light"] == kind]
        parts = []
        for key, lim, what in (("dop_max", 1e-4, "max |ΔDOP| < 1e-4"),
                               ("s0_rms_rel", 1e-4, "S0 RMS < 1e-4"),
                               ("aop_max_deg", 1e-2, "max |ΔAoP| < 0.01°")):
            r_cross = crossover_range(rs, key, lim)
            parts.append(f"{what} beyond {r_cross / 1e3:.3g} km")
        lines.append(f"- {'Sun' if kind == 'sun' else 'Lamp at the same range'}: per-face "
                     "error ∝ 1/range; " + ", ".join(parts) + ".")
    lines += ["", "![range](range_fidelity.png)", ""]
    text = "\n".join(lines)
    path.write_text(text)
    return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--range-size", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="small references (smoke test)")
    ap.add_argument("--only", choices=("a", "b"), default=None)
    args = ap.parse_args(argv)
    RESULTS.mkdir(parents=True, exist_ok=True)
    rows_a = meta_a = eq = rows_b = meta_b = None
    if args.only in (None, "a"):
        rows_a, meta_a = chart_a(args.size, args.repeats, args.quick)
        write_csv(rows_a, RESULTS / "speed_accuracy.csv")
        plot_a(rows_a, RESULTS / "speed_accuracy.png")
        eq = equal_accuracy(rows_a)
    if args.only in (None, "b"):
        print("[b] range sweep ...", flush=True)
        rows_b, meta_b = chart_b(args.range_size)
        write_csv(rows_b, RESULTS / "range_fidelity.csv")
        plot_b(rows_b, meta_b, RESULTS / "range_fidelity.png")
    if rows_a is not None and rows_b is not None:
        print(write_md(rows_a, meta_a, eq, rows_b, meta_b, RESULTS / "speed_accuracy.md"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmark (issue 13 "Speed"): band integration and earthshine — error against cost.

1. **Wavelengths.** For the generated satellite (:mod:`bench.satellite`: Al bus, Au dish, Si /
   Kapton wings; the library's n, k(λ) by name) the orthographic per-face 512² render in the
   V and clear bands with K = 1, 2, 3, 4, 6, 8, 12, 16 wavelengths against K = 64 (the
   reference: within 1e-5 of the 1 nm quadrature for these materials): the largest S0 error
   (relative to the image's peak S0) and DOP error (absolute) over lit pixels, and the render
   time; the automatic choice's K and time beside the monochromatic render.
2. **Earthshine.** A light curve of the same satellite at 500 km (Sun 60° from the zenith of
   the sub-satellite point, observer below, 20 epochs of a slow tumble) with earthshine on:
   (a) the cap quadrature's S0 / DOP error without shadow rays against a 96 × 192 rule for
   n_theta = 4…32 (n_phi = 2 n_theta), with the reported estimate; (b) the error of the shadow
   rays toward the Earth against 64 per sample; times relative to the Sun-only curve; and the
   default "auto" (1e-3) curve's cost over the Sun-only one.

Writes ``bench/results/spectral.md`` and ``bench/results/spectral.png``. The machine is
loaded (2 cores shared by several jobs), so times are this process's CPU time
(``time.process_time``, less sensitive to the other jobs than wall time), medians of
``REPEATS`` runs, indicative only; it is a measurement, not a test.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from satellite import satellite_scene  # noqa: E402

from leopol_addon.imaging.camera import Camera  # noqa: E402
from leopol_addon.imaging.lightcurve import LightCurveOptions, light_curve  # noqa: E402
from leopol_addon.imaging.lights import DirectionalLight  # noqa: E402
from leopol_addon.imaging.raycast import make_caster  # noqa: E402
from leopol_addon.imaging.render import RenderOptions, render_stokes  # noqa: E402
from leopol_addon.optics.pbrdf import PBRDFOptions  # noqa: E402
from leopol_addon.orbit.earthshine import R_EARTH_KM  # noqa: E402
from leopol_addon.orbit.placement import camera_rotation  # noqa: E402

OUT_MD = ROOT / "bench" / "results" / "spectral.md"
OUT_PNG = ROOT / "bench" / "results" / "spectral.png"
REPEATS = 3
#: Interleaved Sun-only / earthshine rounds of the default's timing.
PAIRED_ROUNDS = 15
SIZE = 512
COUNTS = (1, 2, 3, 4, 6, 8, 12, 16)
KS = np.array([0.45, -0.35, 0.82]) / np.linalg.norm([0.45, -0.35, 0.82])
KV = np.array([-0.3, 0.25, 0.92]) / np.linalg.norm([-0.3, 0.25, 0.92])


def _camera(scene) -> Camera:
    rot = camera_rotation(KV, np.array([0.0, 0.0, 1.0]))[0]
    lo, hi = scene.bounds()
    c = 0.5 * (lo + hi)
    r = 0.5 * float(np.linalg.norm(hi - lo))
    return Camera(c + 3 * r * KV, rot, SIZE, SIZE, projection="orthographic",
                  ortho_scale=2.1 * r)


def _median_time(fn, repeats=REPEATS):
    ts, out = [], None
    for _ in range(repeats):
        t0 = time.process_time()
        out = fn()
        ts.append(time.process_time() - t0)
    return statistics.median(ts), out


def _errors(img, ref):
    lit = ref.S[..., 0] > 0
    peak = float(ref.S[..., 0].max())
    s0 = float(np.max(np.abs(img.S[lit, 0] - ref.S[lit, 0]))) / peak
    sig = ref.S[..., 0] > 1e-3 * peak
    dop = float(np.max(np.abs(img.dop()[sig] - ref.dop()[sig])))
    return s0, dop


def wavelengths_part(scene, caster):
    cam = _camera(scene)
    light = DirectionalLight(KS)
    rows = []
    base = dict(samples=1, adaptive=False)

    def mono():
        return render_stokes(scene, cam, light, RenderOptions(**base), caster=caster)
    mono()  # warm-up (the first render's one-time costs are not the monochromatic figure)
    t_mono_before, _ = _median_time(mono)
    for band in ("V", "clear"):
        ref = render_stokes(scene, cam, light, RenderOptions(band=band, wavelengths=64, **base),
                            caster=caster)
        for k in COUNTS:
            t, img = _median_time(lambda k=k, b=band: render_stokes(
                scene, cam, light, RenderOptions(band=b, wavelengths=k, **base),
                caster=caster))
            rows.append((band, k, *_errors(img, ref), t))
        t, img = _median_time(lambda b=band: render_stokes(scene, cam, light,
                                                           RenderOptions(band=b, **base),
                                                           caster=caster))
        rows.append((band, f"auto={img.stats.spectral['wavelengths']}", *_errors(img, ref), t))
    # the monochromatic render timed before and after the bands (a drift of the machine's
    # speed during the part shows as the spread between the two)
    t_mono_after, _ = _median_time(mono)
    return 0.5 * (t_mono_before + t_mono_after), rows


def _tumble(n=20):
    """Epochs: the satellite turning about body x; the Earth along +Z (nadir), the Sun and the
    observer fixed in the orbit frame, expressed in the body frame."""
    ang = np.radians(np.linspace(0.0, 90.0, n))
    nadir0 = np.array([0.0, 0.0, 1.0])
    sun0 = np.array([np.sin(np.radians(60.0)), 0.0, -np.cos(np.radians(60.0))])
    obs0 = np.array([0.2, 0.3, 0.93]) / np.linalg.norm([0.2, 0.3, 0.93])
    out = []
    for a in ang:
        c, s = np.cos(a), np.sin(a)
        rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        out.append((rx @ sun0, rx @ obs0, rx @ nadir0))
    ks, kv, nad = (np.array(x) for x in zip(*out, strict=True))
    return ks, kv, nad


def _paired(scene, ks, kv, common, kw, rounds=PAIRED_ROUNDS):
    """(median earthshine-auto time, median Sun-only time, the last auto curve) of a light
    curve over ``rounds`` interleaved rounds."""
    t_sun_i, t_auto_i, auto = [], [], None
    for _ in range(rounds):
        t_sun_i.append(_median_time(lambda: light_curve(
            scene, ks, kv, options=LightCurveOptions(**common)), 1)[0])
        t, auto = _median_time(lambda: light_curve(scene, ks, kv, options=LightCurveOptions(
            earthshine="auto", **common), **kw), 1)
        t_auto_i.append(t)
    return statistics.median(t_auto_i), statistics.median(t_sun_i), auto


def sample_tumble_part():
    """The sample satellite (its 2,664 triangles, ``sample_geometry.load_sample``) in the
    same tumble, 32 epochs at 128 px across, every epoch facing the lit Earth: the core
    light curve with earthshine auto against the Sun-only one (None without the sample's
    geometry: no ``bpy`` and no cache)."""
    try:
        from sample_geometry import load_sample
        scene = load_sample("attitude_1").geometry
    except ImportError:
        return None
    ks, kv, nad = _tumble(32)
    common = dict(pbrdf=PBRDFOptions(diffuse=True), pixels_across=128)
    kw = dict(nadir=nad, distance_km=np.full(len(ks), R_EARTH_KM + 500.0))
    t_auto, t_sun, auto = _paired(scene, ks, kv, common, kw, rounds=7)
    return scene.n_triangles, t_auto, t_sun, auto.info["earthshine"]


def earthshine_part(scene):
    ks, kv, nad = _tumble()
    dist = np.full(len(ks), R_EARTH_KM + 500.0)
    common = dict(pbrdf=PBRDFOptions(diffuse=True), pixels_across=64)
    kw = dict(nadir=nad, distance_km=dist)
    t_sun, sun = _median_time(lambda: light_curve(scene, ks, kv,
                                                  options=LightCurveOptions(**common)))

    def dop(lc):
        return np.hypot(lc.S[:, 1], lc.S[:, 2]) / lc.S[:, 0]

    # (a) the cap quadrature alone (no shadow rays): error against a 96 × 192 rule; fixed
    # rules (an error target of 1 turns the automatic refinement off)
    flat = dict(common, shadows=False, earthshine_error=1.0)
    ref = light_curve(scene, ks, kv, options=LightCurveOptions(
        earthshine="on", earthshine_nodes=(96, 192), **flat), **kw)
    t_flat, _ = _median_time(lambda: light_curve(scene, ks, kv,
                                                 options=LightCurveOptions(**flat)))
    peak = float(ref.S_earth[:, 0].max())
    quad = []
    for nt in (4, 6, 8, 12, 16, 24, 32):
        t, lc = _median_time(lambda nt=nt: light_curve(scene, ks, kv, options=LightCurveOptions(
            earthshine="on", earthshine_nodes=(nt, 2 * nt), **flat), **kw))
        quad.append((nt, 2 * nt * nt,
                     float(np.max(np.abs(lc.S_earth[:, 0] - ref.S_earth[:, 0]))) / peak,
                     float(np.max(np.abs(dop(lc) - dop(ref)))),
                     float(np.max(lc.earth_error)) / peak, t / t_flat))
    # (b) the shadow rays toward the Earth: error against 64 rays per sample
    fixed = dict(common, earthshine_error=1.0, earthshine_ray_error=0.0)  # q rays exactly
    ref_s = light_curve(scene, ks, kv, options=LightCurveOptions(
        earthshine="on", earthshine_rays=64, **fixed), **kw)
    peak_s = float(ref_s.S_earth[:, 0].max())
    shadow = []
    for q in (1, 2, 4, 8, 16):
        t, lc = _median_time(lambda q=q: light_curve(scene, ks, kv, options=LightCurveOptions(
            earthshine="on", earthshine_rays=q, **fixed), **kw))
        shadow.append((q, float(np.max(np.abs(lc.S_earth[:, 0] - ref_s.S_earth[:, 0])))
                       / peak_s, float(np.max(np.abs(dop(lc) - dop(ref_s)))),
                       float(np.max(lc.earth_error)) / peak_s, t / t_sun))
    # the default against the Sun-only curve: interleaved rounds (a ~0.05 s curve: the
    # machine's momentary load decides single timings), the ratio of the medians
    t_a, t_s, auto = _paired(scene, ks, kv, common, kw)
    # and at the light curve's default resolution (128 px across: four times the samples)
    t_a128, t_s128, _ = _paired(scene, ks, kv, dict(common, pixels_across=128), kw)
    t_auto = (t_a, t_s, t_a128, t_s128)
    ref_auto = float(np.max(np.abs(auto.S_earth[:, 0] - ref_s.S_earth[:, 0]))) / peak_s
    share = float(np.max(ref_s.S_earth[:, 0] / ref_s.S[:, 0]))
    return t_sun, t_flat, t_auto, auto.info["earthshine"], share, quad, shadow, ref_auto


def main() -> int:
    scene = satellite_scene()
    caster = make_caster(scene, "auto")
    t_mono, wrows = wavelengths_part(scene, caster)
    t_sun, t_flat, t_auto, auto_info, share, quad, shadow, e_auto = earthshine_part(scene)
    tumble = sample_tumble_part()
    lines = ["# Band integration and earthshine: error against cost (bench/bench_spectral.py)",
             "", f"Generated satellite ({scene.n_triangles} triangles), {caster.name} caster. "
             f"Loaded shared machine: process CPU time, medians of {REPEATS} runs, indicative "
             "only.", "",
             f"## Wavelengths: {SIZE}² per-face orthographic render",
             "", f"Monochromatic render: {t_mono * 1e3:.0f} ms (after a warm-up; the mean of its "
             "medians before and after the bands). Reference: K = 64.", "",
             "| band | K | max S0 error / peak | max DOP error | time ms | × mono |",
             "| --- | --- | --- | --- | --- | --- |"]
    for band, k, e0, ed, t in wrows:
        lines.append(f"| {band} | {k} | {e0:.2e} | {ed:.2e} | {t * 1e3:.0f} | "
                     f"{t / t_mono:.2f} |")
    lines += ["", "## Earthshine: light curve of 20 epochs, faces method, 64 px across", "",
              f"Sun only: {t_sun:.2f} s with shadow rays, {t_flat:.2f} s without. "
              f"Earthshine's largest share of S0 here: {share:.3f} (the satellite faces the "
              "lit Earth: 'auto' never skips).", "",
              "(a) The cap quadrature, no shadow rays; reference 96 × 192. The estimated "
              "error is |rule − half rule|: the half rule's error, so conservative.", "",
              "| n_theta × n_phi | nodes | max earth-S0 error / peak | max DOP error | "
              "max estimated error / peak | time / Sun only |",
              "| --- | --- | --- | --- | --- | --- |"]
    for nt, nodes, e0, ed, est, r in quad:
        lines.append(f"| {nt} × {2 * nt} | {nodes} | {e0:.2e} | {ed:.2e} | {est:.2e} | "
                     f"{r:.2f} |")
    start = LightCurveOptions().earthshine_nodes  # the cap a light curve starts from
    lines += ["", f"(b) Shadow rays toward the Earth per visible sample ({start[0]} × "
              f"{start[1]} cap, not refined); reference 64 rays.", "",
              "| rays | max earth-S0 error / peak | max DOP error | max estimated error / peak "
              "| time / Sun only |", "| --- | --- | --- | --- | --- |"]
    for q, e0, ed, est, r in shadow:
        lines.append(f"| {q} | {e0:.2e} | {ed:.2e} | {est:.2e} | {r:.2f} |")
    lines += ["", f"Default (auto, tolerance 1e-3, cap from {start[0]} × {start[1]} refined "
              f"to an estimated {LightCurveOptions().earthshine_error:g} of S0 — used "
              f"up to {auto_info['max_nodes_used']} — shadow rays in rounds to half of that, "
              f"at most {LightCurveOptions().earthshine_rays} per sample: used up to "
              f"{auto_info['max_shadow_rays_per_sample_cast']:.3g}): {t_auto[0]:.3f} s = "
              f"**{t_auto[0] / t_auto[1]:.2f} ×** the Sun-only curve's {t_auto[1]:.3f} s "
              f"(medians of {PAIRED_ROUNDS} interleaved rounds); {auto_info['choice']}; largest "
              f"earth-S0 difference from the 64-ray reference of (b) {e_auto:.2e} of its "
              f"peak. At the light curve's default 128 px across: {t_auto[2]:.3f} s = "
              f"**{t_auto[2] / t_auto[3]:.2f} ×** the Sun-only curve's {t_auto[3]:.3f} s "
              f"(the same rounds).", ""]
    if tumble is None:
        lines += ["The sample satellite's tumble: skipped (its geometry needs bpy or the "
                  "cache of bench/sample_geometry.py).", ""]
    else:
        n_tri, t_a, t_s, info = tumble
        lines += [f"The sample satellite ({n_tri} triangles) in the same tumble, 32 epochs, 128 "
                  f"px across, every epoch facing the lit Earth (the core light curve, no "
                  f"operator): earthshine auto {t_a:.3f} s = **{t_a / t_s:.2f} ×** the Sun-only "
                  f"curve's {t_s:.3f} s (medians of 7 interleaved rounds); computed in "
                  f"{info['epochs_computed']} of "
                  f"{info['epochs_computed'] + info['epochs_skipped']} epochs, cap up to "
                  f"{info['max_nodes_used']}, shadow rays up to "
                  f"{info['max_shadow_rays_per_sample_cast']:.3g} per sample.", ""]
    OUT_MD.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing: no chart")
        return 0
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for band, mk in (("V", "o"), ("clear", "s")):
        r = [x for x in wrows if x[0] == band and isinstance(x[1], int)]
        k = [x[1] for x in r]
        ax[0].semilogy(k, [max(x[2], 1e-9) for x in r], mk + "-", label=f"{band}: S0")
        ax[0].semilogy(k, [max(x[3], 1e-9) for x in r], mk + "--", label=f"{band}: DOP")
    ax[0].axhline(1e-3, color="grey", lw=0.8)
    ax[0].set_xlabel("wavelengths K")
    ax[0].set_ylabel("max error (S0 / peak; DOP absolute)")
    tw = ax[0].twinx()
    for band, mk in (("V", "o"), ("clear", "s")):
        r = [x for x in wrows if x[0] == band and isinstance(x[1], int)]
        tw.plot([x[1] for x in r], [x[4] / t_mono for x in r], mk + ":", color="k", alpha=0.5)
    tw.set_ylabel("render time / monochromatic (dotted)")
    ax[0].legend(fontsize=8)
    ax[0].set_title(f"band integration, {SIZE}² render")
    nodes = [x[1] for x in quad]
    ax[1].loglog(nodes, [max(x[2], 1e-9) for x in quad], "o-", label="quadrature: S0 error")
    ax[1].loglog(nodes, [max(x[3], 1e-9) for x in quad], "s--", label="quadrature: DOP error")
    ax[1].loglog(nodes, [max(x[4], 1e-9) for x in quad], "^:", label="quadrature: estimate")
    rays = [x[0] * 100 for x in shadow]
    ax[1].loglog(rays, [max(x[1], 1e-9) for x in shadow], "D-", label="shadow rays: S0 error "
                 "(x = 100 × rays)")
    ax[1].set_xlabel("cap nodes (or 100 × shadow rays per sample)")
    ax[1].set_ylabel("max error (/ peak earth S0; DOP absolute)")
    tw = ax[1].twinx()
    tw.semilogx(nodes, [x[5] for x in quad], "k:", alpha=0.5)
    tw.semilogx(rays, [x[4] for x in shadow], "k-.", alpha=0.5)
    tw.set_ylabel("light-curve time / Sun only (dotted, dash-dot)")
    ax[1].legend(fontsize=7)
    ax[1].set_title("earthshine, 20-epoch light curve")
    fig.tight_layout()
    fig.savefig(OUT_PNG, dpi=110)
    print(f"wrote {OUT_MD} and {OUT_PNG}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

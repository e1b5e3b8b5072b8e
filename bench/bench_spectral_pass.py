"""The sample pass in V magnitudes: the Sun's and the earthshine's contributions, with and
without extinction (issue 13 "Done when").

Runs with the ``bpy`` module (``.venv/bin/python bench/bench_spectral_pass.py``): opens
``sample_scenes/sample_satellite.blend``, the ISS TLE over Siding Spring (2024-10-07
18:44:00-18:53:59 UTC, 5 s steps, Sun-pointing wings), band V, extinction on, and
runs the add-on's light-curve operator (earthshine off, then "auto" at its default
tolerance); then plots ``mag_V_sun``, ``mag_V_earth``, ``mag_V``
(exo-atmospheric) and ``mag_V_observed`` (Kasten–Young air mass × the V band's extinction
coefficient) from its CSV, and the earthshine's share of S0 and the DOP with and without it.
The timing is repeated with the satellite nadir-pointing (wings fixed: no caster to rebuild
per epoch, so a cheaper Sun-only curve against about the same earthshine), and both again in
Debian's Blender 3.4 binary with the legacy zip installed as a user installs it (when
``blender`` is on PATH; :func:`_blender_worker`). Writes
``bench/results/spectral_pass.png`` and ``bench/results/spectral_pass.md``. Timings are
this process's CPU time (a loaded, shared 2-core machine: wall time swings with the other
jobs), indicative only: after one untimed warm-up run (imports, first plots), the two modes
run :data:`REPEATS` times interleaved and the least of each is reported (with the medians
and the ratio of each earthshine run to the Sun-only run just before it);
the wavelength choice's cache is cleared before each run, as in a fresh session.
"""

from __future__ import annotations

import csv
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from sample_geometry import open_sample_pass  # noqa: E402

START, END, STEP = "2024-10-07T18:44:00Z", "2024-10-07T18:53:59Z", 5.0
OUT_PNG = ROOT / "bench" / "results" / "spectral_pass.png"
OUT_MD = ROOT / "bench" / "results" / "spectral_pass.md"
REPEATS = 5


def _run(bpy, ops, tmp: str, earthshine: str) -> tuple[list[dict], float, dict]:
    scene = bpy.context.scene
    scene.leopol.band, scene.leopol.earthshine, scene.leopol.extinction = 'V', earthshine, True
    spectral = sys.modules[ops.__name__.rsplit(".", 1)[0] + ".leopol_addon.optics.spectral"]
    spectral._CHOICES.clear()  # noqa: SLF001 (a fresh session's first light curve)
    t0 = time.process_time()
    lc, _geo, paths, _ = ops.lightcurve_ops.render(bpy.context, tmp, stem=earthshine.lower())
    wall = time.process_time() - t0
    rows = list(csv.DictReader(open(paths["csv"], newline="")))
    return rows, wall, lc.info


def _k_v() -> float:
    """The V band's extinction coefficient (what the light curve's observed column used)."""
    from leopol_addon.optics.spectral import get_band

    return get_band("V").extinction


def _timed(bpy, ops, scene, tmp: str, attitude: str):
    """REPEATS interleaved Sun-only and earthshine runs with the satellite in ``attitude``
    (after an untimed warm-up): (times per mode, the last runs' CSV rows, the last info)."""
    scene.leopol.orbit.attitude_mode = attitude
    _run(bpy, ops, tmp, 'OFF')  # warm-up, untimed
    times: dict[str, list[float]] = {'OFF': [], 'AUTO': []}
    for _ in range(REPEATS):
        rows_off, t, _ = _run(bpy, ops, tmp, 'OFF')
        times['OFF'].append(t)
        rows, t, info = _run(bpy, ops, tmp, 'AUTO')
        times['AUTO'].append(t)
    return times, rows_off, rows, info


def _blender_worker(out_json: str) -> int:
    """Inside Debian's Blender 3.4 binary with the legacy zip installed (``blender -b
    sample.blend --python bench/bench_spectral_pass.py -- --blender-worker OUT.json``): the
    pass as :func:`open_sample_pass` sets it, timed as :func:`_timed` times it (the same
    light-curve job, this Blender's Python and numpy, the installed add-on)."""
    import json

    import addon_utils
    import bpy
    from sample_geometry import set_sample_pass

    addon_utils.enable("leopol", default_set=True)
    ops = sys.modules["leopol.operators"]
    scene = bpy.context.scene
    set_sample_pass(scene, START, END, STEP)
    tmp = tempfile.mkdtemp(prefix="leopol_bench_spectral_pass_")
    out = {}
    for attitude in ("SUN_POINTING", "NADIR"):
        times, _, _, info = _timed(bpy, ops, scene, tmp, attitude)
        es = info["earthshine"]
        out[attitude] = {"times": times, "computed": es["epochs_computed"],
                         "epochs": es["epochs_computed"] + es["epochs_skipped"]}
    out["blender"] = bpy.app.version_string
    Path(out_json).write_text(json.dumps(out))
    return 0


def _in_blender34() -> dict | None:
    """The Blender 3.4 timings (:func:`_blender_worker`), or None without a ``blender``
    binary."""
    import json
    import shutil
    import subprocess

    if shutil.which("blender") is None:
        return None
    from bench_e2e import blender_run, legacy_user_scripts

    tmp = Path(tempfile.mkdtemp(prefix="leopol_bench_spectral_pass_b34_"))
    scripts = legacy_user_scripts(tmp)
    out = tmp / "times.json"
    cmd, env = blender_run(ROOT / "sample_scenes" / "sample_satellite.blend",
                           Path(__file__).resolve(), ["--blender-worker", str(out)], scripts)
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=3600)
    if run.returncode != 0 or not out.is_file():
        raise RuntimeError(f"the Blender 3.4 run failed (exit {run.returncode}):\n"
                           f"{run.stdout[-2000:]}\n{run.stderr[-2000:]}")
    return json.loads(out.read_text())


def _timing_line(label: str, times: dict[str, list[float]], info: dict) -> str:
    t_off, t_on = min(times['OFF']), min(times['AUTO'])
    med_off, med_on = float(np.median(times['OFF'])), float(np.median(times['AUTO']))
    # each earthshine run against the Sun-only run just before it (a drift of the machine's
    # speed between the pairs cancels)
    paired = np.array(times['AUTO']) / np.array(times['OFF'])
    es = info['earthshine'] if 'earthshine' in info else {
        "epochs_computed": info["computed"], "epochs_skipped": info["epochs"] - info["computed"]}
    return (f"- {label}: light-curve operator (process CPU time, least of {REPEATS} "
            f"interleaved runs after a warm-up, loaded shared machine), Sun only: {t_off:.2f} s; "
            f"with earthshine at its default (auto, tolerance 1e-3): {t_on:.2f} s "
            f"(**{t_on / t_off:.2f} x**; medians {med_off:.2f} s and {med_on:.2f} s: "
            f"**{med_on / med_off:.2f} x**; paired ratios {paired.min():.2f} to "
            f"{paired.max():.2f}, median {np.median(paired):.2f} x); earthshine computed in "
            f"{es['epochs_computed']} of {es['epochs_computed'] + es['epochs_skipped']} epochs")


def main() -> int:
    bpy, ops, scene = open_sample_pass(START, END, STEP)
    tmp = tempfile.mkdtemp(prefix="leopol_bench_spectral_pass_")
    # the pass as flown (wings turned to the Sun, a caster per epoch), then nadir-pointing
    # (no wing turns: a cheaper Sun-only curve, about the same earthshine)
    times, rows_off, rows, info = _timed(bpy, ops, scene, tmp, "SUN_POINTING")
    times_nadir, _, _, info_nadir = _timed(bpy, ops, scene, tmp, "NADIR")
    # the same in Debian's Blender 3.4 binary with the zip a user installs
    b34 = _in_blender34()
    b34_lines = ["- Blender 3.4 binary: not found (no `blender` on PATH)"] if b34 is None else [
        _timing_line(f"Blender {b34['blender']} binary, legacy zip, {label}", b34[key]["times"],
                     b34[key]) for key, label in (("SUN_POINTING", "as flown"),
                                                  ("NADIR", "nadir-pointing"))]

    def col(rs, key):
        return np.array([float(r[key]) if r[key] not in ("", "nan") else np.nan for r in rs])

    t = col(rows, "seconds")
    m_sun, m_earth = col(rows, "mag_V_sun"), col(rows, "mag_V_earth")
    m_tot, m_obs = col(rows, "mag_V"), col(rows, "mag_V_observed")
    share = col(rows, "earth_share")
    dop_on, dop_off = col(rows, "dop"), col(rows_off, "dop")
    lines = ["# The sample pass in V magnitudes: Sun and earthshine (bench/bench_spectral_pass.py)",
             "", f"ISS TLE over Siding Spring, {START} to {END}, {STEP:g} s steps, Sun-pointing "
             f"wings, band V ({info['band']['wavelengths']} wavelength(s): "
             f"{info['band']['choice']}).", "",
             _timing_line("as flown (Sun-pointing wings)", times, info),
             _timing_line("nadir-pointing (wings fixed)", times_nadir, info_nadir),
             *b34_lines,
             f"- earthshine share of S0: median {np.nanmedian(share):.3f}, "
             f"max {np.nanmax(share):.3f}",
             f"- V (exo-atmospheric): {np.nanmin(m_tot):.2f} to {np.nanmax(m_tot):.2f} mag; "
             f"observed (extinction {_k_v():.2f} mag per air mass, the V band's): "
             f"{np.nanmin(m_obs):.2f} to "
             f"{np.nanmax(m_obs):.2f}",
             f"- largest DOP change from earthshine: {np.nanmax(np.abs(dop_on - dop_off)):.4f}",
             f"- earthshine: {info['earthshine']['choice']}; largest estimated earthshine S0 "
             f"error as a share of the total S0: "
             f"{info['earthshine']['max_error_of_total_s0']:.2e} (cap quadrature "
             f"{info['earthshine']['max_quadrature_error_of_total_s0']:.2e}, conservative: the "
             f"half rule's error; shadow rays "
             f"{info['earthshine']['max_shadow_ray_error_of_total_s0']:.2e}, one standard "
             f"error); cap from {info['earthshine']['nodes'][0]} x "
             f"{info['earthshine']['nodes'][1]} nodes, at most "
             f"{info['earthshine']['max_nodes_used'][0]} x "
             f"{info['earthshine']['max_nodes_used'][1]} for at most "
             f"{info['earthshine']['max_groups_refined']} (normal, material) group(s)", ""]
    OUT_MD.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    ax[0].plot(t, m_sun, label="Sun (exo-atmospheric)")
    ax[0].plot(t, m_earth, label="earthshine (exo-atmospheric)")
    ax[0].plot(t, m_tot, "k", lw=1.8, label="total (exo-atmospheric)")
    ax[0].plot(t, m_obs, "k--", label="total, with extinction")
    ax[0].invert_yaxis()
    ax[0].set_ylabel("V magnitude")
    ax[0].legend(fontsize=8)
    ax[0].set_title("sample satellite, ISS pass over Siding Spring, V band")
    ax[1].plot(t, dop_off, label="DOP, Sun only")
    ax[1].plot(t, dop_on, label="DOP, Sun + earthshine")
    ax[1].plot(t, share, ":", label="earthshine share of S0")
    ax[1].set_xlabel(f"seconds after {START}")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT_PNG, dpi=110)
    print(f"wrote {OUT_PNG}")
    return 0


if __name__ == "__main__":
    if "--blender-worker" in sys.argv:
        raise SystemExit(_blender_worker(sys.argv[sys.argv.index("--blender-worker") + 1]))
    raise SystemExit(main())

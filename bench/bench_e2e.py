"""End-to-end timing of the render operator where the user stands, beside Mitsuba 3 (issue 11).

What is timed: ``bpy.ops.leopol.render_polarization`` — scene read, BVH/caster build, casting,
shading, files, image load — called as a user calls it, in a fresh process (the first render,
compiles and caches included) and then warm (the next renders in that process), with

* ``bpy``: Blender 5.0 as a Python module (this interpreter), the add-on registered from the
  checkout (``tools/leopol_bpy.py``'s ``load_addon``, what ``make demo`` does);
* ``blender34``: Debian's Blender 3.4 binary with the legacy zip that ``tools/build_dist.py``
  builds, installed by ``bpy.ops.preferences.addon_install`` into a temporary
  ``BLENDER_USER_SCRIPTS`` and enabled (what a Blender user does);

on ``sample_scenes/sample_satellite.blend`` and ``sample_scenes/subpixel_satellite.blend`` at the
scenes' 512², and Mitsuba 3 (``llvm_ad_mono_polarized`` when it loads, ``stokes(direct)``,
stratified sampler with jitter) rendering the same triangles, materials (n, k, σ), Sun and
view in the same run.

Per render the bench records its own wall time around the operator call and the operator's
summary (the stage timings it reports: ``stage_seconds`` below maps them). Accuracy as
``bench/bench_speed_accuracy.py`` defines it (its :func:`errors`): S0 RMS error over hit pixels
/ mean S0, leopol against its own converged image (uniform 8×8 samples per pixel through the
operator, bpy) and Mitsuba against its own (``--mitsuba-ref-spp``, default 1024). Mitsuba sees
a perspective scene (the sample satellite, 2 km away) through the orthographic camera of the
same field at the target (the perspective's ray directions spread 0.13° there); its render
time is ``mi.render`` of the built scene (median of repeats after the first).

Targets (issue 11, figures in ``bench/results/e2e.md``): first / warm ≤ 1.5; files ≤ 15 % of a
warm render; warm operator total at equal S0 accuracy ≤ Mitsuba's 16-spp time (0.5× the goal).
"Equal accuracy": the cheapest leopol sampling whose S0 error is ≤ Mitsuba's at 16 spp.

Usage (from the checkout root; ``make dist``'s wheels are downloaded once into ``wheels/``)::

    .venv/bin/python bench/bench_e2e.py [--repeats 5] [--runners bpy,blender34]
        [--scenes sample,subpixel] [--quick]

``--quick`` (a smoke test on a loaded machine): at most 2 repeats, a 256-spp Mitsuba
reference. Writes ``bench/results/e2e.{md,json,png}`` (``--out`` to change the folder).
The same file is the worker run inside each Blender (``--worker``, internal).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENES = {"sample": ROOT / "sample_scenes" / "sample_satellite.blend",
          "subpixel": ROOT / "sample_scenes" / "subpixel_satellite.blend"}
RUNNERS = ("bpy", "blender34")
#: leopol samplings timed warm (label: operator options); the first is the one timed first
#: in a fresh process (the UI's defaults: 2×2 adaptive at the time of writing are not forced:
#: every option not given here is the scene's).
SAMPLINGS = {
    "uniform 2x2": {"samples": 2, "adaptive": False},
    "uniform 1x1": {"samples": 1, "adaptive": False},
    "uniform 4x4": {"samples": 4, "adaptive": False},
    "adaptive 2x2": {"samples": 2, "adaptive": True},
    "adaptive 3x3": {"samples": 3, "adaptive": True},
    "adaptive 4x4": {"samples": 4, "adaptive": True},
}
REFERENCE = ("reference 8x8", {"samples": 8, "adaptive": False})
MITSUBA_SPP = (4, 16, 64)
TARGET_FIRST_WARM = 1.5
TARGET_FILES_FRACTION = 0.15
TARGET_MITSUBA_RATIO, GOAL_MITSUBA_RATIO = 1.0, 0.5


# =========================================================================== the worker
def _summary_after(bpy, t_call: float, out_dir: Path) -> dict:
    """The newest render summary: the image property ``leopol_render`` the operator sets (its
    report fields), else the JSON report in ``out_dir``."""
    best = None
    for image in bpy.data.images:
        raw = image.get("leopol_render")
        if not raw:
            continue
        try:
            s = json.loads(raw)
        except (TypeError, ValueError):
            continue
        if best is None or s.get("time_unix", 0) > best.get("time_unix", 0):
            best = s
    if best is not None and best.get("time_unix", 0) >= t_call - 1.0:
        return best
    for path in sorted(out_dir.glob("*report*.json")):
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            pass
    return {}


def _export_scene(bpy, path: Path) -> None:
    """Triangles (world, m), per-triangle (n, k, σ, diffuse albedo) of their leopol material,
    the Sun direction and the camera: what Mitsuba needs (``.npz`` + ``.json``)."""
    import numpy as np

    scene = bpy.context.scene
    dg = bpy.context.evaluated_depsgraph_get()
    verts, tris, mats, names = [], [], [], []
    index: dict[str, int] = {}
    offset = 0
    for obj in scene.objects:
        if obj.type != 'MESH' or not obj.visible_get() or obj.hide_render:
            continue
        ev = obj.evaluated_get(dg)
        mesh = ev.to_mesh()
        mesh.calc_loop_triangles()
        mw = np.array(ev.matrix_world, dtype=float)
        co = np.array([v.co for v in mesh.vertices], dtype=float).reshape(-1, 3)
        verts.append(co @ mw[:3, :3].T + mw[:3, 3])
        lt = np.array([t.vertices[:] for t in mesh.loop_triangles], dtype=np.int64).reshape(-1, 3)
        tris.append(lt + offset)
        offset += len(co)
        for t in mesh.loop_triangles:
            slot = obj.material_slots[t.material_index] if obj.material_slots else None
            mat = slot.material if slot is not None else None
            key = mat.name if mat is not None else ""
            if key not in index:
                index[key] = len(names)
                s = mat.leopol if mat is not None and mat.leopol.enabled else None
                names.append({"name": key, "n": s.n if s else None, "k": s.k if s else None,
                              "sigma": s.sigma if s else None,
                              "diffuse_albedo": s.diffuse_albedo if s else None})
            mats.append(index[key])
        ev.to_mesh_clear()
    cam = scene.leopol.observer
    sun = scene.leopol.sun
    r = scene.render
    scale = r.resolution_percentage / 100.0
    info = {
        "materials": names,
        "to_sun": list(sun.matrix_world.to_3x3().col[2].normalized()),
        "camera": {"matrix_world": [list(row) for row in cam.matrix_world],
                   "type": cam.data.type, "ortho_scale": cam.data.ortho_scale,
                   "lens_mm": cam.data.lens, "sensor_width_mm": cam.data.sensor_width,
                   "resolution": [int(r.resolution_x * scale), int(r.resolution_y * scale)]},
        "use_diffuse": bool(getattr(scene.leopol, "use_diffuse", False)),
    }
    np.savez(path.with_suffix(".npz"), vertices=np.concatenate(verts),
             triangles=np.concatenate(tris), material_index=np.array(mats, np.int64))
    path.with_suffix(".json").write_text(json.dumps(info))


#: Functions the operator calls for its files, timed inside it by wrapping the module
#: attribute (the operator imports them when it runs); absent ones are not timed.
FILE_WRITERS = (("leopol_addon.io.previews", "write_previews", "previews"),
                ("leopol_addon.io.exr_numpy", "write_stokes_exr_any", "exr"),
                ("leopol_addon.io.render_report", "write_render_report", "report"))


def _instrument(package: str) -> dict[str, float]:
    """Wrap :data:`FILE_WRITERS` of the add-on ``package`` to add their wall seconds into the
    returned dict (reset it between renders)."""
    import functools
    import importlib

    spent: dict[str, float] = {}
    for module, name, label in FILE_WRITERS:
        try:
            mod = importlib.import_module(f"{package}.{module}")
            original = getattr(mod, name)
        except (ImportError, AttributeError):
            continue

        def wrapped(*a, _original=original, _label=label, **kw):
            t0 = time.perf_counter()
            try:
                return _original(*a, **kw)
            finally:
                spent[_label] = spent.get(_label, 0.0) + time.perf_counter() - t0

        setattr(mod, name, functools.wraps(original)(wrapped))
    return spent


def worker(args: argparse.Namespace) -> int:
    """Inside a fresh Blender process: enable the add-on, run the plan, write the results."""
    t_process = time.perf_counter()
    import bpy

    plan = json.loads(Path(args.plan).read_text())
    out = Path(args.out)
    if args.runner == "bpy":
        sys.path.insert(0, str(ROOT / "tools"))
        from leopol_bpy import load_addon

        load_addon()
        bpy.ops.wm.open_mainfile(filepath=str(args.blend))
    else:
        import addon_utils

        if addon_utils.enable("leopol", default_set=True) is None:
            raise SystemExit("bench_e2e worker: the leopol add-on did not enable")
    t_ready = time.perf_counter()
    op = bpy.ops.leopol.render_polarization
    known = set(op.get_rna_type().properties.keys())
    results = {"runner": args.runner, "blender": bpy.app.version_string,
               "python": platform.python_version(), "addon_ready_s": t_ready - t_process,
               "renders": [], "ignored_options": []}
    if plan.get("export"):
        _export_scene(bpy, out / "scene")
    spent = _instrument("leopol")
    for item in plan["renders"]:
        opts = {k: v for k, v in item["options"].items() if k in known}
        results["ignored_options"] += sorted(set(item["options"]) - set(opts))
        for i in range(item["repeats"]):
            folder = out / item["key"] / str(i)
            t_unix = time.time()
            spent.clear()
            t0 = time.perf_counter()
            status = op(output_dir=str(folder), **opts)
            wall = time.perf_counter() - t0
            results["renders"].append({
                "label": item["label"], "key": item["key"], "index": i, "wall_s": wall,
                "status": sorted(status), "summary": _summary_after(bpy, t_unix, folder),
                "exr": str(next(iter(sorted(folder.glob("*.exr"))), "")),
                "file_writers_s": dict(spent),
            })
            print(f"bench_e2e worker [{args.runner}] {item['label']} #{i}: {wall:.3f} s",
                  flush=True)
            if not item.get("keep_files") and i > 0:
                shutil.rmtree(folder, ignore_errors=True)
    Path(out / "results.json").write_text(json.dumps(results, indent=1))
    return 0


# =========================================================================== stages
def stage_seconds(summary: dict) -> dict[str, float]:
    """The operator's stages from its summary (the fields of its "time ... s: read scene,
    BVH build, ray casting, shading, files, image load" line). Missing fields are NaN."""
    t = summary.get("timings_s", {}) or {}
    nan = float("nan")

    def get(*keys: str) -> float:
        vals = [float(t[k]) for k in keys if k in t]
        return sum(vals) if vals else nan

    return {"read": get("adapt", "read"), "bvh": get("build"),
            "cast": get("cast_primary", "cast_shadow", "cast"),
            "shade": get("shade", "raygen", "output"), "files": get("write", "files"),
            "load": get("load"), "core": float(summary.get("render_seconds", nan)),
            "operator": float(summary.get("total_seconds", nan))}


# =========================================================================== the orchestrator
def _median(xs: list[float]) -> float:
    import numpy as np

    return float(np.median(xs)) if xs else float("nan")


def legacy_user_scripts(tmp: Path) -> Path:
    """Build the legacy zip and install it into a fresh BLENDER_USER_SCRIPTS (as the suite's
    tests/test_addon_blender_binary.py does)."""
    dist = tmp / "dist"
    run = subprocess.run([sys.executable, str(ROOT / "tools" / "build_dist.py"), "--dist",
                          str(dist)], capture_output=True, text=True, timeout=900)
    if run.returncode != 0:
        raise RuntimeError(f"build_dist failed:\n{run.stderr[-3000:]}")
    (legacy,) = sorted(dist.glob("leopol-*-legacy.zip"))
    scripts = tmp / "scripts"
    scripts.mkdir()
    expr = f"import bpy; bpy.ops.preferences.addon_install(filepath={str(legacy)!r})"
    subprocess.run(["blender", "-b", "--factory-startup", "--python-expr", expr],
                   env=dict(os.environ, BLENDER_USER_SCRIPTS=str(scripts)),
                   capture_output=True, text=True, timeout=300)
    if not (scripts / "addons" / "leopol" / "__init__.py").is_file():
        raise RuntimeError("the legacy zip did not install into Blender 3.4")
    return scripts


def blender_run(blend: Path, script: Path, args: list[str], scripts: Path
                ) -> tuple[list[str], dict[str, str]]:
    """The command and environment that run ``script`` with ``args`` in Debian's Blender
    binary on ``blend`` (background, factory settings, a failing script its exit code), with
    the add-on installed in ``scripts`` (:func:`legacy_user_scripts`)."""
    return (["blender", "-b", "--factory-startup", "--python-exit-code", "1", str(blend),
             "--python", str(script), "--", *args],
            dict(os.environ, BLENDER_USER_SCRIPTS=str(scripts)))


def run_worker(runner: str, blend: Path, plan: dict, out: Path,
               scripts: Path | None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps(plan))
    wargs = ["--worker", "--runner", runner, "--blend", str(blend), "--plan",
             str(out / "plan.json"), "--out", str(out)]
    if runner == "bpy":
        cmd = [sys.executable, str(Path(__file__).resolve())] + wargs
        env = dict(os.environ)
    else:
        cmd, env = blender_run(blend, Path(__file__).resolve(), wargs, scripts)
    t0 = time.perf_counter()
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=3600)
    wall = time.perf_counter() - t0
    (out / "stdout.txt").write_text(run.stdout + "\n--- stderr ---\n" + run.stderr)
    if run.returncode != 0 or not (out / "results.json").is_file():
        raise RuntimeError(f"{runner} worker failed on {blend.name} (exit {run.returncode}):\n"
                           f"{run.stdout[-2000:]}\n{run.stderr[-2000:]}")
    res = json.loads((out / "results.json").read_text())
    res["process_wall_s"] = wall
    res["info_lines"] = [ln for ln in run.stdout.splitlines() if "leopol: time" in ln]
    return res


def read_s0(exr: str):
    """(S (H, W, 4), hit mask) of a leopol EXR (public reader)."""
    import numpy as np

    from leopol_addon.io.exr import read_stokes_exr

    ch, _ = read_stokes_exr(exr)
    S = np.stack([ch[f"Stokes.S{i}"] for i in range(4)], axis=-1).astype(float)
    return S, np.asarray(ch["Mask.V"]) > 0


def _reference(S, hit):
    import numpy as np

    from bench.bench_speed_accuracy import Reference

    return Reference(S, hit, np.zeros(hit.shape, bool), np.full(hit.shape, np.nan))


def mitsuba_rows(scene_dir: Path, repeats: int, ref_spp: int) -> tuple[list[dict], dict]:
    """Mitsuba at MITSUBA_SPP (and its reference) on the exported scene; rows with
    time_s and s0 error."""
    import numpy as np

    from bench.bench_speed_accuracy import errors
    from bench.mitsuba_ref import Material, OrthoView, pick_variant, render_mitsuba

    geo = np.load(scene_dir / "scene.npz")
    info = json.loads((scene_dir / "scene.json").read_text())
    mats = [Material(float(m["n"] if m["n"] is not None else 1.015),
                     float(m["k"] if m["k"] is not None else 6.627),
                     float(m["sigma"] if m["sigma"] is not None else 0.2))
            for m in info["materials"]]
    cam = info["camera"]
    mw = np.array(cam["matrix_world"], float)
    u, _, vt = np.linalg.svd(mw[:3, :3])  # Blender's float32 matrix, made orthonormal
    rot = u @ vt
    pos = mw[:3, 3]
    w, h = cam["resolution"]
    if cam["type"] == "ORTHO":
        width_m = float(cam["ortho_scale"])
    else:  # the orthographic view of the same field at the target's centre
        v = geo["vertices"]
        centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
        dist = float((centre - pos) @ -rot[:, 2])
        width_m = dist * float(cam["sensor_width_mm"]) / float(cam["lens_mm"])
    height_m = width_m * h / w if w >= h else width_m
    if w < h:
        width_m = height_m * w / h
    view = OrthoView(pos, rot, width_m, height_m, w, h)
    variant = pick_variant()
    kw = dict(jitter=True, variant=variant)
    args = (geo["vertices"], geo["triangles"], geo["material_index"], mats, view,
            np.array(info["to_sun"], float))
    ref = render_mitsuba(*args, spp=ref_spp, seed=1, **kw)
    reference = _reference(ref.stokes, ref.hit)
    rows = []
    for spp in MITSUBA_SPP:
        img = render_mitsuba(*args, spp=spp, seed=7, repeats=repeats + 1, **kw)
        e = errors(img.stokes, img.hit, reference)
        rows.append({"spp": spp, "time_s": img.render_seconds, "build_s": img.build_seconds,
                     "s0_rms_rel": e["s0_rms_rel"]})
        print(f"    mitsuba {spp:3d} spp: {img.render_seconds * 1e3:7.1f} ms  "
              f"S0 {e['s0_rms_rel']:.4f}", flush=True)
    meta = {"variant": variant, "ref_spp": ref_spp, "triangles": int(len(geo["triangles"])),
            "view": "orthographic" if cam["type"] == "ORTHO" else
            "orthographic of the perspective's field at the target",
            "use_diffuse": info["use_diffuse"],
            "diffuse_albedos": sorted({m["diffuse_albedo"] or 0.0 for m in info["materials"]})}
    return rows, meta


def summarise(res: dict, order: list[str]) -> dict:
    """Per sampling: first wall, warm median wall and stages; first/warm of the first one."""
    out: dict = {"addon_ready_s": res["addon_ready_s"], "blender": res["blender"],
                 "samplings": {}}
    for label in order:
        rs = [r for r in res["renders"] if r["label"] == label]
        if not rs:
            continue
        warm = rs[1:] if len(rs) > 1 else rs
        stages = [stage_seconds(r["summary"]) for r in warm]
        out["samplings"][label] = {
            "first_wall_s": rs[0]["wall_s"], "first_stages": stage_seconds(rs[0]["summary"]),
            "warm_wall_s": _median([r["wall_s"] for r in warm]),
            "warm_walls_s": [r["wall_s"] for r in warm],
            "warm_stages": {k: _median([s[k] for s in stages]) for k in stages[0]},
            "warm_file_writers": {k: _median([r["file_writers_s"].get(k, float("nan"))
                                              for r in warm])
                                  for k in sorted({k for r in warm
                                                   for k in r.get("file_writers_s", {})})},
            "backend": rs[0]["summary"].get("backend"), "exr": rs[0]["exr"],
            "fidelity": rs[0]["summary"].get("fidelity"),
            "rays": rs[0]["summary"].get("rays_total"),
        }
    return out


def previews_cost(exr: str, repeats: int) -> dict:
    """Wall and CPU seconds (all threads) of write_previews and of the EXR writer on one
    rendered image, in this interpreter: how the operator's 'files' stage divides."""
    import numpy as np

    from leopol_addon.imaging.image import StokesImage
    from leopol_addon.io.previews import write_previews

    S, hit = read_s0(exr)
    img = StokesImage(S.astype(np.float32), hit.astype(np.float32),
                      np.zeros(hit.shape, np.int32), np.zeros(hit.shape, np.int32))
    jobs = {"previews": lambda d: write_previews(img, d, "p")}
    try:  # the EXR writer the operator uses (its module may move: then it is not timed)
        from leopol_addon.io.exr_numpy import write_stokes_exr_any

        jobs["exr"] = lambda d: write_stokes_exr_any(img, Path(d) / "p.exr")
    except ImportError:
        pass
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, job in jobs.items():
            wall, cpu = [], []
            for _ in range(repeats + 1):
                t0, c0 = time.perf_counter(), time.process_time()
                job(tmp)
                wall.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            out[f"{name}_s"], out[f"{name}_cpu_s"] = _median(wall[1:]), _median(cpu[1:])
    return out


def orchestrate(args: argparse.Namespace) -> int:
    from bench.bench_speed_accuracy import errors

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    repeats = min(2, args.repeats) if args.quick else args.repeats
    if args.samplings:
        chosen = [x.strip() for x in args.samplings.split(",")]
        unknown = set(chosen) - set(SAMPLINGS)
        if unknown:
            raise SystemExit(f"bench_e2e: unknown samplings {sorted(unknown)} "
                             f"(choose from {list(SAMPLINGS)})")
        for label in list(SAMPLINGS):
            if label not in chosen:
                del SAMPLINGS[label]
    ref_label, ref_opts = REFERENCE
    ref_spp = 256 if args.quick else args.mitsuba_ref_spp
    order = list(SAMPLINGS)
    runners = [r for r in args.runners.split(",") if r]
    scenes = [s for s in args.scenes.split(",") if s]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    report: dict = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, "
                               f"Python {platform.python_version()}, load average {load:.1f} "
                               "at the start" + (" (--quick)" if args.quick else ""),
                    "repeats": repeats, "reference": ref_label, "scenes": {}}
    with tempfile.TemporaryDirectory(prefix="leopol_e2e_") as tmp_s:
        tmp = Path(tmp_s)
        scripts = legacy_user_scripts(tmp) if "blender34" in runners else None
        for scene in scenes:
            blend = SCENES[scene]
            print(f"[{scene}] {blend.name}", flush=True)
            entry: dict = {"runners": {}}
            for runner in runners:
                plan = {"export": runner == runners[0], "renders": [
                    {"label": label, "key": f"s{i}", "options": opts, "repeats": repeats + 1}
                    for i, (label, opts) in enumerate(SAMPLINGS.items())]}
                if runner == runners[0]:
                    plan["renders"].append({"label": ref_label, "key": "ref",
                                            "options": ref_opts, "repeats": 1})
                print(f"  {runner}: {len(plan['renders'])} samplings x {repeats + 1} renders "
                      "in one fresh process ...", flush=True)
                res = run_worker(runner, blend, plan, tmp / scene / runner, scripts)
                entry["runners"][runner] = summarise(res, order + [ref_label])
                entry["runners"][runner]["info_lines"] = res["info_lines"][:2]
                entry["runners"][runner]["ignored_options"] = sorted(
                    set(res["ignored_options"]))
                for label in order:
                    s = entry["runners"][runner]["samplings"][label]
                    print(f"    {label:13s} first {s['first_wall_s']:.3f} s, warm "
                          f"{s['warm_wall_s']:.3f} s (files {s['warm_stages']['files']:.3f}, "
                          f"caster {s['backend']})", flush=True)
            # accuracy: every leopol image against the bpy reference render
            first = entry["runners"][runners[0]]["samplings"]
            S_ref, hit_ref = read_s0(first[ref_label]["exr"])
            reference = _reference(S_ref, hit_ref)
            for runner in runners:
                for label in order:
                    s = entry["runners"][runner]["samplings"][label]
                    S, hit = read_s0(s["exr"])
                    s["s0_rms_rel"] = errors(S, hit, reference)["s0_rms_rel"]
            entry["previews"] = previews_cost(first[order[0]]["exr"], repeats)
            if not args.skip_mitsuba:
                print("  mitsuba ...", flush=True)
                rows, meta = mitsuba_rows(tmp / scene / runners[0], repeats, ref_spp)
                entry["mitsuba"] = {"rows": rows, **meta}
            report["scenes"][scene] = entry
    report["targets"] = targets(report)
    (out / "e2e.json").write_text(json.dumps(report, indent=1, default=float))
    text = write_md(report, out / "e2e.md")
    print(text)
    try:
        plot(report, out / "e2e.png")
    except ImportError:
        pass
    return 0


def targets(report: dict) -> dict:
    """The issue's three ratios per scene and runner (measured in this run)."""
    out: dict = {}
    for scene, entry in report["scenes"].items():
        m16 = next((r for r in entry.get("mitsuba", {}).get("rows", []) if r["spp"] == 16),
                   None)
        for runner, r in entry["runners"].items():
            first_label = next(iter(SAMPLINGS))
            s = r["samplings"][first_label]
            row = {"first_over_warm": s["first_wall_s"] / s["warm_wall_s"],
                   "files_fraction": s["warm_stages"]["files"] / s["warm_wall_s"],
                   "first_label": first_label}
            if m16 is not None:
                ok = [(lab, v) for lab, v in r["samplings"].items() if lab in SAMPLINGS
                      and v.get("s0_rms_rel", 1e9) <= m16["s0_rms_rel"]]
                if ok:
                    lab, v = min(ok, key=lambda kv: kv[1]["warm_wall_s"])
                    t_at = mitsuba_time_at(entry["mitsuba"]["rows"], v["s0_rms_rel"])
                    row.update(equal_label=lab, equal_warm_s=v["warm_wall_s"],
                               equal_s0=v["s0_rms_rel"],
                               over_mitsuba16=v["warm_wall_s"] / m16["time_s"],
                               mitsuba_at_equal_s=t_at,
                               over_mitsuba_at_equal=v["warm_wall_s"] / t_at)
                else:
                    row.update(equal_label=None, over_mitsuba16=float("nan"))
                row["mitsuba16_s"] = m16["time_s"]
                row["mitsuba16_s0"] = m16["s0_rms_rel"]
            out[f"{scene}/{runner}"] = row
    return out


def mitsuba_time_at(rows: list[dict], s0_error: float) -> float:
    """Mitsuba's render time at S0 error ``s0_error``: log–log interpolation along its spp
    rows (extended along the nearest segment beyond them), as bench_speed_accuracy does."""
    import numpy as np

    rs = sorted(rows, key=lambda r: r["s0_rms_rel"])
    e = np.log([r["s0_rms_rel"] for r in rs])
    t = np.log([r["time_s"] for r in rs])
    x = np.log(s0_error)
    i = 0 if x < e[0] else (len(e) - 2 if x > e[-1] else
                            int(np.clip(np.searchsorted(e, x) - 1, 0, len(e) - 2)))
    slope = (t[i + 1] - t[i]) / (e[i + 1] - e[i])
    return float(np.exp(t[i] + slope * (x - e[i])))


def _ok(value: float, limit: float) -> str:
    if value != value:  # NaN
        return "n/a"
    return "met" if value <= limit else "NOT met"


def write_md(report: dict, path: Path) -> str:
    lines = ["# End-to-end render operator timings (bench/bench_e2e.py)", "",
             f"Machine: {report['machine']}. Medians of {report['repeats']} warm renders after "
             "the first, in one fresh process per runner and scene; all ratios from this one "
             f"run. S0 error: RMS over hit pixels / mean S0 against leopol's "
             f"{report['reference']} image (Mitsuba: against its own high-spp image).", "",
             "Stage columns are the operator's own timing line (read scene, BVH build, ray "
             "casting, shading, files, image load; the renderer's threads overlap, so they need "
             "not add up to the total); 'wall' is the bench's clock around the operator call.",
             ""]
    for scene, entry in report["scenes"].items():
        lines += [f"## {scene}", ""]
        for runner, r in entry["runners"].items():
            if r.get("ignored_options"):
                lines += [f"**Warning**: the {runner} operator has no option(s) "
                          f"{r['ignored_options']}: those samplings used the scene's settings.",
                          ""]
        m = entry.get("mitsuba")
        lines += ["| runner | sampling | caster | first wall (s) | warm wall (s) | read | BVH | "
                  "cast | shade | files | load | S0 RMS rel |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for runner, r in entry["runners"].items():
            for label, s in r["samplings"].items():
                st = s["warm_stages"]
                lines.append(
                    f"| {runner} ({r['blender']}) | {label} | {s['backend']} | "
                    f"{s['first_wall_s']:.3f} | {s['warm_wall_s']:.3f} | {st['read']:.3f} | "
                    f"{st['bvh']:.3f} | {st['cast']:.3f} | {st['shade']:.3f} | "
                    f"{st['files']:.3f} | {st['load']:.3f} | "
                    f"{s.get('s0_rms_rel', float('nan')):.4f} |")
        lines.append("")
        for runner, r in entry["runners"].items():
            first = r["samplings"][next(iter(SAMPLINGS))]["first_stages"]
            lines.append(f"- {runner}: add-on ready {r['addon_ready_s']:.2f} s after the process "
                         f"started; its first render ({next(iter(SAMPLINGS))}) by stage: "
                         + ", ".join(f"{k} {first[k]:.3f}" for k in
                                     ("read", "bvh", "cast", "shade", "files", "load"))
                         + " s")
        for runner, r in entry["runners"].items():
            fw = r["samplings"][next(iter(SAMPLINGS))].get("warm_file_writers", {})
            if fw:
                lines.append(f"- {runner}: inside the operator's 'files' ("
                             f"{next(iter(SAMPLINGS))}, warm): " + ", ".join(
                                 f"{k} {v * 1e3:.0f} ms" for k, v in fw.items())
                             + " (EXR: every EXR written, the Blender 3.4 companion included)")
        pc = entry["previews"]
        lines += ["", "Inside 'files', on this image in the bench's Python: four previews "
                      f"{pc['previews_s'] * 1e3:.0f} ms wall ({pc['previews_cpu_s'] * 1e3:.0f} ms "
                      "CPU)" + (f", the EXR {pc['exr_s'] * 1e3:.0f} ms wall "
                                f"({pc['exr_cpu_s'] * 1e3:.0f} ms CPU)" if "exr_s" in pc else "")
                  + ".", ""]
        if m:
            lines += [f"Mitsuba 3 ({m['variant']}, {m['triangles']} triangles, {m['view']}; "
                      f"reference {m['ref_spp']} spp; leopol's diffuse term "
                      f"{'on: Mitsuba lacks it' if m['use_diffuse'] else 'off, as in Mitsuba'}):",
                      "",
                      "| spp | render (ms) | scene build (ms) | S0 RMS rel |", "|---|---|---|---|"]
            for row in m["rows"]:
                lines.append(f"| {row['spp']} | {row['time_s'] * 1e3:.1f} | "
                             f"{row['build_s'] * 1e3:.0f} | {row['s0_rms_rel']:.4f} |")
            lines.append("")
    lines += ["## Targets", "",
              "| scene / runner | first / warm (≤ 1.5) | files / warm (≤ 15 %) | equal-accuracy "
              "sampling | leopol warm (s) | Mitsuba 16 spp (s) | ratio (≤ 1, goal 0.5) | "
              "Mitsuba at leopol's S0 error (s) | ratio to that |",
              "|---|---|---|---|---|---|---|---|---|"]
    for key, t in report["targets"].items():
        ratio = t.get("over_mitsuba16", float("nan"))
        lines.append(
            f"| {key} | {t['first_over_warm']:.2f} ({_ok(t['first_over_warm'], 1.5)}) | "
            f"{100 * t['files_fraction']:.0f} % ({_ok(t['files_fraction'], 0.15)}) | "
            f"{t.get('equal_label') or 'none reached Mitsuba 16 spp'} | "
            f"{t.get('equal_warm_s', float('nan')):.3f} | "
            f"{t.get('mitsuba16_s', float('nan')):.3f} | {ratio:.2f} ({_ok(ratio, 1.0)}) | "
            f"{t.get('mitsuba_at_equal_s', float('nan')):.3f} | "
            f"{t.get('over_mitsuba_at_equal', float('nan')):.2f} |")
    lines += ["", f"first / warm and files / warm are for '{next(iter(SAMPLINGS))}' (the first "
              "render of the process). Equal accuracy: the cheapest leopol sampling (warm) whose "
              "S0 error is at most Mitsuba's at 16 spp; the last two columns compare it with "
              "Mitsuba's time interpolated (log–log over 4/16/64 spp) to leopol's own error.",
              "", "![e2e](e2e.png)", ""]
    text = "\n".join(lines)
    path.write_text(text, encoding="utf-8")
    return text


def plot(report: dict, path: Path) -> None:
    """Stacked warm stages per runner and sampling (linear seconds), the warm wall time, the
    first render (▼, its value written where it leaves the chart) and Mitsuba's 16-spp time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = ("read", "bvh", "cast", "shade", "files", "load")
    scenes = list(report["scenes"])
    fig, axes = plt.subplots(1, len(scenes), figsize=(6.5 * len(scenes), 5.2), squeeze=False)
    for ax, scene in zip(axes[0], scenes, strict=True):
        entry = report["scenes"][scene]
        m16 = [r["time_s"] for r in entry.get("mitsuba", {}).get("rows", []) if r["spp"] == 16]
        cells = [(runner, label, s) for runner, r in entry["runners"].items()
                 for label, s in r["samplings"].items() if label in SAMPLINGS]
        sums = [sum(v for v in s["warm_stages"].values() if v == v) - s["warm_stages"]["core"]
                - s["warm_stages"]["operator"] for _, _, s in cells]
        top = 1.15 * max([s["warm_wall_s"] for _, _, s in cells] + m16 + sums)
        labels = []
        for x, (runner, label, s) in enumerate(cells):
            bottom = 0.0
            for i, st in enumerate(stages):
                v = s["warm_stages"][st]
                v = 0.0 if v != v else v
                ax.bar(x, v, bottom=bottom, color=f"C{i}", label=st if x == 0 else None)
                bottom += v
            ax.plot([x], [s["warm_wall_s"]], "k_", ms=18, label="warm wall" if x == 0 else None)
            first = s["first_wall_s"]
            ax.plot([x], [min(first, 0.97 * top)], "rv",
                    label="first render" if x == 0 else None)
            if first > 0.97 * top:
                ax.annotate(f"{first:.1f} s", (x, 0.97 * top), textcoords="offset points",
                            xytext=(6, -3), fontsize=7, color="r")
            labels.append(f"{runner}\n{label}")
        for t in m16:
            ax.axhline(t, color="k", ls="--", lw=1, label="Mitsuba 16 spp render")
        ax.set_ylim(0, top)
        ax.set_xticks(range(len(labels)), labels, fontsize=7, rotation=60)
        ax.set_ylabel("seconds (operator stages, warm medians)")
        ax.set_title(f"{scene} (512², stages may overlap in time)")
    axes[0][0].legend(fontsize=7, ncol=9, loc="upper left", bbox_to_anchor=(0.0, -0.32))
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="warm renders per sampling")
    ap.add_argument("--runners", default=",".join(RUNNERS))
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--mitsuba-ref-spp", type=int, default=1024)
    ap.add_argument("--skip-mitsuba", action="store_true")
    ap.add_argument("--samplings", default="",
                    help="comma-separated subset of the leopol samplings (default: all)")
    ap.add_argument("--quick", action="store_true", help="smoke test (see the docstring)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results"))
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--runner", default="bpy", help=argparse.SUPPRESS)
    ap.add_argument("--blend", default="", help=argparse.SUPPRESS)
    ap.add_argument("--plan", default="", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker(args)
    sys.path.insert(0, str(ROOT))
    return orchestrate(args)


if __name__ == "__main__":
    code = main()
    if code:
        raise SystemExit(code)

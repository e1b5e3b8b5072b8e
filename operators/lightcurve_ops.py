"""``leopol.render_light_curve``: the pass as a polarimetric light curve (CSV + plot PNG).

For every epoch of the pass (leopol > Orbit > Pass; the visible part only on request) the
satellite's meshes — taken in its **body frame** (the model's axes mapped by nadir/wing axis,
scene units × the unit scale = metres) — are rendered by the core
(:func:`~..leopol_addon.imaging.lightcurve.light_curve`) for a distant Sun along k_s and a
distant observer along k_v with per-face pBRDF evaluation and shadow rays: by default
(``lc_method`` FACES) each face's exact Stokes vector times its exact projected area times its
visible-and-lit fraction (sampled with rays at ``lc_pixels_across`` samples across the
satellite), or (GRID) an orthographic integration image of ``lc_pixels_across`` pixels across
the satellite summed times the pixel area — radiant intensity per unit solar irradiance,
m² sr⁻¹ — scaled by the Earth-shadow sunlit
fraction. The camera basis (image up toward the site's zenith) is the one
``leopol.place_from_orbit`` gives the scene camera, so AoP agrees with renders of the posed
scene. Sun-pointing wings turn per epoch about their hinge (as ``keyframe_pass`` poses them);
in the BLENDER attitude mode the scene is evaluated on each epoch's frame (``frame_start + i``,
as ``keyframe_pass`` lays the pass out), so the satellite's own animation is followed.

Files in the output folder: ``<stem>.csv`` (frame, time_utc, seconds, az/el/range, phase,
Sun elevation, visible, then the integrated Stokes columns of :mod:`..leopol_addon.io.lightcurve`),
``<stem>.json``, ``<stem>.png`` and, with "Frame EXRs", ``<stem>_frames/<stem>_NNNNN.exr``
(each epoch's integration-grid Stokes image). The scene is not changed (except that the PNG
is loaded as an image); the total number of rays is reported.
"""

from __future__ import annotations

import hashlib
import json

import bpy
import numpy as np
from bpy.props import StringProperty

from ..leopol_addon.validate import integer_in
from . import common, orbit_ops, properties, scene_adapter
from .orbit_ops import settings


def body_frame_geometry(scene: bpy.types.Scene, inputs: orbit_ops.Inputs):
    """(ArticulatedGeometry in the body frame, metres; the adapter's defaulted-slot list) of
    the satellite's meshes at the current frame; wings of ``inputs`` become hinges."""
    from ..leopol_addon.imaging.lightcurve import ArticulatedGeometry, Hinge
    from ..leopol_addon.imaging.scene import SceneGeometry

    depsgraph = bpy.context.evaluated_depsgraph_get()
    adapted = scene_adapter.adapt_objects(depsgraph, inputs.meshes, scene.leopol.wavelength_nm)
    g = adapted.geometry
    mw = np.array(inputs.sat.matrix_world, dtype=float)
    to_body = inputs.c @ orbit_ops.rotation_of(mw).T
    unit = scene.unit_settings.scale_length or 1.0
    v = ((g.vertices - mw[:3, 3]) @ to_body.T) * unit
    base = SceneGeometry(v, g.triangles, g.material_index, g.materials, g.face_index,
                         g.object_index, g.object_names)
    hinges = []
    for w in inputs.wings:
        if w.obj.name not in g.object_names:
            continue  # a wing without mesh: nothing to turn
        oi = g.object_names.index(w.obj.name)
        verts = np.unique(g.triangles[g.object_index == oi])
        pivot = to_body @ (np.array(w.obj.matrix_world.translation) - mw[:3, 3]) * unit
        hinges.append(Hinge(w.obj.name, verts, pivot, [0.0, 1.0, 0.0]))
    return ArticulatedGeometry(base, tuple(hinges)), list(adapted.defaulted)


def spectral_materials(scene: bpy.types.Scene, names: list) -> list:
    """The library Material (n, k(λ)) of each adapted material (Blender material names; None:
    the default optics): its preset, or constant n, k for CUSTOM."""
    from ..leopol_addon.optics.materials import Material, get_material

    out = []
    for name in names:
        mat = None if name is None else bpy.data.materials.get(name)
        if mat is None or not mat.leopol.enabled:
            out.append(get_material(properties.DEFAULT_PRESET))
        elif mat.leopol.preset == properties.CUSTOM:
            out.append(Material.from_nk(mat.name, mat.leopol.n, mat.leopol.k))
        else:
            out.append(get_material(mat.leopol.preset))
    return out


def light_keywords(scene: bpy.types.Scene, geo, options) -> dict:
    """light_curve keywords for the band, earthshine and magnitudes of a pass."""
    from ..leopol_addon.imaging.sources import earth_geometry

    kw: dict = {"range_km": np.asarray(geo.range_km, float),
                "elevation_deg": (np.asarray(geo.el_deg, float) if scene.leopol.extinction
                                  else None)}
    if options.earthshine != "off":
        eg = earth_geometry(geo)
        kw.update(nadir=eg.nadir, distance_km=eg.distance_km)
    return kw


def render(context: bpy.types.Context, output_dir: str = "", start: str = "", end: str = "",
           step_s: float = 0.0, stem: str = "lightcurve"):
    """Validate, compute and write the light curve; returns (LightCurve, PassGeometry, paths,
    warnings). Runs :func:`render_job` straight through."""
    return common.JobRunner("lightcurve", lambda r: render_job(
        context, r, output_dir, start, end, step_s, stem)).run_all()


def render_job(context: bpy.types.Context, runner: common.JobRunner, output_dir: str = "",
               start: str = "", end: str = "", step_s: float = 0.0, stem: str = "lightcurve"):
    """The light curve as a job generator (:class:`.common.JobRunner`): validation here, each
    piece of :data:`CHECKPOINT_EPOCHS` epochs a bpy-free :class:`.common.Background` step
    (the BLENDER attitude mode: one epoch per step on the main thread, the scene evaluated on
    its frame), all files in one transaction (a cancel aborts it); returns what
    :func:`render` does."""
    from ..leopol_addon.io.transaction import OutputTransaction, check_name, check_output_dir
    from ..leopol_addon.orbit.placement import scene_placement

    scene = context.scene
    s = settings(scene)
    stem = check_name((stem or "lightcurve").strip(), "stem")
    out = check_output_dir(common.output_path(scene, output_dir), "output folder")
    inputs = orbit_ops.gather(scene, need_sun=False, need_camera=False)
    times = orbit_ops.pass_times(scene, start, end, step_s)
    geo, frames = orbit_ops.pass_geometry_for_frames(inputs, times, s.visible_only,
                                                     scene.frame_start)
    pl = scene_placement(geo, inputs.c, s.world_frame.lower())
    art, defaulted = body_frame_geometry(scene, inputs)  # (the current frame's, for the key)
    options = _options(scene, s)
    light_kw = light_keywords(scene, geo, options)  # band, earthshine, magnitudes
    # One output transaction for the CSV, JSON, PNG and frame EXRs: all appear together when
    # the pass is done; an error leaves nothing, SIGINT or SIGKILL nothing visible
    # (io.transaction). A rerun of the same job (same inputs: resume key) resumes from the
    # last checkpoint (every CHECKPOINT_EPOCHS epochs); any other run cleans it up.
    key = _resume_key(scene, s, geo, frames, pl, art, options, stem)
    with OutputTransaction(out, param="output folder", kind="lightcurve",
                           resume_key=key) as tx:
        paths, lc, warnings = yield from _compute_and_write(
            runner, tx, scene, s, inputs, geo, frames, pl, stem, art, defaulted, options,
            light_kw)
    paths = {k: tx.final(v) for k, v in paths.items()}
    return lc, geo, paths, warnings


#: Epochs between two checkpoints of a light curve (the most a resumed run recomputes).
CHECKPOINT_EPOCHS = 16
_FIELDS = ("S", "dop", "aop_deg", "sunlit_fraction", "projected_area_m2", "lit_area_m2",
           "pixel_size_m", "rays")
#: The LightCurve's optional per-epoch fields (earthshine, range and elevation for the
#: magnitudes), checkpointed where present.
_OPTIONAL = ("S_earth", "earth_error", "earth_skipped", "range_km", "elevation_deg")


def _options(scene: bpy.types.Scene, s):
    from ..leopol_addon.imaging.lightcurve import LightCurveOptions

    ls = scene.leopol
    return LightCurveOptions(method=s.lc_method.lower(), pixels_across=s.lc_pixels_across,
                             samples=s.lc_samples, shadows=s.lc_shadows, pbrdf=ls.options(),
                             band=ls.band_choice(), wavelengths=ls.spectral_wavelengths or None,
                             earthshine=ls.earthshine.lower(),
                             earthshine_albedo=ls.earth_albedo,
                             extinction=ls.extinction_k or None)


def _resume_key(scene, s, geo, frames, pl, art, options, stem: str) -> str:
    """A fingerprint of everything the light curve's files depend on: the per-epoch
    directions, camera rotations, sunlit fractions and wing angles (the pass, the site, the
    attitude), the body-frame geometry and its optics, the options, the stem."""
    from ..leopol_addon import __version__

    h = hashlib.sha256()
    h.update(json.dumps({
        "version": __version__, "stem": stem, "exr": bool(s.lc_write_exr),
        "options": repr(options), "wavelength_nm": float(scene.leopol.wavelength_nm),
        "times": list(geo.time), "frames": [int(f) for f in frames], "mode": s.attitude_mode,
        "materials": [repr(m) for m in art.base.materials],
        "hinges": [(hg.name, np.asarray(hg.pivot).tolist()) for hg in art.hinges],
        "blend": bpy.data.filepath}, sort_keys=True, default=repr).encode())
    for arr in (pl.k_s, pl.k_v, pl.camera_rotation_body, geo.sunlit_fraction,
                pl.wing_angle_rad, art.base.vertices, art.base.triangles,
                art.base.material_index):
        if arr is not None:
            h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def _resumed_parts(tx, n: int, frame_path, sunlit) -> list:
    """The completed epochs of an adopted checkpoint as one LightCurve piece ([] if there is
    none or it does not validate: then the staging folder is emptied, a clean start)."""
    from ..leopol_addon.imaging.lightcurve import LightCurve

    loaded = tx.load_checkpoint()
    if loaded is None:
        if tx.resumed:
            tx.reset()
        return []
    arrays, info = loaded
    try:
        done = len(arrays["S"])
        ok = 0 < done <= n and arrays["S"].shape == (done, 4) and all(
            np.shape(arrays[f]) == (done,) for f in _FIELDS[1:])
        if ok and frame_path is not None:  # every lit epoch's frame EXR is there
            ok = all(frame_path(i).is_file() for i in range(done) if sunlit[i] > 0)
        ok = ok and all(len(arrays[f]) == done for f in _OPTIONAL if f in arrays)
    except KeyError:
        ok = False
    if not ok:
        tx.reset()
        return []
    return [LightCurve(*(np.asarray(arrays[f]) for f in _FIELDS), info=info,
                       **{f: np.asarray(arrays[f]) for f in _OPTIONAL if f in arrays})]


def _checkpoint(tx, parts: list) -> None:
    from ..leopol_addon.imaging.lightcurve import LightCurve

    lc = LightCurve.concatenate(parts)
    tx.save_checkpoint({**{f: getattr(lc, f) for f in _FIELDS},
                        **{f: getattr(lc, f) for f in _OPTIONAL
                           if getattr(lc, f) is not None}}, lc.info)


def _compute_and_write(runner, tx, scene, s, inputs, geo, frames, pl, stem: str, art,
                       defaulted, options, light_kw: dict):
    """The epochs (frame EXRs into the staging folder as they come, a checkpoint every
    :data:`CHECKPOINT_EPOCHS`), then the CSV/JSON/PNG; returns (staged paths, LightCurve,
    warnings)."""
    from ..leopol_addon.imaging.lightcurve import LightCurve, light_curve
    from ..leopol_addon.io.exr_numpy import exr_writer, write_stokes_exr_any
    from ..leopol_addon.io.lightcurve import write_light_curve

    n = len(geo)
    frame_path = None
    if s.lc_write_exr:
        def frame_path(i: int):
            return tx.staging / f"{stem}_frames" / f"{stem}_{int(frames[i]):05d}.exr"

    parts = _resumed_parts(tx, n, frame_path, geo.sunlit_fraction)
    done = sum(len(p) for p in parts)
    on_image = None
    frames_dir = None
    if s.lc_write_exr:
        frames_dir = tx.folder(f"{stem}_frames", "stem")

        def on_image(i: int, image) -> None:
            image.metadata.update(time_utc=geo.time[i], frame=int(frames[i]),
                                  satellite=geo.satellite, site=inputs.site.name,
                                  wavelength_nm=scene.leopol.wavelength_nm,
                                  k_s_body=pl.k_s[i].tolist(), k_v_body=pl.k_v[i].tolist(),
                                  exr_writer=exr_writer())
            # the writer io chose: OpenEXR, else the numpy one (Debian's Blender 3.4)
            write_stokes_exr_any(image, frame_path(i))

    warnings: list[str] = []
    yield common.Total(n + 1)

    def note(i: int, _total: int, text: str) -> None:  # i: epochs done (1-based)
        runner.advance_to(i, f"{geo.time[i - 1]} {text}")  # raises JobCancelled on Esc

    if done:
        yield common.Done(done, f"resumed {done} of {n} epochs from the checkpoint of an "
                          "interrupted run")
    if inputs.mode == "blender":
        current = (scene.frame_current, scene.frame_subframe)
        try:
            for i in range(done, n):
                scene.frame_set(int(frames[i]))
                art, defaulted = body_frame_geometry(scene, inputs)
                if options.band is not None:
                    light_kw["spectral_materials"] = spectral_materials(
                        scene, [o.name for o in art.base.materials])
                parts.append(light_curve(
                    art, pl.k_s[i:i + 1], pl.k_v[i:i + 1],
                    sunlit_fraction=geo.sunlit_fraction[i:i + 1], options=options,
                    **{k: (v if k == "spectral_materials" else v[i:i + 1])
                       for k, v in light_kw.items() if v is not None},
                    camera_rotations=pl.camera_rotation_body[i:i + 1], first_epoch=i,
                    on_image=None if on_image is None else
                    (lambda _j, im, i=i: on_image(i, im))))
                if (i + 1) % CHECKPOINT_EPOCHS == 0 and i + 1 < n:
                    _checkpoint(tx, parts)
                yield f"{geo.time[i]} S0 {parts[-1].S[0, 0]:.4g} m2/sr"
        finally:
            scene.frame_set(current[0], subframe=current[1])
    else:
        if options.band is not None:
            light_kw["spectral_materials"] = spectral_materials(
                scene, [o.name for o in art.base.materials])
        angles = None
        if art.hinges and pl.wing_angle_rad is not None:
            angles = np.stack([pl.wing_angle_rad - w.theta for w in inputs.wings
                               if w.obj.name in [h.name for h in art.hinges]], axis=1)
        for a in range(done, n, CHECKPOINT_EPOCHS):  # pieces: the same epochs' results
            b = min(a + CHECKPOINT_EPOCHS, n)      # (seeds per epoch: first_epoch)
            parts.append((yield common.Background(
                light_curve,
                art, pl.k_s[a:b], pl.k_v[a:b], sunlit_fraction=geo.sunlit_fraction[a:b],
                hinge_angles=None if angles is None else angles[a:b], options=options,
                progress=lambda i, _n, text, a=a: note(a + i, n, text),
                on_image=None if on_image is None else
                (lambda j, im, a=a: on_image(a + j, im)),
                camera_rotations=pl.camera_rotation_body[a:b], first_epoch=a,
                **{k: (v if k == "spectral_materials" else v[a:b])
                   for k, v in light_kw.items() if v is not None})))
            if b < n:
                _checkpoint(tx, parts)
            yield common.Done(0, runner.message)  # the UI's turn (epochs counted by note)
    lc = LightCurve.concatenate(parts)
    lc.info["backend"] = next((p.info.get("backend") for p in parts
                               if p.info.get("backend")), lc.info.get("backend", ""))
    lc.info["resumed_epochs"] = done
    if defaulted:
        warnings.append("default optics (Al, sigma 0.2) for " + ", ".join(defaulted))
    dark = dark_epochs(lc, frames)
    if dark:
        warnings.append(dark)
    t0 = geo.epochs.utc[0]
    seconds = (np.asarray(geo.epochs.utc) - t0).astype(np.int64) / 1e9
    leading = {"frame": [int(f) for f in frames], "time_utc": geo.time,
               "seconds": seconds, "az_deg": geo.az_deg, "el_deg": geo.el_deg,
               "range_km": geo.range_km, "phase_angle_deg": geo.phase_angle_deg,
               "sun_el_deg": geo.sun_el_deg, "visible": geo.visible}
    meta = {"satellite": geo.satellite, "tle": [inputs.tle.line1, inputs.tle.line2],
            "site": {"name": inputs.site.name, "lat_deg": inputs.site.lat_deg,
                     "lon_deg": inputs.site.lon_deg, "height_m": inputs.site.height_m},
            "attitude": geo.attitude, "world_frame": s.world_frame.lower(),
            "model_axes": {"nadir": s.nadir_axis, "wing": s.wing_axis},
            "wavelength_nm": scene.leopol.wavelength_nm, "band": options.band,
            "earthshine": lc.info.get("earthshine"), "start_utc": geo.time[0],
            "end_utc": geo.time[-1], "frames": [int(frames[0]), int(frames[-1])],
            "camera_basis": "x = image right, y = image up toward the site's zenith "
                            "(alt-az), propagation toward the observer",
            "blend_file": bpy.data.filepath or None,
            "frame_exrs": None if frames_dir is None else
            {"folder": frames_dir.name, "exr_writer": exr_writer()}}
    light_text = (f"{scene.leopol.wavelength_nm:g} nm" if options.band is None
                  else f"band {lc.info['band']['band']}")
    if options.earthshine != "off":
        light_text += ", earthshine"
    title = (f"{geo.satellite} from {inputs.site.name}, {geo.attitude}, "
             f"{light_text} — {s.lc_method.lower()}, "
             f"{s.lc_pixels_across} px across, "
             f"{lc.rays_total:,} rays")
    paths = write_light_curve(
        lc, tx.staging, stem=stem, leading=leading, seconds=seconds, visible=geo.visible,
        title=title, time_label=f"seconds after {geo.time[0]} (UTC)", metadata=meta)
    yield f"wrote {', '.join(p.name for p in paths.values())}"
    if frames_dir is not None:
        paths["exr_dir"] = frames_dir
    return paths, lc, warnings


def dark_epochs(lc, frames) -> str | None:
    """A warning naming the epochs whose visible area is mostly unlit (lit area below
    :data:`.render_ops.LIT_WARN_FRACTION` of the projected area: the Sun behind the satellite,
    Earth shadow or self-shadow), or None."""
    from .render_ops import LIT_WARN_FRACTION

    area = np.asarray(lc.projected_area_m2, float)
    lit = np.asarray(lc.lit_area_m2, float) * np.asarray(lc.sunlit_fraction, float)
    dark = (area > 0) & (lit < LIT_WARN_FRACTION * area)
    if not dark.any():
        return None
    where = [int(f) for f in np.asarray(frames)[dark]]
    return (f"{int(dark.sum())} of {len(area)} epochs are mostly dark (lit area < "
            f"{100 * LIT_WARN_FRACTION:g} % of the visible area), frames "
            + ", ".join(map(str, where[:8])) + (" ..." if len(where) > 8 else ""))


class LEOPOL_OT_render_light_curve(common.JobOperator, orbit_ops.PassRangeProperties,
                                   bpy.types.Operator):
    """Render the pass (leopol > Orbit > Pass) as a polarimetric light curve of the whole
    satellite: integrated S0, S1, S2, DOP and AoP versus time, CSV + plot PNG (shown in the
    Image Editor; Esc cancels)"""

    bl_idname = "leopol.render_light_curve"
    bl_label = "Render Light Curve"
    bl_options = {'REGISTER'}
    job_task = "lightcurve"

    output_dir: StringProperty(
        name="Output folder", default="", subtype='DIR_PATH', options={'SKIP_SAVE'},
        description="Folder for the CSV, JSON and PNG; empty: the scene's leopol output folder")
    stem: StringProperty(name="File name", default="lightcurve", options={'SKIP_SAVE'},
                         description="File name stem of the outputs")

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return orbit_ops.has_settings(context)

    def job(self, context: bpy.types.Context, runner: common.JobRunner):
        return (yield from render_job(context, runner, self.output_dir, self.start, self.end,
                                      self.step_s, self.stem))

    def finish(self, context: bpy.types.Context, result) -> set[str]:
        lc, geo, paths, warnings = result
        images = common.load_images([paths["png"]]) if "png" in paths else []
        common.report_warnings(self, warnings)
        lit = lc.S[:, 0] > 0
        s0 = (f"S0 {lc.S[lit, 0].min():.4g}-{lc.S[lit, 0].max():.4g} m2/sr, DOP "
              f"{lc.dop[lit].min():.3f}-{lc.dop[lit].max():.3f}" if lit.any()
              else "the satellite is dark at every epoch")
        self.report({'INFO'}, (
            f"leopol: light curve of {geo.satellite}: {len(lc)} epochs, "
            f"{lc.rays_total} rays in {lc.info['seconds']:.1f} s ({lc.info['backend']}); "
            f"{s0}; wrote {paths['csv']}"))
        common.console(f"lightcurve: {len(lc)} epochs, {lc.rays_total} rays, "
                       f"{lc.info['seconds']:.2f} s; files: "
                       + ", ".join(str(p) for p in paths.values()))
        files = [p for k, p in paths.items() if k != "exr_dir"]
        common.remember_result("lightcurve", files, images, images[0] if images else None)
        if images and not bpy.app.background:
            common.show_image(context, images[0])
        return {'FINISHED'}


CLASSES = (LEOPOL_OT_render_light_curve,)
register, unregister = bpy.utils.register_classes_factory(CLASSES)


def add_cli_command(subparsers) -> None:
    """``blender -c leopol lightcurve FILE.blend --out DIR [orbit flags] [--pixels N]
    [--samples N] [--exr] [--no-shadows]``."""
    p = subparsers.add_parser("lightcurve", help="polarimetric light curve of a pass")
    orbit_ops.add_orbit_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--stem", default="lightcurve", help="file name stem (default lightcurve)")
    p.add_argument("--method", choices=("faces", "grid"), help="integrator (default faces)")
    p.add_argument("--pixels", type=int, metavar="N",
                   help="pixels across the satellite: sample density / grid size (default 128)")
    p.add_argument("--samples", type=int, metavar="N", help="n x n samples per grid pixel")
    p.add_argument("--exr", action="store_true", help="also write each epoch's EXR")
    p.add_argument("--no-shadows", action="store_true", help="no shadow rays")
    add_light_arguments(p)
    p.add_argument("--extinction-k", type=float, default=None, metavar="MAG",
                   help="extinction coefficient, magnitudes per air mass (0: the band's "
                        "default)")
    p.add_argument("--no-extinction", action="store_true",
                   help="no magnitudes through the atmosphere")
    p.set_defaults(run=_run_cli)


def add_light_arguments(p) -> None:
    """``--band``, ``--wavelengths``, ``--earthshine``, ``--earth-albedo`` (shared by
    ``render`` and ``lightcurve``)."""
    p.add_argument("--band", default=None, metavar="NAME|FILE",
                   help="spectral band: V, B, R, I, clear, mono (one wavelength) or a band "
                        "CSV path (default: the file's setting)")
    p.add_argument("--wavelengths", type=int, default=None, metavar="N",
                   help="wavelengths across the band (0: automatic)")
    p.add_argument("--earthshine", choices=("off", "auto", "on"), default=None,
                   help="earthshine from the sunlit Earth (default: the file's setting; a "
                        "render takes the Earth's position from the Orbit settings)")
    p.add_argument("--earth-albedo", type=float, default=None, metavar="A",
                   help="Lambertian albedo of the Earth, in [0, 1] (default 0.3)")


def apply_light_arguments(scene: bpy.types.Scene, args) -> None:
    """Set the scene's band (and earthshine/extinction, when given) from the flags; bad
    values raise LeopolError naming the flag, before anything is computed."""
    from ..leopol_addon.errors import LeopolError
    from ..leopol_addon.optics.spectral import get_band

    ls = scene.leopol
    band = getattr(args, "band", None)
    if band is not None:
        key = band.strip().upper()
        if key == "MONO":
            ls.band = 'MONO'
        elif key in ("V", "B", "R", "I", "CLEAR"):
            ls.band = key
        else:
            try:
                get_band(band)
            except LeopolError as err:
                raise LeopolError(f"--band: {err}") from None
            ls.band, ls.band_file = 'FILE', str(band)
    if getattr(args, "wavelengths", None) is not None:
        integer_in("--wavelengths", args.wavelengths, 0, 64, "(0: automatic)")
        ls.spectral_wavelengths = args.wavelengths
    if getattr(args, "earthshine", None) is not None:
        ls.earthshine = args.earthshine.upper()
    a = getattr(args, "earth_albedo", None)
    if a is not None:
        if not 0.0 <= a <= 1.0:
            raise LeopolError(f"--earth-albedo must be in [0, 1] (got {a})")
        ls.earth_albedo = a
    k = getattr(args, "extinction_k", None)
    if k is not None:
        if not (k >= 0.0 and k < 10.0):
            raise LeopolError(f"--extinction-k must be in [0, 10) magnitudes per air mass "
                              f"(got {k})")
        ls.extinction_k = k
    if getattr(args, "no_extinction", False):
        ls.extinction = False


def _run_cli(args) -> int:
    from . import cli

    orbit_ops.check_orbit_arguments(args)
    if args.pixels is not None:
        integer_in("--pixels", args.pixels, 4, 4096, "pixels across the satellite")
    if args.samples is not None:
        integer_in("--samples", args.samples, 1, 16, "(n for n x n samples per grid pixel)")
    scene = cli.open_blend(args.blend)
    orbit_ops.apply_orbit_arguments(scene, args)
    apply_light_arguments(scene, args)
    s = settings(scene)
    if args.pixels is not None:
        s.lc_pixels_across = args.pixels
    if args.samples is not None:
        s.lc_samples = args.samples
    if args.method:
        s.lc_method = args.method.upper()
    s.lc_write_exr = bool(args.exr)
    s.lc_shadows = not args.no_shadows
    status = cli.run_operator(bpy.ops.leopol.render_light_curve,
                              output_dir=str(args.out), stem=args.stem)
    if status == 0:
        orbit_ops._save(args)
    return status

"""``leopol.render_polarization``: the Stokes image of the scene as the observer camera sees it.

What it does (issue 4, architecture.md "Data flow"):

1. validates the scene before anything is written: the observer camera (perspective or
   orthographic, square pixels), the Sun light (``scene.leopol.sun``: SUN = directional, POINT =
   near-field lamp), at least one visible mesh, the output folder (writable, not created yet);
2. reads every visible mesh object from the evaluated depsgraph (modifiers applied, world
   space) through :func:`.scene_adapter.adapt_objects`;
3. maps the Blender camera onto the core's :class:`~..leopol_addon.imaging.camera.Camera`
   (:func:`core_camera`) and the light onto a
   :class:`~..leopol_addon.imaging.lights.DirectionalLight` / ``PointLight`` (:func:`core_light`);
4. calls :func:`~..leopol_addon.imaging.render.render_stokes` (which refuses, before allocating,
   a request larger than the memory limit, and a camera inside the target);
5. writes ``<stem>.exr`` (multilayer, the channels of :data:`~..leopol_addon.io.exr.CHANNELS`),
   ``<stem>_{intensity,dop,aop,fusion}.png`` and the report through the core's output
   transaction (:func:`~..leopol_addon.io.render_files.write_render_files`): all files appear
   together or none do; a repeated render gets the next free name ``<stem>_0001`` unless
   ``overwrite``; the EXR writer (OpenEXR, else the numpy writer of Debian's Blender 3.4) is
   io's choice, recorded in the metadata;
6. loads the EXR as a multilayer image (Image Editor; an earlier render of the same stem and
   folder keeps its datablock, pointed at the new file), sets the serialised record on it
   (``image["leopol.<key>"]``, the strings of the EXR header) and reports fidelity, rays and
   timings.

Radiometry: the Sun is taken with irradiance 1, so images are radiance per unit solar
irradiance (sr⁻¹, physics.md §6), whatever the light's Blender strength; a POINT lamp gets the
intensity that gives irradiance 1 at the centre of the target's bounding box (the same units
at the target, the falloff across it kept). Both choices are recorded in the EXR header.

Blender before 5.0 (at least 3.4) does not read two-part EXR channel names whose channel token
is not a colour/vector letter (``Stokes.S0``, ``Polarizer.I45``: "unknown channel token"), so
those layers would be missing in its Image Editor. :func:`blender_reads_leopol_channels`
probes this once per session; where the names are not read, a companion file
``<stem>_blender.exr`` with three-part names (``Stokes.S0.V``, ``Polarizer.I0.V``,
``leopol.DOP.V`` ...) and the same pixels is written too, and that one is loaded.

Undo: the operator changes no scene data (objects, meshes, materials, settings); it only adds
or reloads an image datablock, as ``leopol.analyse_materials`` does, so it has no ``UNDO``
flag. The last render's summary (fidelity, rays, seconds, files) is stored on that image as
the custom property ``leopol_render``; the Render panel shows the newest one.

Options: every operator option not passed explicitly is taken from the scene's render
settings ``scene.leopol_render`` (:class:`LeopolRenderSettings`, shown in the Render panel);
``output_dir`` defaults to ``scene.leopol.output_dir``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import tempfile
import time
from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from ..leopol_addon import __version__
from ..leopol_addon.errors import LeopolError
from ..leopol_addon.imaging.camera import Camera
from ..leopol_addon.imaging.lights import DirectionalLight, PointLight
from ..leopol_addon.imaging.options import MAX_SAMPLES, option_default
from ..leopol_addon.io.render_files import PREVIEW_NAMES
from . import common, panels, scene_adapter

#: Image custom property with the render summary (JSON string).
SUMMARY_KEY = "leopol_render"
#: The previews written beside the EXR: ``PREVIEW_NAMES`` (``<stem>_<name>.png``), io's list.

FIDELITY_ITEMS = [
    ('AUTO', "Auto", "Per face when k_s and k_v vary less than the tolerance across the "
     "target (distant Sun and observer), else per sample"),
    ('PER_FACE', "Per face", "Evaluate the pBRDF once per triangle (exact for a directional "
     "Sun and an orthographic camera)"),
    ('PER_SAMPLE', "Per sample", "Evaluate the pBRDF at every lit sample (near field: a lamp "
     "or a close perspective camera)"),
]
BACKEND_ITEMS = [
    ('AUTO', "Auto", "Embree (embreex) when installed, else Blender's BVHTree"),
    ('BVH', "BVHTree", "Blender's mathutils.bvhtree.BVHTree (always available; one Python call "
     "per ray)"),
    ('EMBREE', "Embree", "Embree 4 through the embreex package (batched; needs embreex)"),
]


# --------------------------------------------------------------------------- settings
def _settings_props(owner_is_operator: bool) -> dict:
    """The render options, shared by the scene settings and the operator (same names); the
    defaults are :class:`~..leopol_addon.imaging.options.RenderOptions`' own."""
    skip = {'SKIP_SAVE'} if owner_is_operator else set()
    return {
        "samples": IntProperty(
            name="Samples", default=option_default("samples"), min=1, max=MAX_SAMPLES,
            soft_max=16, options=skip,
            description="n for an n x n stratified pattern of samples per pixel (count; 1 = "
                        "the pixel centre)"),
        "adaptive": BoolProperty(
            name="Adaptive", default=option_default("adaptive"), options=skip,
            description="Cast the n x n pattern only in pixels crossed by a projected "
                        "silhouette, crease or material border (thin parts included) or at a "
                        "shadow boundary, one ray elsewhere"),
        "fidelity": EnumProperty(
            name="Fidelity", items=FIDELITY_ITEMS,
            default=option_default("fidelity").upper(), options=skip,
            description="Where the pBRDF is evaluated: per face, per sample, or chosen from "
                        "the angular spread of k_s and k_v across the target"),
        "fidelity_tolerance_deg": FloatProperty(
            name="Tolerance", default=option_default("fidelity_tolerance_deg"), min=0.0,
            soft_max=1.0, precision=4, options=skip,
            description="Largest angular spread of k_s and k_v across the target (degrees) "
                        "for which Auto evaluates per face"),
        "shadows": BoolProperty(
            name="Shadows", default=option_default("shadows"), options=skip,
            description="Cast a shadow ray toward the light from every hit (self-shadowing: "
                        "wings shadow the bus)"),
        "backend": EnumProperty(
            name="Ray caster", items=BACKEND_ITEMS, default=option_default("backend").upper(),
            options=skip,
            description="Ray-casting backend"),
        "smooth_shading": BoolProperty(
            name="Smooth shading", default=option_default("smooth_shading"), options=skip,
            description="Shade with the meshes' own shading normals (Shade Smooth, auto "
                        "smooth, custom normals) interpolated across each triangle; needs "
                        "per-sample fidelity (Auto picks it). Off: flat, geometric normals"),
        "resolution_scale": FloatProperty(
            name="Scale", default=0.0, min=0.0, max=400.0, precision=2, subtype='PERCENTAGE',
            options=skip,
            description="Percentage of the render resolution to render (percent; 0 = the "
                        "scene's Resolution %). The field of view does not change"),
        "frame_in_name": BoolProperty(
            name="Frame in name", default=False, options=skip,
            description="Add the frame number to the file name (<stem>_0042): renders of an "
                        "animation's frames keep one file set per frame"),
        "file_stem": StringProperty(
            name="File name", default="render", options=skip,
            description="Stem of the output files: <stem>.exr and <stem>_<preview>.png"),
    }


class LeopolRenderSettings(bpy.types.PropertyGroup):
    """Scene settings of ``leopol.render_polarization`` (``scene.leopol_render``)."""

    __annotations__ = _settings_props(False)


OPTION_NAMES = tuple(_settings_props(False))


# --------------------------------------------------------------------------- Blender -> core
def render_size(scene: bpy.types.Scene, scale_percent: float = 0.0) -> tuple[int, int]:
    """Pixels (width, height) as Blender renders them: resolution × percentage / 100,
    truncated (``BKE_render_resolution``); ``scale_percent`` > 0 replaces the percentage."""
    r = scene.render
    pct = float(scale_percent) if scale_percent > 0 else float(r.resolution_percentage)
    w = int(math.floor(r.resolution_x * pct / 100.0 + 1e-9))
    h = int(math.floor(r.resolution_y * pct / 100.0 + 1e-9))
    if w < 1 or h < 1:
        raise LeopolError(f"render size {r.resolution_x}x{r.resolution_y} at {pct:g} % is "
                          "below one pixel: raise the resolution or the scale")
    return w, h


def core_camera(scene: bpy.types.Scene, cam_obj: bpy.types.Object,
                scale_percent: float = 0.0) -> Camera:
    """The core :class:`Camera` equal to Blender's view of ``cam_obj`` (perspective or
    orthographic): pose from ``matrix_world`` (scale removed), lens, sensor width/height,
    sensor_fit, ortho_scale, shift_x/y, and the render size (:func:`render_size`).
    Raises :class:`LeopolError` for panoramic cameras and non-square pixels."""
    data = cam_obj.data
    if data.type not in ('PERSP', 'ORTHO'):
        raise LeopolError(f"camera {cam_obj.name!r} is {data.type}: leopol renders "
                          "perspective and orthographic cameras only")
    r = scene.render
    if abs(r.pixel_aspect_x - r.pixel_aspect_y) > 1e-9 * max(r.pixel_aspect_x, 1.0):
        raise LeopolError(f"pixel aspect {r.pixel_aspect_x:g}:{r.pixel_aspect_y:g} is not "
                          "square: set Output > Format > Aspect X = Aspect Y")
    width, height = render_size(scene, scale_percent)
    common_kw = dict(sensor_fit=data.sensor_fit, shift_x=float(data.shift_x),
                     shift_y=float(data.shift_y))
    matrix = np.array(cam_obj.matrix_world, dtype=float)
    if data.type == 'ORTHO':
        return Camera.from_matrix_world(matrix, width, height, projection="orthographic",
                                        ortho_scale=float(data.ortho_scale), **common_kw)
    return Camera.from_matrix_world(matrix, width, height, projection="perspective",
                                    focal_length_mm=float(data.lens),
                                    sensor_width_mm=float(data.sensor_width),
                                    sensor_height_mm=float(data.sensor_height), **common_kw)


def core_light(light_obj: bpy.types.Object, target_center: np.ndarray
               ) -> DirectionalLight | PointLight:
    """SUN → directional light along the object's +Z (it shines along −Z), irradiance 1;
    POINT → lamp at the object's location with irradiance 1 at ``target_center`` (module
    docstring, "Radiometry")."""
    m = np.array(light_obj.matrix_world, dtype=float)
    if light_obj.data.type == 'SUN':
        return DirectionalLight.from_matrix_world(m, irradiance=1.0)
    pos = m[:3, 3]
    dist2 = float(np.sum((np.asarray(target_center, dtype=float) - pos) ** 2))
    if not dist2 > 0:
        raise LeopolError(f"point light {light_obj.name!r} sits at the target's centre")
    return PointLight(pos, intensity=dist2)


# --------------------------------------------------------------------------- output folder
def _planned_output_dir(scene: bpy.types.Scene, override: str) -> Path:
    """The output folder as :func:`common.output_path` resolves it, checked for writability
    without creating anything (the render's output transaction creates it when it commits,
    :mod:`~..leopol_addon.io.transaction`)."""
    from ..leopol_addon.io.transaction import check_output_dir

    return check_output_dir(common.output_path(scene, override), "output folder")


def _stem(text: str) -> str:
    from ..leopol_addon.io.transaction import check_name

    return check_name(text.strip(), "file name (stem)")


# --------------------------------------------------------------------------- Blender's EXR reader


def image_passes(image: bpy.types.Image) -> dict[str, list[str]]:
    """{layer: [pass, ...]} of a multilayer image as Blender reads it (what the Image Editor
    and the compositor offer), from a temporary compositor node group (removed again)."""
    tree = bpy.data.node_groups.new(".leopol_probe", "CompositorNodeTree")
    try:
        node = tree.nodes.new("CompositorNodeImage")
        node.image = image
        try:
            node.layer = "\x01leopol-no-such-layer"
            message = ""
        except TypeError as err:  # lists the valid layers
            message = str(err)
        found = re.search(r"not found in \((.*)\)", message)
        layers = re.findall(r"'([^']*)'", found.group(1)) if found else []
        out: dict[str, list[str]] = {}
        for layer in layers or [""]:
            if layer:
                node.layer = layer
            out[layer] = sorted(s.name for s in node.outputs if s.enabled)
        return out
    finally:
        bpy.data.node_groups.remove(tree)


def blender_channel_name(name: str) -> str:
    """The three-part name of a leopol channel in the companion file (module docstring):
    ``Stokes.S0`` → ``Stokes.S0.V``, ``DOP.V`` → ``leopol.DOP.V``."""
    layer, chan = name.split(".")
    return f"leopol.{layer}.V" if chan == "V" else f"{layer}.{chan}.V"


#: {companion?: (passes, image type)} as this Blender reads leopol's channel names, probed
#: once per session on a 2×2 file (:func:`scheme_passes`).
_passes_seen: dict[bool, tuple[dict[str, list[str]], str]] = {}


def scheme_passes(companion: bool) -> tuple[dict[str, list[str]], str]:
    """({layer: passes}, image type) that this Blender shows for a file with leopol's
    channels (:data:`~..leopol_addon.io.exr.CHANNELS`), named as the main EXR or (``companion``)
    as the companion: probed once per session on a 2×2 file with exactly those names in a
    temporary folder (nothing stays in ``bpy.data``). A render's own file has the same names,
    so it need not be read at render time (Blender reads it when it is first shown)."""
    if companion not in _passes_seen:
        from ..leopol_addon.io.exr import CHANNELS
        from ..leopol_addon.io.exr_numpy import write_exr

        folder = tempfile.mkdtemp(prefix="leopol_exr_probe_")
        try:
            px = np.ones((2, 2), np.float32)
            names = [blender_channel_name(c) if companion else c for c in CHANNELS]
            path = write_exr(os.path.join(folder, "probe.exr"), {n: px for n in names})
            image = bpy.data.images.load(str(path))
            try:
                _passes_seen[companion] = (image_passes(image), image.type)
            finally:
                bpy.data.images.remove(image)
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    return _passes_seen[companion]


def blender_reads_leopol_channels() -> bool:
    """Whether this Blender's EXR reader shows leopol's ``Stokes.S0`` channels (the probe of
    :func:`scheme_passes`)."""
    found = scheme_passes(False)[0]
    return "Stokes" in found.get("", []) or "S0" in found.get("Stokes", [])


def _previous_image(stem: str, requested: str, folder: Path) -> bpy.types.Image | None:
    """The image of an earlier render of ``requested`` into ``folder`` (its summary says so),
    to be pointed at the new file ``stem`` instead of adding a datablock per render."""
    for image in bpy.data.images:
        raw = image.get(SUMMARY_KEY)
        if not raw:
            continue
        try:
            summary = json.loads(raw)
        except (TypeError, ValueError):
            continue
        if summary.get("requested_stem") == requested and \
                summary.get("output_dir") == str(folder) and summary.get("stem") != stem:
            return image
    return None


def load_multilayer(path: Path, reuse: bpy.types.Image | None = None,
                    scheme: bool | None = None
                    ) -> tuple[bpy.types.Image, dict[str, list[str]], str]:
    """Load (or reload) an EXR as a Blender image — into ``reuse`` if given (an earlier
    render's datablock); ({layer: passes}) as Blender reads it, and the image type.
    ``scheme`` (the operator's: companion file or not): the passes and type are those of the
    session's probe of that naming scheme (:func:`scheme_passes`), the file itself is not read."""
    if reuse is not None:
        reuse.filepath = str(path)
        reuse.reload()
        image = reuse
    else:
        (image,) = common.load_images([path])
    # The compositor probe makes Blender read the file (~40 ms at 512², ~0.5 s the first time
    # in Blender 3.4); the passes of leopol's files depend only on their channel names.
    if scheme is None:
        return image, image_passes(image), image.type
    passes, kind = scheme_passes(scheme)
    return image, passes, kind


# --------------------------------------------------------------------------- the job
#: Cap quadrature of a render's earthshine (n_theta, n_phi; no automatic refinement in renders).
RENDER_EARTH_NODES = (24, 48)


def earthshine_cap(scene: bpy.types.Scene, light):  # -> EarthCap
    """The Earth's cap for a render: the orbit settings' satellite position at the frame's
    epoch of the keyframed pass (else the Orbit time), in the placement's world frame; the
    Sun direction of the scene's Sun light (a distant Sun is needed). LeopolError if the orbit
    settings are incomplete."""
    from ..leopol_addon.orbit.earthshine import earth_cap
    from ..leopol_addon.orbit.placement import scene_placement
    from . import orbit_ops

    if not light.is_distant:
        raise LeopolError("earthshine needs a SUN light (a distant Sun), not a lamp")
    s = orbit_ops.settings(scene)
    try:
        inputs = orbit_ops.gather(scene, need_sun=False, need_camera=False)
    except LeopolError as err:
        raise LeopolError(f"earthshine in a render needs the Orbit settings (TLE, site, "
                          f"satellite): {err}") from None
    when = orbit_ops.frame_epoch(scene) or s.time_utc
    t = orbit_ops.parse_time(when, "time")
    b2w = orbit_ops.blender_body_to_world(inputs) if inputs.mode == "blender" else None
    geo = orbit_ops.geometry(inputs, [t], b2w)
    pl = scene_placement(geo, inputs.c, s.world_frame.lower())
    r = np.asarray(geo.r_sat_teme[0], dtype=float)
    nadir = pl.teme_to_world[0] @ (-r / np.linalg.norm(r))
    return earth_cap(nadir, float(np.linalg.norm(r)), light.direction_to_light,
                     scene.leopol.earth_albedo, n_theta=RENDER_EARTH_NODES[0],
                     n_phi=RENDER_EARTH_NODES[1])


def _options(op: bpy.types.Operator | None, scene: bpy.types.Scene, overrides: dict) -> dict:
    """Effective options: the operator's explicitly set ones, else the scene's."""
    s = scene.leopol_render
    out = {}
    for name in OPTION_NAMES:
        if name in overrides:
            out[name] = overrides[name]
        elif op is not None and op.properties.is_property_set(name):
            out[name] = getattr(op, name)
        else:
            out[name] = getattr(s, name)
    return out


#: The numeric render options: (unit in messages, upper limit beyond the property's own or
#: None); an angular spread beyond 180 degrees is not an angle between directions.
_OPTION_CHECKS = {"samples": ("(n for n x n samples per pixel)", None),
                  "fidelity_tolerance_deg": ("deg", 180.0),
                  "resolution_scale": ("% (0: the scene's Resolution %)", None)}


def check_options(options: dict) -> None:
    """The numeric options inside their properties' hard ranges and finite: a NaN or a value
    stored through an ID property bypasses Blender's clamp (a NaN scale silently rendered at the
    scene's percentage). LeopolError naming the option, the range and the unit."""
    from .cli import check_setting

    for name, (unit, hi) in _OPTION_CHECKS.items():
        check_setting(name, LeopolRenderSettings, name, options[name], unit, hi=hi)


def render(context: bpy.types.Context, options: dict, output_dir: str = "",
           progress: common.Progress | None = None, overwrite: bool = False) -> dict:
    """Validate, render, write and load (module docstring); returns the summary dict.
    Raises :class:`LeopolError` for bad input with nothing written and the scene untouched.
    Runs :func:`render_job` straight through (``progress``: its steps counted there too)."""
    return common.drive("render", render_job(context, options, output_dir, overwrite), progress)


#: Steps :func:`render_job` reports (the progress bar's range).
RENDER_STEPS = 5


def render_job(context: bpy.types.Context, options: dict, output_dir: str = "",
               overwrite: bool = False):
    """The render as a job generator (:class:`.common.JobRunner`): validation and the scene
    read here, the core render as a :class:`.common.Background` step (bpy-free), the files
    in one transaction, the EXR loaded; returns the summary dict."""
    from ..leopol_addon.imaging.render import RenderOptions, render_stokes, scene_bounds
    from ..leopol_addon.io.exr import CHANNELS
    from ..leopol_addon.io.metadata import image_record
    from ..leopol_addon.io.render_files import write_render_files
    from . import wait_for_preload

    yield common.Total(RENDER_STEPS)
    t_start = time.perf_counter()
    wait_for_preload()  # the core's modules, imported in the background at registration
    check_options(options)
    scene = context.scene
    settings = scene.leopol
    cam_obj = common.observer_camera(scene)
    if cam_obj.name not in scene.objects:
        raise LeopolError(f"observer camera {cam_obj.name!r} is not in scene {scene.name!r}")
    light_obj = common.sun_light(scene)
    camera = core_camera(scene, cam_obj, options["resolution_scale"])
    stem = _stem(options["file_stem"])
    if options.get("frame_in_name"):
        stem = _stem(f"{stem}_{scene.frame_current:04d}")
    out_dir = _planned_output_dir(scene, output_dir)
    companion = not blender_reads_leopol_channels()
    objects = scene_adapter.scene_mesh_objects(scene, context.view_layer)
    if not objects:
        raise LeopolError(f"scene {scene.name!r} has no visible mesh object to render")
    opts = RenderOptions(
        samples=int(options["samples"]), adaptive=bool(options["adaptive"]),
        fidelity=options["fidelity"].lower(),
        fidelity_tolerance_deg=float(options["fidelity_tolerance_deg"]),
        shadows=bool(options["shadows"]), pbrdf=settings.options(),
        backend=options["backend"].lower(), smooth_shading=bool(options["smooth_shading"]),
        band=settings.band_choice(), wavelengths=settings.spectral_wavelengths or None,
        earthshine="on" if settings.earthshine == 'ON' else "auto")
    depsgraph = context.evaluated_depsgraph_get()
    t_a = time.perf_counter()
    adapted = scene_adapter.adapt_objects(depsgraph, objects, settings.wavelength_nm,
                                          shading_normals=opts.smooth_shading)
    geometry = adapted.geometry
    if geometry.n_triangles == 0:
        raise LeopolError(f"the visible meshes of scene {scene.name!r} have no faces")
    lo, hi = scene_bounds(geometry)
    light = core_light(light_obj, 0.5 * (lo + hi))
    t_adapt = time.perf_counter() - t_a
    yield (f"read {len(objects)} mesh object(s), {geometry.n_triangles} triangles")
    attitude = next((o.get("leopol_attitude") for o in scene.objects
                     if "leopol_attitude" in o.keys()), None)
    metadata = {
        "wavelength_nm": float(settings.wavelength_nm),
        "blend_file": bpy.data.filepath or None, "scene": scene.name,
        "camera_object": cam_obj.name, "light_object": light_obj.name,
        "objects": [o.name for o in objects], "attitude": attitude,
        "blender_version": bpy.app.version_string, "frame": scene.frame_current,
        "radiometry": ("Sun irradiance 1: S in sr^-1 per unit solar irradiance"
                       if light.is_distant else
                       "lamp intensity set for irradiance 1 at the target's bounding-box "
                       "centre: S in sr^-1 per unit irradiance there"),
        "defaulted_material_slots": list(adapted.defaulted),
    }
    spectral = None
    if opts.band is not None:
        from .lightcurve_ops import spectral_materials

        spectral = spectral_materials(scene, list(adapted.material_names))
    cap = None
    if settings.earthshine != 'OFF':
        cap = earthshine_cap(scene, light)
        yield common.Total(RENDER_STEPS + 1)
        yield (f"earthshine: Earth's cap at {cap.distance_km:.0f} km from its centre, "
               f"{int(cap.lit.sum())} lit nodes")
    image = yield common.Background(render_stokes, geometry, camera, light, opts,
                                    metadata=metadata, spectral_materials=spectral,
                                    earthshine=cap)
    stats = image.stats
    yield (f"rendered {camera.width}x{camera.height}: {stats.rays_total} rays, "
         f"fidelity {stats.fidelity}")
    # One output transaction (io.render_files): all files or none, distinct names unless
    # overwriting, the EXR writer chosen once in io (recorded in the metadata).
    t_w = time.perf_counter()
    record = image_record(image.metadata, __version__)
    written = write_render_files(
        image, out_dir, stem, record=record, previews=PREVIEW_NAMES,
        companion_names={c: blender_channel_name(c) for c in CHANNELS} if companion else None,
        overwrite=overwrite)
    image.metadata["exr_writer"] = written.exr_writer
    yield (f"wrote {written.exr.name} ({written.exr_writer})")
    yield (f"wrote {len(written.previews)} previews and the report")
    t_write = time.perf_counter() - t_w
    files = written.files
    t_l = time.perf_counter()
    shown = written.companion if companion else written.exr
    blender_image, passes, image_type = load_multilayer(
        shown, _previous_image(written.stem, stem, out_dir), scheme=companion)
    for key in [k for k in blender_image.keys() if k.startswith("leopol.")]:
        del blender_image[key]  # a reused datablock: no key of the previous record stays
    for key, text in written.metadata.blender.items():  # the record, as the EXR header has it
        blender_image[key] = text
    t_load = time.perf_counter() - t_l
    yield (f"loaded {shown.name} as image {blender_image.name!r}")
    timings = dict(stats.timings)
    summary = {
        "leopol_version": __version__, "time_unix": time.time(),
        "resolution": [camera.width, camera.height], "projection": camera.projection,
        "fidelity": stats.fidelity, "fidelity_reason": stats.fidelity_reason,
        "backend": stats.backend, "samples": stats.samples, "adaptive": stats.adaptive,
        "rays_primary": stats.rays_primary, "rays_shadow": stats.rays_shadow,
        "rays_total": stats.rays_total, "edge_pixels": stats.edge_pixels,
        "timings_s": {"adapt": t_adapt, **timings, "write": t_write, "load": t_load},
        "render_seconds": stats.total_seconds,
        "total_seconds": time.perf_counter() - t_start,
        "files": [str(f) for f in files], "image": blender_image.name,
        "image_type": image_type, "image_passes": passes,
        "companion_exr": str(written.companion) if companion else None,
        "exr_writer": written.exr_writer, "stem": written.stem, "requested_stem": stem,
        "output_dir": str(out_dir),
        "defaulted_material_slots": list(adapted.defaulted),
    }
    hit = image.mask > 0
    summary["target_pixels"] = int(hit.sum())
    summary["lit_pixels"] = int((hit & (image.S[..., 0] > 0)).sum())
    summary["previews"] = {k: str(v) for k, v in written.previews.items()}
    blender_image[SUMMARY_KEY] = json.dumps(summary)
    return summary


#: A render whose lit target pixels are fewer than this fraction of its target pixels (hit
#: by a camera ray) is reported as mostly dark.
LIT_WARN_FRACTION = 0.05


def lit_warning(target_pixels: int, lit_pixels: int, what: str = "the target") -> str | None:
    """The "mostly dark" warning text, or None (:data:`LIT_WARN_FRACTION`)."""
    if target_pixels == 0:
        return f"{what} covers no pixel: the camera does not see it"
    if lit_pixels < LIT_WARN_FRACTION * target_pixels:
        return (f"{what} is mostly dark: {lit_pixels:,} of {target_pixels:,} target pixels "
                f"lit ({100 * lit_pixels / target_pixels:.1f} % < "
                f"{100 * LIT_WARN_FRACTION:g} %): the Sun is behind it or it is in shadow")
    return None


def check_loaded(summary: dict) -> list[str]:
    """Warnings if the loaded image is not a multilayer image with the Stokes layer."""
    passes = summary["image_passes"]
    warnings = []
    if summary["image_type"] != 'MULTILAYER':
        warnings.append(f"Blender loaded {summary['image']!r} as {summary['image_type']}, not "
                        "as a multilayer image")
    if not ("Stokes" in passes.get("", []) or "S0" in passes.get("Stokes", [])):
        warnings.append(f"the Stokes layer of {summary['image']!r} is not visible in Blender "
                        f"(layers: {passes})")
    return warnings


def summary_lines(summary: dict) -> list[str]:
    """The INFO report lines of a render summary."""
    t = summary["timings_s"]
    w, h = summary["resolution"]
    lines = [
        f"rendered {w}x{h} ({summary['projection']}, {summary['backend']}, "
        f"{summary['samples']}x{summary['samples']} samples"
        f"{' adaptive' if summary['adaptive'] else ''}); fidelity {summary['fidelity']}: "
        f"{summary['fidelity_reason']}",
        f"rays: {summary['rays_primary']} primary + {summary['rays_shadow']} shadow = "
        f"{summary['rays_total']} ({summary['edge_pixels']} edge pixels refined)",
        f"time {summary['total_seconds']:.2f} s: read scene {t['adapt']:.2f}, BVH build "
        f"{t.get('build', 0):.2f}, ray casting "
        f"{t.get('cast_primary', 0) + t.get('cast_shadow', 0):.2f}, shading "
        f"{t.get('shade', 0) + t.get('raygen', 0) + t.get('output', 0):.2f}, files "
        f"{t['write']:.2f}, image load {t['load']:.2f}",
        f"wrote {', '.join(Path(f).name for f in summary['files'])} (EXR by "
        f"{summary['exr_writer']}) in "
        f"{Path(summary['files'][0]).parent}; image {summary['image']!r} in the Image Editor",
    ]
    if summary.get("companion_exr"):
        lines.append(f"this Blender does not read the 'Stokes.S0' channel names: loaded the "
                     f"companion {Path(summary['companion_exr']).name} (three-part names)")
    return lines


def latest_summary() -> tuple[bpy.types.Image, dict] | None:
    """The newest render summary among the loaded images (None if there is none)."""
    best = None
    for image in bpy.data.images:
        raw = image.get(SUMMARY_KEY)
        if not raw:
            continue
        try:
            summary = json.loads(raw)
        except (TypeError, ValueError):
            continue
        if best is None or summary.get("time_unix", 0) > best[1].get("time_unix", 0):
            best = (image, summary)
    return best


class LEOPOL_OT_render_polarization(common.JobOperator, bpy.types.Operator):
    """Render the Stokes image of the scene as the observer camera sees it (multilayer EXR +
    intensity, DOP, AoP and fusion PNGs, shown in the Image Editor; Esc cancels)"""

    bl_idname = "leopol.render_polarization"
    bl_label = "Render Polarization"
    bl_options = {'REGISTER'}  # no scene data change (an image datablock only): no UNDO
    job_task = "render"

    __annotations__ = {
        **_settings_props(True),
        "output_dir": StringProperty(
            name="Output folder", default="", subtype='DIR_PATH', options={'SKIP_SAVE'},
            description="Folder for the EXR and PNGs; empty: the scene's leopol output folder"),
        "overwrite": BoolProperty(
            name="Overwrite", default=False, options={'SKIP_SAVE'},
            description="Replace the files of an earlier render of the same file name; off: "
                        "a repeated render gets the next free name <stem>_0001, <stem>_0002, ..."),
    }

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return context.scene is not None

    def execute(self, context: bpy.types.Context) -> set[str]:
        return common.run_straight(self, context, LEOPOL_OT_render_polarization)

    def job(self, context: bpy.types.Context, runner: common.JobRunner):
        opts = _options(self, context.scene, {})
        return (yield from render_job(context, opts, self.output_dir,
                                      overwrite=bool(getattr(self, "overwrite", False))))

    def finish(self, context: bpy.types.Context, summary: dict) -> set[str]:
        for line in summary_lines(summary):
            self.report({'INFO'}, f"leopol: {line}")
        common.report_warnings(self, check_loaded(summary))
        dark = lit_warning(summary["target_pixels"], summary["lit_pixels"])
        if dark:
            self.report({'WARNING'}, f"leopol: {dark}")
        if summary["defaulted_material_slots"]:
            d = summary["defaulted_material_slots"]
            self.report({'WARNING'}, f"leopol: {len(d)} material slot(s) without leopol "
                        "settings use the default (Al, sigma 0.2): " + "; ".join(d[:5])
                        + (" ..." if len(d) > 5 else ""))
        show_render(context, summary)
        return {'FINISHED'}


#: The previews shown beside the EXR (false colour with their colour bars drawn in).
SHOWN_PREVIEWS = ("dop", "aop", "fusion", "intensity")


def show_render(context: bpy.types.Context, summary: dict,
                load_previews: bool | None = None) -> list[bpy.types.Image]:
    """Load the render's false-colour previews (DOP, AoP with its cyclic map, unpolarized
    pixels marked, colour bars drawn in) as images, remember the result for the panel's "Last
    result" box and show the DOP preview in an Image Editor (a new window where the screen has
    none; nothing in background mode). ``load_previews``: default only with a UI (batch
    runs load the EXR alone). Returns the loaded images (EXR image first)."""
    exr = bpy.data.images.get(summary["image"])
    previews = summary.get("previews", {})
    if load_previews is None:
        load_previews = not bpy.app.background
    pngs = [Path(previews[k]) for k in SHOWN_PREVIEWS if k in previews and load_previews]
    images = ([exr] if exr is not None else []) + common.load_images(pngs)
    main = images[1] if len(images) > 1 else (images[0] if images else None)
    common.remember_result("render", [Path(f) for f in summary["files"]], images, main)
    if main is not None and not bpy.app.background:
        common.show_image(context, main)
    return images


# --------------------------------------------------------------------------- panel
class LEOPOL_PT_render(panels._SidebarPanel, bpy.types.Panel):
    bl_idname = "LEOPOL_PT_render"
    bl_label = "Render"
    bl_order = panels.PANEL_ORDER["render"]

    def draw(self, context: bpy.types.Context) -> None:
        layout = panels.split_layout(self.layout)
        s = context.scene.leopol_render
        layout.prop(s, "samples", text="Samples")
        layout.prop(s, "adaptive")
        if s.resolution_scale > 0:
            layout.prop(s, "resolution_scale", text="Scale")
        else:
            row = layout.row(align=True)
            row.prop(s, "resolution_scale", text="Scale")
            row.label(text=f"Auto ({context.scene.render.resolution_percentage} %)")
        layout.prop(s, "file_stem", text="File")
        layout.prop(s, "frame_in_name")
        layout.prop(context.scene.leopol, "output_dir", text="Folder")
        layout.operator("leopol.render_polarization", icon='RENDER_STILL')
        last = latest_summary()
        if last is not None:
            image, summary = last
            box = layout.box()
            w, h = summary["resolution"]
            box.label(text=f"Last: {image.name} ({w}x{h})", icon='IMAGE_DATA')
            box.label(text=f"Fidelity: {summary['fidelity'].replace('_', ' ')}")
            box.label(text=f"Rays: {summary['rays_total']:,}")
            box.label(text=f"Time: {summary['total_seconds']:.2f} s")
            if "target_pixels" in summary:
                dark = lit_warning(summary["target_pixels"], summary["lit_pixels"])
                if dark:
                    box.label(text="Mostly dark: "
                              f"{summary['lit_pixels']}/{summary['target_pixels']} lit",
                              icon='ERROR')
        common.draw_last_result(layout, "render")


class LEOPOL_PT_render_options(panels._SidebarPanel, bpy.types.Panel):
    bl_idname = "LEOPOL_PT_render_options"
    bl_label = "Sampling and Shading"
    bl_parent_id = "LEOPOL_PT_render"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context: bpy.types.Context) -> None:
        layout = panels.split_layout(self.layout)
        s = context.scene.leopol_render
        layout.prop(s, "fidelity")
        row = layout.row()
        row.active = s.fidelity == 'AUTO'
        row.prop(s, "fidelity_tolerance_deg")
        layout.prop(s, "shadows")
        layout.prop(s, "smooth_shading", text="Smooth")
        layout.prop(s, "backend")


CLASSES = (LeopolRenderSettings, LEOPOL_OT_render_polarization, LEOPOL_PT_render,
           LEOPOL_PT_render_options)


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.leopol_render = bpy.props.PointerProperty(type=LeopolRenderSettings)


def unregister() -> None:
    del bpy.types.Scene.leopol_render
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)


# --------------------------------------------------------------------------- batch
def add_cli_command(subparsers) -> None:  # argparse._SubParsersAction
    """``blender -c leopol render FILE.blend --out DIR [--attitude NAME|all ...] [--spp N] ...``"""
    p = subparsers.add_parser("render", help="Stokes image: multilayer EXR and PNG previews")
    add_render_arguments(p)
    p.set_defaults(run=run_cli)


def add_render_arguments(p) -> None:  # argparse.ArgumentParser
    p.add_argument("blend", help=".blend file to render")
    p.add_argument("--out", default="", help="output folder (default: the scene's leopol "
                   "output folder); with --attitude one sub-folder per attitude")
    p.add_argument("--attitude", action="append", default=None, metavar="NAME",
                   help="render in this named attitude (repeat, comma-separate, or 'all')")
    p.add_argument("--spp", type=int, default=None, metavar="N",
                   help="n for n x n samples per pixel")
    p.add_argument("--adaptive", action=argparse.BooleanOptionalAction, default=None,
                   help="adaptive supersampling (--no-adaptive: every pixel n x n)")
    p.add_argument("--fidelity", choices=["auto", "per_face", "per_sample"], default=None)
    p.add_argument("--tolerance", type=float, default=None, metavar="DEG",
                   help="auto fidelity tolerance, degrees")
    p.add_argument("--shadows", action=argparse.BooleanOptionalAction, default=None,
                   help="shadow rays (--no-shadows: off)")
    p.add_argument("--backend", choices=["auto", "bvh", "embree"], default=None)
    p.add_argument("--smooth", action=argparse.BooleanOptionalAction, default=None,
                   help="smooth shading with the meshes' shading normals")
    p.add_argument("--scale", type=float, default=None, metavar="PERCENT",
                   help="percentage of the render resolution (default: the scene's)")
    p.add_argument("--stem", default=None, help="output file stem (default: the scene's)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier render's files of the same stem (default: the "
                        "next free name <stem>_0001, ...)")

    from .lightcurve_ops import add_light_arguments

    add_light_arguments(p)


def attitude_names(scene: bpy.types.Scene, requested: list[str] | None) -> list[str | None]:
    """Attitude names from ``--attitude`` values ('all' = every one, sorted); [None] if none."""
    from . import attitude_ops

    if not requested:
        return [None]
    names: list[str] = []
    for item in requested:
        names += [n.strip() for n in item.split(",") if n.strip()]
    known = sorted({n for o in attitude_ops.attitude_objects(scene)
                    for n in attitude_ops.attitudes(o)})
    if "all" in names:
        if not known:
            raise LeopolError("--attitude all: the scene has no named attitudes")
        return list(known)
    for n in names:
        if n not in known:
            raise LeopolError(f"--attitude: attitude {n!r} is not defined (known: "
                              f"{', '.join(known) or 'none'})")
    return list(dict.fromkeys(names))


def check_cli_arguments(args) -> None:
    """Refuse ``--spp``, ``--tolerance``, ``--scale`` values the render settings would clamp
    (their own hard limits; LeopolError naming the flag, the range and the unit)."""
    from .cli import check_setting

    for flag, name in (("--spp", "samples"), ("--tolerance", "fidelity_tolerance_deg"),
                       ("--scale", "resolution_scale")):
        value = getattr(args, flag[2:])
        if value is not None:
            unit, hi = _OPTION_CHECKS[name]
            check_setting(flag, LeopolRenderSettings, name, value, unit, hi=hi)


def run_cli(args) -> int:
    """Open the file, then per attitude: set it and run the operator into its folder."""
    from . import cli
    from .lightcurve_ops import apply_light_arguments

    check_cli_arguments(args)
    scene = cli.open_blend(args.blend)
    apply_light_arguments(scene, args)
    names = attitude_names(scene, args.attitude)
    kwargs: dict[str, object] = {}
    for arg, prop in (("spp", "samples"), ("adaptive", "adaptive"), ("tolerance",
                      "fidelity_tolerance_deg"), ("shadows", "shadows"),
                      ("scale", "resolution_scale"), ("stem", "file_stem"),
                      ("smooth", "smooth_shading")):
        value = getattr(args, arg)
        if value is not None:
            kwargs[prop] = value
    for arg in ("fidelity", "backend"):
        if getattr(args, arg) is not None:
            kwargs[arg] = getattr(args, arg).upper()
    base = args.out
    if base:
        base = str(Path(base).expanduser().absolute())
    for name in names:
        if name is not None:
            status = cli.run_operator(bpy.ops.leopol.set_attitude, attitude=name)
            if status:
                return status
            common.console(f"render: attitude {name}")
        out = base
        if name is not None:
            root = base or bpy.path.abspath(scene.leopol.output_dir)
            from ..leopol_addon.io.transaction import check_name

            out = str(Path(root) / check_name(name, "--attitude (a sub-folder name)"))
        status = cli.run_operator(bpy.ops.leopol.render_polarization, output_dir=out,
                                  overwrite=bool(getattr(args, "overwrite", False)), **kwargs)
        if status:
            return status
    return 0

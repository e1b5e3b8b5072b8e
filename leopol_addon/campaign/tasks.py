"""Tasks: the spec expanded into (pass × variant), and the task itself.

:func:`expand` finds the passes of every satellite over every site in the window
(orbit/passes.py ``find_passes`` above ``min_el_deg``), lays each pass's epochs on the
``step_s`` grid from rise to set (clipped to the window; with ``visible_only`` only the
sunlit epochs with the Sun below ``max_sun_el_deg``, a pass without such epochs is dropped)
and crosses the passes with the variants (attitudes × materials × wavelengths), in a fixed
order, so a task index always means the same task. :func:`run_task` computes one task's light
curve exactly as ``leopol.render_light_curve`` does in Blender (pass geometry → scene
placement → hinge angles of Sun-tracking wings → imaging/lightcurve.py ``light_curve``): a pure
function of (scene, task) — and therefore of (scene, spec, task index).

``task_id``: 16 hex digits of SHA-256 over everything that determines the task's rows (TLE
lines, site, epochs, variant, wavelength, light-curve options, scene digest), so a resumed
campaign recognises its finished tasks and a changed spec or scene never reuses stale rows.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import LeopolError
from ..imaging.lightcurve import LightCurveOptions, light_curve
from ..orbit.passes import Observatory, find_passes, pass_geometry
from ..orbit.placement import scene_placement
from ..orbit.timescales import format_utc, time_grid
from ..orbit.tle import parse_tle
from .scene_file import PortableScene
from .spec import AttitudeVariant, CampaignSpec, MaterialVariant

#: Columns that describe the task (the same on every row of a task), then per-epoch geometry;
#: the light-curve columns (``LightCurve.columns()``) follow.
TASK_COLUMNS = ("task_id", "task_index", "satellite", "satnum", "site", "pass_index",
                "attitude", "attitude_mode", "material_variant", "wavelength_nm")
GEOMETRY_COLUMNS = ("epoch", "time_utc", "seconds", "az_deg", "el_deg", "range_km",
                    "phase_angle_deg", "sun_el_deg", "visible", "wing_angle_deg")


@dataclass(frozen=True)
class Pass:
    """One pass: satellite (TLE lines), site, its index among that pair's passes in the window,
    and the epochs (UTC datetime64[ns]) to compute."""

    satellite: str
    satnum: str
    line1: str
    line2: str
    site: Observatory
    index: int
    times: NDArray[np.datetime64]
    max_el_deg: float


@dataclass(frozen=True)
class Task:
    """One pass × one variant (attitude, material set, wavelength)."""

    index: int
    task_id: str
    pass_: Pass
    attitude: AttitudeVariant
    material: MaterialVariant
    wavelength_nm: float
    lightcurve: LightCurveOptions
    dut1_s: float
    min_el_deg: float
    max_sun_el_deg: float
    max_epoch_age_days: float | None
    image_epochs: tuple[int | str, ...] = ()

    @property
    def epochs(self) -> int:
        return len(self.pass_.times)

    def describe(self) -> str:
        p = self.pass_
        return (f"{p.satellite} over {p.site.name} pass {p.index + 1} "
                f"({format_utc(p.times[0], 's')}, {self.epochs} epochs), {self.attitude.name}, "
                f"{self.material.name}, {self.wavelength_nm:g} nm")


def _passes(spec: CampaignSpec) -> list[Pass]:
    w = spec.window
    out: list[Pass] = []
    for sat in spec.satellites:
        for site in spec.sites:
            try:
                events = find_passes(sat.tle, site, w.start, w.end, dut1_s=w.dut1_s,
                                     min_el_deg=w.min_el_deg, step_s=w.search_step_s,
                                     max_epoch_age_days=w.max_epoch_age_days)
            except LeopolError as err:
                raise spec.error(f"satellites[{sat.entry + 1}] {sat.tle.label} over "
                                 f"{site.name}: {err}", "satellites", sat.entry) from None
            for j, ev in enumerate(events):
                t0 = ev.rise if ev.rise is not None else w.start
                t1 = ev.set if ev.set is not None else w.end
                if not t1 > t0:
                    continue
                times = time_grid(t0, t1, w.step_s, max_epochs=1_000_000)
                if w.visible_only:
                    geo = pass_geometry(sat.tle, site, times, dut1_s=w.dut1_s,
                                        max_epoch_age_days=w.max_epoch_age_days,
                                        min_el_deg=w.min_el_deg,
                                        max_sun_el_deg=w.max_sun_el_deg)
                    times = times[geo.visible]
                if len(times) == 0:
                    continue
                out.append(Pass(sat.name, sat.tle.satnum, sat.tle.line1, sat.tle.line2, site, j,
                                times.astype("datetime64[ns]"), ev.max_el_deg))
    return out


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def expand(spec: CampaignSpec, scene_sha256: str) -> list[Task]:
    """All tasks of the spec in order (module docstring); LeopolError naming the [window]
    line when the window holds no pass with epochs to compute."""
    passes = _passes(spec)
    if not passes:
        w = spec.window
        raise spec.error(
            f"[window] {format_utc(w.start, 's')} to {format_utc(w.end, 's')} holds no pass "
            f"above {w.min_el_deg:g} deg" + (" with sunlit epochs in a dark sky"
                                            if w.visible_only else "")
            + " for any satellite and site: nothing to run", "window")
    lc = dataclasses.asdict(spec.lightcurve)
    w = spec.window
    tasks: list[Task] = []
    for p in passes:
        for att in spec.attitudes:
            for mat in spec.materials:
                for wl in spec.wavelengths_nm:
                    key = {"tle": [p.line1, p.line2], "site": dataclasses.asdict(p.site),
                           "t0": str(p.times[0]), "t1": str(p.times[-1]), "n": len(p.times),
                           "attitude": dataclasses.asdict(att), "material":
                           dataclasses.asdict(mat), "wavelength_nm": wl, "lightcurve": lc,
                           "scene": scene_sha256, "dut1_s": w.dut1_s,
                           "max_sun_el_deg": w.max_sun_el_deg, "min_el_deg": w.min_el_deg,
                           "images": list(spec.image_epochs)}
                    tasks.append(Task(len(tasks), _digest(key), p, att, mat, wl,
                                      spec.lightcurve, w.dut1_s, w.min_el_deg,
                                      w.max_sun_el_deg, w.max_epoch_age_days,
                                      spec.image_epochs))
    ids = [t.task_id for t in tasks]
    if len(set(ids)) != len(ids):
        raise spec.error("two tasks are identical (a variant listed twice?)", "materials")
    return tasks


@dataclass
class TaskResult:
    """One task's rows as named columns (equal length), with its rays and compute seconds;
    ``images``: (epoch, StokesImage) at the spec's ``image_epochs`` (orthographic
    integration-grid images, camera basis, S scaled by the sunlit fraction)."""

    columns: dict[str, NDArray | list]
    rays: int
    seconds: float
    images: list = dataclasses.field(default_factory=list)

    @property
    def rows(self) -> int:
        return len(self.columns["epoch"])


def run_task(scene: PortableScene, task: Task) -> TaskResult:
    """The task's light curve (module docstring): one row per epoch."""
    t_start = time.perf_counter()
    p = task.pass_
    tle = parse_tle(p.line1, p.line2, p.satellite)
    geo = pass_geometry(tle, p.site, p.times, dut1_s=task.dut1_s, attitude=task.attitude.spec(),
                        max_epoch_age_days=task.max_epoch_age_days, min_el_deg=task.min_el_deg,
                        max_sun_el_deg=task.max_sun_el_deg)
    pl = scene_placement(geo, scene.model_to_body)
    art = scene.with_optics(task.material.optics(scene, task.wavelength_nm))
    angles = None
    if art.hinges and pl.wing_angle_rad is not None:
        angles = np.stack([pl.wing_angle_rad - t0 for t0 in scene.hinge_theta0_rad], axis=1)
    lc = light_curve(art, pl.k_s, pl.k_v, sunlit_fraction=geo.sunlit_fraction,
                     hinge_angles=angles, options=task.lightcurve,
                     camera_rotations=pl.camera_rotation_body)
    n = len(lc)
    images = []
    for e in image_epoch_indices(task.image_epochs, geo.el_deg):
        got = []
        light_curve(art, pl.k_s[e:e + 1], pl.k_v[e:e + 1],
                    sunlit_fraction=geo.sunlit_fraction[e:e + 1],
                    hinge_angles=None if angles is None else angles[e:e + 1],
                    options=task.lightcurve, camera_rotations=pl.camera_rotation_body[e:e + 1],
                    first_epoch=e, on_image=lambda _i, im, got=got: got.append(im))
        for im in got:
            im.metadata.update(time_utc=geo.time[e], epoch=e, satellite=p.satellite,
                               site=p.site.name, attitude=task.attitude.name,
                               material_variant=task.material.name,
                               wavelength_nm=task.wavelength_nm, task_id=task.task_id,
                               k_s_body=pl.k_s[e].tolist(), k_v_body=pl.k_v[e].tolist())
            images.append((e, im))
    seconds = (np.asarray(geo.epochs.utc) - p.times[0]).astype(np.int64) / 1e9
    cols: dict[str, NDArray | list] = {
        "task_id": [task.task_id] * n, "task_index": np.full(n, task.index, np.int32),
        "satellite": [p.satellite] * n, "satnum": [p.satnum] * n, "site": [p.site.name] * n,
        "pass_index": np.full(n, p.index, np.int32), "attitude": [task.attitude.name] * n,
        "attitude_mode": [task.attitude.mode] * n,
        "material_variant": [task.material.name] * n,
        "wavelength_nm": np.full(n, task.wavelength_nm),
        "epoch": np.arange(n, dtype=np.int32),
        "time_utc": np.asarray(geo.epochs.utc, dtype="datetime64[ns]"), "seconds": seconds,
        "az_deg": geo.az_deg, "el_deg": geo.el_deg, "range_km": geo.range_km,
        "phase_angle_deg": geo.phase_angle_deg, "sun_el_deg": geo.sun_el_deg,
        "visible": np.asarray(geo.visible, bool),
        "wing_angle_deg": (np.full(n, np.nan) if geo.wing_angle_deg is None
                           else np.asarray(geo.wing_angle_deg, float)),
    }
    for name, values in lc.columns().items():  # generic: new light-curve columns travel
        if name in cols:
            raise LeopolError(f"light-curve column {name!r} clashes with a task column")
        cols[name] = values
    return TaskResult(cols, lc.rays_total, time.perf_counter() - t_start, images)


def image_epoch_indices(selection: tuple[int | str, ...], el_deg: NDArray) -> list[int]:
    """Epoch indices of ``image_epochs`` in a pass of ``len(el_deg)`` epochs: integers
    (negative from the end; out of range: skipped) and "culmination" (highest elevation),
    sorted, each once."""
    n = len(el_deg)
    out = set()
    for s in selection:
        if s == "culmination":
            out.add(int(np.argmax(el_deg)))
        elif -n <= int(s) < n:
            out.add(int(s) % n)
    return sorted(out)


def plan_rows(tasks: list[Task]) -> dict[str, Any]:
    """Totals of a plan: tasks, passes, epochs."""
    return {"tasks": len(tasks), "passes": len({(t.pass_.satellite, t.pass_.site.name,
                                                 t.pass_.index) for t in tasks}),
            "epochs": int(sum(t.epochs for t in tasks))}

"""The campaign spec: one TOML file (``tomllib``), validated before anything starts.

Every problem is a :class:`LeopolError` that names the spec file and line
(``spec.toml:12: [window] end ...``); the CLI turns it into exit status 2. The keys
(docs/campaigns.md has the full reference)::

    version = 1                     # spec format version
    name = "week"                   # campaign name (reports)
    scene = "sat.leopol-scene.npz"  # portable scene (scene_file.py), relative to the spec
    output = "out/week"             # result folder, relative to the spec
    wavelengths_nm = [550.0]        # one task axis; each value is passed through as a value

    [window]   start, end (UTC ISO 8601), step_s (epoch step in a pass, s), min_el_deg,
               visible_only (keep sunlit epochs with the Sun below max_sun_el_deg),
               max_sun_el_deg, search_step_s (pass finder sampling), dut1_s,
               max_epoch_age_days (0: no limit)
    [[satellites]]  tle (file, relative to the spec; or "scene": the scene's sample TLEs),
                    names (list; default: every set in the file)
    [[sites]]       preset (observatories.json name) | name, lat_deg, lon_deg, height_m
    [[attitudes]]   name, mode (nadir | sun_pointing | inertial), quaternion_wxyz (inertial),
                    wing_limit_deg
    [[materials]]   name; set = { <scene material> = "<preset>" | { preset = ..., n = ...,
                    k = ..., sigma = ..., diffuse_albedo = ... } }; grid = { material = ...,
                    n = [...], k = [...], sigma = [...], diffuse_albedo = [...] } (one variant
                    per combination); no set/grid: the scene as exported
    [lightcurve]    method, pixels_across, samples, max_face_samples, seed, shadows, smith,
                    diffuse (imaging/lightcurve.py LightCurveOptions)
    [outputs]       image_epochs: Stokes EXR images at these epochs of every task (indices in
                    the pass, negative from its end, or "culmination"); default none

Variants are attitudes × materials × wavelengths; a task is one pass × one variant.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import LeopolError
from ..imaging.lightcurve import LightCurveOptions
from ..optics.materials import get_material, list_materials
from ..optics.pbrdf import PBRDFOptions
from ..optics.spec import SurfaceOptics
from ..orbit.attitude import AttitudeSpec
from ..orbit.passes import Observatory, get_observatory
from ..orbit.timescales import parse_utc
from ..orbit.tle import TLE, load_tle_file, parse_tle, select_tle
from .scene_file import PortableScene, load_scene

try:  # Python >= 3.11; Blender 3.4-4.0 bundle 3.10 (the campaign runner needs 3.11 or tomli)
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - depends on the interpreter
    try:
        import tomli as tomllib  # type: ignore[no-redef]
    except ModuleNotFoundError:
        tomllib = None  # type: ignore[assignment]

SPEC_VERSION = 1
#: Fields of the core's optics type a material variant may set (generic: fields added to
#: SurfaceOptics later become settable without a change here).
OPTICS_FIELDS = tuple(f.name for f in dataclasses.fields(SurfaceOptics) if f.name != "name")
CAMPAIGN_MODES = ("nadir", "sun_pointing", "inertial")

_TOP = {"version", "name", "scene", "output", "wavelengths_nm", "window", "satellites",
        "sites", "attitudes", "materials", "lightcurve", "outputs"}
_WINDOW = {"start", "end", "step_s", "min_el_deg", "visible_only", "max_sun_el_deg",
           "search_step_s", "dut1_s", "max_epoch_age_days"}
_SAT = {"tle", "names"}
_SITE = {"preset", "name", "lat_deg", "lon_deg", "height_m"}
_ATT = {"name", "mode", "quaternion_wxyz", "wing_limit_deg"}
_MAT = {"name", "set", "grid"}
_OUT = {"image_epochs"}
_LC = {f.name for f in dataclasses.fields(LightCurveOptions) if f.name != "pbrdf"} | {
    "smith", "diffuse"}


# --------------------------------------------------------------------------- line numbers
_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"^\s*(\"[^\"]*\"|'[^']*'|[A-Za-z0-9_\-]+)\s*=")


def line_map(text: str) -> dict[tuple, int]:
    """1-based line of each table header and key: ``("window",)``, ``("window", "end")``,
    ``("attitudes", 2)``, ``("attitudes", 2, "mode")``, ``("scene",)``."""
    lines: dict[tuple, int] = {}
    counts: dict[str, int] = {}
    current: tuple = ()
    depth = 0  # bracket depth of a multi-line array value
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0] if '"' not in raw and "'" not in raw else raw
        if depth == 0:
            m = _HEADER.match(line)
            if m and "=" not in line:
                name = m.group(2).strip().strip("\"'")
                if m.group(1) == "[[":
                    counts[name] = counts.get(name, -1) + 1
                    current = (*name.split("."), counts[name]) if "." not in name else \
                        (name.split(".")[0], counts.get(name.split(".")[0], 0),
                         *name.split(".")[1:])
                else:
                    parts = name.split(".")
                    if parts[0] in counts and len(parts) > 1:  # [materials.set] of the last
                        current = (parts[0], counts[parts[0]], *parts[1:])
                    else:
                        current = tuple(parts)
                lines.setdefault(current, no)
                continue
            k = _KEY.match(line)
            if k:
                lines.setdefault((*current, k.group(1).strip("\"'")), no)
        depth += line.count("[") - line.count("]") if depth or _KEY.match(line) else 0
        depth = max(depth, 0)
    return lines


class _Where:
    """Builds ``file:line: message`` errors from key paths."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.lines = line_map(text)

    def line(self, *key: Any) -> int | None:
        k = tuple(key)
        while k:
            if k in self.lines:
                return self.lines[k]
            k = k[:-1]
        return None

    def error(self, message: str, *key: Any) -> LeopolError:
        no = self.line(*key)
        return LeopolError(f"{self.path.name}:{no if no else '?'}: {message}")


def _label(key: tuple) -> str:
    out = []
    for k in key:
        if isinstance(k, int):
            out[-1] = f"{out[-1]}[{k + 1}]"
        else:
            out.append(str(k))
    return ".".join(out)


# --------------------------------------------------------------------------- the spec types
@dataclass(frozen=True)
class Window:
    """The time window: UTC ``start``/``end`` (datetime64[ns]), ``step_s`` (s, epochs in a
    pass), ``min_el_deg``, ``visible_only``, ``max_sun_el_deg``, ``search_step_s``,
    ``dut1_s``, ``max_epoch_age_days`` (None: no limit)."""

    start: np.datetime64
    end: np.datetime64
    step_s: float = 10.0
    min_el_deg: float = 10.0
    visible_only: bool = True
    max_sun_el_deg: float = -6.0
    search_step_s: float = 30.0
    dut1_s: float = 0.0
    max_epoch_age_days: float | None = 30.0


@dataclass(frozen=True)
class Satellite:
    """One TLE to fly; ``entry``: its [[satellites]] index (for messages)."""

    tle: TLE
    entry: int

    @property
    def name(self) -> str:
        return self.tle.name or f"#{self.tle.satnum}"


@dataclass(frozen=True)
class AttitudeVariant:
    """A named attitude hypothesis (orbit/attitude.py modes without ``blender``)."""

    name: str
    mode: str
    quaternion_wxyz: tuple[float, float, float, float] | None = None
    wing_limit_deg: float = 180.0

    def spec(self) -> AttitudeSpec:
        return AttitudeSpec(self.mode, quaternion_wxyz=self.quaternion_wxyz,
                            wing_limit_deg=self.wing_limit_deg)


@dataclass(frozen=True)
class MaterialOverride:
    """Replace one scene material's optics: from ``preset`` (library key, at the task's
    wavelength, its sigma and albedo) and/or explicit SurfaceOptics ``values``."""

    material: str
    preset: str | None = None
    values: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class MaterialVariant:
    """A named material set: overrides of some scene materials (none: as exported)."""

    name: str
    overrides: tuple[MaterialOverride, ...] = ()

    def optics(self, scene: PortableScene, wavelength_nm: float) -> tuple[SurfaceOptics, ...]:
        """The scene's optics with this variant applied at ``wavelength_nm`` (nm).

        A material keeps its exported values, except that a preset material at another
        wavelength than the export's re-reads n and k from its preset; then the override's
        preset (n, k at the wavelength, its sigma and albedo), then its explicit values."""
        by_name = {o.material: o for o in self.overrides}
        out = []
        for entry in scene.materials:
            o = entry.optics
            ov = by_name.get(entry.name)
            if entry.preset and not math.isclose(wavelength_nm, scene.wavelength_nm) and (
                    ov is None or ov.preset is None):
                n, k = get_material(entry.preset).nk(wavelength_nm)
                o = dataclasses.replace(o, n=float(n), k=float(k))
            if ov is None:
                out.append(o)
                continue
            if ov.preset is not None:
                m = get_material(ov.preset)
                n, k = m.nk(wavelength_nm)
                o = dataclasses.replace(o, n=float(n), k=float(k), sigma=float(m.sigma),
                                        diffuse_albedo=float(m.diffuse_albedo))
            if ov.values:
                o = dataclasses.replace(o, **dict(ov.values))
            out.append(o)
        return tuple(out)


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign spec (module docstring). ``digest``: SHA-256 of the spec text."""

    path: Path
    name: str
    scene_path: Path
    output: Path
    window: Window
    satellites: tuple[Satellite, ...]
    sites: tuple[Observatory, ...]
    attitudes: tuple[AttitudeVariant, ...]
    materials: tuple[MaterialVariant, ...]
    wavelengths_nm: tuple[float, ...]
    lightcurve: LightCurveOptions
    digest: str
    image_epochs: tuple[int | str, ...] = ()
    where: _Where = dataclasses.field(repr=False, compare=False, default=None)  # type: ignore

    def error(self, message: str, *key: Any) -> LeopolError:
        return self.where.error(message, *key)


# --------------------------------------------------------------------------- parsing
def _check_keys(where: _Where, table: Any, allowed: set[str], key: tuple) -> dict:
    if not isinstance(table, dict):
        raise where.error(f"{_label(key)} must be a table", *key)
    for k in table:
        if k not in allowed:
            place = f"[{_label(key)}]" if key else "the top level"
            raise where.error(f"unknown key {k!r} in {place} (known: "
                              f"{', '.join(sorted(allowed))})", *key, k)
    return table


def _number(where: _Where, table: dict, key: tuple, name: str, default: float | None, *,
            lo: float = -math.inf, hi: float = math.inf, integer: bool = False) -> Any:
    if name not in table:
        if default is None:
            raise where.error(f"{_label(key)}: {name} is required", *key)
        return default
    v = table[name]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or (integer and int(v) != v):
        raise where.error(f"{_label((*key, name))} must be a {'whole ' if integer else ''}"
                          f"number (got {v!r})", *key, name)
    if not lo <= v <= hi:
        raise where.error(f"{_label((*key, name))} must be in [{lo:g}, {hi:g}] (got {v!r})",
                          *key, name)
    return int(v) if integer else float(v)


def _bool(where: _Where, table: dict, key: tuple, name: str, default: bool) -> bool:
    v = table.get(name, default)
    if not isinstance(v, bool):
        raise where.error(f"{_label((*key, name))} must be true or false (got {v!r})", *key, name)
    return v


def _string(where: _Where, table: dict, key: tuple, name: str, default: str | None) -> str:
    if name not in table:
        if default is None:
            raise where.error(f"{_label(key) or 'the spec'}: {name} is required", *key)
        return default
    v = table[name]
    if not isinstance(v, str) or not v.strip():
        raise where.error(f"{_label((*key, name))} must be a non-empty string (got {v!r})",
                          *key, name)
    return v.strip()


def _list(where: _Where, data: dict, name: str) -> list:
    v = data.get(name)
    if v is None:
        raise where.error(f"[[{name}]]: at least one entry is required", name)
    if not isinstance(v, list) or not v:
        raise where.error(f"{name} must be a non-empty array of tables", name)
    return v


def _window(where: _Where, data: dict) -> Window:
    key = ("window",)
    w = _check_keys(where, data.get("window", None) if "window" in data else
                    _missing(where, "[window] is required"), _WINDOW, key)
    times = {}
    for name in ("start", "end"):
        text = w.get(name)
        if text is None:
            raise where.error(f"[window] {name} is required", *key)
        try:
            times[name] = parse_utc(str(text), name)
        except LeopolError as err:
            raise where.error(f"[window] {err}", *key, name) from None
    if not times["end"] > times["start"]:
        raise where.error(f"[window] is empty: end {w['end']} is not after start {w['start']}",
                          *key, "end")
    age = _number(where, w, key, "max_epoch_age_days", 30.0, lo=0.0)
    return Window(
        times["start"], times["end"],
        step_s=_number(where, w, key, "step_s", 10.0, lo=1e-3, hi=86400.0),
        min_el_deg=_number(where, w, key, "min_el_deg", 10.0, lo=-90.0, hi=90.0),
        visible_only=_bool(where, w, key, "visible_only", True),
        max_sun_el_deg=_number(where, w, key, "max_sun_el_deg", -6.0, lo=-90.0, hi=90.0),
        search_step_s=_number(where, w, key, "search_step_s", 30.0, lo=1.0, hi=600.0),
        dut1_s=_number(where, w, key, "dut1_s", 0.0, lo=-0.9, hi=0.9),
        max_epoch_age_days=age if age > 0 else None)


def _missing(where: _Where, message: str) -> Any:
    raise where.error(message)


def _satellites(where: _Where, data: dict, base: Path, scene: PortableScene
                ) -> tuple[Satellite, ...]:
    out: list[Satellite] = []
    for i, entry in enumerate(_list(where, data, "satellites")):
        key = ("satellites", i)
        e = _check_keys(where, entry, _SAT, key)
        src = _string(where, e, key, "tle", None)
        try:
            if src == "scene":
                if not scene.tles:
                    raise LeopolError("the scene file carries no TLEs")
                tles = [parse_tle(l1, l2, name, source="scene") for name, l1, l2 in scene.tles]
            else:
                p = Path(src)
                tles = load_tle_file(p if p.is_absolute() else base / p)
        except LeopolError as err:
            raise where.error(f"satellites[{i + 1}].tle: {err}", *key, "tle") from None
        except OSError as err:
            raise where.error(f"satellites[{i + 1}].tle: cannot read {src!r} ({err})",
                              *key, "tle") from None
        names = e.get("names")
        if names is None:
            chosen = tles
        else:
            if not isinstance(names, list) or not names or \
                    not all(isinstance(n, str) for n in names):
                raise where.error(f"satellites[{i + 1}].names must be a non-empty list of "
                                  "strings", *key, "names")
            try:
                chosen = [select_tle(tles, n) for n in names]
            except LeopolError as err:
                raise where.error(f"satellites[{i + 1}].names: {err}", *key, "names") from None
        out.extend(Satellite(t, i) for t in chosen)
    labels = [s.tle.label for s in out]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise where.error(f"satellites: {', '.join(dup)} listed more than once", "satellites")
    return tuple(out)


def _sites(where: _Where, data: dict) -> tuple[Observatory, ...]:
    out = []
    for i, entry in enumerate(_list(where, data, "sites")):
        key = ("sites", i)
        e = _check_keys(where, entry, _SITE, key)
        try:
            if "preset" in e:
                if set(e) - {"preset"}:
                    raise LeopolError("give either preset or name/lat_deg/lon_deg/height_m")
                out.append(get_observatory(_string(where, e, key, "preset", None)))
            else:
                out.append(Observatory(
                    _string(where, e, key, "name", None),
                    _number(where, e, key, "lat_deg", None), _number(where, e, key, "lon_deg",
                                                                      None),
                    _number(where, e, key, "height_m", 0.0)))
        except LeopolError as err:
            if str(err).startswith(where.path.name):
                raise
            raise where.error(f"sites[{i + 1}]: {err}", *key) from None
    names = [s.name for s in out]
    if len(set(names)) != len(names):
        raise where.error("sites: two sites have the same name", "sites")
    return tuple(out)


def _names_unique(where: _Where, items: list, table: str) -> None:
    seen: dict[str, int] = {}
    for i, it in enumerate(items):
        if it.name in seen:
            raise where.error(f"{table}[{i + 1}]: name {it.name!r} is already used by "
                              f"{table}[{seen[it.name] + 1}]", table, i, "name")
        seen[it.name] = i


def _attitudes(where: _Where, data: dict) -> tuple[AttitudeVariant, ...]:
    out = []
    for i, entry in enumerate(_list(where, data, "attitudes")):
        key = ("attitudes", i)
        e = _check_keys(where, entry, _ATT, key)
        mode = _string(where, e, key, "mode", None)
        if mode not in CAMPAIGN_MODES:
            extra = (" ('blender' follows a Blender animation: export an inertial quaternion "
                     "instead)" if mode == "blender" else "")
            raise where.error(f"attitudes[{i + 1}].mode must be one of "
                              f"{', '.join(CAMPAIGN_MODES)} (got {mode!r}){extra}",
                              *key, "mode")
        q = e.get("quaternion_wxyz")
        if mode == "inertial" and q is None:
            raise where.error(f"attitudes[{i + 1}]: mode 'inertial' needs quaternion_wxyz",
                              *key, "mode")
        if q is not None and mode != "inertial":
            raise where.error(f"attitudes[{i + 1}]: quaternion_wxyz is only for mode "
                              "'inertial'", *key, "quaternion_wxyz")
        if q is not None and (not isinstance(q, list) or len(q) != 4 or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in q)):
            raise where.error(f"attitudes[{i + 1}].quaternion_wxyz must be 4 numbers",
                              *key, "quaternion_wxyz")
        v = AttitudeVariant(_string(where, e, key, "name", mode), mode,
                            None if q is None else tuple(float(x) for x in q),
                            _number(where, e, key, "wing_limit_deg", 180.0, lo=0.0, hi=180.0))
        try:
            v.spec()
        except LeopolError as err:
            raise where.error(f"attitudes[{i + 1}]: {err}", *key) from None
        out.append(v)
    _names_unique(where, out, "attitudes")
    return tuple(out)


def _override(where: _Where, scene: PortableScene, key: tuple, material: str, value: Any,
              wavelengths: tuple[float, ...]) -> MaterialOverride:
    label = f"{_label(key)}: material {material!r}"
    if material not in scene.material_names:
        raise where.error(f"{label} is not in the scene (its materials: "
                          f"{', '.join(scene.material_names)})", *key)
    preset, values = None, {}
    if isinstance(value, str):
        preset = value
    elif isinstance(value, dict):
        for k, x in value.items():
            if k == "preset":
                preset = x if isinstance(x, str) else _missing(
                    where, f"{label}: preset must be a string")
            elif k in OPTICS_FIELDS:
                if isinstance(x, bool) or not isinstance(x, (int, float)):
                    raise where.error(f"{label}: {k} must be a number (got {x!r})", *key)
                values[k] = float(x)
            else:
                raise where.error(f"{label}: unknown key {k!r} (known: preset, "
                                  f"{', '.join(OPTICS_FIELDS)})", *key)
    else:
        raise where.error(f"{label}: give a preset name or a table", *key)
    if preset is not None and preset not in list_materials():
        raise where.error(f"{label}: unknown preset {preset!r} (known: "
                          f"{', '.join(list_materials())})", *key)
    ov = MaterialOverride(material, preset, tuple(sorted(values.items())))
    return ov


def _materials(where: _Where, data: dict, scene: PortableScene,
               wavelengths: tuple[float, ...]) -> tuple[MaterialVariant, ...]:
    if "materials" not in data:
        default = MaterialVariant("as_exported")
        for wl in wavelengths:
            try:
                default.optics(scene, wl)
            except LeopolError as err:
                raise where.error(f"wavelengths_nm: {wl:g} nm for the scene's materials: "
                                  f"{err}", "wavelengths_nm") from None
        return (default,)
    out: list[MaterialVariant] = []
    for i, entry in enumerate(_list(where, data, "materials")):
        key = ("materials", i)
        e = _check_keys(where, entry, _MAT, key)
        name = _string(where, e, key, "name", None)
        base: list[MaterialOverride] = []
        if "set" in e:
            s = e["set"]
            if not isinstance(s, dict) or not s:
                raise where.error(f"materials[{i + 1}].set must be a non-empty table",
                                  *key, "set")
            base = [_override(where, scene, (*key, "set"), m, v, wavelengths)
                    for m, v in s.items()]
        if "grid" not in e:
            out.append(MaterialVariant(name, tuple(base)))
            continue
        g = e["grid"]
        gkey = (*key, "grid")
        if not isinstance(g, dict) or "material" not in g:
            raise where.error(f"materials[{i + 1}].grid needs material = <scene material> and "
                              "value lists", *gkey)
        axes = {k: v for k, v in g.items() if k != "material"}
        for k, v in axes.items():
            if k not in OPTICS_FIELDS:
                raise where.error(f"materials[{i + 1}].grid: unknown key {k!r} (known: "
                                  f"material, {', '.join(OPTICS_FIELDS)})", *gkey)
            if not isinstance(v, list) or not v or not all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
                raise where.error(f"materials[{i + 1}].grid.{k} must be a non-empty list of "
                                  "numbers", *gkey)
        if not axes:
            raise where.error(f"materials[{i + 1}].grid has no value lists", *gkey)
        names = sorted(axes)
        for combo in itertools.product(*(axes[k] for k in names)):
            values = dict(zip(names, combo, strict=True))
            tag = ",".join(f"{k}={values[k]:g}" for k in names)
            ov = _override(where, scene, gkey, str(g["material"]), values, wavelengths)
            rest = [b for b in base if b.material != ov.material]
            out.append(MaterialVariant(f"{name}[{tag}]", (*rest, ov)))
    _names_unique(where, out, "materials")
    # an impossible variant fails here, not on a worker: evaluate every one at every wavelength
    for i, v in enumerate(out):
        for wl in wavelengths:
            try:
                v.optics(scene, wl)
            except (LeopolError, TypeError) as err:
                entry = next((j for j, e in enumerate(data["materials"])
                              if e.get("name") == v.name.split("[")[0]), i)
                part = "grid" if "[" in v.name else "set"
                raise where.error(f"materials: variant {v.name!r} at {wl:g} nm: {err}",
                                  "materials", entry, part) from None
    return tuple(out)


def _lightcurve(where: _Where, data: dict) -> LightCurveOptions:
    """LightCurveOptions from [lightcurve]: every field of the dataclass except ``pbrdf``
    (generic, so options added to the core later are settable without a change here; a value
    must have its default's type), plus ``smith`` and ``diffuse`` for the pBRDF options."""
    key = ("lightcurve",)
    t = _check_keys(where, data.get("lightcurve", {}), _LC, key)
    d = LightCurveOptions()
    values: dict[str, Any] = {}
    for name, v in t.items():
        if name in ("smith", "diffuse"):
            continue
        default = getattr(d, name)
        kind = type(default) if default is not None else int
        ok = (isinstance(v, bool) if kind is bool else
              (isinstance(v, (int, float)) and not isinstance(v, bool)
               and (kind is float or float(v).is_integer()))
              if kind in (int, float) else isinstance(v, kind))
        if not ok:
            what = {bool: "true or false", int: "a whole number", float: "a number",
                    str: "a string"}.get(kind, kind.__name__)
            raise where.error(f"lightcurve.{name} must be {what} (got {v!r})", *key, name)
        values[name] = int(v) if kind is int else float(v) if kind is float else v
    try:
        return LightCurveOptions(**values, pbrdf=PBRDFOptions(
            shadowing="smith" if _bool(where, t, key, "smith", False) else "none",
            diffuse=_bool(where, t, key, "diffuse", False)))
    except LeopolError as err:
        if str(err).startswith(where.path.name):
            raise
        bad = next((k for k in values if k in str(err)), None)
        raise where.error(f"[lightcurve] {err}", *key, *((bad,) if bad else ())) from None


def _outputs(where: _Where, data: dict) -> tuple[int | str, ...]:
    key = ("outputs",)
    t = _check_keys(where, data.get("outputs", {}), _OUT, key)
    v = t.get("image_epochs", [])
    if not isinstance(v, list) or not all(
            (isinstance(x, int) and not isinstance(x, bool)) or x == "culmination" for x in v):
        raise where.error(f"outputs.image_epochs must be a list of epoch indices (negative: "
                          f"from the pass's end) or \"culmination\" (got {v!r})",
                          *key, "image_epochs")
    return tuple(dict.fromkeys(v))


def _wavelengths(where: _Where, data: dict, scene: PortableScene) -> tuple[float, ...]:
    v = data.get("wavelengths_nm", [scene.wavelength_nm])
    if not isinstance(v, list) or not v or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and x > 0 for x in v):
        raise where.error(f"wavelengths_nm must be a non-empty list of positive numbers (nm) "
                          f"(got {v!r})", "wavelengths_nm")
    if len(set(v)) != len(v):
        raise where.error("wavelengths_nm lists a wavelength twice", "wavelengths_nm")
    return tuple(float(x) for x in v)


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign spec (module docstring); LeopolError naming the line."""
    path = Path(path).resolve()
    if tomllib is None:
        raise LeopolError("campaign specs need Python 3.11+ (tomllib) or the tomli package")
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise LeopolError(f"campaign spec {str(path)!r}: cannot read ({err.strerror})") from None
    try:
        text = raw.decode("utf-8")
        data = tomllib.loads(text)
    except UnicodeDecodeError:
        raise LeopolError(f"{path.name}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as err:
        raise LeopolError(f"{path.name}: not valid TOML: {err}") from None
    where = _Where(path, text)
    _check_keys(where, data, _TOP, ())
    version = data.get("version", SPEC_VERSION)
    if version != SPEC_VERSION:
        raise where.error(f"version {version!r} is not supported (this leopol reads "
                          f"version {SPEC_VERSION})", "version")
    base = path.parent
    scene_text = _string(where, data, (), "scene", None)
    scene_path = Path(scene_text) if Path(scene_text).is_absolute() else base / scene_text
    try:
        scene = load_scene(scene_path)
    except LeopolError as err:
        raise where.error(f"scene: {err}", "scene") from None
    out_text = _string(where, data, (), "output", None)
    output = Path(out_text) if Path(out_text).is_absolute() else base / out_text
    window = _window(where, data)
    wavelengths = _wavelengths(where, data, scene)
    return CampaignSpec(
        path=path, name=_string(where, data, (), "name", path.stem), scene_path=scene_path,
        output=output, window=window, satellites=_satellites(where, data, base, scene),
        sites=_sites(where, data), attitudes=_attitudes(where, data),
        materials=_materials(where, data, scene, wavelengths), wavelengths_nm=wavelengths,
        lightcurve=_lightcurve(where, data), digest=hashlib.sha256(raw).hexdigest(),
        image_epochs=_outputs(where, data), where=where)

"""The portable scene: what the core needs from a Blender scene, in one versioned file.

A campaign's workers do not run Blender: the scene is exported once (operators/campaign_ops.py
from the current Orbit settings, or :func:`save_scene` from numpy) and every worker loads it
with numpy alone.

Format ``leopol-scene`` version :data:`FORMAT_VERSION` — one uncompressed ``.npz`` (numpy's zip
of ``.npy`` arrays; docs/campaigns.md):

* ``header``: uint8 array, UTF-8 JSON: ``format``, ``version``, ``units`` ("m"), ``frame``
  ("body": the satellite's body frame of orbit/attitude.py), ``model_to_body`` (3×3, the
  model-axes rotation C of the export: body = C · model), ``wavelength_nm`` of the export,
  ``object_names``, ``materials`` (one entry per optics index: ``name``, ``optics_type``
  ("SurfaceOptics"), ``optics`` (that dataclass's fields, generically, so fields added later
  travel without a format change), ``preset`` (the library key the material's n and k come
  from, or null for typed constants: a campaign at another wavelength re-reads the preset),
  ``settings`` (the Blender material's full leopol property group as exported, informative)),
  ``hinges`` (``name``, ``pivot`` m, ``axis``, ``theta0_rad``: the wing angle of the exported
  pose, orbit/attitude.py), ``tles`` (sample TLEs: ``[name, line1, line2]``), ``observatories``
  (``name``, ``lat_deg``, ``lon_deg``, ``height_m``), ``source`` (free text: the .blend file),
  ``sha256``;
* arrays ``vertices`` (V, 3) float64 m, ``triangles`` (T, 3) int64, ``material_index``,
  ``face_index``, ``object_index`` (T,) int64, ``hinge_<i>`` (vertex indices of hinge i).

``sha256`` is the SHA-256 of the canonical content (:func:`content_digest`: the header without
``sha256``, as sorted JSON, then each array's name, dtype, shape and bytes in name order); a
load recomputes it and refuses a file that does not match. Workers cache a loaded scene by it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import LeopolError
from ..imaging.lightcurve import ArticulatedGeometry, Hinge
from ..imaging.scene import SceneGeometry
from ..optics.spec import SurfaceOptics
from ..orbit.passes import Observatory
from ._atomic import write_atomic

FORMAT = "leopol-scene"
FORMAT_VERSION = 1
SUFFIX = ".leopol-scene.npz"

_OPTICS_TYPES: dict[str, type] = {"SurfaceOptics": SurfaceOptics}


@dataclass(frozen=True)
class MaterialEntry:
    """One optics entry: the core's optics at the export wavelength, where they came from."""

    optics: SurfaceOptics
    preset: str | None = None
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.optics.name


@dataclass(frozen=True)
class PortableScene:
    """A satellite in its body frame with its materials, hinges, sample TLEs and sites.

    ``geometry``: :class:`ArticulatedGeometry` (body frame, metres; ``geometry.base.materials``
    are ``materials[i].optics``). ``hinge_theta0_rad``: per hinge, the wing angle of the
    exported pose (a task turns hinge i by ``wing_angle − theta0``). ``model_to_body`` (3, 3).
    ``tles``: ``(name, line1, line2)``. ``sha256``: content digest (module docstring).
    """

    geometry: ArticulatedGeometry
    materials: tuple[MaterialEntry, ...]
    hinge_theta0_rad: tuple[float, ...] = ()
    model_to_body: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    wavelength_nm: float = 550.0
    tles: tuple[tuple[str, str, str], ...] = ()
    observatories: tuple[Observatory, ...] = ()
    source: str = ""
    sha256: str = ""

    def __post_init__(self) -> None:
        if len(self.materials) != len(self.geometry.base.materials):
            raise LeopolError("portable scene: one material entry per optics index expected")
        if len(self.hinge_theta0_rad) != len(self.geometry.hinges):
            raise LeopolError("portable scene: one theta0 per hinge expected")

    @property
    def material_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.materials)

    def with_optics(self, optics: tuple[SurfaceOptics, ...]) -> ArticulatedGeometry:
        """The geometry with its materials replaced (same order and count)."""
        if len(optics) != len(self.materials):
            raise LeopolError(f"{len(self.materials)} materials expected (got {len(optics)})")
        b = self.geometry.base
        base = SceneGeometry(b.vertices, b.triangles, b.material_index, tuple(optics),
                             b.face_index, b.object_index, b.object_names)
        return ArticulatedGeometry(base, self.geometry.hinges)


def _optics_record(o: SurfaceOptics) -> dict[str, Any]:
    return {f.name: getattr(o, f.name) for f in dataclasses.fields(o)}


def _canonical_header(header: dict[str, Any]) -> bytes:
    h = {k: v for k, v in header.items() if k != "sha256"}
    return json.dumps(h, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def content_digest(header: dict[str, Any], arrays: dict[str, NDArray]) -> str:
    """SHA-256 (hex) of the canonical content (module docstring)."""
    h = hashlib.sha256(_canonical_header(header))
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _to_jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _to_jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_to_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


def scene_content(scene: PortableScene) -> tuple[dict[str, Any], dict[str, NDArray]]:
    """(header without sha256, arrays) of a scene (module docstring)."""
    b = scene.geometry.base
    header = {
        "format": FORMAT, "version": FORMAT_VERSION, "units": "m", "frame": "body",
        "model_to_body": np.asarray(scene.model_to_body, dtype=float).tolist(),
        "wavelength_nm": float(scene.wavelength_nm),
        "object_names": list(b.object_names),
        "materials": [{"name": m.name, "optics_type": type(m.optics).__name__,
                       "optics": _optics_record(m.optics), "preset": m.preset,
                       "settings": _to_jsonable(m.settings)} for m in scene.materials],
        "hinges": [{"name": h.name, "pivot": h.pivot.tolist(), "axis": h.axis.tolist(),
                    "theta0_rad": float(t)}
                   for h, t in zip(scene.geometry.hinges, scene.hinge_theta0_rad, strict=True)],
        "tles": [list(t) for t in scene.tles],
        "observatories": [{"name": o.name, "lat_deg": o.lat_deg, "lon_deg": o.lon_deg,
                           "height_m": o.height_m} for o in scene.observatories],
        "source": scene.source,
    }
    arrays: dict[str, NDArray] = {
        "vertices": np.asarray(b.vertices, dtype=np.float64),
        "triangles": np.asarray(b.triangles, dtype=np.int64),
        "material_index": np.asarray(b.material_index, dtype=np.int64),
        "face_index": np.asarray(b.face_index, dtype=np.int64),
        "object_index": np.asarray(b.object_index, dtype=np.int64),
    }
    for i, h in enumerate(scene.geometry.hinges):
        arrays[f"hinge_{i}"] = np.asarray(h.vertices, dtype=np.int64)
    return header, arrays


def save_scene(scene: PortableScene, path: str | Path) -> str:
    """Write ``scene`` to ``path`` atomically (module docstring); returns its sha256."""
    header, arrays = scene_content(scene)
    header["sha256"] = digest = content_digest(header, arrays)
    blob = np.frombuffer(json.dumps(header, sort_keys=True, allow_nan=False).encode(), np.uint8)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, header=blob, **arrays)

    write_atomic(path, write)
    return digest


def load_scene(path: str | Path) -> PortableScene:
    """Read and verify a portable scene (LeopolError naming the file for any problem)."""
    path = Path(path)
    where = f"scene file {str(path)!r}"
    try:
        raw = path.read_bytes()
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise LeopolError(f"{where}: no such file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise LeopolError(f"{where}: not a readable .npz ({err})") from None
    if "header" not in arrays:
        raise LeopolError(f"{where}: no header (not a {FORMAT} file)")
    try:
        header = json.loads(arrays.pop("header").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise LeopolError(f"{where}: the header is not JSON ({err})") from None
    if header.get("format") != FORMAT:
        raise LeopolError(f"{where}: format {header.get('format')!r}, expected {FORMAT!r}")
    if header.get("version") != FORMAT_VERSION:
        raise LeopolError(f"{where}: version {header.get('version')!r} is not supported "
                          f"(this leopol reads version {FORMAT_VERSION})")
    digest = content_digest(header, arrays)
    if digest != header.get("sha256"):
        raise LeopolError(f"{where}: checksum mismatch (the file is damaged or was edited): "
                          f"sha256 {digest[:12]}… != recorded {str(header.get('sha256'))[:12]}…")
    try:
        materials = []
        for m in header["materials"]:
            cls = _OPTICS_TYPES.get(m["optics_type"])
            if cls is None:
                raise LeopolError(f"{where}: unknown optics type {m['optics_type']!r}")
            known = {f.name for f in dataclasses.fields(cls)}
            extra = sorted(set(m["optics"]) - known)
            if extra:
                raise LeopolError(f"{where}: material {m['name']!r} has optics fields this "
                                  f"leopol does not know: {', '.join(extra)}")
            materials.append(MaterialEntry(cls(**m["optics"]), m.get("preset"),
                                           dict(m.get("settings") or {})))
        base = SceneGeometry(arrays["vertices"], arrays["triangles"], arrays["material_index"],
                             tuple(e.optics for e in materials), arrays["face_index"],
                             arrays["object_index"], tuple(header["object_names"]))
        hinges = tuple(Hinge(h["name"], arrays[f"hinge_{i}"], h["pivot"], h["axis"])
                       for i, h in enumerate(header["hinges"]))
        sites = tuple(Observatory(o["name"], o["lat_deg"], o["lon_deg"], o["height_m"])
                      for o in header["observatories"])
        return PortableScene(
            geometry=ArticulatedGeometry(base, hinges), materials=tuple(materials),
            hinge_theta0_rad=tuple(float(h["theta0_rad"]) for h in header["hinges"]),
            model_to_body=np.array(header["model_to_body"], dtype=float),
            wavelength_nm=float(header["wavelength_nm"]),
            tles=tuple(tuple(t) for t in header["tles"]), observatories=sites,
            source=str(header.get("source", "")), sha256=digest)
    except KeyError as err:
        raise LeopolError(f"{where}: missing entry {err}") from None
    except LeopolError as err:
        raise LeopolError(f"{where}: {err}") from None

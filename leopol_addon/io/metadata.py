"""One serialisation of a job's metadata for its three readers: the EXR header, the JSON
report and the Blender image's custom properties.

The input is a plain mapping (e.g. a render record's ``to_dict()``): string keys, JSON-able
values (numbers, strings, booleans, None, lists, nested mappings; numpy arrays and scalars are
accepted). :func:`serialise_metadata` turns it into

* ``report``: strict JSON (numpy → Python, NaN/±inf → ``None``), keys in the caller's order —
  what the JSON report stores;
* ``exr_header``: ``{"leopol.<key>": text}`` for every key, plus ``leopol.metadata`` = the whole
  report as one JSON string;
* ``blender``: ``{"leopol.<key>": text}`` for every key (Blender's ID properties hold strings;
  the operator sets them on the image).

``text`` is the value itself for a plain string and its compact JSON (sorted keys) otherwise,
so :func:`decode_value` inverts it exactly. Both string dicts are made from
the one ``report`` (nothing is computed twice), and ``decode(exr_header) == decode(blender) ==
report`` is what the tests assert.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

#: Prefix of every attribute / property name.
PREFIX = "leopol."
#: The header attribute holding the whole report as JSON.
WHOLE_KEY = "leopol.metadata"


def jsonable(value: Any) -> Any:
    """Strict-JSON form: mappings (string keys), lists, str, int, float (finite), bool, None;
    numpy arrays and scalars converted; NaN and ±inf → None; anything else → its ``str``."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (str, bool)) or value is None:
        return value
    tolist = getattr(value, "tolist", None)  # numpy arrays and scalars, without numpy
    if callable(tolist) and not isinstance(value, (int, float)):
        return jsonable(tolist())
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return str(value)


def encode_value(value: Any) -> str:
    """A JSON-able value as the text of one attribute (module docstring): a string as itself
    unless it would read back as JSON (``"550"``, ``"null"``), then as a JSON string."""
    if isinstance(value, str) and decode_value(value) == value:
        return value
    return json.dumps(value, sort_keys=True, allow_nan=False, separators=(",", ":"))


def decode_value(text: str) -> Any:
    """The value of an attribute text: JSON if it parses, else the string itself."""
    try:
        return json.loads(text)
    except ValueError:
        return text


@dataclass(frozen=True)
class SerialisedMetadata:
    """The three forms of one metadata mapping (module docstring)."""

    report: dict[str, Any]
    exr_header: dict[str, str]
    blender: dict[str, str]


def serialise_metadata(metadata: Mapping[str, Any]) -> SerialisedMetadata:
    """The report, EXR header attributes and Blender properties of ``metadata``."""
    report = jsonable(metadata)
    if not isinstance(report, dict):
        raise TypeError("metadata must be a mapping")
    attrs = {PREFIX + key: encode_value(value) for key, value in report.items()}
    attrs.pop(WHOLE_KEY, None)  # a caller key "metadata" cannot shadow the whole record
    header = dict(attrs)
    header[WHOLE_KEY] = json.dumps(report, sort_keys=True, allow_nan=False)
    return SerialisedMetadata(report=report, exr_header=header, blender=attrs)


def image_record(metadata: Mapping[str, Any], version: str) -> dict[str, Any]:
    """The record of a Stokes image's metadata (the layout :mod:`..imaging.render` gives it):
    ``version``, ``fidelity``, ``wavelength_nm`` ("unknown" if absent), ``camera``,
    ``light``, ``model`` ({"model", "materials"}), ``render``, ``stokes_basis``, then every
    other key of ``metadata`` as it is (``materials``, ``time_utc``, ...)."""
    md = dict(metadata)
    render = md.get("render") or {}
    wl = md.get("wavelength_nm")
    record: dict[str, Any] = {
        "version": str(md.get("leopol_version", version)),
        "fidelity": str(render.get("fidelity", "unknown")) if isinstance(render, Mapping)
        else "unknown",
        "wavelength_nm": "unknown" if wl is None else wl,
        "camera": md.get("camera", {}), "light": md.get("light", {}),
        "model": {"model": md.get("model", {}), "materials": md.get("materials", [])},
        "render": render,
        "stokes_basis": str(md.get("stokes_basis", "camera: x = image right, y = image up")),
    }
    for key, value in md.items():
        if key not in record and key != "leopol_version":
            record[key] = value
    return record


def decode_attributes(attributes: Mapping[str, str]) -> dict[str, Any]:
    """The metadata back from ``exr_header`` or ``blender`` strings (``leopol.metadata``
    ignored: it is the whole record again)."""
    return {key[len(PREFIX):]: decode_value(text) for key, text in attributes.items()
            if key.startswith(PREFIX) and key != WHOLE_KEY}

"""Campaigns: sweeps of passes × attitude, material and wavelength variants on Dask.

* :mod:`.scene_file` — the portable scene (what the core needs from a Blender scene, one
  versioned, checksummed ``.npz``, loaded without bpy);
* :mod:`.spec` — the TOML campaign spec (validated with the spec line in every message);
* :mod:`.tasks` — expansion into tasks (one pass × one variant) and the task itself, a pure
  function of (scene, spec, task index);
* :mod:`.run` — execution (serial, an embedded Dask ``LocalCluster`` or any Dask scheduler),
  one Parquet dataset of results written per task atomically, resume, failures table;
* :mod:`.cli` — ``python -m leopol_addon campaign plan|run``.

Only :mod:`.run` needs the optional dependencies (``dask[distributed]``, ``pyarrow``); the
scene file, spec and tasks need numpy alone. docs/campaigns.md describes the formats.
"""

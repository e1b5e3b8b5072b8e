"""leopol: optical polarization of LEO satellites (Priest–Meier pBRDF) as a Blender add-on.

This root module only registers. The physics lives in the bpy-free core ``leopol_addon/``; the
Blender layer (properties, panels, operators, batch commands) in ``operators/``, imported lazily
in :func:`register` so that this package can be imported and inspected without ``bpy``.

Blender 4.2+ installs leopol as an extension (``blender_manifest.toml``; Blender installs the
``sgp4``, ``OpenEXR`` and ``matplotlib`` wheels it names). Blender 3.4–4.1 installs it as a
legacy add-on (``bl_info``); the legacy zip carries those wheels unpacked in ``_vendor/``, which
:func:`register` appends to ``sys.path`` only for modules that are not importable already.
"""

bl_info = {
    "name": "leopol",
    "author": "leopol developers",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "3D Viewport > Sidebar > leopol; Properties > Material > leopol",
    "description": "Optical polarization of LEO satellites with the Priest-Meier "
                   "polarimetric microfacet BRDF",
    "doc_url": "",
    "category": "Render",
}

#: Third-party modules leopol uses beyond Blender's own numpy: import name -> what needs it.
_DEPENDENCIES = {
    "sgp4": "orbit propagation (TLE passes)",
    "OpenEXR": "multilayer EXR output",
    "matplotlib": "PNG plots of the analyses",
    "embreex": "the Embree ray caster (Blender's slower BVHTree is used instead)",
}
_added_paths: list[str] = []


def _ensure_dependencies() -> list[str]:
    """Put ``_vendor/`` on ``sys.path`` if a dependency is missing; return what is still missing."""
    import importlib.util
    import os
    import sys

    def missing() -> list[str]:
        return [name for name in _DEPENDENCIES if importlib.util.find_spec(name) is None]

    absent = missing()
    vendor = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_vendor")
    if absent and os.path.isdir(vendor) and vendor not in sys.path:
        sys.path.append(vendor)
        _added_paths.append(vendor)
        importlib.invalidate_caches()
        absent = missing()
    for name in absent:
        print(f"leopol: Python module {name!r} is missing ({_DEPENDENCIES[name]} will not work); "
              f"install the leopol zip that bundles it, or `pip install {name}` into "
              f"Blender's Python")
    return absent


def register() -> None:
    from . import operators

    operators.register(missing_dependencies=_ensure_dependencies())


def unregister() -> None:
    import sys

    from . import operators

    operators.unregister()
    while _added_paths:
        path = _added_paths.pop()
        if path in sys.path:
            sys.path.remove(path)

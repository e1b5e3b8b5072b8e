"""The Blender layer of leopol: properties, panels, operators and batch commands.

Everything Blender-specific lives here; the physics is imported from the bpy-free core
(``..leopol_addon``). Modules register in the order of :data:`_MODULES` and unregister in
reverse. A new area (imaging: ``leopol.render_polarization``; orbit: TLE placement and passes)
adds its own module here, its panel with the next ``bl_order`` of :data:`panels.PANEL_ORDER`,
and its ``blender -c leopol`` sub-command to :data:`cli.CLI_MODULES`.
"""

from __future__ import annotations

from . import (
    analysis_ops,
    attitude_ops,
    campaign_ops,
    cli,
    common,
    detector,
    face_ops,
    lightcurve_ops,
    live_view,
    material_ops,
    observation_ops,
    orbit_ops,
    orbit_props,
    panels,
    properties,
    render_ops,
)

_MODULES = (properties, detector, material_ops, analysis_ops, face_ops, attitude_ops, panels,
            live_view, render_ops, orbit_props, orbit_ops, lightcurve_ops, observation_ops,
            campaign_ops, cli)


def register(missing_dependencies: list[str] | None = None) -> None:
    """Register every class, property and CLI command; ``missing_dependencies``: for the UI."""
    common.MISSING_DEPENDENCIES[:] = list(missing_dependencies or [])
    done = []
    try:
        for module in _MODULES:
            module.register()
            done.append(module)
    except Exception:
        for module in reversed(done):  # leave nothing half-registered
            module.unregister()
        raise


def unregister() -> None:
    for module in reversed(_MODULES):
        module.unregister()

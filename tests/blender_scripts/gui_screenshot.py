"""Run inside the Blender GUI (under Xvfb): show leopol's sidebar and save a screenshot.

``blender --factory-startup FILE.blend --python gui_screenshot.py -- OUT.png``: enables the
add-on ``leopol`` (installed by the caller), evaluates the face polarization of the selected
meshes so the viewport shows the DOP colours, opens the 3D viewport's sidebar on the "leopol"
tab and the Material properties, then saves a screenshot from a timer and quits.
"""

import sys

import addon_utils
import bpy

OUT = sys.argv[sys.argv.index("--") + 1]
TABS_BEFORE_LEOPOL = 3


def override(area):
    window = bpy.context.window_manager.windows[0]
    region = next(r for r in area.regions if r.type == 'WINDOW')
    return {"window": window, "screen": window.screen, "area": area, "region": region}


def call(op, ctx, **kw):
    if hasattr(bpy.context, "temp_override"):  # Blender 3.2+
        with bpy.context.temp_override(**ctx):
            return op(**kw)
    return op(ctx, **kw)


def cycle_sidebar_to_leopol(window, sidebar):
    """Blender < 4.0 cannot choose a sidebar tab from Python: hover the sidebar and press
    Ctrl+Tab (the UI's "next tab" key) until the last tab, "leopol", is active. Needs
    ``--enable-event-simulate``. Factory tabs: Item, Tool, View, then add-on tabs."""
    x = sidebar.x + sidebar.width // 2
    y = sidebar.y + sidebar.height // 2
    window.event_simulate(type='MOUSEMOVE', value='NOTHING', x=x, y=y)
    for _ in range(TABS_BEFORE_LEOPOL):
        window.event_simulate(type='TAB', value='PRESS', x=x, y=y, ctrl=True)
        window.event_simulate(type='TAB', value='RELEASE', x=x, y=y, ctrl=True)


def setup():
    screen = bpy.context.window_manager.windows[0].screen
    view3d = max((a for a in screen.areas if a.type == 'VIEW_3D'), key=lambda a: a.width)
    space = view3d.spaces.active
    space.show_region_ui = True
    space.shading.type = 'SOLID'
    space.shading.color_type = 'VERTEX'  # "Attribute": the active colour attribute (DOP)
    sidebar = next(r for r in view3d.regions if r.type == 'UI')
    if hasattr(sidebar, "active_panel_category"):  # Blender 4.0+
        sidebar.active_panel_category = "leopol"
    else:
        cycle_sidebar_to_leopol(bpy.context.window_manager.windows[0], sidebar)
    for area in screen.areas:
        if area.type == 'PROPERTIES':
            area.spaces.active.context = 'MATERIAL'
    call(bpy.ops.leopol.face_polarization, override(view3d))
    call(bpy.ops.view3d.view_selected, override(view3d))
    for obj in bpy.context.scene.objects:  # no selection outlines over the DOP colours
        obj.select_set(False)
    print("gui_screenshot: set up", flush=True)


def shoot():
    window = bpy.context.window_manager.windows[0]
    area = max(window.screen.areas, key=lambda a: a.width * a.height)
    call(bpy.ops.screen.screenshot, override(area), filepath=OUT)
    print(f"gui_screenshot: saved {OUT}", flush=True)
    bpy.ops.wm.quit_blender()


def step(state=[0]):  # noqa: B006 - a tiny state machine across timer calls
    state[0] += 1
    if state[0] == 1:
        setup()
        return 1.5
    shoot()
    return None


if addon_utils.enable("leopol", default_set=True) is None:
    print("gui_screenshot: could not enable leopol", flush=True)
    sys.exit(1)
# Select every satellite part so the viewport frames it and the DOP attribute covers it all.
for obj in bpy.context.scene.objects:
    obj.select_set(obj.type == 'MESH')
bpy.context.view_layer.objects.active = bpy.context.scene.objects.get("Bus")
bpy.app.timers.register(step, first_interval=1.0)

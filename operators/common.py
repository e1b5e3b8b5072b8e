"""Helpers shared by leopol's operators: error reporting, progress, scene look-ups, output folder.

Every operator follows one pattern: validate everything first (raising
:class:`~..leopol_addon.errors.LeopolError` with a message that names the culprit), change the
scene only after validation passed, and let :func:`run_guarded` turn a ``LeopolError`` into
``self.report({'ERROR'}, ...)`` + ``{'CANCELLED'}``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from pathlib import Path

import bpy

from ..leopol_addon.errors import LeopolError

#: Third-party modules the root ``__init__`` could not find (shown in the Scene panel).
MISSING_DEPENDENCIES: list[str] = []

#: Light types accepted as the illuminant: SUN (distant, the LEO case) and POINT (near field).
LIGHT_TYPES = ("SUN", "POINT")


_interrupted = False


def run_guarded(op: bpy.types.Operator, body: Callable[[], set[str]]) -> set[str]:
    """Run ``body``; a :class:`LeopolError` becomes an ERROR report and ``{'CANCELLED'}``; a
    ``KeyboardInterrupt`` (SIGINT in batch runs) a WARNING "interrupted" and ``{'CANCELLED'}``
    — the job's output transaction has already removed its files — remembered for
    :func:`take_interrupt` (the batch CLI then exits with status 130)."""
    global _interrupted
    try:
        return body()
    except LeopolError as err:
        op.report({'ERROR'}, f"leopol: {err}")
        return {'CANCELLED'}
    except KeyboardInterrupt:
        _interrupted = True
        op.report({'WARNING'}, "leopol: interrupted (nothing written)")
        return {'CANCELLED'}


def take_interrupt() -> bool:
    """Whether an operator was interrupted since the last call (and clear the flag)."""
    global _interrupted
    was, _interrupted = _interrupted, False
    return was


def report_warnings(op: bpy.types.Operator, warnings: Iterable[str]) -> None:
    """Each warning as a ``WARNING`` report of ``op`` (prefixed ``leopol:``)."""
    for w in warnings:
        op.report({'WARNING'}, f"leopol: {w}")


class Progress:
    """``window_manager.progress_*`` plus, in background mode, a progress line on stdout.

    Use as ``with Progress(context, "analyse", 4) as p: ... p.step("Al done")``.
    """

    def __init__(self, context: bpy.types.Context, task: str, total: int) -> None:
        self.wm = context.window_manager
        self.task, self.total, self.done = task, max(int(total), 1), 0

    def __enter__(self) -> Progress:
        self.wm.progress_begin(0, self.total)
        return self

    def step(self, message: str = "") -> None:
        self.done = min(self.done + 1, self.total)
        self.wm.progress_update(self.done)
        if bpy.app.background:
            print(f"leopol: {self.task} [{self.done}/{self.total}] {message}".rstrip(), flush=True)

    def skip(self, count: int, message: str = "") -> None:
        """Count ``count`` steps as done at once (work resumed from a checkpoint)."""
        self.done = min(self.done + max(int(count), 0), self.total)
        self.wm.progress_update(self.done)
        if bpy.app.background:
            print(f"leopol: {self.task} [{self.done}/{self.total}] {message}".rstrip(), flush=True)

    def __exit__(self, *exc: object) -> None:
        self.wm.progress_end()


def sun_light(scene: bpy.types.Scene) -> bpy.types.Object:
    """The scene's leopol illuminant (``scene.leopol.sun``): a SUN or POINT light object."""
    sun = scene.leopol.sun
    if sun is None:
        raise LeopolError("no Sun: set the Sun light in leopol > Scene (scene.leopol.sun)")
    if sun.type != 'LIGHT' or sun.data.type not in LIGHT_TYPES:
        raise LeopolError(f"Sun object {sun.name!r} must be a SUN or POINT light")
    if sun.name not in scene.objects:
        raise LeopolError(f"Sun object {sun.name!r} is not in scene {scene.name!r}")
    return sun


def observer_camera(scene: bpy.types.Scene) -> bpy.types.Object:
    """The observer: ``scene.leopol.observer``, or the scene camera when that is empty."""
    cam = scene.leopol.observer or scene.camera
    if cam is None:
        raise LeopolError("no observer camera: set leopol > Scene > Observer or a scene camera")
    if cam.type != 'CAMERA':
        raise LeopolError(f"observer {cam.name!r} must be a camera (got {cam.type})")
    return cam


def output_path(scene: bpy.types.Scene, override: str = "") -> Path:
    """``override`` or ``scene.leopol.output_dir`` resolved to a path (nothing created or
    checked on disk). A ``//``-relative path is relative to the saved .blend file's folder."""
    raw = (override or scene.leopol.output_dir).strip()
    if not raw:
        raise LeopolError("output folder is empty: set leopol > Scene > Output folder")
    if raw.startswith("//") and not bpy.data.filepath:
        raise LeopolError(f"output folder {raw!r} is relative to the .blend file, which is not "
                          "saved: save the file or give an absolute folder")
    return Path(bpy.path.abspath(raw)).expanduser()


def output_dir(scene: bpy.types.Scene, override: str = "") -> Path:
    """:func:`output_path` checked as a folder the job can write to (nothing created: the
    job's output transaction creates it, :mod:`~..leopol_addon.io.transaction`)."""
    from ..leopol_addon.io.transaction import check_output_dir

    return check_output_dir(output_path(scene, override), "output folder")


#: Custom property on every image :func:`load_images` loaded.
LOADED_KEY = "leopol_loaded"


def load_images(paths: list[Path]) -> list[bpy.types.Image]:
    """Load (or reload, if already loaded) image files so they show in the Image Editor.

    The pixel buffers of the images loaded by earlier calls are freed (Blender reads them again
    from their files when they are shown): renders into new folders would otherwise keep every
    earlier result in memory (~14 MB per 512² render)."""
    images = []
    for path in paths:
        image = bpy.data.images.load(str(path), check_existing=True)
        image.reload()
        image[LOADED_KEY] = True
        images.append(image)
    new = {image.as_pointer() for image in images}
    for image in bpy.data.images:
        if image.get(LOADED_KEY) and image.as_pointer() not in new and image.has_data:
            image.buffers_free()
    return images


def console(message: str) -> None:
    """A line on stdout in background mode (batch logs), nothing in the UI."""
    if bpy.app.background:
        print(f"leopol: {message}", file=sys.stdout, flush=True)


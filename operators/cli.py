"""``blender -c leopol COMMAND ...``: the batch entry point of the add-on (Blender 4.2+).

Each area contributes sub-commands through a module of this package with
``add_cli_command(subparsers)``; its sub-parser sets ``run`` (a function of the parsed
namespace returning an exit status). Listed in :data:`CLI_MODULES` (imaging will add
``render``, orbit ``pass``). Exit status: 0 success, 1 operator failure, 2 bad input
(:class:`LeopolError`, an operator's ERROR report, or bad flags), 130 interrupted (SIGINT:
one line ``leopol: interrupted``, nothing of the job written).

Blender before 4.2 has no ``-c``: use ``blender -b FILE --python-expr "import bpy;
bpy.ops.leopol.…()"`` there (README "Batch use"); the operators are the same.
"""

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import bpy

from ..leopol_addon.errors import LeopolError

COMMAND_ID = "leopol"
#: Modules (relative to this package) that provide ``add_cli_command(subparsers)``.
CLI_MODULES: tuple[str, ...] = (".analysis_ops", ".face_ops", ".render_ops", ".orbit_ops",
                                ".lightcurve_ops")

_handles: list[object] = []


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=f"blender -c {COMMAND_ID}",
        description="leopol batch commands: each opens a .blend file and runs an operator.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in CLI_MODULES:
        importlib.import_module(name, __package__).add_cli_command(sub)
    return parser


def execute(argv: Sequence[str]) -> int:
    """Parse ``argv`` (the arguments after ``-c leopol``) and run the sub-command."""
    parser = build_parser()
    try:
        args = parser.parse_args(list(argv))
    except SystemExit as exit_:  # --help (0) or bad flags (2)
        return int(exit_.code or 0)
    try:
        return int(args.run(args))
    except LeopolError as err:
        print(f"leopol: error: {err}", file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:  # SIGINT: the job's output transaction wrote nothing
        print("leopol: interrupted", file=sys.stderr, flush=True)
        return 130


def open_blend(path: str) -> bpy.types.Scene:
    """Open a .blend file (error if it does not exist); returns its active scene."""
    file = Path(path).expanduser().resolve()
    if not file.is_file():
        raise LeopolError(f"blend file {str(file)!r} does not exist")
    bpy.ops.wm.open_mainfile(filepath=str(file))
    return bpy.context.scene


def select_only(objects: Sequence[bpy.types.Object]) -> None:
    """Make ``objects`` the selection (the first one active) in the current view layer."""
    layer = bpy.context.view_layer
    for obj in layer.objects:
        obj.select_set(False)
    for obj in objects:
        obj.select_set(True)
    if objects:
        layer.objects.active = objects[0]


def run_operator(operator: Callable[..., set[str]], **kwargs: object) -> int:
    """Call a ``bpy.ops`` operator; exit status 0 if it FINISHED, 2 on an ERROR report."""
    from . import common

    try:
        result = operator(**kwargs)
    except RuntimeError as err:  # bpy.ops raises this when the operator reported an ERROR
        print(f"leopol: error: {str(err).strip()}", file=sys.stderr, flush=True)
        return 2
    if common.take_interrupt():  # the operator caught a SIGINT: stop the whole command
        raise KeyboardInterrupt
    return 0 if 'FINISHED' in result else 1


def register() -> None:
    if hasattr(bpy.utils, "register_cli_command"):  # Blender 4.2+
        _handles.append(bpy.utils.register_cli_command(COMMAND_ID, execute))


def unregister() -> None:
    while _handles:
        bpy.utils.unregister_cli_command(_handles.pop())

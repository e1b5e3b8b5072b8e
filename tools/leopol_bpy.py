"""Run leopol's batch commands with Blender as a Python module (the ``bpy`` of ``.venv``).

::

    .venv/bin/python tools/leopol_bpy.py COMMAND [--blend FILE.blend] [ARGS ...]
    .venv/bin/python tools/leopol_bpy.py --help            # the commands
    .venv/bin/python tools/leopol_bpy.py lightcurve --help # one command's flags

COMMAND is any sub-command of ``blender -c leopol`` (Blender 4.2+; the add-on's
``operators/cli.py`` and the modules in its ``CLI_MODULES``: ``faces``, ``analyse``, ``place``,
``pass``, ``lightcurve``, ...), so the same flags work with either; ``--blend FILE`` may be given
instead of the positional .blend file. The add-on is registered from this checkout (imported as
the package ``leopol``, the way ``sample_scenes/build_sample_satellite.py`` does), without
installing anything. Exit status: 0 success, 1 operator failure, 2 bad input, 130 interrupted
(SIGINT: one line, no partial file).

Extending: a batch command belongs in the add-on (an ``add_cli_command`` in its module, listed
in ``operators/cli.CLI_MODULES``) so that ``blender -c leopol`` has it too; a command that only
makes sense here goes into :data:`TOOL_COMMANDS` (name -> function of the remaining argv
returning an exit status).

Example (the README's pass: the ISS pass over Siding Spring of 2024-10-07, rendered on the
sample satellite model, which is not the ISS — a geometry example)::

    .venv/bin/python tools/leopol_bpy.py lightcurve --blend sample_scenes/sample_satellite.blend \\
        --tle sample_scenes/tles/leo_2024-10.tle --name "ISS (ZARYA)" --site "Siding Spring" \\
        --start 2024-10-07T18:43:00Z --end 2024-10-07T18:55:00Z --step-s 2 --out out/pass
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Commands of this tool only (name -> main(argv) -> exit status); others go to the add-on.
TOOL_COMMANDS: dict[str, Callable[[list[str]], int]] = {}


def load_addon():
    """Import the checkout as the add-on package ``leopol`` and register it; returns it."""
    import bpy

    if "leopol" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "leopol", ROOT / "__init__.py", submodule_search_locations=[str(ROOT)])
        module = importlib.util.module_from_spec(spec)
        sys.modules["leopol"] = module
        spec.loader.exec_module(module)
    addon = sys.modules["leopol"]
    if not hasattr(bpy.types.Scene, "leopol"):
        addon.register()
    return addon


def _blend_positional(argv: list[str]) -> list[str]:
    """``COMMAND --blend F rest`` -> ``COMMAND F rest`` (the add-on's commands take it first)."""
    args = list(argv)
    for flag in ("--blend",):
        for i, a in enumerate(args):
            if a == flag and i + 1 < len(args):
                value = args[i + 1]
                del args[i:i + 2]
                return args[:1] + [value] + args[1:]
            if a.startswith(flag + "="):
                del args[i]
                return args[:1] + [a.split("=", 1)[1]] + args[1:]
    return args


def main(argv: list[str] | None = None) -> int:
    """Run one command; SIGINT anywhere (loading Blender, inside an operator) ends with the
    line ``leopol: interrupted`` and status 130, the job's files not written."""
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print("leopol: interrupted", file=sys.stderr, flush=True)
        return 130


def _main(argv: list[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in TOOL_COMMANDS:
        return int(TOOL_COMMANDS[argv[0]](argv[1:]))
    addon = load_addon()
    cli = addon.operators.cli
    if not argv or argv[0] in ("-h", "--help"):
        parser = cli.build_parser()
        parser.prog = "tools/leopol_bpy.py"
        parser.print_help()
        if TOOL_COMMANDS:
            print("\ntool-only commands: " + ", ".join(sorted(TOOL_COMMANDS)))
        return 0
    return int(cli.execute(_blend_positional(argv)))


if __name__ == "__main__":
    sys.exit(main())

"""Command-line dispatcher for ``python -m leopol_addon <command> ...``.

Each sub-system contributes its commands through a module with ``register(subparsers)``;
that function adds sub-parsers whose ``func`` default takes the parsed ``argparse.Namespace``
and returns an exit status. :class:`~leopol_addon.errors.LeopolError` becomes a one-line
message on stderr (one line, at most :data:`~leopol_addon.validate.MESSAGE_LIMIT` characters)
and exit status 2 (the same status argparse uses for bad flags); SIGINT (``KeyboardInterrupt``)
the line ``leopol: interrupted`` and exit status 130, with nothing of the job left visible
(every writer goes through :mod:`.io.transaction`).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from . import __version__
from .errors import LeopolError
from .validate import bounded_message

# Modules (relative to this package) that provide ``register(subparsers)``.
COMMAND_MODULES: tuple[str, ...] = (
    ".optics.cli",
    ".orbit.cli",
    ".imaging.cli",
    ".imaging.instrument.cli",
    ".campaign.cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m leopol_addon",
        description="leopol: optical polarization of LEO satellites (Priest-Meier pBRDF).",
    )
    parser.add_argument("--version", action="version", version=f"leopol {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name, __package__).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except LeopolError as err:
        print(f"leopol: error: {bounded_message(str(err))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # SIGINT: the output transaction has removed its files
        print("leopol: interrupted", file=sys.stderr)
        return 130

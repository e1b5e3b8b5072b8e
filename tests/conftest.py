"""Shared test helpers.

``require(name)`` imports an optional test dependency. Locally a missing one skips the test;
under CI (``CI=true``) it fails, because ``.ci/run`` installs every dependency and a skip there
would hide a broken install. ``run_cli(capsys, *argv)`` runs ``leopol_addon.cli.main``.
"""

from __future__ import annotations

import importlib
import os
import shutil
from types import ModuleType

import pytest

IN_CI = os.environ.get("CI", "").lower() in {"1", "true", "yes"}


def require(module: str) -> ModuleType:
    """Import ``module`` or skip (locally) / fail (in CI)."""
    try:
        return importlib.import_module(module)
    except Exception as err:  # ImportError, or a library that aborts on import
        if IN_CI:
            pytest.fail(f"{module} is required in CI but could not be imported: {err}")
        pytest.skip(f"{module} not available: {err}")


def require_binary(name: str) -> str:
    """Path of an executable on PATH, or skip (locally) / fail (in CI)."""
    path = shutil.which(name)
    if path is None:
        if IN_CI:
            pytest.fail(f"{name} is required in CI but is not on PATH")
        pytest.skip(f"{name} not on PATH")
    return path


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``leopol_addon.cli.main(argv)``; an argparse error's
    ``SystemExit`` becomes its status."""
    from leopol_addon.cli import main

    try:
        rc = main(list(argv))
    except SystemExit as exc:  # argparse errors
        rc = int(exc.code)
    out = capsys.readouterr()
    return rc, out.out, out.err

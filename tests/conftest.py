"""Shared test helpers.

``require(name)`` imports an optional test dependency. Locally a missing one skips the test
(or, called at module level, the whole module); under CI (``CI=true``) it fails, because
``.ci/run`` installs every dependency and a skip there would hide a broken install. Modules
that can abort the interpreter instead of raising (``bpy``, ``mitsuba``, ``embreex``) are
first probed in a subprocess (``tools/check_env.py``, once per session), so a broken install
is a skip or failure with the probe's reason, not "Fatal Python error: Aborted".
``require_binary(name)`` does the same for an executable (``blender``: it must also run).
``run_cli(capsys, *argv)`` runs ``leopol_addon.cli.main``.

Mitsuba's fast ``llvm_*`` variant is optional locally (``bench.mitsuba_ref`` falls back to the
scalar variant when its probe fails; the reason is printed in the session summary) and
required in CI.
"""

from __future__ import annotations

import importlib
import os
import shutil
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tools import check_env  # noqa: E402

IN_CI = os.environ.get("CI", "").lower() in {"1", "true", "yes"}

#: Modules probed in a subprocess before their first import here: module -> probe name.
PROBED = {"bpy": "bpy", "mathutils": "bpy", "bpy_extras": "bpy", "addon_utils": "bpy",
          "mitsuba": "mitsuba", "drjit": "mitsuba", "embreex": "embreex"}
#: Probes whose failure is only reported locally (the code falls back), but fails in CI.
REPORTED: dict[str, str] = {"mitsuba": "mitsuba_llvm"}


def missing(reason: str) -> None:
    """Skip (locally) or fail (in CI) the current test — or module, at module level."""
    if IN_CI:
        pytest.fail(f"required in CI: {reason}", pytrace=False)
    pytest.skip(reason, allow_module_level=True)


def require(module: str) -> ModuleType:
    """Import ``module`` or skip (locally) / fail (in CI); usable at module level."""
    root = module.split(".", 1)[0]
    if root in PROBED:
        result = check_env.probe(PROBED[root])
        if not result.ok:
            missing(f"{module}: {result.reason}")
    extra = REPORTED.get(root)
    if extra is not None and IN_CI:
        result = check_env.probe(extra)
        if not result.ok:
            missing(f"{module}: {result.reason}")
    try:
        return importlib.import_module(module)
    except Exception as err:  # ImportError, or a library that fails on import
        missing(f"{module} not available: {type(err).__name__}: {err}")
        raise  # not reached (missing raises)


def require_binary(name: str) -> str:
    """Path of an executable on PATH, or skip (locally) / fail (in CI). ``blender`` must also
    run (``blender -b --version`` and a Python expression importing numpy)."""
    if name == "blender":
        result = check_env.probe("blender")
        if not result.ok:
            missing(result.reason)
    path = shutil.which(name)
    if path is None:
        missing(f"{name} not on PATH (system packages: tools/system-packages.txt)")
    return path


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    """One line per probe that ran this session and failed (the skips name them too; the
    Mitsuba LLVM fallback is only reported here)."""
    results = dict(check_env.RESULTS)
    ref = sys.modules.get("bench.mitsuba_ref")
    if ref is not None and ref.llvm_variant_probe.cache_info().currsize:
        ok, reason = ref.llvm_variant_probe()
        note = "" if ok else "; bench.mitsuba_ref falls back to the scalar variant"
        results["mitsuba_llvm"] = check_env.Probe("mitsuba_llvm", ok, reason + note)
    for p in results.values():
        if not p.ok:
            terminalreporter.write_line(f"leopol: probe {p.name} failed: {p.reason}")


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

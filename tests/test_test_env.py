"""The test environment itself (issue 16, item 1): ``require`` skips at module level (and
fails under ``CI=true``), probes that abort are contained in their subprocess, Mitsuba's LLVM
probe catches an unusable libLLVM, and ``tools/bootstrap.sh`` names what is missing.

Each behaviour is checked by running pytest (or the script) in a subprocess on a tiny
temporary test file, the way a user's session would see it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from conftest import require

from tools import check_env

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
MISSING = "leopol_no_such_module_xyz"


def _pytest(tmp_path: Path, body: str, ci: bool) -> subprocess.CompletedProcess:
    """pytest -rs on ``body`` (a test module that can ``from conftest import require``) and on a
    test that passes, with tests/conftest.py as a plugin (its session summary)."""
    test = tmp_path / "test_tiny.py"
    test.write_text(body, encoding="utf-8")
    (tmp_path / "test_other.py").write_text("def test_ok():\n    pass\n", encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), str(ROOT)])
    if ci:
        env["CI"] = "true"
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider",
                           "-p", "conftest", "--rootdir", str(tmp_path), str(tmp_path)],
                          cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)


MODULE_LEVEL = f"""
from conftest import require

require({MISSING!r})


def test_needs_it():
    raise AssertionError("must not run")
"""


def test_module_level_require_of_a_missing_module_skips_the_module(tmp_path):
    run = _pytest(tmp_path, MODULE_LEVEL, ci=False)
    out = run.stdout + run.stderr
    assert run.returncode == 0, out
    assert "1 passed, 1 skipped" in out and "ERROR" not in out and "error" not in out.split(
        "short test summary")[-1].split(MISSING)[0], out
    assert f"{MISSING} not available" in out  # the reason, in the -rs summary


def test_module_level_require_of_a_missing_module_fails_in_ci(tmp_path):
    run = _pytest(tmp_path, MODULE_LEVEL, ci=True)
    out = run.stdout + run.stderr
    assert run.returncode not in (0, 5), out
    assert "skipped" not in out, out
    assert f"required in CI: {MISSING} not available" in out, out


ABORTING_PROBE = """
import sys
from conftest import check_env, require

# embreex's probe replaced by one whose subprocess aborts the interpreter
check_env.PROBES["embreex"] = lambda: check_env.run_probe(
    "embreex", [sys.executable, "-c", "import os; os.abort()"], "aborting probe")
require("embreex")


def test_needs_it():
    raise AssertionError("must not run")
"""


def test_a_probe_that_aborts_skips_with_its_reason(tmp_path):
    run = _pytest(tmp_path, ABORTING_PROBE, ci=False)
    out = run.stdout + run.stderr
    assert run.returncode == 0, out
    assert "1 passed, 1 skipped" in out and "Fatal Python error" not in out, out
    assert "aborting probe failed in a subprocess (killed by signal 6" in out, out
    assert "leopol: probe embreex failed" in out  # the session summary line


def test_a_probe_that_aborts_fails_in_ci(tmp_path):
    run = _pytest(tmp_path, ABORTING_PROBE, ci=True)
    out = run.stdout + run.stderr
    assert run.returncode not in (0, 5), out
    assert "required in CI: embreex: aborting probe failed" in out, out


def test_run_probe_names_exit_status_and_last_error_line():
    bad = check_env.run_probe("x", [sys.executable, "-c", "import os; os.abort()"], "abort")
    assert not bad.ok and "killed by signal 6" in bad.reason
    err = check_env.run_probe("x", [sys.executable, "-c", f"import {MISSING}"], "import")
    assert not err.ok
    assert f"exit 1: ModuleNotFoundError: No module named '{MISSING}'" in err.reason
    good = check_env.run_probe("x", [sys.executable, "-c", "pass"], "nothing")
    assert good.ok and good.reason == ""


@pytest.mark.parametrize("library", ["/nonexistent/libLLVM.so",
                                     "/usr/lib/x86_64-linux-gnu/libLLVM-15.so"])
def test_mitsuba_llvm_probe_catches_an_unusable_libllvm(library):
    """With libLLVM missing the variant raises; with Debian's libLLVM 15 (present beside 19 on
    Debian 12) a drjit kernel runs but the first render aborts the process: both are reported,
    and this process survives."""
    require("mitsuba")
    if library.endswith("-15.so") and not Path(library).exists():
        pytest.skip(f"{library} not installed (Debian 12's libllvm15)")
    code = ("from bench.mitsuba_ref import llvm_variant_probe\n"
            "ok, reason = llvm_variant_probe()\nprint(ok)\nprint(reason)\n")
    env = dict(os.environ, DRJIT_LIBLLVM_PATH=library, PYTHONPATH=str(ROOT))
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=600, cwd=ROOT)
    assert run.returncode == 0, run.stderr[-2000:]
    ok, reason = run.stdout.splitlines()[-2:]
    assert ok == "False"
    assert "llvm_ad_mono_polarized variant failed in a subprocess" in reason
    assert "libLLVM >= 16" in reason
    if library.endswith("-15.so"):
        assert "aborted (signal 6)" in reason


def test_system_package_list_is_the_one_ci_and_make_use():
    names = check_env.system_packages()
    assert {"blender", "python3-numpy", "xvfb", "xauth", "libllvm19", "make"} <= set(names)
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    make = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert "tools/bootstrap.sh" in ci and "tools/bootstrap.sh" in make
    assert not any(n in ci for n in ("libllvm19", "xauth")), "a second list in .ci/run"


def _as_user(argv: list[str]) -> list[str]:
    if os.geteuid() != 0:
        return argv
    runuser = shutil.which("runuser")
    if runuser is None:
        pytest.skip("running as root without runuser: cannot run bootstrap.sh as a user")
    return [runuser, "-u", "nobody", "--", *argv]


@pytest.mark.parametrize("ci", [False, True])
def test_bootstrap_as_a_user_names_the_missing_package_and_the_command(tmp_path, ci):
    if shutil.which("dpkg-query") is None:
        pytest.skip("no dpkg-query (not Debian): bootstrap.sh cannot check packages")
    folder = Path(tempfile.mkdtemp(prefix="leopol_pkgs_"))  # readable by the user below
    folder.chmod(0o755)
    listing = folder / "packages.txt"
    listing.write_text("# test list\nleopol-no-such-package  # never installed\n")
    listing.chmod(0o644)
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env["LEOPOL_SYSTEM_PACKAGES"] = str(listing)
    if ci:
        env["CI"] = "true"
    run = subprocess.run(_as_user(["env", *(f"{k}={v}" for k, v in env.items()
                                              if k in ("LEOPOL_SYSTEM_PACKAGES", "CI", "PATH")),
                                   "bash", str(ROOT / "tools" / "bootstrap.sh")]),
                         capture_output=True, text=True, timeout=120, env=env)
    shutil.rmtree(folder)
    lines = run.stdout.strip().splitlines()
    assert len(lines) == 1, run.stdout + run.stderr
    assert lines[0].startswith("leopol: missing system packages: leopol-no-such-package")
    assert "sudo apt-get install -y --no-install-recommends leopol-no-such-package" in lines[0]
    assert run.returncode == (1 if ci else 0)


def test_bootstrap_as_root_runs_apt_get_update_then_installs_the_missing(tmp_path):
    """As root: ``apt-get update`` then ``apt-get install`` of exactly the missing packages
    (a stub ``apt-get`` on PATH records its calls; nothing is installed)."""
    if os.geteuid() != 0:
        pytest.skip("bootstrap.sh installs only as root")
    if shutil.which("dpkg-query") is None:
        pytest.skip("no dpkg-query (not Debian): bootstrap.sh cannot check packages")
    stub = tmp_path / "bin"
    stub.mkdir()
    calls = tmp_path / "calls.txt"
    (stub / "apt-get").write_text(f'#!/bin/sh\necho "$*" >> {calls}\n')
    (stub / "apt-get").chmod(0o755)
    listing = tmp_path / "packages.txt"
    listing.write_text("make  # installed\nleopol-no-such-package  # missing\n")
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env.update(LEOPOL_SYSTEM_PACKAGES=str(listing), PATH=f"{stub}{os.pathsep}{env['PATH']}")
    run = subprocess.run(["bash", str(ROOT / "tools" / "bootstrap.sh")], capture_output=True,
                         text=True, timeout=120, env=env)
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.strip() == "leopol: installing the missing system packages: " \
        "leopol-no-such-package"
    assert calls.read_text().splitlines() == [
        "update -qq", "install -y -qq --no-install-recommends leopol-no-such-package"]


@pytest.mark.parametrize("ci", [False, True])
def test_bootstrap_as_root_when_apt_get_fails_says_so_and_fails_only_in_ci(tmp_path, ci):
    if os.geteuid() != 0:
        pytest.skip("bootstrap.sh installs only as root")
    if shutil.which("dpkg-query") is None:
        pytest.skip("no dpkg-query (not Debian): bootstrap.sh cannot check packages")
    stub = tmp_path / "bin"
    stub.mkdir()
    (stub / "apt-get").write_text("#!/bin/sh\necho 'E: no network' >&2\nexit 100\n")
    (stub / "apt-get").chmod(0o755)
    listing = tmp_path / "packages.txt"
    listing.write_text("leopol-no-such-package\n")
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env.update(LEOPOL_SYSTEM_PACKAGES=str(listing), PATH=f"{stub}{os.pathsep}{env['PATH']}")
    if ci:
        env["CI"] = "true"
    run = subprocess.run(["bash", str(ROOT / "tools" / "bootstrap.sh")], capture_output=True,
                         text=True, timeout=120, env=env)
    last = run.stdout.strip().splitlines()[-1]
    assert last.startswith("leopol: apt-get could not install leopol-no-such-package")
    assert last.endswith("fail under CI=true" if ci else "skip")
    assert run.returncode == (1 if ci else 0)

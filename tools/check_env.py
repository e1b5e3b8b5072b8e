"""What the test suite and the demo need beyond ``requirements-dev.txt``, probed safely.

Each probe runs in a subprocess, because the failures it looks for can abort the interpreter
(Mitsuba's LLVM variants with an unsupported libLLVM: "Fatal Python error: Aborted") or hang
it. A probe answers :class:`Probe` (``ok``, and a one-line ``reason`` naming what is missing and
how to get it); results are cached per process, so a pytest session runs each at most once.

Probes: ``bpy`` (the bpy module with mathutils), ``mitsuba`` (its scalar polarized variant),
``mitsuba_llvm`` (``bench.mitsuba_ref.llvm_variant_probe``: a tiny render in the LLVM
variant), ``embreex`` (a one-triangle Embree scene hit by one ray), ``blender`` (the binary:
``blender -b --version`` and a Python expression importing numpy).

Command line: ``python tools/check_env.py bpy blender ...`` prints one line per failing
probe and exits 1 if any failed (0 and no output when all pass); ``--quiet`` prints nothing.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The system packages (Debian names), read by tools/bootstrap.sh.
SYSTEM_PACKAGES = ROOT / "tools" / "system-packages.txt"
#: Seconds a probe may take (loaded machines compile Mitsuba kernels slowly).
TIMEOUT_S = 300


@dataclass(frozen=True)
class Probe:
    """Outcome of one probe: ``ok``, and ``reason`` (one line; '' when ok)."""

    name: str
    ok: bool
    reason: str = ""


def system_packages() -> list[str]:
    """Package names of :data:`SYSTEM_PACKAGES` (comments and blank lines dropped)."""
    lines = SYSTEM_PACKAGES.read_text(encoding="utf-8").splitlines()
    return [w for line in lines for w in line.split("#", 1)[0].split()]


def _hint(text: str) -> str:
    """An install hint for a failure text (a missing shared library is Blender's runtime)."""
    if "cannot open shared object file" in text:
        return ("; the bpy module needs Blender's runtime libraries: sudo apt-get install "
                "--no-install-recommends blender")
    if "No module named" in text:
        return "; it is in requirements-dev.txt: make venv"
    return ""


def run_probe(name: str, argv: list[str], what: str, env: dict | None = None) -> Probe:
    """Run ``argv``; ok on exit 0, else the failure's last telling line (a signal is named)."""
    try:
        res = subprocess.run(argv, capture_output=True, text=True, timeout=TIMEOUT_S,
                             env=env if env is not None else dict(os.environ),
                             stdin=subprocess.DEVNULL)
    except (OSError, subprocess.TimeoutExpired) as err:
        return Probe(name, False, f"{what}: did not run ({err})")
    if res.returncode == 0:
        return Probe(name, True)
    lines = [ln.strip() for ln in (res.stderr + "\n" + res.stdout).splitlines() if ln.strip()]
    last = next((ln for ln in reversed(lines) if "Error" in ln or "error" in ln),
                lines[-1] if lines else "no output")
    how = (f"killed by signal {-res.returncode}" if res.returncode < 0
           else f"exit {res.returncode}")
    return Probe(name, False, f"{what} failed in a subprocess ({how}: {last[:240]})"
                 f"{_hint(last)}")


def _python(code: str) -> list[str]:
    return [sys.executable, "-c", code]


def _probe_bpy() -> Probe:
    return run_probe("bpy", _python("import bpy, mathutils, bpy_extras"),
                     "import bpy")


def _probe_mitsuba() -> Probe:
    code = ("import mitsuba as mi\nmi.set_variant('scalar_spectral_polarized')\n"
            "mi.load_dict({'type': 'sphere'})\n")
    return run_probe("mitsuba", _python(code), "import mitsuba (scalar_spectral_polarized)")


def _probe_mitsuba_llvm() -> Probe:
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from bench.mitsuba_ref import llvm_variant_probe

    ok, reason = llvm_variant_probe()
    return Probe("mitsuba_llvm", ok, reason)


def _probe_embreex() -> Probe:
    code = (
        "import numpy as np\n"
        "from embreex import mesh_construction, rtcore_scene\n"
        "s = rtcore_scene.EmbreeScene()\n"
        "v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)\n"
        "mesh_construction.TriangleMesh(s, v, np.array([[0, 1, 2]], np.int32))\n"
        "hit = s.run(np.array([[0.2, 0.2, 1]], np.float32), np.array([[0, 0, -1]], np.float32))\n"
        "assert list(hit) == [0], hit\n")
    return run_probe("embreex", _python(code), "embreex (Embree) one-ray query")


def _probe_blender() -> Probe:
    exe = shutil.which("blender")
    if exe is None:
        return Probe("blender", False, "the blender binary is not on PATH: sudo apt-get install "
                     "--no-install-recommends blender python3-numpy")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    first = run_probe("blender", [exe, "-b", "--factory-startup", "--version"],
                      f"{exe} -b --version", env)
    if not first.ok:
        return first
    expr = "import numpy, sys; print('numpy', numpy.__version__)"
    second = run_probe("blender", [exe, "-b", "--factory-startup", "--python-exit-code", "1",
                                   "--python-expr", expr], f"{exe} -b --python-expr "
                       "'import numpy' (sudo apt-get install python3-numpy)", env)
    return second


PROBES = {"bpy": _probe_bpy, "mitsuba": _probe_mitsuba, "mitsuba_llvm": _probe_mitsuba_llvm,
          "embreex": _probe_embreex, "blender": _probe_blender}


#: The probes run in this process: name -> result.
RESULTS: dict[str, Probe] = {}


def probe(name: str) -> Probe:
    """The result of probe ``name`` (one of :data:`PROBES`), run once per process."""
    if name not in PROBES:
        raise ValueError(f"unknown probe {name!r}; known: {', '.join(PROBES)}")
    if name not in RESULTS:
        RESULTS[name] = PROBES[name]()
    return RESULTS[name]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("probes", nargs="+", choices=sorted(PROBES))
    parser.add_argument("--quiet", action="store_true", help="print nothing, exit status only")
    args = parser.parse_args(argv)
    failed = [p for p in (probe(n) for n in args.probes) if not p.ok]
    if not args.quiet:
        for p in failed:
            print(f"leopol: {p.name}: {p.reason}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

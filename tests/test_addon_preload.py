"""The add-on imports the core's render modules in a background thread when it registers
(operators.preload_core): the first render in a fresh Blender no longer pays those imports."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from conftest import require

require("bpy")

SCRIPT = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {root!r}); sys.path.insert(0, {tools!r})
    import leopol_bpy
    leopol_bpy.load_addon()
    pkg = [m for m in sys.modules if m.endswith(".operators") and "leopol" in m][0]
    ops = sys.modules[pkg]
    t = ops.preload_core()
    print("thread", t is not None)
    ops.wait_for_preload()
    print("warmed", ops.preloaded)
    names = [n.replace("..", "") for n in ops.PRELOAD]
    print("loaded", all(any(m.endswith(n.split("leopol_addon")[1]) and "leopol_addon" in m
                            for m in sys.modules) for n in names))
""")


def _run(env_extra: dict) -> str:
    import os
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, **env_extra}
    out = subprocess.run([sys.executable, "-c", SCRIPT.format(root=str(root),
                                                              tools=str(root / "tools"))],
                         capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def test_registration_preloads_the_render_modules_in_a_thread():
    text = _run({})
    assert "thread True" in text and "loaded True" in text and "warmed True" in text


def test_preload_can_be_switched_off():
    """Off, registration leaves the render modules unimported (so the test above does not
    pass because registration imports them anyway)."""
    text = _run({"LEOPOL_PRELOAD": "0"})
    assert "thread False" in text and "loaded False" in text and "warmed False" in text

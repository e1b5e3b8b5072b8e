"""Benchmark: campaign throughput on Dask vs serial, and the per-task overhead.

``.venv/bin/python bench/bench_campaign.py`` (no bpy needed: the sample satellite's exported
portable scene, ``sample_scenes/campaigns/sample_satellite.leopol-scene.npz``, 2664 triangles).

1. **Throughput**: 40 tasks (ISS passes over Siding Spring and Paranal in two weeks, visible
   epochs at 5 s, attitudes nadir and inertial) run serially in this process
   (``--serial`` path: no Dask) and on an embedded 2-worker ``LocalCluster``; the issue's
   target is ≤ 0.6× the serial wall time. Both write their Parquet datasets; the rows are
   compared for equality.
2. **Per-task overhead**: one 600-epoch light curve (1 s steps along the 2024-10-07 pass,
   nadir) submitted 3 times to a 1-worker cluster: overhead = client wall time − the light
   curve's own compute time (scheduling, transfer, scene cache lookup, Parquet write), against
   the issue's ≤ 5 % of the light curve. The first submission also pays the worker's one-time
   scene load (reported apart).

Writes ``bench/results/campaign.md``. The machine (2 cores) is shared by several sessions:
the figures are from a loaded machine, a measurement, not a test.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from leopol_addon.campaign.run import (  # noqa: E402
    SINGLE_THREADED_ENV,
    execute_task,
    local_cluster,
    read_results,
    run_campaign,
)
from leopol_addon.campaign.scene_file import load_scene  # noqa: E402
from leopol_addon.campaign.spec import load_spec  # noqa: E402
from leopol_addon.campaign.tasks import expand  # noqa: E402

SCENE = ROOT / "sample_scenes" / "campaigns" / "sample_satellite.leopol-scene.npz"
TLE = ROOT / "sample_scenes" / "campaigns" / "sample_satellite.tle"

SPEC = f"""
version = 1
name = "bench"
scene = "{SCENE}"
output = "{{out}}"
[window]
start = "2024-09-30T00:00:00Z"
end = "2024-10-14T00:00:00Z"
step_s = {{step}}
min_el_deg = 10.0
visible_only = true
[[satellites]]
tle = "{TLE}"
[[sites]]
preset = "Siding Spring"
[[sites]]
preset = "Paranal"
[[attitudes]]
name = "nadir"
mode = "nadir"
[[attitudes]]
name = "inertial"
mode = "inertial"
quaternion_wxyz = [0.9238795, 0.0, 0.3826834, 0.0]
[lightcurve]
pixels_across = 64
"""


def _spec(folder: Path, out: str, step_s: float = 5.0):
    path = folder / f"{out}.toml"
    path.write_text(SPEC.format(out=folder / out, step=step_s))
    spec = load_spec(path)
    return spec, expand(spec, load_scene(SCENE).sha256)


def _equal(x, y) -> bool:
    try:
        return bool(np.array_equal(x, y, equal_nan=True))
    except TypeError:  # strings
        return bool(np.array_equal(x, y))


def half(k: int, folder: Path, n_tasks: int, name: str, step_s: float) -> None:
    """Control run: every second task (k = 0 or 1) serially, in its own output folder."""
    spec, tasks = _spec(folder, f"{name}_{k}", step_s)
    run_campaign(spec, tasks[:n_tasks][k::2], load_scene(SCENE).sha256, serial=True,
                 echo=None)


def throughput(folder: Path, n_tasks: int = 40, rounds: int = 2, step_s: float = 5.0) -> dict:
    """``rounds`` × (serial, 2-worker LocalCluster, the same with Dask's monitors, control),
    interleaved so that a change of
    the machine's load hits all three alike; ``step_s`` the epoch step (a task's size)."""
    sha = load_scene(SCENE).sha256
    runs = []
    for r in range(rounds):
        spec_s, tasks = _spec(folder, f"serial{r}_{step_s:g}", step_s)
        spec_d, tasks_d = _spec(folder, f"dask{r}_{step_s:g}", step_s)
        if len(tasks) < n_tasks:
            raise SystemExit(f"only {len(tasks)} tasks in the bench window")
        tasks, tasks_d = tasks[:n_tasks], tasks_d[:n_tasks]
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        rep_s = run_campaign(spec_s, tasks, sha, serial=True, echo=None)
        serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        rep_d = run_campaign(spec_d, tasks_d, sha, workers=2, echo=None)
        dask = time.perf_counter() - t0  # includes starting and stopping the LocalCluster
        # the same cluster with Dask's own profiler and monitor intervals (only the malloc
        # setting of WORKER_DASK_CONFIG kept): what the quieter workers gain
        spec_l, tasks_l = _spec(folder, f"loud{r}_{step_s:g}", step_s)
        t0 = time.perf_counter()
        run_campaign(spec_l, tasks_l[:n_tasks], sha, workers=2, echo=None, profile=True)
        loud = time.perf_counter() - t0
        # control: the same tasks as two plain serial processes (half each), no Dask — the
        # parallel capacity this (shared) machine gives two processes right now
        t0 = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, __file__, "--half", str(k), str(folder),
                                   str(n_tasks), f"control{r}_{step_s:g}", str(step_s)],
                                  env={**os.environ, **SINGLE_THREADED_ENV})  # as the workers
                 for k in (0, 1)]
        if any(p.wait() for p in procs):
            raise SystemExit("control run failed")
        control = time.perf_counter() - t0
        a, b = read_results(spec_s.output), read_results(spec_d.output)
        key = [("task_index", "ascending"), ("epoch", "ascending")]
        a, b = a.sort_by(key), b.sort_by(key)
        same = a.column_names == b.column_names and all(
            _equal(a.column(c).to_numpy(zero_copy_only=False),
                   b.column(c).to_numpy(zero_copy_only=False)) for c in a.column_names)
        runs.append({"step_s": step_s, "load": load0, "serial_s": serial, "dask_s": dask,
                     "loud_s": loud,
                     "control_s": control,
                     "cluster_s": rep_d.cluster_seconds,
                     "serial_task_s": rep_s.task_seconds, "dask_task_s": rep_d.task_seconds,
                     "rows_equal": same})
    storage = sum(p.stat().st_size for p in (spec_d.output / "lightcurves").glob("*.parquet"))
    return {"tasks": n_tasks, "epochs": sum(t.epochs for t in tasks), "runs": runs,
            "rays": rep_s.rays, "bytes": storage, "rows": rep_s.rows}


def overhead(folder: Path, repeats: int = 3) -> dict:
    from distributed import Client

    spec, tasks = _spec(folder, "overhead")
    t = next(x for x in tasks if x.attitude.name == "nadir" and x.pass_.site.name.startswith(
        "Siding") and str(x.pass_.times[0]).startswith("2024-10-07"))
    t0 = t.pass_.times[0]
    times = t0 + np.arange(600).astype("timedelta64[s]").astype("timedelta64[ns]")
    task = dataclasses.replace(t, pass_=dataclasses.replace(t.pass_, times=times),
                               task_id="overhead600")
    out = folder / "overhead"
    sha = load_scene(SCENE).sha256
    # in-process reference: the light curve alone, warm
    execute_task(str(SCENE), sha, task, str(out))
    local = execute_task(str(SCENE), sha, task, str(out))
    rows = []
    with local_cluster(1) as cluster, Client(cluster) as client:  # as `campaign run` starts it
        for i in range(repeats):
            c0 = time.perf_counter()
            o = client.submit(execute_task, str(SCENE), sha, task, str(out), pure=False,
                              key=f"overhead-{i}").result()
            wall = time.perf_counter() - c0
            rows.append((wall, o.compute_seconds, o.seconds))
    return {"epochs": 600, "local_compute_s": local.compute_seconds,
            "local_task_s": local.seconds, "runs": rows}


def main() -> None:
    if len(sys.argv) == 7 and sys.argv[1] == "--half":
        half(int(sys.argv[2]), Path(sys.argv[3]), int(sys.argv[4]), sys.argv[5],
             float(sys.argv[6]))
        return
    with tempfile.TemporaryDirectory(prefix="leopol_bench_campaign_") as tmp:
        folder = Path(tmp)
        th = throughput(folder)
        big = throughput(folder, rounds=2, step_s=1.0)  # 5x the epochs per task
        ov = overhead(folder)
    cpus = os.cpu_count()
    try:
        load = os.getloadavg()
    except OSError:
        load = (float("nan"),) * 3
    lines = [
        "# Campaign benchmark (bench/bench_campaign.py)", "",
        f"Machine: {cpus} cores, **shared and loaded** (load average {load[0]:.1f} / "
        f"{load[1]:.1f} / {load[2]:.1f} when the run ended); the figures are a measurement "
        "on a loaded machine, not a test. Scene: the sample satellite (2664 triangles, "
        "faces integrator, 64 samples across).", "",
        "## Throughput: 40 tasks, serial vs 2-worker LocalCluster", "",
        "Interleaved rounds (serial, Dask, Dask with its monitors, control); the control "
        "runs the same tasks as two plain serial processes (half each, no Dask): its ratio "
        "is what two processes can gain on this machine at that moment, Dask or not. The cluster is"
        " `campaign.run.local_cluster` (forkserver start, no Dask malloc trim threshold, no "
        "statistical profiler, monitors at 1-2 s: `WORKER_DASK_CONFIG`); a fourth run in each "
        "round starts it with Dask's own profiler and monitor intervals.", "",
        "| epoch step | round | load avg | serial s | 2 workers s (of which cluster "
        "start+stop) | control s | Dask / serial | Dask without start+stop / serial "
        "| Dask with Dask's profiler and monitors / serial "
        "| control / serial | task s serial / Dask | rows equal |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for t in (th, big):
        for i, r in enumerate(t["runs"]):
            lines.append(
                f"| {r['step_s']:g} s | {i + 1} | {r['load']:.1f} | {r['serial_s']:.1f} | "
                f"{r['dask_s']:.1f} ({r['cluster_s']:.1f}) | "
                f"{r['control_s']:.1f} | **{r['dask_s'] / r['serial_s']:.2f}** | "
                f"{(r['dask_s'] - r['cluster_s']) / r['serial_s']:.2f} | "
                f"{r['loud_s'] / r['serial_s']:.2f} | "
                f"{r['control_s'] / r['serial_s']:.2f} | {r['serial_task_s']:.1f} / "
                f"{r['dask_task_s']:.1f} | {r['rows_equal']} |")
    lines += [
        "", f"Target: Dask / serial ≤ 0.6. {th['tasks']} tasks; at 5 s steps "
        f"{th['epochs']} epochs, {th['rays']:,} rays; at 1 s steps {big['epochs']} epochs, "
        f"{big['rays']:,} rays. Parquet (zstd, 5 s steps): {th['bytes'] / 1e3:.0f} kB for "
        f"{th['rows']} rows = {th['bytes'] / max(th['rows'], 1):.0f} B per epoch row (incl. "
        "per-file footers).", "",
        "## Per-task overhead on a 600-epoch light curve (1-worker LocalCluster)", "",
        f"In process: light curve {ov['local_compute_s']:.2f} s, whole task (with the "
        f"Parquet write) {ov['local_task_s']:.2f} s.", "",
        "| submission | client wall s | light curve s | task on worker s | overhead s | "
        "overhead % |", "|---|---|---|---|---|---|"]
    for i, (wall, comp, task_s) in enumerate(ov["runs"]):
        lines.append(f"| {i + 1}{' (scene load)' if i == 0 else ''} | {wall:.2f} | {comp:.2f} "
                     f"| {task_s:.2f} | {wall - comp:.3f} | {100 * (wall - comp) / comp:.1f} |")
    steady = [(w - c) / c for w, c, _ in ov["runs"][1:]]
    lines += ["", f"Steady-state overhead (submissions 2+): **{100 * np.mean(steady):.1f} %** "
              "of the light curve (target ≤ 5 %).", ""]
    text = "\n".join(lines)
    print(text)
    (ROOT / "bench" / "results" / "campaign.md").write_text(text, encoding="utf-8")


if __name__ == "__main__":
    main()

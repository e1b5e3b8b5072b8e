"""``python -m leopol_addon campaign plan|run SPEC.toml``.

``plan`` validates the spec, expands it into tasks and lists them with an estimate of rays and
time (from a calibration of a few epochs per attitude on this machine); ``run`` runs them
(embedded ``LocalCluster`` with all cores by default, ``--workers N``, ``--scheduler
tcp://host:8786`` for any Dask cluster, ``--serial`` without Dask), a progress line per
task, then writes ``summary.csv`` and ``lightcurves.png``. Every spec problem is found before
anything starts: one line naming the spec line, exit status 2.
"""

from __future__ import annotations

import argparse
import sys
import time

from ..errors import LeopolError
from ..validate import integer_in


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("campaign", help="sweeps of passes x variants on Dask "
                              "(docs/campaigns.md)")
    sub = p.add_subparsers(dest="campaign_command", metavar="ACTION", required=True)
    plan = sub.add_parser("plan", help="list the tasks of a spec with estimated rays and time")
    plan.add_argument("spec", help="campaign spec (TOML)")
    plan.add_argument("--workers", type=int, default=None,
                      help="workers for the time estimate (default: all cores)")
    plan.add_argument("--no-calibrate", action="store_true",
                      help="skip the calibration light curve (no ray/time estimate)")
    plan.add_argument("--limit", type=int, default=None, metavar="N",
                      help="list at most N tasks (the totals count all)")
    plan.set_defaults(func=_plan)
    run = sub.add_parser("run", help="run (or resume) a campaign")
    run.add_argument("spec", help="campaign spec (TOML)")
    run.add_argument("--scheduler", metavar="ADDRESS",
                     help="Dask scheduler, e.g. tcp://host:8786 (default: an embedded "
                          "LocalCluster)")
    run.add_argument("--workers", type=int, default=None,
                     help="LocalCluster worker processes (default: all cores)")
    run.add_argument("--serial", action="store_true", help="run in this process, no Dask")
    run.add_argument("--profile", action="store_true",
                     help="the embedded LocalCluster with Dask's statistical profiler and "
                          "default monitors (the dashboard's Profile page; slower tasks)")
    run.add_argument("--quiet", action="store_true", help="no line per task")
    run.add_argument("--no-summary", action="store_true",
                     help="do not write summary.csv / lightcurves.png")
    run.set_defaults(func=_run)


def _load(args):
    from .spec import load_spec
    from .tasks import expand

    spec = load_spec(args.spec)
    from .scene_file import load_scene

    scene = load_scene(spec.scene_path)
    return spec, scene, expand(spec, scene.sha256)


def calibrate(scene, tasks, epochs: int = 8) -> dict[str, tuple[float, float]]:
    """Per attitude variant: (seconds, rays) per epoch, measured here on ``epochs`` epochs
    spread evenly over the first three tasks with that attitude (epochs in the Earth's
    shadow included: they cost no rays, as in the campaign)."""
    import dataclasses

    import numpy as np

    from .tasks import run_task

    out: dict[str, tuple[float, float]] = {}
    for name in dict.fromkeys(t.attitude.name for t in tasks):
        mine = [t for t in tasks if t.attitude.name == name][:3]
        times = np.concatenate([t.pass_.times for t in mine])
        pick = np.unique(np.linspace(0, len(times) - 1, min(epochs, len(times))).astype(int))
        seconds = rays = 0.0
        for j, t in enumerate(mine):
            first = sum(m.epochs for m in mine[:j])
            local = pick[(pick >= first) & (pick < first + t.epochs)] - first
            if not len(local):
                continue
            short = dataclasses.replace(t, pass_=dataclasses.replace(
                t.pass_, times=t.pass_.times[local]))
            if j == 0:
                run_task(scene, short)  # warm-up (caster build, imports)
            t0 = time.perf_counter()
            rays += run_task(scene, short).rays
            seconds += time.perf_counter() - t0
        out[name] = (seconds / len(pick), rays / len(pick))
    return out


def _plan(args: argparse.Namespace) -> int:
    import os

    if args.workers is not None:
        integer_in("--workers", args.workers, 1, 100000, "")
    spec, scene, tasks = _load(args)
    workers = args.workers or os.cpu_count() or 1
    cal = {} if args.no_calibrate else calibrate(scene, tasks)
    total_s = total_rays = 0.0
    print(f"campaign {spec.name}: {len(tasks)} tasks; scene {spec.scene_path.name} "
          f"({scene.geometry.base.n_triangles} triangles, sha256 {scene.sha256[:12]}…); "
          f"output {spec.output}")
    print(f"{'task':>6} {'id':16} {'epochs':>6} {'est. rays':>11} {'est. s':>7}  description")
    for i, t in enumerate(tasks):
        sec, rays = cal.get(t.attitude.name, (float("nan"), float("nan")))
        total_s += sec * t.epochs
        total_rays += rays * t.epochs
        if args.limit is None or i < args.limit:
            print(f"{t.index:>6} {t.task_id:16} {t.epochs:>6} {rays * t.epochs:>11,.0f} "
                  f"{sec * t.epochs:>7.2f}  {t.describe()}")
    if args.limit is not None and len(tasks) > args.limit:
        print(f"   ... {len(tasks) - args.limit} more")
    epochs = sum(t.epochs for t in tasks)
    if cal:
        print(f"total: {len(tasks)} tasks, {epochs} epochs, ~{total_rays:,.0f} rays, "
              f"~{total_s:.0f} s of compute = ~{total_s / workers:.0f} s on {workers} "
              f"worker(s) (calibrated here on up to 8 epochs per attitude)")
    else:
        print(f"total: {len(tasks)} tasks, {epochs} epochs")
    return 0


def _run(args: argparse.Namespace) -> int:
    from .run import require_dependencies, run_campaign

    if args.workers is not None:
        integer_in("--workers", args.workers, 1, 4096, "")
    if args.serial and args.scheduler:
        raise LeopolError("--serial and --scheduler exclude each other")
    require_dependencies(dask=not args.serial)
    spec, scene, tasks = _load(args)  # everything validated before anything starts
    print(f"campaign {spec.name}: {len(tasks)} tasks, {sum(t.epochs for t in tasks)} epochs; "
          f"output {spec.output}", flush=True)

    def echo(line: str) -> None:
        print(line, flush=True)

    import signal
    import threading

    def terminate(_signum, _frame):  # SIGTERM (e.g. Blender's Cancel): stop like Ctrl-C,
        raise KeyboardInterrupt      # so the embedded cluster is shut down, not orphaned

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, terminate) if main else None
    try:
        report = run_campaign(spec, tasks, scene.sha256, scheduler=args.scheduler,
                              workers=args.workers, serial=args.serial,
                              echo=None if args.quiet else echo, profile=args.profile)
    except KeyboardInterrupt:
        print("leopol: campaign interrupted; finished tasks are kept: run again to resume",
              file=sys.stderr)
        return 130
    finally:
        if main:
            signal.signal(signal.SIGTERM, previous)
    print(f"campaign {spec.name}: {report.summary()}", flush=True)
    if not args.no_summary and report.done + report.skipped:
        from .results import write_summary

        paths = write_summary(spec.output)
        print("wrote " + ", ".join(str(p) for p in paths.values()), flush=True)
    print(f"results: {spec.output / 'lightcurves'} (Parquet dataset)"
          + (f"; failures: {spec.output / 'failures'}" if report.failed else ""), flush=True)
    return 1 if report.failed else 0

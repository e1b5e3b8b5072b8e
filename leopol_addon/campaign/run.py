"""Running a campaign: serially, on an embedded Dask ``LocalCluster``, or on any Dask cluster.

Output folder (``output`` of the spec; docs/campaigns.md)::

    campaign.json                         the plan: spec and scene digests, one entry per task
    lightcurves/task-NNNNNN-<id>.parquet  one file per finished task, one row per epoch
    failures/task-NNNNNN-<id>.parquet     one file (one row) per task that raised
    images/task-NNNNNN-<id>/epoch_EEEEE.exr  Stokes images at the spec's image_epochs

``lightcurves/`` is one Parquet dataset (``pyarrow.dataset.dataset(out / "lightcurves")``):
the task's parameters are columns of every row (tasks.py ``TASK_COLUMNS``). Each file is
written by the worker that computed it, to a temporary ``.…tmp`` name, fsync'ed and renamed
(``_atomic.py``), so a reader — or a resume — never sees half a task. File names are fixed by
the task (index and id), so a task run twice (a killed worker's task that Dask retries) writes
the same rows to the same name: never duplicated. A resume reads each existing file's footer
and skips the task when its ``leopol.task_id`` metadata and row count match; anything else is
recomputed. A task that raises writes its error to ``failures/`` and the campaign goes on.

Workers load the scene once per process (cached by its sha256). Dask and pyarrow are optional
dependencies (:func:`require_dependencies`).
"""

from __future__ import annotations

import itertools
import json
import os
import time
import traceback
from collections.abc import Callable
from contextlib import ExitStack, contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import LeopolError
from ._atomic import TMP_SUFFIX, remove_stale_temporaries, write_atomic, write_text_atomic
from .scene_file import PortableScene, load_scene
from .spec import CampaignSpec
from .tasks import Task, TaskResult, run_task

ROWS_FORMAT = "leopol-campaign-rows 1"
#: Tasks kept in flight on a Dask cluster: this many per worker, at least IN_FLIGHT_MIN.
IN_FLIGHT_PER_WORKER = 4
IN_FLIGHT_MIN = 64
INSTALL_HINT = ("campaigns need dask[distributed] and pyarrow: "
                "pip install \"dask[distributed]\" pyarrow")


def require_dependencies(dask: bool = True) -> None:
    """Raise LeopolError with the install command if pyarrow (or distributed) is missing."""
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
        if dask:
            import distributed  # noqa: F401
    except ImportError as err:
        raise LeopolError(f"{INSTALL_HINT} ({err})") from None


def task_file(out: Path, task: Task, kind: str = "lightcurves") -> Path:
    return Path(out) / kind / f"task-{task.index:06d}-{task.task_id}.parquet"


def image_folder(out: Path, task: Task) -> Path:
    """``images/task-NNNNNN-<id>/`` (``epoch_EEEEE.exr`` per chosen epoch)."""
    return Path(out) / "images" / f"task-{task.index:06d}-{task.task_id}"


# --------------------------------------------------------------------------- the worker side
_SCENES: dict[str, PortableScene] = {}


def cached_scene(path: str, sha256: str) -> PortableScene:
    """The scene at ``path``, loaded once per process and checked against ``sha256``."""
    scene = _SCENES.get(sha256)
    if scene is None:
        scene = load_scene(path)
        if scene.sha256 != sha256:
            raise LeopolError(f"scene file {path!r} changed since the campaign was planned "
                              f"(sha256 {scene.sha256[:12]}… != {sha256[:12]}…)")
        _SCENES[sha256] = scene
    return scene


def result_table(result: TaskResult, task: Task):
    """The task's rows as a pyarrow Table with the leopol metadata."""
    import numpy as np
    import pyarrow as pa

    arrays = {}
    for name, values in result.columns.items():
        if name == "time_utc":
            arrays[name] = pa.array(np.asarray(values, "datetime64[ns]").astype(np.int64),
                                    pa.timestamp("ns", tz="UTC"))
        elif isinstance(values, list):
            arrays[name] = pa.array(values, pa.string())
        else:
            arrays[name] = pa.array(np.asarray(values))
    table = pa.table(arrays)
    meta = {"leopol.format": ROWS_FORMAT, "leopol.task_id": task.task_id,
            "leopol.task_index": str(task.index), "leopol.rows": str(result.rows),
            "leopol.rays": str(result.rays), "leopol.seconds": f"{result.seconds:.6f}",
            "leopol.task": task.describe()}
    return table.replace_schema_metadata({k.encode(): v.encode() for k, v in meta.items()})


def _write_parquet(table, path: Path) -> None:
    import pyarrow.parquet as pq

    write_atomic(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))


@dataclass(frozen=True)
class TaskOutcome:
    """What a worker reports for one task: ``status`` "done" or "failed"; ``seconds``: the
    whole task on the worker (scene cache, compute, Parquet write), ``compute_seconds``: the
    light curve alone (tasks.run_task)."""

    index: int
    task_id: str
    status: str
    rows: int = 0
    rays: int = 0
    seconds: float = 0.0
    error: str = ""
    worker_pid: int = 0
    compute_seconds: float = 0.0


def _worker_sees(scene_path: str, out: str) -> str:
    """'' if this process can read the scene and write into the output folder, else why."""
    if not os.path.isfile(scene_path):
        return f"no scene file {scene_path}"
    probe = Path(out) / "lightcurves" / f".probe-{os.getpid()}{TMP_SUFFIX}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        return f"cannot write in {out} ({err.strerror})"
    return ""


def execute_task(scene_path: str, scene_sha256: str, task: Task, out: str) -> TaskOutcome:
    """Compute one task and write its file (or its failure record); never raises for a
    failure of the task itself (a killed process, of course, returns nothing)."""
    out_p = Path(out)
    t0 = time.perf_counter()
    try:
        scene = cached_scene(scene_path, scene_sha256)
        result = run_task(scene, task)
        if result.images:  # before the rows: a finished task has its images
            from ..io.exr import write_stokes_exr

            folder = image_folder(out_p, task)
            for epoch, image in result.images:
                write_stokes_exr(image, folder / f"epoch_{epoch:05d}.exr")
        _write_parquet(result_table(result, task), task_file(out_p, task))
        with suppress(FileNotFoundError):
            task_file(out_p, task, "failures").unlink()
        return TaskOutcome(task.index, task.task_id, "done", result.rows, result.rays,
                           time.perf_counter() - t0, worker_pid=os.getpid(),
                           compute_seconds=result.seconds)
    except Exception as err:  # a failing task is recorded, the campaign goes on
        text = f"{type(err).__name__}: {err}"
        record_failure(out_p, task, text, traceback.format_exc())
        return TaskOutcome(task.index, task.task_id, "failed", seconds=time.perf_counter() - t0,
                           error=text, worker_pid=os.getpid())


def record_failure(out: Path, task: Task, error: str, trace: str = "") -> Path:
    """Write the task's row of the failures table (atomically)."""
    import pyarrow as pa

    row = pa.table({"task_id": [task.task_id], "task_index": [task.index],
                    "task": [task.describe()], "error": [error], "traceback": [trace],
                    "time_utc": [time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())]})
    path = task_file(out, task, "failures")
    _write_parquet(row, path)
    return path


# --------------------------------------------------------------------------- the client side
def completed(out: Path, task: Task) -> bool:
    """Whether the task's file exists, is readable Parquet and holds this task's rows."""
    import pyarrow.parquet as pq

    path = task_file(out, task)
    if not path.exists():
        return False
    try:
        md = pq.read_metadata(path)
        meta = {k.decode(): v.decode() for k, v in (md.metadata or {}).items()}
    except Exception:  # unreadable: recompute
        return False
    return (meta.get("leopol.format") == ROWS_FORMAT and meta.get("leopol.task_id") ==
            task.task_id and md.num_rows == task.epochs)


def write_plan(spec: CampaignSpec, scene_sha256: str, tasks: list[Task]) -> Path:
    """``campaign.json`` in the output folder (atomically)."""
    plan = {"format": "leopol-campaign 1", "name": spec.name, "spec": str(spec.path),
            "spec_sha256": spec.digest, "scene": str(spec.scene_path),
            "scene_sha256": scene_sha256,
            "tasks": [{"index": t.index, "task_id": t.task_id, "epochs": t.epochs,
                       "task": t.describe()} for t in tasks]}
    return write_text_atomic(spec.output / "campaign.json", json.dumps(plan, indent=1))


@dataclass
class CampaignReport:
    """Totals of a run: tasks done now, skipped (already complete), failed; rows; rays;
    wall seconds; compute seconds summed over tasks; seconds spent starting and stopping the
    embedded cluster (included in the wall time); the outcomes."""

    tasks: int
    done: int = 0
    skipped: int = 0
    failed: int = 0
    rows: int = 0
    rays: int = 0
    wall_seconds: float = 0.0
    task_seconds: float = 0.0
    workers: int = 1
    cluster_seconds: float = 0.0
    outcomes: list[TaskOutcome] = field(default_factory=list)

    def summary(self) -> str:
        return (f"{self.done} tasks computed, {self.skipped} already complete, {self.failed} "
                f"failed of {self.tasks}; {self.rows} epochs, {self.rays:,} rays; "
                f"{self.wall_seconds:.1f} s wall on {self.workers} worker(s) "
                f"({self.task_seconds:.1f} s of task time)")


def _eta(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


ProgressHook = Callable[[TaskOutcome, "CampaignReport", Any], None]


#: Worker processes run one task at a time on one core: numpy's BLAS (OpenBLAS/MKL) and OpenMP
#: pools left at their default (a thread per core in every worker) oversubscribe the machine
#: (bench/bench_campaign.py measures both).
SINGLE_THREADED_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                       "MKL_NUM_THREADS": "1"}

#: Dask's nannies start workers with ``MALLOC_TRIM_THRESHOLD_=65536`` (its default
#: ``distributed.nanny.pre-spawn-environ``, meant to return freed memory to the OS). Setting
#: it also turns off glibc's dynamic mmap threshold, so every numpy array above 128 kB a task
#: makes is mmap-ed and unmapped again: the 40-task bench campaign then takes ~19x the page
#: faults and ~1.2x the CPU time of the same tasks run serially (bench/bench_campaign.py). A
#: light-curve task frees its arrays when it ends, so the embedded cluster unsets it.
#:
#: The rest quiets the periodic work each worker, nanny and the scheduler does beside the task,
#: which on a machine with as many workers as cores takes its CPU from the tasks: Dask's
#: statistical profiler (every 10 ms it takes the GIL from the task's thread to walk its stack:
#: off — a campaign's tasks are one function, ``execute_task``, timed by its own outcome), the
#: memory monitor of worker and nanny (every 100 ms → 1 s: a task holds tens of MB), the
#: system monitor (500 ms → 2 s) and the event-loop tick (20 ms → 500 ms, Dask's own test
#: setting). On the 40-task bench campaign at 1 s steps the 2 workers took 0.51-0.53× the
#: serial time with it and 0.56-0.62× without, interleaved in the same rounds
#: (bench/results/campaign.md).
WORKER_DASK_CONFIG = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                      "distributed.worker.profile.enabled": False,
                      "distributed.worker.memory.monitor-interval": "1s",
                      "distributed.admin.system-monitor.interval": "2s",
                      "distributed.admin.system-monitor.gil.enabled": False,
                      "distributed.admin.tick.interval": "500ms"}


def _start_method() -> str:
    """How the embedded cluster starts its worker processes: ``forkserver`` where the platform
    has it (one fresh server process imports Python, numpy and Dask once and forks every
    worker from it: a single-threaded parent, so as safe as ``spawn``, and the cluster starts
    and stops in about half the wall time of Dask's default ``spawn`` of each worker from
    scratch, bench/results/campaign.md), else ``spawn``."""
    import multiprocessing

    return ("forkserver" if "forkserver" in multiprocessing.get_all_start_methods()
            else "spawn")


@contextmanager
def local_cluster(n_workers: int, *, dashboard: str | None = None, profile: bool = False):
    """The embedded ``LocalCluster`` (a context manager; closed at exit): ``n_workers``
    processes of one thread each, with :data:`SINGLE_THREADED_ENV`, without Dask's malloc trim
    threshold and its profiler, with slower monitors (:data:`WORKER_DASK_CONFIG`; ``profile``:
    Dask's own profiler and monitor intervals, for the dashboard's Profile page, at the
    tasks' expense), started by :func:`_start_method` — the config held for the cluster's
    lifetime, so a worker the nanny restarts is started the same way."""
    import logging

    import dask
    from distributed import LocalCluster

    config = {k: v for k, v in WORKER_DASK_CONFIG.items() if not profile or "MALLOC" in k}
    with dask.config.set({**config,
                          "distributed.worker.multiprocessing-method": _start_method()}), \
            LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                         dashboard_address=dashboard, silence_logs=logging.CRITICAL,
                         env=dict(SINGLE_THREADED_ENV)) as cluster:
        yield cluster


def run_campaign(spec: CampaignSpec, tasks: list[Task], scene_sha256: str, *,
                 scheduler: str | None = None, workers: int | None = None,
                 serial: bool = False, echo: Callable[[str], None] | None = print,
                 on_outcome: ProgressHook | None = None, profile: bool = False
                 ) -> CampaignReport:
    """Run the tasks not yet complete; returns a :class:`CampaignReport`.

    ``serial``: in this process, no Dask. Otherwise ``scheduler`` (``tcp://host:8786``) or an
    embedded ``LocalCluster`` of ``workers`` processes (default: all cores), one thread each
    (``profile``: with Dask's profiler and monitors, :func:`local_cluster`).
    ``echo``: the progress line per completed task (tasks done, epochs, rays, ETA).
    ``on_outcome(outcome, report, client)`` after each task (tests use it to kill a worker
    or to interrupt). Ctrl-C stops the run; finished tasks stay, a resume does the rest.
    """
    require_dependencies(dask=not serial)
    out = spec.output
    (out / "lightcurves").mkdir(parents=True, exist_ok=True)
    (out / "failures").mkdir(parents=True, exist_ok=True)
    for sub in ("lightcurves", "failures"):
        remove_stale_temporaries(out / sub)
    known = {task_file(out, t).name for t in tasks}
    stale = [p for p in (out / "lightcurves").glob("task-*.parquet") if p.name not in known]
    if stale:
        raise LeopolError(f"output {str(out)!r} holds {len(stale)} task file(s) of another "
                          f"campaign (e.g. {stale[0].name}): choose another output folder or "
                          "remove them")
    write_plan(spec, scene_sha256, tasks)
    todo = [t for t in tasks if not completed(out, t)]
    report = CampaignReport(tasks=len(tasks), skipped=len(tasks) - len(todo))
    say = echo or (lambda _s: None)
    if report.skipped:
        say(f"campaign {spec.name}: {report.skipped} of {len(tasks)} tasks already complete "
            "(checked), resuming")
    start = time.perf_counter()
    total_epochs = sum(t.epochs for t in todo)
    epochs_done = 0
    by_index = {t.index: t for t in tasks}

    def record(o: TaskOutcome, client: Any) -> None:
        nonlocal epochs_done
        report.outcomes.append(o)
        report.task_seconds += o.seconds
        task = by_index[o.index]
        epochs_done += task.epochs
        if o.status == "done":
            report.done += 1
            report.rows += o.rows
            report.rays += o.rays
        else:
            report.failed += 1
        elapsed = time.perf_counter() - start
        left = total_epochs - epochs_done
        eta = elapsed / max(epochs_done, 1) * left
        finished = report.done + report.failed + report.skipped
        line = (f"[{finished}/{len(tasks)}] task {o.index} {o.status} in {o.seconds:.2f} s: "
                f"{task.epochs} epochs, {o.rays:,} rays; total {report.rows} epochs, "
                f"{report.rays:,} rays, {report.failed} failed; ETA {_eta(eta)}")
        if o.status == "failed":
            line += f" — {o.error}"
        say(line)
        if on_outcome is not None:
            on_outcome(o, report, client)

    scene_path = str(spec.scene_path)
    try:
        if serial or not todo:
            report.workers = 1
            for t in todo:
                record(execute_task(scene_path, scene_sha256, t, str(out)), None)
        else:
            _run_dask(todo, scene_path, scene_sha256, str(out), scheduler, workers, report,
                      record, say, profile)
    finally:
        report.wall_seconds = time.perf_counter() - start
    return report


def submission_order(tasks: list[Task]) -> list[Task]:
    """The tasks longest first (most epochs; ties by index), as they are submitted (and
    prioritised) on a cluster: the last tasks to start are the short ones, so no worker waits
    long for the one still finishing a long pass (longest-processing-time-first scheduling;
    its makespan is within 4/3 of the optimum)."""
    return sorted(tasks, key=lambda t: (-t.epochs, t.index))


def _run_dask(todo: list[Task], scene_path: str, sha: str, out: str, scheduler: str | None,
              workers: int | None, report: CampaignReport,
              record: Callable[[TaskOutcome, Any], None], say: Callable[[str], None],
              profile: bool = False) -> None:
    from distributed import Client, as_completed

    cluster = None
    dashboard: str | None = None
    stack = ExitStack()  # holds the embedded cluster (and its Dask config) until the end
    t_start = time.perf_counter()
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as err:
            raise LeopolError(f"--scheduler {scheduler}: cannot connect ({err})") from None
    else:
        n = workers or os.cpu_count() or 1
        try:
            import bokeh  # noqa: F401
            dashboard = ":0"
        except ImportError:
            dashboard = None
        cluster = stack.enter_context(local_cluster(n, dashboard=dashboard, profile=profile))
        try:
            client = Client(cluster)
        except BaseException:
            stack.close()
            raise
    report.cluster_seconds = time.perf_counter() - t_start
    try:
        report.workers = len(client.scheduler_info().get("workers", {})) or (workers or 1)
        if cluster is None or dashboard:
            with suppress(Exception):  # no dashboard (bokeh missing): no link
                say(f"dashboard: {client.dashboard_link}")
        if cluster is None:  # a remote cluster: do its workers see the scene and the output?
            blind = {w: why for w, why in client.run(_worker_sees, scene_path, out).items()
                     if why}
            if blind:
                w, why = next(iter(blind.items()))
                raise LeopolError(f"{len(blind)} worker(s) cannot use the campaign's files "
                                  f"(e.g. {w}: {why}): the scene and the output folder must "
                                  "be on a filesystem shared under the same path "
                                  "(docs/campaigns.md)")
        # A bounded window of tasks in flight (refilled as they finish): the scheduler and
        # the client hold O(window) state however large the campaign is.
        window = max(IN_FLIGHT_MIN, IN_FLIGHT_PER_WORKER * max(report.workers, 1))
        pending = iter(submission_order(todo))
        by_key: dict[str, Task] = {}

        def submit(t: Task):
            fut = client.submit(execute_task, scene_path, sha, t, out, pure=False,
                                key=f"leopol-task-{t.index:06d}-{t.task_id}",
                                priority=t.epochs)
            by_key[fut.key] = t
            return fut

        queue = as_completed([submit(t) for t in itertools.islice(pending, window)])
        for fut in queue:
            t = by_key.pop(fut.key)
            try:
                outcome = fut.result()
            except Exception as err:  # e.g. KilledWorker: the task killed every worker
                text = f"{type(err).__name__}: {err}"
                record_failure(Path(out), t, text)
                outcome = TaskOutcome(t.index, t.task_id, "failed", error=text)
            fut.release()
            nxt = next(pending, None)
            if nxt is not None:
                queue.add(submit(nxt))
            record(outcome, client)
    finally:
        t_stop = time.perf_counter()
        client.close()
        stack.close()
        report.cluster_seconds += time.perf_counter() - t_stop


# --------------------------------------------------------------------------- reading back
def read_results(out: str | Path):
    """The campaign's rows as one pyarrow Table (the ``lightcurves/`` dataset)."""
    require_dependencies(dask=False)
    import pyarrow.dataset as ds

    folder = Path(out) / "lightcurves"
    if not any(folder.glob("task-*.parquet")):
        raise LeopolError(f"{str(folder)!r}: no finished tasks")
    return ds.dataset(folder, format="parquet").to_table()


def read_failures(out: str | Path):
    """The failures table (pyarrow Table; empty when nothing failed)."""
    require_dependencies(dask=False)
    import pyarrow as pa
    import pyarrow.dataset as ds

    folder = Path(out) / "failures"
    if not any(folder.glob("task-*.parquet")):
        return pa.table({"task_id": pa.array([], pa.string()),
                         "task_index": pa.array([], pa.int64()),
                         "task": pa.array([], pa.string()), "error": pa.array([], pa.string())})
    return ds.dataset(folder, format="parquet").to_table()

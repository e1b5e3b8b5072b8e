"""Campaigns: the portable scene, the spec's errors, serial = Dask row for row, killed workers,
interrupt and resume, failures (issue 15). Small scenes and few epochs: the machine is shared."""

from __future__ import annotations

import dataclasses
import os
import re
import signal
from pathlib import Path

import numpy as np
import pytest
from campaign_scenes import SPEC, TLE_FILE, small_satellite, write_campaign
from conftest import require, run_cli

from leopol_addon.campaign import scene_file
from leopol_addon.campaign.scene_file import load_scene, save_scene
from leopol_addon.campaign.spec import load_spec
from leopol_addon.campaign.tasks import expand, run_task
from leopol_addon.errors import LeopolError
from leopol_addon.imaging.lightcurve import light_curve
from leopol_addon.optics.materials import get_material
from leopol_addon.orbit.passes import pass_geometry
from leopol_addon.orbit.placement import scene_placement
from leopol_addon.orbit.tle import load_tle_file, select_tle


# ---------------------------------------------------------------------------- scene file
def test_scene_file_round_trip_and_checksum(tmp_path):
    sc = small_satellite()
    path = tmp_path / "s.leopol-scene.npz"
    digest = save_scene(sc, path)
    back = load_scene(path)
    assert back.sha256 == digest and len(digest) == 64
    b0, b1 = sc.geometry.base, back.geometry.base
    for name in ("vertices", "triangles", "material_index", "face_index", "object_index"):
        np.testing.assert_array_equal(getattr(b0, name), getattr(b1, name))
    assert b1.materials == b0.materials and back.materials[1].preset == "Si"
    assert [h.name for h in back.geometry.hinges] == ["Wing+", "Wing-"]
    np.testing.assert_array_equal(back.geometry.hinges[1].vertices, sc.geometry.hinges[1].vertices)
    assert back.tles == sc.tles and back.observatories == sc.observatories
    # the same content gives the same digest; one changed vertex byte is refused
    assert save_scene(back, tmp_path / "again.leopol-scene.npz") == digest
    header, arrays = scene_file.scene_content(sc)
    arrays["vertices"] = arrays["vertices"].copy()
    arrays["vertices"][3, 1] += 1e-9
    header["sha256"] = digest  # a damaged file keeps its recorded digest
    blob = np.frombuffer(__import__("json").dumps(header).encode(), np.uint8)
    bad = tmp_path / "bad.leopol-scene.npz"
    np.savez(bad, header=blob, **arrays)
    with pytest.raises(LeopolError, match="checksum mismatch"):
        load_scene(bad)
    header["version"] = 99
    blob = np.frombuffer(__import__("json").dumps(header).encode(), np.uint8)
    np.savez(bad, header=blob, **arrays)
    with pytest.raises(LeopolError, match="version 99 is not supported"):
        load_scene(bad)
    with pytest.raises(LeopolError, match="no such file"):
        load_scene(tmp_path / "missing.npz")


# ---------------------------------------------------------------------------- the task
def test_task_is_the_light_curve_of_its_pass(tmp_path):
    """A task's rows are the core light curve of the pass under the attitude (independent
    call chain: pass_geometry → scene_placement → wing hinge angles → light_curve)."""
    spec = load_spec(write_campaign(tmp_path))
    scene = load_scene(spec.scene_path)
    tasks = expand(spec, scene.sha256)
    task = next(t for t in tasks if t.attitude.mode == "sun_pointing" and t.epochs >= 4)
    got = run_task(scene, task)
    iss = select_tle(load_tle_file(TLE_FILE), "ISS (ZARYA)")
    geo = pass_geometry(iss, task.pass_.site, task.pass_.times, attitude="sun_pointing",
                        min_el_deg=10.0)
    pl = scene_placement(geo)
    wing = np.deg2rad(geo.wing_angle_deg)
    ref = light_curve(scene.geometry, pl.k_s, pl.k_v, sunlit_fraction=geo.sunlit_fraction,
                      hinge_angles=np.stack([wing, wing], axis=1), options=spec.lightcurve,
                      camera_rotations=pl.camera_rotation_body)
    np.testing.assert_array_equal(got.columns["S0_m2_sr"], ref.S[:, 0])
    np.testing.assert_array_equal(got.columns["dop"], ref.dop)
    assert got.columns["task_id"] == [task.task_id] * task.epochs
    np.testing.assert_allclose(got.columns["el_deg"], geo.el_deg)


def test_material_variants_and_wavelengths(tmp_path):
    extra = """
[[materials]]
name = "as_built"

[[materials]]
name = "gold_bus"
set = { Bus = "Au", Cells = { sigma = 0.3 } }

[[materials]]
name = "rough"
grid = { material = "Bus", sigma = [0.05, 0.4] }
"""
    path = write_campaign(tmp_path, extra=extra)
    path.write_text(path.read_text().replace("wavelengths_nm = [550.0]",
                                             "wavelengths_nm = [550.0, 700.0]"))
    spec = load_spec(path)
    scene = load_scene(spec.scene_path)
    names = [m.name for m in spec.materials]
    assert names == ["as_built", "gold_bus", "rough[sigma=0.05]", "rough[sigma=0.4]"]
    gold = spec.materials[1].optics(scene, 700.0)
    n, k = get_material("Au").nk(700.0)
    assert (gold[0].n, gold[0].k) == (pytest.approx(n), pytest.approx(k))
    assert gold[1].sigma == 0.3 and gold[1].n == pytest.approx(get_material("Si").nk(700.0)[0])
    # a preset material not overridden follows the task's wavelength; typed values stay
    as_built = spec.materials[0].optics(scene, 700.0)
    assert as_built[0].k == pytest.approx(get_material("Al").nk(700.0)[1])
    assert spec.materials[0].optics(scene, 550.0) == scene.geometry.base.materials
    assert [o.sigma for o in (spec.materials[2].optics(scene, 550.0)[0],
                              spec.materials[3].optics(scene, 550.0)[0])] == [0.05, 0.4]
    tasks = expand(spec, scene.sha256)
    n_pass = len({(t.pass_.site.name, t.pass_.index) for t in tasks})
    assert len(tasks) == n_pass * 2 * 4 * 2 and len({t.task_id for t in tasks}) == len(tasks)


# ---------------------------------------------------------------------------- bad specs
def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


BAD = [
    ("unknown key", lambda s: s.replace("step_s = 90.0", "step_s = 90.0\nstep = 3"),
     "step = 3", r"unknown key 'step' in \[window\]"),
    ("unreadable TLE", lambda s: s.replace(str(TLE_FILE), "missing.tle"),
     "missing.tle", r"satellites\[1\]\.tle"),
    ("empty window", lambda s: s.replace('end = "2024-10-09T00:00:00Z"',
                                         'end = "2024-10-06T00:00:00Z"'),
     'end = "2024-10-06', r"\[window\] is empty"),
    ("window without passes", lambda s: s.replace('end = "2024-10-09T00:00:00Z"',
                                                  'end = "2024-10-07T00:05:00Z"'),
     "[window]", r"holds no pass"),
    ("unknown preset", lambda s: s + '\n[[materials]]\nname = "x"\nset = { Bus = "Unobtainium" }\n',
     "Unobtainium", r"unknown preset 'Unobtainium'"),
    ("material not in the scene",
     lambda s: s + '\n[[materials]]\nname = "x"\nset = { Hull = "Au" }\n',
     "Hull", r"material 'Hull' is not in the scene"),
    ("inertial without quaternion",
     lambda s: s + '\n[[attitudes]]\nname = "q"\nmode = "inertial"\n',
     'mode = "inertial"', r"needs quaternion_wxyz"),
    ("wavelength outside a preset", lambda s: s.replace("[550.0]", "[550.0, 90000.0]"),
     "wavelengths_nm", r"90000 nm.*outside"),
    ("negative n", lambda s: s + '\n[[materials]]\nname = "neg"\nset = { Bus = { n = -1.0 } }\n',
     "set = { Bus = { n", r"n for Bus must be > 0"),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_spec_names_the_line_exits_2_and_starts_nothing(tmp_path, capsys, case):
    _, edit, needle, pattern = case
    text = edit(SPEC.format(step_s=90.0, tle=TLE_FILE))
    path = write_campaign(tmp_path, spec_text=text)
    for action in ("plan", "run"):
        rc, out, err = run_cli(capsys, "campaign", action, str(path))
        assert rc == 2, (out, err)
        m = re.search(r"spec\.toml:(\d+): (.*)", err)
        assert m, err
        assert int(m.group(1)) == _line_of(text, needle), err
        assert re.search(pattern, m.group(2)), err
        assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()  # nothing started


# ---------------------------------------------------------------------------- execution
def _spec(tmp_path: Path, output: str, step_s: float = 90.0):
    text = SPEC.format(step_s=step_s, tle=TLE_FILE).replace('output = "out"',
                                                            f'output = "{output}"')
    path = tmp_path / f"{output}.toml"
    if not (tmp_path / "sat.leopol-scene.npz").exists():
        write_campaign(tmp_path, spec_text=text)
    path.write_text(text)
    spec = load_spec(path)
    return spec, expand(spec, load_scene(spec.scene_path).sha256)


def _rows(out: Path):
    from leopol_addon.campaign.run import read_results

    t = read_results(out)
    cols = {c: t.column(c).to_numpy(zero_copy_only=False) for c in t.column_names}
    order = np.lexsort((cols["epoch"], cols["task_index"]))
    return {c: v[order] for c, v in cols.items()}


def _assert_each_task_once(out: Path, tasks) -> None:
    rows = _rows(out)
    ids, counts = np.unique(rows["task_id"], return_counts=True)
    expect = {t.task_id: t.epochs for t in tasks}
    assert dict(zip(ids.tolist(), counts.tolist(), strict=True)) == expect
    for t in tasks:  # every epoch once, in order
        sel = rows["task_id"] == t.task_id
        np.testing.assert_array_equal(rows["epoch"][sel], np.arange(t.epochs))


def test_dask_campaign_equals_serial_row_for_row(tmp_path):
    require("distributed")
    from leopol_addon.campaign.run import run_campaign

    spec_s, tasks = _spec(tmp_path, "serial")
    spec_d, tasks_d = _spec(tmp_path, "dask")
    assert len(tasks) >= 20 and [t.task_id for t in tasks] == [t.task_id for t in tasks_d]
    rep_s = run_campaign(spec_s, tasks, load_scene(spec_s.scene_path).sha256, serial=True,
                         echo=None)
    lines: list[str] = []
    rep_d = run_campaign(spec_d, tasks_d, load_scene(spec_d.scene_path).sha256, workers=2,
                         echo=lines.append)
    assert rep_s.done == rep_d.done == len(tasks) and rep_d.workers == 2
    assert len({o.worker_pid for o in rep_d.outcomes}) == 2  # both workers took tasks
    a, b = _rows(spec_s.output), _rows(spec_d.output)
    assert a.keys() == b.keys() and len(a["epoch"]) == sum(t.epochs for t in tasks)
    for c in a:
        np.testing.assert_array_equal(a[c], b[c], err_msg=c)
    assert np.any(a["S0_m2_sr"] > 0)
    progress = [ln for ln in lines if ln.startswith("[")]
    assert len(progress) == len(tasks) and "ETA" in progress[-1]
    assert progress[-1].startswith(f"[{len(tasks)}/{len(tasks)}]")


def test_killed_worker_task_is_retried_once_and_rows_are_whole(tmp_path, monkeypatch):
    require("distributed")
    from leopol_addon.campaign import run as run_mod
    from leopol_addon.campaign.run import run_campaign

    # a small window of tasks in flight, so that tasks are still being submitted (refilled)
    # while the worker dies
    monkeypatch.setattr(run_mod, "IN_FLIGHT_MIN", 3)
    monkeypatch.setattr(run_mod, "IN_FLIGHT_PER_WORKER", 1)

    spec, tasks = _spec(tmp_path, "killed", step_s=30.0)
    killed: list[int] = []

    def kill_one(outcome, report, client) -> None:
        if killed:
            return
        busy = [w for w, keys in client.processing().items() if keys]
        pids = client.run(os.getpid)
        target = pids[busy[0]] if busy else next(iter(pids.values()))
        os.kill(target, signal.SIGKILL)
        killed.append(target)

    rep = run_campaign(spec, tasks, load_scene(spec.scene_path).sha256, workers=2, echo=None,
                       on_outcome=kill_one)
    assert killed  # a worker died mid-campaign (its in-flight task went to another)
    assert rep.failed == 0 and rep.done == len(tasks)
    _assert_each_task_once(spec.output, tasks)


def test_interrupted_campaign_resumes_without_duplicates(tmp_path):
    require("distributed")
    from leopol_addon.campaign.run import completed, run_campaign

    spec, tasks = _spec(tmp_path, "resume")
    sha = load_scene(spec.scene_path).sha256

    def stop(outcome, report, client) -> None:
        if report.done >= 6:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(spec, tasks, sha, workers=2, echo=None, on_outcome=stop)
    finished = [t for t in tasks if completed(spec.output, t)]
    assert 6 <= len(finished) < len(tasks)
    # a damaged finished file (truncated: what a non-atomic writer would leave) is redone
    victim = finished[0]
    from leopol_addon.campaign.run import task_file

    p = task_file(spec.output, victim)
    p.write_bytes(p.read_bytes()[:100])
    assert not completed(spec.output, victim)
    rep = run_campaign(spec, tasks, sha, workers=2, echo=None)
    assert rep.skipped == len(finished) - 1 and rep.done == len(tasks) - rep.skipped
    _assert_each_task_once(spec.output, tasks)
    again = run_campaign(spec, tasks, sha, serial=True, echo=None)
    assert again.skipped == len(tasks) and again.done == 0


def test_a_failing_task_is_recorded_and_the_campaign_goes_on(tmp_path, monkeypatch):
    require("pyarrow")
    from leopol_addon.campaign import run as run_mod

    spec, tasks = _spec(tmp_path, "failing")
    sha = load_scene(spec.scene_path).sha256
    real = run_mod.run_task

    def flaky(scene, task):
        if task.index == 3:
            raise LeopolError("synthetic failure of task 3")
        return real(scene, task)

    monkeypatch.setattr(run_mod, "run_task", flaky)
    rep = run_mod.run_campaign(spec, tasks, sha, serial=True, echo=None)
    assert rep.failed == 1 and rep.done == len(tasks) - 1
    fails = run_mod.read_failures(spec.output)
    assert fails.column("task_index").to_pylist() == [3]
    assert "synthetic failure of task 3" in fails.column("error")[0].as_py()
    monkeypatch.setattr(run_mod, "run_task", real)
    rep = run_mod.run_campaign(spec, tasks, sha, serial=True, echo=None)
    assert rep.done == 1 and rep.skipped == len(tasks) - 1
    assert run_mod.read_failures(spec.output).num_rows == 0
    _assert_each_task_once(spec.output, tasks)


def test_another_campaigns_files_are_refused(tmp_path):
    require("pyarrow")
    from leopol_addon.campaign.run import run_campaign

    spec, tasks = _spec(tmp_path, "shared")
    sha = load_scene(spec.scene_path).sha256
    run_campaign(spec, tasks[:2], sha, serial=True, echo=None)
    changed = [dataclasses.replace(t, task_id="0" * 16) for t in tasks[:2]]
    with pytest.raises(LeopolError, match="another campaign"):
        run_campaign(spec, changed, sha, serial=True, echo=None)


def test_images_at_chosen_epochs(tmp_path):
    """``[outputs] image_epochs``: one Stokes EXR per chosen epoch of each task, whose integral
    (Σ S · p²) is that epoch's light-curve row (grid integration of the same geometry)."""
    require("pyarrow")
    from leopol_addon.campaign.run import image_folder, run_campaign
    from leopol_addon.io.exr import image_from_exr

    text = SPEC.format(step_s=90.0, tle=TLE_FILE).replace(
        "pixels_across = 16", 'pixels_across = 16\nmethod = "grid"') + \
        '\n[outputs]\nimage_epochs = [0, "culmination", -1, 99]\n'
    spec = load_spec(write_campaign(tmp_path, spec_text=text))
    tasks = expand(spec, load_scene(spec.scene_path).sha256)
    run_campaign(spec, tasks, load_scene(spec.scene_path).sha256, serial=True, echo=None)
    rows = _rows(spec.output)
    n_images = 0
    for t in tasks:
        sel = rows["task_id"] == t.task_id
        el, s0, lit = rows["el_deg"][sel], rows["S0_m2_sr"][sel], rows["sunlit_fraction"][sel]
        want = sorted({0, int(np.argmax(el)), t.epochs - 1} | ({99} if t.epochs > 99 else set()))
        want = [e for e in want if lit[e] > 0]  # no image in the Earth's shadow
        files = sorted(image_folder(spec.output, t).glob("epoch_*.exr")) if want else []
        assert [int(f.stem.split("_")[1]) for f in files] == want
        n_images += len(files)
        for f in files:
            e = int(f.stem.split("_")[1])
            img = image_from_exr(f)
            s = np.asarray(img.S, dtype=float)
            assert img.metadata["task_id"] == t.task_id and img.metadata["epoch"] == e
            p = rows["pixel_size_m"][sel][e]
            assert s[..., 0].sum() * p * p == pytest.approx(s0[e], rel=1e-5)
    assert n_images >= 10
    with pytest.raises(LeopolError, match=r"spec\.toml:\d+: outputs\.image_epochs"):
        load_spec(write_campaign(tmp_path / "bad", spec_text=text.replace(
            '"culmination"', '"noon"')))


def test_missing_dask_is_a_clear_error(tmp_path, capsys, monkeypatch):
    import sys

    path = write_campaign(tmp_path)
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    rc, _out, err = run_cli(capsys, "campaign", "run", str(path))
    assert rc == 2 and 'pip install "dask[distributed]" pyarrow' in err
    assert not (tmp_path / "out").exists()
    rc, out, _err = run_cli(capsys, "campaign", "plan", str(path), "--no-calibrate")
    assert rc == 0 and re.search(r"campaign test: \d+ tasks", out)  # planning needs neither


@pytest.mark.parametrize("line, pattern", [
    ("pixels_across = 2", r"pixels_across must be a whole number in \[4, 4096\]"),
    ("pixels_across = 16.5", r"lightcurve\.pixels_across must be a whole number"),
    ('method = "mesh"', r"method must be 'faces' or 'grid'"),
    ("shadows = 1", r"lightcurve\.shadows must be true or false"),
])
def test_bad_lightcurve_option_names_its_line(tmp_path, line, pattern):
    text = SPEC.format(step_s=90.0, tle=TLE_FILE).replace("pixels_across = 16", line)
    with pytest.raises(LeopolError) as err:
        load_spec(write_campaign(tmp_path, spec_text=text))
    m = re.match(r"spec\.toml:(\d+): (.*)", str(err.value))
    assert m and int(m.group(1)) == _line_of(text, line), str(err.value)
    assert re.search(pattern, m.group(2)), str(err.value)


def test_external_scheduler_and_worker_file_check(tmp_path):
    """``scheduler=`` connects to a running cluster (here a LocalCluster started apart, as
    ``dask scheduler`` + ``dask worker`` would be); the workers' view of the scene and output
    is checked first."""
    require("distributed")
    from distributed import LocalCluster

    from leopol_addon.campaign.run import _worker_sees, run_campaign

    assert "no scene file" in _worker_sees(str(tmp_path / "none.npz"), str(tmp_path))
    assert "cannot write" in _worker_sees(__file__, str(tmp_path / "missing" / "dir"))
    spec, tasks = _spec(tmp_path, "external")
    (spec.output / "lightcurves").mkdir(parents=True)
    assert _worker_sees(str(spec.scene_path), str(spec.output)) == ""
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        rep = run_campaign(spec, tasks[:5], load_scene(spec.scene_path).sha256,
                           scheduler=cluster.scheduler_address, echo=None)
        assert rep.done == 5 and rep.workers == 1 and rep.cluster_seconds >= 0
        assert len(cluster.scheduler_info["workers"]) == 1  # the cluster outlives the run
    _assert_each_task_once(spec.output, tasks[:5])


def test_sigterm_stops_the_cli_and_its_cluster_then_resume(tmp_path):
    """What Blender's Esc does: SIGTERM to ``campaign run`` ends it with status 130, its
    worker processes go with it, and the next run completes the rest."""
    require("distributed")
    psutil = require("psutil")
    import subprocess
    import sys
    import time

    spec, tasks = _spec(tmp_path, "term", step_s=20.0)
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root))
    cmd = [sys.executable, "-m", "leopol_addon", "campaign", "run", str(spec.path),
           "--workers", "2", "--no-summary"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    for line in proc.stdout:
        if line.startswith("[1/"):
            break
    children = psutil.Process(proc.pid).children(recursive=True)
    assert children  # the LocalCluster's worker processes
    proc.terminate()
    rest = proc.stdout.read()
    assert proc.wait(timeout=60) == 130, rest
    deadline = time.time() + 20
    while time.time() < deadline and any(c.is_running() and c.status() != "zombie"
                                         for c in children):
        time.sleep(0.2)
    assert not any(c.is_running() and c.status() != "zombie" for c in children)
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "already complete" in done.stdout
    _assert_each_task_once(spec.output, tasks)


def _alloc_faults() -> tuple[str | None, int]:
    """In a worker: its MALLOC_TRIM_THRESHOLD_ and the minor page faults of 200 numpy
    allocations of 1 MB (a light-curve task's pattern: many arrays above 128 kB)."""
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(200):
        a = np.ones(131072)
        del a
    return (os.environ.get("MALLOC_TRIM_THRESHOLD_"),
            resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)


def test_tasks_are_submitted_longest_first(tmp_path):
    """On a cluster the tasks go longest first (most epochs, ties by index): the short ones
    fill the end, so no worker idles behind the last long pass."""
    from leopol_addon.campaign.run import submission_order

    _, tasks = _spec(tmp_path, "order")
    order = submission_order(tasks)
    assert sorted(t.index for t in order) == sorted(t.index for t in tasks)
    assert [t.epochs for t in order] == sorted((t.epochs for t in tasks), reverse=True)
    assert len({t.epochs for t in tasks}) > 1  # the plan has passes of several lengths
    for a, b in zip(order, order[1:], strict=False):
        assert a.epochs > b.epochs or (a.epochs == b.epochs and a.index < b.index)


def _periodic(dask_worker) -> dict[str, float]:
    """In a worker or nanny: its periodic callbacks and their intervals (ms)."""
    return {k: v.callback_time for k, v in dask_worker.periodic_callbacks.items()}


def test_embedded_cluster_workers_keep_glibcs_dynamic_mmap_threshold(monkeypatch):
    """Dask's default nanny environment (MALLOC_TRIM_THRESHOLD_=65536) makes every large numpy
    array of a task a fresh mmap: page faults on each allocation. The embedded cluster's
    workers run without it (and single-threaded BLAS), so the same allocations fault ≥ 10×
    less than in a worker of Dask's default LocalCluster; ``profile=True`` brings back Dask's
    profiler and monitors, not its malloc setting."""
    require("distributed")
    from distributed import Client, LocalCluster

    from leopol_addon.campaign.run import SINGLE_THREADED_ENV, local_cluster

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)  # Dask sets it in the parent
    with local_cluster(1) as cluster, Client(cluster) as client:
        (first,) = client.run(_alloc_faults).values()
        client.restart()  # a worker the nanny starts again is started the same way
        (ours,) = client.run(_alloc_faults).values()
        (blas,) = client.run(os.environ.get, "OPENBLAS_NUM_THREADS").values()
        (quiet,) = client.run(_periodic).values()
        (quiet_nanny,) = client.run(_periodic, nanny=True).values()
    assert first[0] is None
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        (default,) = client.run(_alloc_faults).values()
        (loud,) = client.run(_periodic).values()
    # the periodic work beside the task (WORKER_DASK_CONFIG): no statistical profiler (Dask's
    # default samples the task's stack every 10 ms), monitors at 1-2 s, in the restarted worker
    # and its nanny too
    assert "profile" in loud and loud["profile"] == 10 and loud["memory_monitor"] == 100
    assert "profile" not in quiet and "profile-cycle" not in quiet
    assert quiet["memory_monitor"] == quiet_nanny["memory_monitor"] == 1000
    assert quiet["monitor"] == 2000 and quiet["tick"] == 500
    assert ours[0] is None and default[0] == "65536"
    assert blas == SINGLE_THREADED_ENV["OPENBLAS_NUM_THREADS"]
    assert default[1] >= 200 * 32  # each 1 MB array faulted its pages in again
    assert ours[1] * 10 <= default[1], (ours, default)
    # profile=True (campaign run --profile): Dask's own profiler and monitors, the malloc
    # setting kept
    with local_cluster(1, profile=True) as cluster, Client(cluster) as client:
        (prof,) = client.run(_periodic).values()
        (prof_env,) = client.run(_alloc_faults).values()
    assert prof.get("profile") == 10 and prof["memory_monitor"] == 100
    assert prof_env[0] is None

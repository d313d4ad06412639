"""`python -m solver sweep`: design sweeps on Dask (solver/sweep/, solver/cli/sweep.py).

The reference for every number is the single run: a sweep variant must give exactly (==, not
within a tolerance) what compute_escape / compute_irradiance and the `escape` / `irradiance`
commands give on the variant's own lamp.obj, because the issue asks for identical numbers and the
computation is deterministic (fixed sampling seed, same code, same inputs). The lamp is a coarse
spiral (12 segments per turn, 6 around: 876 to 1,300 triangles) with 9 desk points, so a variant
takes well under a second; the worker-kill test uses more escape samples to be caught mid-run.

Clusters here listen on 127.0.0.1 only (ports chosen by the OS) and are shut down at the end.
"""
import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from solver import compute_escape, compute_irradiance
from solver.formats.meshio import read_mesh, read_points_csv, write_obj
from solver.core.lamps import desk_grid_points, spiral_cfl

ROOT = Path(__file__).absolute().parent.parent
PY = sys.executable
HAS_DASK = True
try:
    import distributed  # noqa: F401
except ImportError:
    HAS_DASK = False
needs_dask = pytest.mark.skipif(not HAS_DASK, reason="dask.distributed is not installed (pip install "
                                                     "'dask[distributed]')")
COARSE = {"segments_per_turn": 12, "segments_around": 6}
GRID = {"turns_per_strand": [2.0, 3.0], "helix_radius_m": [0.016, 0.024]}
ESCAPE = {"max_samples": 100, "resolution": 32}


def toml_value(v):
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def sweep_text(fixed=COARSE, vary=GRID, escape=ESCAPE, extra_measure=None, variants=None):
    lines = ["[lamp]", 'generator = "spiral_cfl"', "[lamp.fixed]"]
    lines += [f"{k} = {toml_value(v)}" for k, v in fixed.items()]
    if vary:
        lines += ["[lamp.vary]"] + [f"{k} = {toml_value(v)}" for k, v in vary.items()]
    lines += ["[measure]", "flux_lm = 900", f"escape = {toml_value(escape)}", 'receivers = "pts.csv"']
    lines += [f"{k} = {toml_value(v)}" for k, v in (extra_measure or {}).items()]
    for table in variants or ():
        lines += ["[[variant]]"] + [f"{k} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def write_sweep(folder: Path, text: str, name="sweep.toml") -> Path:
    pts, nrm = desk_grid_points(nx=3, ny=3)
    rows = "".join(f"{p[0]:.6g},{p[1]:.6g},{p[2]:.6g},{n[0]:g},{n[1]:g},{n[2]:g}\n" for p, n in zip(pts, nrm))
    (folder / "pts.csv").write_text("x,y,z,nx,ny,nz\n" + rows)
    (folder / name).write_text(text)
    return folder / name


def run_cli(*args, timeout=180, **kw):
    return subprocess.run([PY, "-m", "solver", *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, **kw)


def read_results(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def reference(kwargs: dict, folder: Path, escape=ESCAPE, points_csv=None):
    """The single run: the generator's lamp written as the sweep writes it (OBJ, 6 decimals) and read
    back, then compute_escape and compute_irradiance with the commands' defaults."""
    obj = folder / "ref_lamp.obj"
    write_obj(obj, spiral_cfl(**kwargs))
    mesh = read_mesh(obj)
    esc = compute_escape(mesh, method="hemicube", resolution=escape.get("resolution"),
                         max_samples=escape.get("max_samples", 1000), tolerance=0.005)
    pts, nrm = read_points_csv(points_csv)
    irr = compute_irradiance(mesh, pts, nrm, flux_lm=900.0, tolerance=0.005)
    return obj.read_bytes(), esc, irr


def variant_kwargs(row: dict) -> dict:
    return {**COARSE, "turns_per_strand": float(row["turns_per_strand"]),
            "helix_radius_m": float(row["helix_radius_m"])}


# ---------------------------------------------------------------------------------------------
# a local cluster


@pytest.mark.slow
@needs_dask
def test_local_sweep_equals_single_runs_and_rerun_skips(tmp_path):
    sweep = write_sweep(tmp_path, sweep_text())
    out = tmp_path / "out"
    r = run_cli("sweep", sweep, "--out", out, "--workers", 2)
    assert r.returncode == 0, r.stderr
    assert "4 variants: 0 already finished, 4 computed, 0 failed" in r.stdout
    rows = read_results(out)
    assert [row["label"] for row in rows] == ["v01", "v02", "v03", "v04"]
    assert {(row["turns_per_strand"], row["helix_radius_m"]) for row in rows} == \
        {("2.0", "0.016"), ("2.0", "0.024"), ("3.0", "0.016"), ("3.0", "0.024")}
    for row in rows:
        assert row["status"] == "ok" and row["error"] == ""
        folder = out / "variants" / row["id"]
        obj, esc, irr = reference(variant_kwargs(row), tmp_path, points_csv=tmp_path / "pts.csv")
        assert (folder / "lamp.obj").read_bytes() == obj
        # identical numbers (the CSV holds repr(float), which round-trips exactly)
        assert float(row["escape_fraction"]) == esc.escape_fraction
        assert float(row["escape_standard_error"]) == esc.standard_error
        assert float(row["efficiency"]) == esc.escape_fraction
        assert float(row["flux_out_lm"]) == 900.0 * esc.escape_fraction
        e = irr.irradiance
        assert float(row["e_min_lux"]) == e.min() and float(row["e_max_lux"]) == e.max()
        assert float(row["e_mean_lux"]) == e.mean() and float(row["u0"]) == e.min() / e.mean()
        written = np.loadtxt(folder / "result.csv", delimiter=",", skiprows=1)
        np.testing.assert_array_equal(written[:, 6], np.array([float("%.15g" % x) for x in e]))
        doc = json.loads((folder / "summary.json").read_text())
        assert doc["escape"]["escape_fraction"] == esc.escape_fraction
        assert doc["irradiance"]["method"] == irr.method
    # the commands on the variant's own files give the same numbers and the same result CSV
    for row in rows[:2]:
        folder = out / "variants" / row["id"]
        esc_json, irr_csv = tmp_path / f"esc_{row['label']}.json", tmp_path / f"irr_{row['label']}.csv"
        r1 = run_cli("escape", "--emitter", folder / "lamp.obj", "--max-samples", 100, "--resolution", 32,
                     "--json", esc_json, "--quiet")
        r2 = run_cli("irradiance", "--emitter", folder / "lamp.obj", "--receivers", tmp_path / "pts.csv",
                     "--flux-lm", 900, "--out", irr_csv, "--quiet")
        assert r1.returncode == 0 and r2.returncode == 0, r1.stderr + r2.stderr
        assert json.loads(esc_json.read_text())["escape_fraction"] == float(row["escape_fraction"])
        assert irr_csv.read_bytes() == (folder / "result.csv").read_bytes()
    # the plot and the progress
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "sweep: 4/4" in r.stderr
    # rerun: every variant skipped, nothing rewritten
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("variants/*/*")}
    r = run_cli("sweep", sweep, "--out", out, "--workers", 2)
    assert r.returncode == 0, r.stderr
    assert "4 variants: 4 already finished, 0 computed, 0 failed" in r.stdout
    assert "local Dask cluster" not in r.stderr  # no cluster started when nothing is left to do
    assert {p: p.stat().st_mtime_ns for p in out.glob("variants/*/*")} == stamps
    # a changed measure setting changes every variant's id: all recomputed, in new folders
    sweep.write_text(sweep_text(escape={"max_samples": 50, "resolution": 32}))
    r = run_cli("sweep", sweep, "--out", out, "--workers", 2)
    assert "4 variants: 0 already finished, 4 computed, 0 failed" in r.stdout
    assert not {row["id"] for row in rows} & {row["id"] for row in read_results(out)}


@pytest.mark.slow
@needs_dask
def test_local_cluster_workers(tmp_path, monkeypatch):
    """Every port on 127.0.0.1, one thread per worker, and without Dask's MALLOC_TRIM_THRESHOLD_
    (which doubles a variant's time, docs/sweep.md)."""
    from solver import sweep as engine
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    with engine.dask_client(None, 2, lambda msg: None) as client:
        info = client.scheduler_info()
        assert client.scheduler.address.startswith("tcp://127.0.0.1:")
        assert all(w.startswith("tcp://127.0.0.1:") and d["nthreads"] == 1 for w, d in info["workers"].items())
        assert len(info["workers"]) == 2
        assert set(client.run(os.environ.get, "MALLOC_TRIM_THRESHOLD_").values()) == {None}


@pytest.mark.slow
@needs_dask
def test_failing_variant_is_recorded_and_the_others_finish(tmp_path, capsys):
    from solver.cli import main
    bad = {"turns_per_strand": 2.0, "tube_diameter_m": 0.012}  # wider than the 11 mm spacing
    good = {"turns_per_strand": 2.0}
    sweep = write_sweep(tmp_path, sweep_text(vary=None, variants=[bad, good]))
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    rows = {row["label"]: row for row in read_results(out)}
    assert rows["v01"]["status"] == "failed"
    assert "spacing 0.011 m must exceed the tube diameter 0.012 m" in rows["v01"]["error"]
    assert rows["v01"]["escape_fraction"] == ""
    assert rows["v02"]["status"] == "ok" and rows["v02"]["error"] == ""
    assert 0.3 < float(rows["v02"]["escape_fraction"]) < 0.9
    doc = json.loads((out / "variants" / rows["v01"]["id"] / "summary.json").read_text())
    assert doc["status"] == "failed" and "tube diameter" in doc["error"]
    assert "v01 failed: adjacent spacing" in capsys.readouterr().out
    # a rerun keeps the finished variant and tries the failed one again
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert "2 variants: 1 already finished, 1 computed, 1 failed" in capsys.readouterr().out


# ---------------------------------------------------------------------------------------------
# a real cluster: `dask scheduler` and two `dask worker` processes on 127.0.0.1


def _dask_cli() -> list[str]:
    exe = Path(PY).with_name("dask")
    return [str(exe)] if exe.exists() else [PY, "-m", "dask"]


DASK_YAML = """\
distributed:
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: null
"""


@contextlib.contextmanager
def dask_cluster(tmp_path: Path, n_workers=2):
    """A scheduler and n_workers `dask worker` processes (nanny, 1 process, 1 thread each), every
    port on 127.0.0.1 and picked by the OS; hemilux reaches the workers through PYTHONPATH (the
    README's recipe), the workers run in a folder that is not the repository."""
    sched_file = tmp_path / "scheduler.json"
    procs, logs = [], []
    config = tmp_path / "dask-config"  # the README's hemilux.yaml for workers
    config.mkdir()
    (config / "hemilux.yaml").write_text(DASK_YAML)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "DASK_CONFIG": str(config)}
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    loop = ["--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"]

    def start(args, name):
        log = open(tmp_path / f"{name}.log", "w")
        logs.append(log)
        procs.append(subprocess.Popen(_dask_cli() + args, cwd=tmp_path, env=env, stdout=log,
                                      stderr=subprocess.STDOUT, start_new_session=True))
    try:
        start(["scheduler", "--port", "0", "--scheduler-file", str(sched_file), *loop], "scheduler")
        deadline = time.monotonic() + 30
        while not (sched_file.exists() and sched_file.stat().st_size) and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written whole, but give the scheduler its moment
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(n_workers):
            start(["worker", address, "--nworkers", "1", "--nthreads", "1", "--death-timeout", "60",
                   *loop], f"worker{i}")
        client = distributed.Client(address, timeout=30)
        try:
            client.wait_for_workers(n_workers, timeout=60)
            yield address, client
        finally:
            client.close()
    finally:
        for p in procs[::-1]:  # workers first; each process group is the one we started
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs[::-1]:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=5)
        for log in logs:
            log.close()


def _busy_worker(client, timeout=60):
    """(worker address, task key) of a worker that has a variant, once it has run for a moment."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for worker, keys in client.processing().items():
            if keys:
                time.sleep(0.2)  # let it get into the computation
                if keys[0] in client.processing().get(worker, ()):
                    return worker, keys[0]
        time.sleep(0.05)
    raise AssertionError("no worker took a variant")


SLOW_ESCAPE = {"max_samples": 300, "resolution": 64}  # 0.5-1 s per variant on this machine


@pytest.mark.slow
@needs_dask
def test_scheduler_cluster_survives_a_killed_worker(tmp_path):
    sweep = write_sweep(tmp_path, sweep_text(escape=SLOW_ESCAPE))
    out = tmp_path / "out"
    with dask_cluster(tmp_path) as (address, client):
        from solver import SolverError
        from solver import sweep as engine
        engine.check_workers(client, address)  # they import this hemilux (through PYTHONPATH)
        # the README's hemilux.yaml keeps Dask's MALLOC_TRIM_THRESHOLD_ out of the workers
        assert set(client.run(os.environ.get, "MALLOC_TRIM_THRESHOLD_").values()) == {None}
        with pytest.raises(SolverError, match="runs different solver code"):
            engine.check_workers(client, address, expected="0" * 16)
        proc = subprocess.Popen([PY, "-m", "solver", "sweep", str(sweep), "--out", str(out),
                                 "--scheduler", address], cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            worker, key = _busy_worker(client)
            pid = client.run(os.getpid, workers=[worker])[worker]
            os.kill(pid, signal.SIGKILL)  # the process computing the variant, not its nanny
            stdout, stderr = proc.communicate(timeout=180)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert proc.returncode == 0, stderr
        assert "4 variants: 0 already finished, 4 computed, 0 failed" in stdout
        rows = read_results(out)
        assert [row["status"] for row in rows] == ["ok"] * 4
        # the nanny replaced the killed worker process
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(client.scheduler_info()["workers"]) < 2:
            time.sleep(0.2)
        pids = client.run(os.getpid)
        assert len(pids) == 2 and pid not in pids.values()
        # the variant that was killed mid-run was recomputed, to the single run's numbers
        killed = next(row for row in rows if key == f"hemilux-variant-{row['id']}")
        doc = json.loads((out / "variants" / killed["id"] / "summary.json").read_text())
        assert not doc["worker"].endswith(f":{pid}")  # it had not finished there: computed again
        _, esc, irr = reference(variant_kwargs(killed), tmp_path, escape=SLOW_ESCAPE,
                                points_csv=tmp_path / "pts.csv")
        assert float(killed["escape_fraction"]) == esc.escape_fraction
        assert float(killed["e_mean_lux"]) == irr.irradiance.mean()

        # Ctrl-C in the middle of a sweep (a changed flux: every variant new) leaves whole files
        sweep.write_text(sweep.read_text().replace("flux_lm = 900", "flux_lm = 1000"))
        proc = subprocess.Popen([PY, "-m", "solver", "sweep", str(sweep), "--out", str(out),
                                 "--scheduler", address], cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            before = set(out.glob("variants/*/summary.json"))
            deadline = time.monotonic() + 120
            while set(out.glob("variants/*/summary.json")) == before and time.monotonic() < deadline:
                time.sleep(0.05)
            proc.send_signal(signal.SIGINT)
            stdout, stderr = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert proc.returncode == 130, stderr
        assert "interrupted; the finished variants are kept" in stderr
        assert not list(out.glob("variants/.*")) and not list(out.glob(".*"))  # no temporaries
        for p in out.glob("variants/*/summary.json"):
            json.loads(p.read_text())
        rows = read_results(out)
        done = [row for row in rows if row["status"] == "ok"]
        assert 1 <= len(done) < 4 and all(row["status"] in ("ok", "pending") for row in rows)
        r = run_cli("sweep", sweep, "--out", out, "--scheduler", address)
        assert r.returncode == 0, r.stderr
        assert f"4 variants: {len(done)} already finished, {4 - len(done)} computed, 0 failed" in r.stdout


# ---------------------------------------------------------------------------------------------
# mistakes: one error line, exit code 2, no output


BAD_FILES = [
    ("[lamp\n", "not valid TOML"),
    ('[lamp]\ngenerator = "globe"\n[measure]\nflux_lm = 900\nescape = true\n', "generator 'globe' is unknown"),
    ('[lamp]\ngenerator = "spiral_cfl"\n[lamp.vary]\nturns = [2.0]\n[measure]\nflux_lm = 900\nescape = true\n',
     "spiral_cfl has no parameter 'turns'"),
    ('[lamp]\ngenerator = "spiral_cfl"\n[lamp.vary]\nturns_per_strand = 2.0\n[measure]\nflux_lm = 900\n'
     'escape = true\n', "expected a non-empty list"),
    ('[lamp]\ngenerator = "spiral_cfl"\n[lamp.vary]\nsegments_around = [6.5]\n[measure]\nflux_lm = 900\n'
     'escape = true\n', "expected an integer"),
    ('[lamp]\ngenerator = "spiral_cfl"\n[measure]\nescape = true\n', "flux_lm or flux_w"),
    ('[lamp]\ngenerator = "spiral_cfl"\n[measure]\nflux_lm = 900\n', "nothing to measure"),
    ('[lamp]\ngenerator = "spiral_cfl"\n[measure]\nflux_lm = 900\nreceivers = "nope.csv"\n', "file not found"),
    ('[lamp]\ngenerator = "spiral_cfl"\n[measure]\nflux_lm = 900\nescape = {samples = 10}\n',
     "unknown key 'samples'"),
    ('[lamp]\ngenerator = "spiral_cfl"\n[measure]\nflux_lm = 900\nescape = {resolution = 4}\n',
     "outside the supported range"),
    ('[lamp]\ngenerator = "spiral_cfl"\n[measure]\nflux_lm = 900\nescape = {method = "ray"}\n',
     "'ray' is not one of hemicube"),
    ('[lamp]\ngenerator = "spiral_cfl"\n[measure]\nflux_lm = 900\nescape = true\nirradiance = {}\n',
     "needs receivers"),
    ('[lamp]\nmeshes = ["missing.obj"]\n[measure]\nflux_lm = 900\nescape = true\n', "cannot read"),
    ('[lamp]\ngenerator = "spiral_cfl"\n[lamp.vary]\nturns_per_strand = [2.0]\n[[variant]]\n'
     'turns_per_strand = 3.0\n[measure]\nflux_lm = 900\nescape = true\n', "not both"),
]


@needs_dask
@pytest.mark.parametrize("text,message", BAD_FILES, ids=[m for _, m in BAD_FILES])
def test_bad_sweep_file(tmp_path, capsys, text, message):
    from solver.cli import main
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert not (tmp_path / "out").exists()


@needs_dask
@pytest.mark.parametrize("key,value", [("photometry", "true")])
def test_missing_features_are_refused_up_front(tmp_path, capsys, key, value):
    from solver import sweep as engine
    from solver.cli import main
    if key == "photometry" and engine.photometry_available():
        pytest.skip("photometry is available in this build")
    path = write_sweep(tmp_path, sweep_text() + f"{key} = {value}\n")
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "not available in this build" in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@needs_dask
def test_unusable_scheduler_and_options(tmp_path, capsys, monkeypatch):
    from solver import sweep as engine
    from solver.cli import main
    sweep = write_sweep(tmp_path, sweep_text())
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9",
                 "--workers", "2"]) == 2
    assert "--workers sets the local cluster's size" in capsys.readouterr().err
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT_S", 2.0)
    import socket
    with socket.socket() as s:  # a port nobody listens on (bound, never listening)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        assert main(["sweep", str(sweep), "--out", str(out), "--scheduler", f"tcp://127.0.0.1:{port}",
                     "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --scheduler") and "cannot reach" in err[0]
    assert not out.exists()


def test_missing_dask_gives_one_clear_line(tmp_path):
    sweep = write_sweep(tmp_path, sweep_text())
    code = ("import sys; sys.modules['distributed'] = None; sys.modules['dask'] = None\n"
            "from solver.cli import main\n"
            f"sys.exit(main(['sweep', {str(sweep)!r}, '--out', {str(tmp_path / 'out')!r}]))")
    r = subprocess.run([PY, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr == 'error: the sweep needs dask.distributed: pip install "dask[distributed]"\n'
    assert not (tmp_path / "out").exists()


def test_solver_does_not_import_dask():
    code = ("import sys, solver, solver.sweep, solver.cli\n"
            "solver.cli.build_parser()\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed', 'matplotlib'))\n"
            "print(bad)")
    r = subprocess.run([PY, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_pareto_front():
    from solver.sweep import pareto_front
    pts = [(0.5, 0.6), (0.6, 0.5), (0.4, 0.4), (0.55, 0.55), (0.6, 0.5), (0.3, 0.7)]
    # (0.4, 0.4) is beaten by (0.5, 0.6); the duplicate (0.6, 0.5) beats neither copy
    assert pareto_front(pts) == [5, 0, 3, 1, 4]
    assert pareto_front([(1.0, 1.0)]) == [0]


@pytest.mark.slow
@needs_dask
def test_photometry_columns(tmp_path):
    from solver import sweep as engine
    if not engine.photometry_available():
        pytest.skip("photometry is not available in this build (issue 10): its columns are untested")
    from solver.solves.photometry import compute_photometry
    sweep = write_sweep(tmp_path, sweep_text(vary={"turns_per_strand": [2.0]},
                                             extra_measure={"photometry": {"c_step_deg": 15.0,
                                                                           "gamma_step_deg": 15.0}}))
    out = tmp_path / "out"
    r = run_cli("sweep", sweep, "--out", out, "--workers", 1)
    assert r.returncode == 0, r.stderr
    (row,) = read_results(out)
    mesh = read_mesh(out / "variants" / row["id"] / "lamp.obj")
    # the photometry command's default: its resolution follows the tolerance 0.005
    ph = compute_photometry(mesh, flux_lm=900.0, c_step_deg=15.0, gamma_step_deg=15.0, tolerance=0.005)
    assert float(row["max_intensity_cd"]) == ph.max_intensity_cd
    assert float(row["beam_angle_deg"]) == ph.beam_angle_deg
    assert float(row["efficiency"]) == ph.efficiency and float(row["flux_out_lm"]) == ph.flux_out
    ies = out / "variants" / row["id"] / "photometry.ies"
    if ies.exists():  # the IES writer (formats/ies.py) reads back to the same table
        from solver.formats.ies import expand_ies, read_ies
        _, _, table = expand_ies(read_ies(ies))
        assert abs(table.max() - ph.max_intensity_cd) <= 1e-6 * ph.max_intensity_cd  # 7 digits written


def test_defaults_are_the_commands_defaults(tmp_path):
    """escape = true and receivers alone compute what `escape` and `irradiance` compute without
    options (the same method, resolution, samples), so the sweep and the commands agree."""
    from solver.cli import build_parser
    from solver.sweep import load_sweep
    path = write_sweep(tmp_path, '[lamp]\ngenerator = "spiral_cfl"\n[measure]\nflux_lm = 900\n'
                                 'escape = true\nreceivers = "pts.csv"\n')
    measure = load_sweep(path).measure
    esc = build_parser().parse_args(["escape", "--emitter", "x.obj"])
    irr = build_parser().parse_args(["irradiance", "--emitter", "x.obj", "--flux-lm", "900",
                                     "--receivers", "r.csv", "--out", "o.csv"])
    assert measure["escape"] == {"method": esc.method, "resolution": esc.resolution,
                                 "max_samples": esc.max_samples, "patch_size_m": esc.patch_size}
    assert measure["irradiance"] == {"method": irr.method, "resolution": irr.resolution}
    assert measure["flux"] == 900.0 and measure["flux_unit"] == "lm"
    assert measure["tolerance"] == esc.tolerance == irr.tolerance == 0.005


def test_results_and_plot_from_what_has_finished(tmp_path, monkeypatch):
    """results.csv lists every variant (pending until done); sweep.png needs matplotlib, and its
    absence is a warning, not a failure."""
    pytest.importorskip("matplotlib", reason="the plot half needs matplotlib")
    from solver import sweep as engine
    sweep = engine.load_sweep(write_sweep(tmp_path, sweep_text()))
    done = {v.id: {"status": "ok", "escape": {"escape_fraction": 0.6 + 0.01 * i, "standard_error": 0.01},
                   "irradiance": {"min": 1.0, "mean": 2.0, "max": 3.0, "u0": 0.5 - 0.01 * i},
                   "seconds": 1.0, "error": None}
            for i, v in enumerate(sweep.variants[:2])}
    out = tmp_path / "out"
    out.mkdir()
    warnings = []
    state = {"plot_at": -1e9, "plot": None}
    engine.refresh(out, sweep, done, state, warnings.append, force=True)
    rows = read_results(out)
    assert [r["status"] for r in rows] == ["ok", "ok", "pending", "pending"]
    assert float(rows[1]["flux_out_lm"]) == 900.0 * 0.61 and rows[2]["escape_fraction"] == ""
    assert state["plot"] == "written" and (out / "sweep.png").exists() and not warnings
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as if it were not installed
    (out / "sweep.png").unlink()
    state = {"plot_at": -1e9, "plot": None}
    engine.refresh(out, sweep, done, state, warnings.append, force=True)
    assert state["plot"].startswith("skipped: matplotlib is not installed")
    assert len(warnings) == 1 and "results.csv" in warnings[0] and not (out / "sweep.png").exists()
    engine.refresh(out, sweep, done, state, warnings.append, force=True)
    assert len(warnings) == 1  # said once

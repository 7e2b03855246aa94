"""Faults in the middle of a run: a SIGKILL of the command, a full disk.

A command killed with SIGKILL leaves no process behind that holds its output open.

Its workers are forks of multiprocessing's worker server; each worker holds the server's liveness pipe,
so the server waits for them, and both keep the killed command's stdout and stderr open.  Whatever reads
that output (a CI runner, a pipe to ``tee``) would wait forever.  The workers must notice that the command
that made their pool is gone and end.

A full disk ends a command in one line (exit 1); once there is space again the same command resumes
from the points it had finished and leaves no temporary behind.
"""

import os
import signal
import subprocess
import sys
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d))
    return out


def _descendants(pid: int) -> list[int]:
    todo, seen = [pid], []
    while todo:
        for c in _children(todo.pop()):
            seen.append(c)
            todo.append(c)
    return seen


def _sweep_with_workers(out, **popen_kw):
    """Start ``tables`` on two workers; return (its process, its descendants) once the workers run."""
    p = subprocess.Popen([sys.executable, "pipeline.py", "tables", "--grid", "thesis", "--magnet", "opener",
                          "--workers", "2", "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE, **popen_kw)
    procs, t0 = [], time.time()
    while time.time() - t0 < 120 and len(procs := _descendants(p.pid)) < 4:  # the worker server, its workers
        time.sleep(0.2)
    assert len(procs) >= 4, f"the workers did not start: {procs}"
    time.sleep(1.0)
    return p, procs


def _left_alive(procs, wait_s: float = 10.0) -> list[int]:
    """The processes of ``procs`` still running after up to ``wait_s`` (one that closed its files may be exiting)."""
    t1 = time.time()
    while (alive := [q for q in procs if _state(q) not in ("Z", "gone")]) and time.time() - t1 < wait_s:
        time.sleep(0.1)
    return alive


def _kill_all(procs) -> None:
    for q in procs:
        try:
            os.kill(q, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.mark.slow
def test_killing_a_command_ends_its_workers_and_its_output(tmp_path):
    p, procs = _sweep_with_workers(tmp_path / "out", stderr=subprocess.STDOUT)
    try:
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
        # EOF on the output only when no process holds it any more
        out = p.stdout.read() if _eof_within(p.stdout, 30.0) else None
        assert out is not None, "the killed command's output is still held open after 30 s"
        assert not (alive := _left_alive(procs)), f"processes left: {alive}"
    finally:
        _kill_all(procs)
        p.stdout.close()


def _parent(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as fh:
        return int(fh.read().rsplit(")", 1)[1].split()[1])


@pytest.mark.slow
def test_a_worker_killed_by_the_system_is_one_line_and_the_sweep_resumes(tmp_path):
    """What the out-of-memory killer does to a pool worker (SIGKILL): it was a BrokenProcessPool traceback."""
    p, procs = _sweep_with_workers(tmp_path / "out", stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.time()  # once some points are kept
        while time.time() - t0 < 120 and len(list((tmp_path / "out").rglob("*.npz"))) < 20:
            time.sleep(0.1)
        worker = next(q for q in procs if _parent(q) != p.pid)  # a fork of the worker server, not the server
        os.kill(worker, signal.SIGKILL)
        _, err = p.communicate(timeout=120)
        lines = err.strip().splitlines()
        assert p.returncode == 1 and len(lines) == 1, err[-2000:]
        assert lines[0].startswith("error: a worker process was killed") and str(tmp_path / "out") in lines[0]
        assert not (alive := _left_alive(procs)), f"processes left: {alive}"
    finally:
        _kill_all(procs)
    r = subprocess.run([sys.executable, "pipeline.py", "tables", "--grid", "thesis", "--magnet", "opener",
                        "--workers", "2", "--out", str(tmp_path / "out")], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0 and " 0 reused" not in r.stdout and "reused" in r.stdout, r.stdout + r.stderr[-2000:]


def test_a_broken_pool_stops_the_sweep_where_a_failing_worker_only_fails_its_points():
    """A killed worker is not a solver failure: its gap's points must not be recorded as failed and the rest go on."""
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool
    from types import SimpleNamespace

    from fem.sweep import SweepStats, _collect_future

    task = SimpleNamespace(todo=("opener",), gap_mm=0.5)
    failing, broken = Future(), Future()
    failing.set_exception(RuntimeError("gmsh could not mesh"))
    broken.set_exception(BrokenProcessPool("A child process terminated abruptly"))
    stats = SweepStats(points=2)
    _collect_future(failing, task, None, stats)
    assert len(stats.failed) == 1
    with pytest.raises(BrokenProcessPool):
        _collect_future(broken, task, None, stats)
    assert len(stats.failed) == 1


def _state(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


def _eof_within(stream, seconds: float) -> bool:
    """Whether reading ``stream`` reaches its end within ``seconds`` (the data before it is discarded)."""
    import select

    fd, t_end = stream.fileno(), time.time() + seconds
    while time.time() < t_end:
        ready, _, _ = select.select([fd], [], [], max(t_end - time.time(), 0.0))
        if ready and not os.read(fd, 65536):
            return True
    return False


@pytest.fixture
def small_disk(tmp_path):
    """A 3 MiB tmpfs (needs the right to mount: skipped without it); yields (path, grow), grow() frees space."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3M", "tmpfs", str(mnt)],
                                           capture_output=True).returncode != 0:
        pytest.skip("cannot mount a small tmpfs here")

    def grow():
        subprocess.run(["mount", "-o", "remount,size=64M", str(mnt)], check=True)

    try:
        yield mnt, grow
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.slow
def test_a_full_disk_ends_tables_in_one_line_and_the_run_resumes(small_disk):
    mnt, grow = small_disk
    cmd = [sys.executable, "pipeline.py", "tables", "--grid", "thesis", "--magnet", "opener", "--workers", "2",
           "--out", str(mnt / "out")]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and len(lines) == 1 and "no space left on the device" in lines[0], r.stderr[-2000:]
    grow()
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "reused" in r.stdout and " 0 reused" not in r.stdout, r.stdout
    assert not [n for n in os.listdir(mnt / "out") if n.startswith(".tmp-")]


@pytest.mark.slow
def test_sigterm_ends_a_sweep_in_one_line_with_143_and_no_process_left(tmp_path):
    out = tmp_path / "out"
    p, procs = _sweep_with_workers(out, stderr=subprocess.PIPE, text=True)
    try:
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
        lines = err.strip().splitlines()
        assert p.returncode == 143 and len(lines) == 1 and "SIGTERM" in lines[0] and "resume" in lines[0], err
        assert not (alive := _left_alive(procs)), f"processes left: {alive}"
        assert not [f for _, _, fs in os.walk(out) for f in fs if f.startswith(".tmp-")]
    finally:
        _kill_all(procs)


#: BLAS and OpenMP without their thread pools: a pool that cannot map a thread's stack under the limit can
#: wait forever (seen once in the full suite) instead of failing
_ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

_UNDER_A_MEMORY_LIMIT = """
import faulthandler, os, resource, sys
faulthandler.dump_traceback_later(240, exit=True)  # a hang (twice in the full suite with every extra) shows where
import numpy, scipy.sparse.linalg, skfem, gmsh  # the footprint of every import, before the limit
import matplotlib
matplotlib.use("Agg")
import matplotlib.backends.backend_agg, matplotlib.pyplot, PIL.Image, meshio  # loaded lazily by --export
import pipeline
import clapper_cli.static, fem.static, fem.export, fem.figures
def vm_bytes():
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmSize:"))
limit = vm_bytes() + int(sys.argv[1]) * 2**20
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
raise SystemExit(pipeline.main(sys.argv[2:]))
"""


def test_superlu_s_own_allocation_failure_is_a_memory_error(monkeypatch):
    """SuperLU says a refused allocation as a RuntimeError from its allocator as often as a MemoryError.

    Under the address-space limit below the factorisation raised ``RuntimeError: SUPERLU_MALLOC fails for buf in
    intCalloc()``, a traceback instead of the out-of-memory line; any other RuntimeError stays what it is.
    """
    import scipy.sparse as sp

    from fem import linsolve

    def refuse(message):
        def splu(*a, **k):
            raise RuntimeError(message)
        return splu

    K = sp.identity(3, format="csc")
    monkeypatch.setattr(linsolve, "splu", refuse("SUPERLU_MALLOC fails for buf in intCalloc() at line 173"))
    with pytest.raises(MemoryError, match="SUPERLU_MALLOC") as info:
        linsolve._superlu(K)
    assert isinstance(info.value.__cause__, RuntimeError)
    monkeypatch.setattr(linsolve, "splu", refuse("Factor is exactly singular"))
    with pytest.raises(RuntimeError, match="singular"):
        linsolve._superlu(K)


@pytest.mark.parametrize("mesh_scale, fits", [(1.0, True), (0.25, False)])
def test_running_out_of_memory_is_one_line_and_writes_nothing(tmp_path, mesh_scale, fits):
    """400 MB of address space beyond the imports: the default mesh solves, a 4x finer one does not fit.

    It was a MemoryError traceback from SuperLU.  (SuperLU is chosen because MKL maps its libraries
    lazily and aborts by itself when a mapping is refused; for the same reason everything the command
    loads lazily, matplotlib's Agg backend among them, is imported before the limit.)
    """
    out = tmp_path / "export"
    r = subprocess.run([sys.executable, "-c", _UNDER_A_MEMORY_LIMIT, "400", "static", "--magnet", "opener",
                        "--gap-mm", "0.5", "--mmf-At", "1000", "--element-order", "2", "--mesh-scale",
                        str(mesh_scale), "--export", str(out)], cwd=ROOT, capture_output=True, text=True,
                       timeout=300, env={**os.environ, "CLAPPER_LINEAR_SOLVER": "superlu", **_ONE_THREAD})
    lines = r.stderr.strip().splitlines()
    if fits:  # the control: the limit is not so tight that every solve fails
        assert r.returncode == 0 and (out / "problem.json").exists(), r.stderr[-2000:]
    else:
        assert r.returncode == 1 and len(lines) == 1, r.stderr[-2000:]
        # SuperLU's C code may have printed "malloc fails for ..." (no newline) to the same stream first
        assert f"error: out of memory under {out};" in lines[0], lines
        assert not out.exists()

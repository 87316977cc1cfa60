"""Studies on a Dask distributed cluster: a real scheduler and two workers on loopback give the
same records as the local pool; the store is written by the submitting process alone."""

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import distributed
import pytest

from granbench.study.store import Store

ROOT = Path(__file__).resolve().parents[1]

STUDY = """
[study]
name = "tiny"
scene = "slider"
engine = "liggghts"
repeats = 2
theta_a = "tilt"
[fixed]
length_d = 12.0
width_d = 8.0
depth_d = 3.0
diameter_m = 6.0e-3
young_pa = 5.0e6
sigma_star = 9.0
shallow_ok = true
l_star = 6.0
max_time_s = 0.2
relax_s = 0.02
[tilt]
theta_start_deg = 20.0
rate_deg_s = 40.0
relax_start_s = 0.1
[grid]
delta_theta_deg = [3.0]
p_star = [0.2, 5.0]
"""
# what may differ between two runs of the same record: timing (also in the log) and the host
VOLATILE = {"wall_s", "cpu_s", "host", "log_tail"}


def _env(**extra: str) -> dict[str, str]:
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path, **extra}


def _stop(procs: list[subprocess.Popen]) -> None:
    """Workers first, then the scheduler (a worker whose scheduler goes first can hang in its
    own shutdown). Each was started in a session of its own: its group is it and its runs."""
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


@contextmanager
def _cluster(root: Path, worker_envs: list[dict[str, str]]) -> Iterator[Path]:
    """A scheduler and one single-thread worker per environment, on loopback; yields the
    scheduler file once every worker has joined, and tears everything down on the way out."""
    sched_file = root / "scheduler.json"
    procs: list[subprocess.Popen] = []
    loopback = ["--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"]
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--port", "0", *loopback,
             "--scheduler-file", str(sched_file)],
            env=_env(), stdout=subprocess.DEVNULL, stderr=open(root / "scheduler.log", "w"),
            start_new_session=True))
        t0 = time.time()
        while not sched_file.exists() and time.time() - t0 < 60:
            assert procs[0].poll() is None, (root / "scheduler.log").read_text()
            time.sleep(0.2)
        for i, env in enumerate(worker_envs):
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                 str(sched_file), "--nthreads", "1", "--no-nanny", *loopback,
                 "--local-directory", str(root / f"scratch{i}"), "--name", f"w{i + 1}"],
                env=env, stdout=subprocess.DEVNULL,
                stderr=open(root / f"worker{i + 1}.log", "w"), start_new_session=True))
        with distributed.Client(scheduler_file=str(sched_file), timeout="30s") as client:
            client.wait_for_workers(len(worker_envs), timeout=90)
        yield sched_file
    finally:
        _stop(procs[::-1])


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """Two workers, each with a run directory of its own; they share a bed cache (as on a
    cluster with GRANBENCH_CACHE on a shared filesystem), which the submitting process never
    sees."""
    root = tmp_path_factory.mktemp("dask")
    workers = [root / "w1", root / "w2"]
    envs = [_env(GRANBENCH_CACHE=str(root / "cache"), GRANBENCH_WORKDIR=str(w / "runs"))
            for w in workers]
    with _cluster(root, envs) as sched_file:
        yield sched_file, workers, root / "cache"


def granbench(args: list[str], cache: Path, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "granbench", *args], capture_output=True,
                          text=True, timeout=timeout, env=_env(GRANBENCH_CACHE=str(cache)))


def _ran(workers: list[Path]) -> set[str]:
    """The run directories the workers made."""
    return {p.name for w in workers if (w / "runs").is_dir() for p in (w / "runs").iterdir()}


@pytest.mark.liggghts
@pytest.mark.slow
def test_dask_cluster_gives_the_local_pool_records(tmp_path, cluster):
    sched_file, workers, worker_cache = cluster
    study = tmp_path / "tiny.toml"
    study.write_text(STUDY)
    address = json.loads(sched_file.read_text())["address"]
    t0 = time.perf_counter()
    local = granbench(["run", str(study), "--out", str(tmp_path / "local"), "--workers", "2"],
                      tmp_path / "cache-local")
    t_local = time.perf_counter() - t0
    assert local.returncode == 0, local.stderr
    t0 = time.perf_counter()
    remote = granbench(["run", str(study), "--out", str(tmp_path / "dask"), "--scheduler",
                        address], tmp_path / "cache-client")
    t_dask = time.perf_counter() - t0
    print(f"local pool {t_local:.1f} s, Dask (2 workers) {t_dask:.1f} s")
    assert remote.returncode == 0, remote.stderr
    assert "2 workers, 2 threads" in remote.stdout
    assert remote.stdout.splitlines()[-1] == f"6 ok, 0 failed -> {tmp_path / 'dask'}"
    status = [granbench(["status", str(tmp_path / d)], tmp_path).stdout for d in ("local", "dask")]
    assert status[0] == status[1] == "done 6  failed 0  pending 0\n"
    a = {r["id"]: r for r in Store(tmp_path / "local").records()}
    b = {r["id"]: r for r in Store(tmp_path / "dask").records()}
    assert sorted(a) == sorted(b) and len(a) == 6
    for rid in a:  # same physics to the last digit (serial LIGGGHTS runs are bitwise repeatable)
        assert {k: v for k, v in a[rid].items() if k not in VOLATILE} == \
            {k: v for k, v in b[rid].items() if k not in VOLATILE}, rid
    thetas = [r["summary"]["theta_a_deg"] for r in b.values() if r["kind"] == "tilt"]
    assert len(thetas) == 2 and all(15.0 < t < 45.0 for t in thetas)
    # the runs happened on the workers, in their own directories and with their bed cache;
    # the client only wrote the store (its cache is never touched)
    ran = _ran(workers)
    assert ran == set(b)
    assert not (tmp_path / "dask" / "work").exists()
    assert not (tmp_path / "cache-client").exists()
    assert len(list((worker_cache / "beds").glob("*.csv"))) == 2  # one bed per packing
    # run again: nothing is resubmitted
    again = granbench(["run", str(study), "--out", str(tmp_path / "dask"), "--scheduler",
                       str(sched_file)], tmp_path / "cache-client")
    assert again.returncode == 0, again.stderr
    assert len(Store(tmp_path / "dask").records()) == 6, "the rerun made new run ids"
    assert _ran(workers) == ran
    assert {r["id"]: r["wall_s"] for r in Store(tmp_path / "dask").records()} == \
        {rid: r["wall_s"] for rid, r in b.items()}


def test_scheduler_that_does_not_answer_is_one_line(tmp_path):
    study = tmp_path / "tiny.toml"
    study.write_text(STUDY)
    p = granbench(["run", str(study), "--out", str(tmp_path / "out"), "--scheduler",
                   "tcp://127.0.0.1:1"], tmp_path, timeout=60)
    assert p.returncode == 2
    assert p.stderr == ("granbench: error: --scheduler: no Dask scheduler answers at "
                        "tcp://127.0.0.1:1 (Connection refused)\n")
    assert not (tmp_path / "out").exists()
    p = granbench(["run", str(study), "--scheduler", "localhost:8786"], tmp_path, timeout=60)
    assert p.returncode == 2 and "expected tcp://HOST:PORT or a scheduler file" in p.stderr


def test_without_dask_the_error_says_how_to_install(tmp_path):
    study = tmp_path / "tiny.toml"
    study.write_text(STUDY)
    code = ("import sys; sys.modules['distributed'] = None; from granbench.cli import main; "
            f"sys.exit(main(['run', {str(study)!r}, '--out', {str(tmp_path / 'out')!r}, "
            "'--scheduler', 'tcp://127.0.0.1:8786']))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=_env(), timeout=60)
    assert p.returncode == 2
    assert p.stderr.strip() == ("granbench: error: --scheduler: needs dask.distributed, which "
                                "is not installed; install it with: pip install "
                                "\"granbench[dask]\"")
    assert not (tmp_path / "out").exists()


def test_a_worker_without_the_engine_stops_the_study(tmp_path):
    study = tmp_path / "tiny.toml"
    study.write_text(STUDY)
    no_engines = _env(PATH=str(Path(sys.executable).parent))  # python, but no liggghts
    with _cluster(tmp_path, [no_engines]) as sched_file:
        p = granbench(["run", str(study), "--out", str(tmp_path / "out"), "--scheduler",
                       str(sched_file)], tmp_path, timeout=120)
    assert p.returncode == 1
    line = p.stderr.strip()
    assert line.startswith("granbench: liggghts is not installed on Dask worker(s) tcp://"
                           "127.0.0.1:") and "install: apt-get install" in line, p.stderr
    assert not (tmp_path / "out" / "records").exists()

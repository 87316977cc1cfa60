"""Studies on Slurm batch jobs (`granbench run --cluster slurm`): a real single-node Slurm on
loopback (granbench/bench/slurm_cluster.py) runs a tiny reference-engine study through
dask-jobqueue and gives the local pool's records; every option is refused in one line before
a job is submitted."""

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from granbench.bench import slurm_cluster
from granbench.bench.slurm_cycle import JOBS, STUDY, _env, granbench
from granbench.cli import main
from granbench.study import slurm as gslurm
from granbench.study.store import Store

ROOT = Path(__file__).resolve().parents[1]

VOLATILE = {"wall_s", "cpu_s", "host", "log_tail"}  # timing (also in the log) and the host


@pytest.fixture(scope="module")
def slurm():
    why = slurm_cluster.unavailable()
    if why:
        pytest.skip(why)
    t0 = time.perf_counter()
    with slurm_cluster.running_slurm() as s:
        print(f"\nSlurm up in {time.perf_counter() - t0:.1f} s")
        yield s
        t1 = time.perf_counter()
    print(f"Slurm down in {time.perf_counter() - t1:.1f} s")
    left = s.leftovers()
    assert not left, f"processes of the test Slurm still alive: {left}"
    assert not s.root.exists()


def _study(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(STUDY)
    return path


@pytest.mark.slow
def test_slurm_jobs_give_the_local_pool_records(tmp_path, slurm):
    study = _study(tmp_path)
    cache = tmp_path / "cache"
    t0 = time.perf_counter()
    local = granbench(["run", str(study), "--out", str(tmp_path / "local"), "--workers", "2"],
                      _env(GRANBENCH_CACHE=str(cache)), tmp_path)
    t_local = time.perf_counter() - t0
    assert local.returncode == 0, local.stderr
    # the workers get the submitting environment (sbatch exports it): the same bed cache, a
    # run directory of their own
    env = _env(slurm.env, GRANBENCH_CACHE=str(cache), GRANBENCH_WORKDIR=str(tmp_path / "runs"))
    t0 = time.perf_counter()
    run = subprocess.Popen([sys.executable, "-m", "granbench", "run", str(study), "--out",
                            str(tmp_path / "slurm"), *JOBS], env=env, cwd=tmp_path,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    heard: set[str] = set()  # what the scheduler and the job's processes listen on
    try:
        while run.poll() is None and time.perf_counter() - t0 < 600:
            heard |= slurm_cluster.listening([run.pid, *slurm_cluster.steps(slurm)])
            time.sleep(0.5)
        out, err = run.communicate(timeout=60)
    finally:
        if run.poll() is None:
            run.kill()
    p = subprocess.CompletedProcess(run.args, run.returncode, out, err)
    t_slurm = time.perf_counter() - t0
    # scheduler, its dashboard, workers, nannies and the workers' HTTP servers: loopback only
    assert heard == {"127.0.0.1"}, heard
    print(f"local pool {t_local:.1f} s, Slurm (1 job x 2 workers) {t_slurm:.1f} s")
    logs = "\n".join(slurm.log(n) for n in ("slurmctld.log", "slurmd.log"))
    assert p.returncode == 0, p.stderr + logs
    lines = p.stdout.splitlines()
    first = next(x for x in lines if x.startswith("study tiny"))
    # the scheduler on loopback (--interface lo); workers counted once the first one joined
    assert re.search(r"\[Slurm partition debug: 1 x 2 cores, 2GB, 00:10:00; Dask "
                     r"tcp://127\.0\.0\.1:\d+: [12] workers, [12] threads; dashboard ", first)
    dashboard = first.split("; dashboard ")[1]
    assert dashboard.startswith(("http://127.0.0.1:", "none")), dashboard
    assert p.stdout.splitlines()[-1] == f"2 ok, 0 failed -> {tmp_path / 'slurm'}"

    a = {r["id"]: r for r in Store(tmp_path / "local").records()}
    b = {r["id"]: r for r in Store(tmp_path / "slurm").records()}
    assert sorted(a) == sorted(b) and len(a) == 2
    # one pour for the packing both runs share: the second run waits for it and reuses it
    assert sorted(r["summary"]["bed_reused"] for r in a.values()) == [False, True]
    for rid in a:  # the reference DEM is deterministic: same physics to the last digit
        sa, sb = dict(a[rid]["summary"]), dict(b[rid]["summary"])
        sa.pop("bed_reused")
        assert sb.pop("bed_reused") is True  # the cache is shared with the Slurm jobs
        assert sa == sb, rid
        assert {k: v for k, v in a[rid].items() if k not in VOLATILE | {"summary"}} == \
            {k: v for k, v in b[rid].items() if k not in VOLATILE | {"summary"}}, rid
    assert all(r["status"] == "ok" for r in b.values())
    heavy = next(r for r in b.values() if r["point"]["p_star"] == 5.0)
    assert heavy["summary"]["outcome"] == "slid"  # the heavy slider goes at 25 deg
    # the runs happened in the batch job: in its workers' run directory, under Slurm
    assert {d.name for d in (tmp_path / "runs").iterdir()} == set(b)
    assert not (tmp_path / "slurm" / "work").exists()
    job_logs = list(tmp_path.glob("slurm-*.out"))  # sbatch's default output, in the cwd
    assert len(job_logs) == 1, job_logs
    job_id = re.fullmatch(r"slurm-(\d+)\.out", job_logs[0].name).group(1)
    assert re.search(rf"Allocate JobId={job_id} NodeList=localhost #CPUs=2",
                     (slurm.root / "slurmctld.log").read_text())
    assert "Registered to:" in job_logs[0].read_text()
    # granbench cancelled its job on the way out: the queue empties without the test's help
    t0 = time.time()
    while slurm.jobs() and time.time() - t0 < 30:
        time.sleep(0.5)
    assert slurm.jobs() == []


def test_a_study_stopped_while_its_job_is_queued_cancels_the_job(tmp_path, slurm):
    """Partition down: the job stays queued and granbench waits for a worker; SIGTERM ends
    the study (exit 143, nothing run) and takes the queued job with it."""
    study = _study(tmp_path)
    env = _env(slurm.env, GRANBENCH_CACHE=str(tmp_path / "cache"))
    assert slurm.cmd("scontrol", "update", "PartitionName=debug", "State=DOWN").returncode == 0
    try:
        p = subprocess.Popen([sys.executable, "-m", "granbench", "run", str(study), "--out",
                              str(tmp_path / "out"), *JOBS], env=env, cwd=tmp_path,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        t0 = time.time()
        while not slurm.jobs() and time.time() - t0 < 120 and p.poll() is None:
            time.sleep(0.5)
        queued = slurm.cmd("squeue", "-h", "-o", "%j %T %r").stdout.split()
        assert queued == ["granbench", "PENDING", "PartitionDown"], (queued, p.poll())
        time.sleep(2)  # granbench is in its wait for the first worker
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
        slurm.cmd("scontrol", "update", "PartitionName=debug", "State=UP")
    assert p.returncode == 143, err
    assert err.strip().splitlines()[-1] == "interrupted: 0 done, 2 pending; run again to resume"
    assert out.splitlines() == [f"waiting for a Dask worker to join {out.split()[-2]} ..."]
    t0 = time.time()
    while slurm.jobs() and time.time() - t0 < 30:
        time.sleep(0.5)
    assert slurm.jobs() == []


def test_options_are_checked_against_the_partition(tmp_path, slurm, capsys, monkeypatch):
    """sinfo's view of partition debug (this machine's CPUs and memory, 2 h limit) bounds
    each option; nothing is submitted and no study directory is made."""
    monkeypatch.setenv("SLURM_CONF", slurm.env["SLURM_CONF"])
    monkeypatch.setenv("PATH", slurm.env["PATH"])
    study, out = _study(tmp_path), tmp_path / "out"
    cpus = int(re.search(r"CPUs=(\d+)", slurm_cluster._node_line()).group(1))
    mib = int(re.search(r"RealMemory=(\d+)", slurm_cluster._node_line()).group(1))
    cases = [
        (["--partition", "nope"], "--partition: no partition 'nope'; allowed: debug"),
        (["--cores", str(cpus + 1)], f"--cores: expected 1 to {cpus} (the most CPUs of a node "
         f"in partition debug), got {cpus + 1}"),
        (["--memory", f"{mib + 1}MiB"], f"--memory: expected 256MiB to {mib}MiB (the most "
         f"memory of a node in partition debug), got '{mib + 1}MiB'"),
        (["--walltime", "02:00:01"], "--walltime: expected at most the time limit of "
         "partition debug (02:00:00), got '02:00:01'"),
    ]
    for args, message in cases:
        code = main(["run", str(study), "--out", str(out), "--cluster", "slurm", *args])
        assert (code, capsys.readouterr().err) == (2, f"granbench: error: {message}\n"), args
    assert not out.exists() and slurm.jobs() == []


@pytest.mark.parametrize("args, message", [
    (["--cores", "0"], "--cores: expected an integer in [1, 1024] (cores per job), got 0"),
    (["--jobs", "1001"], "--jobs: expected an integer in [1, 1000] (batch jobs), got 1001"),
    (["--memory", "12"], "--memory: expected a size per job such as 4GB or 500MiB, got '12'"),
    (["--memory", "100MB"], "--memory: expected 256MiB to 64TiB per job, got '100MB'"),
    (["--walltime", "1:00"], "--walltime: expected HH:MM:SS or D-HH:MM:SS, got '1:00'"),
    (["--walltime", "00:61:00"], "--walltime: expected HH:MM:SS or D-HH:MM:SS, got "
     "'00:61:00'"),
    (["--walltime", "00:00:30"], "--walltime: expected 00:01:00 to 365-00:00:00, got "
     "'00:00:30'"),
    (["--partition", "a b"], "--partition: expected a partition name (letters, digits, _ . -)"
     ", got 'a b'"),
    (["--scheduler", "tcp://127.0.0.1:1"], "--cluster: starts its own scheduler; give "
     "--cluster or --scheduler, not both"),
])
def test_bad_options_are_one_line(tmp_path, capsys, args, message):
    study, out = _study(tmp_path), tmp_path / "out"
    code = main(["run", str(study), "--out", str(out), "--cluster", "slurm", *args])
    assert (code, capsys.readouterr().err) == (2, f"granbench: error: {message}\n")
    assert not out.exists()


def test_interface_must_exist_and_options_need_the_cluster(tmp_path, capsys):
    import psutil

    study = _study(tmp_path)
    code = main(["run", str(study), "--cluster", "slurm", "--interface", "nosuch0"])
    err = capsys.readouterr().err
    assert code == 2 and err == ("granbench: error: --interface: no network interface "
                                 "'nosuch0' on this machine; allowed: "
                                 + ", ".join(sorted(psutil.net_if_addrs())) + "\n")
    code = main(["run", str(study), "--jobs", "4"])
    assert (code, capsys.readouterr().err) == (
        2, "granbench: error: --jobs: is an option of --cluster slurm\n")
    with pytest.raises(SystemExit) as exit_:  # argparse's own one-line refusal
        main(["run", str(study), "--cluster", "pbs"])
    assert exit_.value.code == 2 and capsys.readouterr().err == (
        "granbench: error: argument --cluster: invalid choice: 'pbs' (choose from 'slurm')\n")


def test_without_dask_jobqueue_or_sbatch_the_error_says_what_is_missing(tmp_path):
    study, out = _study(tmp_path), tmp_path / "out"
    code = ("import sys; sys.modules['dask_jobqueue'] = None; from granbench.cli import main; "
            f"sys.exit(main(['run', {str(study)!r}, '--out', {str(out)!r}, "
            "'--cluster', 'slurm']))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=_env(), timeout=60)
    assert (p.returncode, p.stderr) == (2, "granbench: error: --cluster: slurm needs "
                                        "dask-jobqueue, which is not installed; install it "
                                        "with: pip install \"granbench[slurm]\"\n")
    bare = _env(PATH=str(Path(sys.executable).parent))  # python, but no Slurm commands
    p = granbench(["run", str(study), "--out", str(out), "--cluster", "slurm"], bare, tmp_path)
    assert (p.returncode, p.stderr) == (2, "granbench: error: --cluster: slurm needs sbatch "
                                        "on PATH: run on a machine that submits Slurm jobs "
                                        "(a login node)\n")
    assert not out.exists()


def test_slurm_time_formats():
    assert gslurm.walltime_s("1-02:03:04") == 93784
    assert [gslurm.slurm_limit_s(t) for t in ("infinite", "30", "05:00", "2:00:00",
                                              "1-00:00:00")] == \
        [float("inf"), 1800, 300, 7200, 86400]
    assert gslurm.parse_size("4GB") == 4 * 10**9 and gslurm.parse_size("1.5 GiB") == 3 * 2**29

"""A study's runs on Slurm: `granbench run STUDY --cluster slurm` starts a Dask scheduler in
this process and submits batch jobs (dask-jobqueue's SLURMCluster) whose workers run the
engines; the jobs are cancelled when the study ends, however it ends.

Every option is checked before anything is submitted: its form here, then against the
partition's nodes as `sinfo` reports them, then the whole job with `sbatch --test-only`.
"""

from __future__ import annotations

import argparse
import math
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from granbench.errors import InputError
from granbench.study.pools import DaskPool

SLURM_INSTALL = 'pip install "granbench[slurm]"'
CORES = (1, 1024)  # per job; one single-thread worker per core
JOBS = (1, 1000)
MEMORY = (256 * 2**20, 64 * 2**40)  # per job [bytes]
WALLTIME = (60, 365 * 86400)  # [s]
_NAME = re.compile(r"[A-Za-z0-9_.-]{1,64}")
_SIZE = re.compile(r"\s*(\d+(?:\.\d+)?)\s*([KMGT])(i?)B?\s*", re.I)
_TIME = re.compile(r"(?:(\d+)-)?(\d{1,2}):(\d{2}):(\d{2})")


@dataclass(frozen=True)
class SlurmOptions:
    """What each batch job asks for; `partition` None is the cluster's default partition and
    `interface` None lets Dask choose the scheduler's and workers' addresses."""

    partition: str | None = None
    cores: int = 1
    memory: str = "2GB"
    walltime: str = "01:00:00"
    jobs: int = 1
    interface: str | None = None

    @property
    def memory_bytes(self) -> int:
        return parse_size(self.memory)


def parse_size(text: str) -> int:
    """'4GB' = 4e9 bytes, '4GiB' = 4 * 2**30 bytes (Dask's convention)."""
    m = _SIZE.fullmatch(text)
    if not m:
        raise ValueError(text)
    power = "KMGT".index(m.group(2).upper()) + 1
    return int(float(m.group(1)) * (1024 if m.group(3) else 1000) ** power)


def walltime_s(text: str) -> int:
    m = _TIME.fullmatch(text.strip())
    if not m or int(m.group(3)) > 59 or int(m.group(4)) > 59:
        raise ValueError(text)
    d, h, mi, s = (int(g or 0) for g in m.groups())
    return ((d * 24 + h) * 60 + mi) * 60 + s


def slurm_limit_s(text: str) -> float:
    """A partition's time limit as sinfo prints it: infinite, [D-]HH:MM:SS, MM:SS or MM."""
    text = text.strip()
    if text.lower() in ("infinite", "unlimited", "n/a", ""):
        return math.inf
    days, _, rest = text.rpartition("-")
    parts = [int(p) for p in rest.split(":")]
    h, m, s = ([0] * (3 - len(parts)) + parts) if len(parts) > 1 else (0, parts[0], 0)
    return ((int(days or 0) * 24 + h) * 60 + m) * 60 + s


def options(partition: str | None = None, cores: int | None = None, memory: str | None = None,
            walltime: str | None = None, jobs: int | None = None,
            interface: str | None = None) -> SlurmOptions:
    """The options as given on the command line (None: the default), each checked for form
    and range; raises InputError naming the flag."""
    if partition is not None and not _NAME.fullmatch(partition):
        raise InputError("--partition", f"expected a partition name (letters, digits, _ . -), "
                         f"got {partition!r}")
    if cores is None:
        cores = 1
    if not CORES[0] <= cores <= CORES[1]:
        raise InputError("--cores", f"expected an integer in [{CORES[0]}, {CORES[1]}] (cores "
                         f"per job), got {cores}")
    memory = memory or f"{2 * cores}GB"
    try:
        size = parse_size(memory)
    except ValueError:
        raise InputError("--memory", f"expected a size per job such as 4GB or 500MiB, got "
                         f"{memory!r}") from None
    if not MEMORY[0] <= size <= MEMORY[1]:
        raise InputError("--memory", f"expected 256MiB to 64TiB per job, got {memory!r}")
    walltime = walltime or "01:00:00"
    try:
        seconds = walltime_s(walltime)
    except ValueError:
        raise InputError("--walltime", f"expected HH:MM:SS or D-HH:MM:SS, got {walltime!r}"
                         ) from None
    if not WALLTIME[0] <= seconds <= WALLTIME[1]:
        raise InputError("--walltime", f"expected 00:01:00 to 365-00:00:00, got {walltime!r}")
    if jobs is None:
        jobs = 1
    if not JOBS[0] <= jobs <= JOBS[1]:
        raise InputError("--jobs", f"expected an integer in [{JOBS[0]}, {JOBS[1]}] (batch "
                         f"jobs), got {jobs}")
    if interface is not None:
        import psutil  # a dependency of distributed

        here = sorted(psutil.net_if_addrs())
        if interface not in here:
            raise InputError("--interface", f"no network interface {interface!r} on this "
                             f"machine; allowed: {', '.join(here)}")
    return SlurmOptions(partition, cores, memory, walltime, jobs, interface)


FLAGS = ("partition", "cores", "memory", "walltime", "jobs", "interface")


def add_arguments(run: argparse.ArgumentParser) -> None:
    sl = run.add_argument_group("Slurm batch jobs (--cluster slurm; docs/dask.md)")
    sl.add_argument("--cluster", choices=["slurm"], help="start a Dask cluster of Slurm batch "
                    "jobs for this study (needs dask-jobqueue); they are cancelled at its end")
    sl.add_argument("--partition", help="partition (queue) of the jobs (default: the "
                    "cluster's default partition)")
    sl.add_argument("--cores", type=int, help="cores per job, one run on each (default 1)")
    sl.add_argument("--memory", help="memory per job, e.g. 8GB (default 2GB per core)")
    sl.add_argument("--walltime", help="time limit per job, HH:MM:SS or D-HH:MM:SS "
                    "(default 01:00:00)")
    sl.add_argument("--jobs", type=int, help="number of batch jobs (default 1)")
    sl.add_argument("--interface", help="network interface of the scheduler and workers, "
                    "e.g. ib0 (default: Dask's choice)")


def from_args(args: argparse.Namespace) -> SlurmOptions | None:
    """The batch jobs `--cluster slurm` asks for, checked for form before the study starts
    (None without --cluster)."""
    given = [f for f in FLAGS if getattr(args, f) is not None]
    if args.cluster is None:
        if given:
            raise InputError(f"--{given[0]}", "is an option of --cluster slurm")
        return None
    if args.scheduler:
        raise InputError("--cluster", "starts its own scheduler; give --cluster or "
                         "--scheduler, not both")
    return options(**{f: getattr(args, f) for f in FLAGS})


def _sinfo() -> list[tuple[str, bool, int, int, float]]:
    """(partition, is default, CPUs, memory MiB, time limit s) for every node of every
    partition."""
    try:
        out = subprocess.run(["sinfo", "-h", "-N", "-o", "%P|%c|%m|%l"], capture_output=True,
                             text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise InputError("--cluster", f"slurm: sinfo failed ({type(exc).__name__})") from None
    if out.returncode != 0:
        raise InputError("--cluster", "slurm: sinfo cannot reach the controller ("
                         + (out.stderr.strip().splitlines() or ["no message"])[-1] + ")")
    rows = []
    for line in out.stdout.splitlines():
        name, cpus, mem, limit = line.split("|")
        rows.append((name.rstrip("*"), name.endswith("*"), int(cpus.rstrip("+")),
                     int(mem.rstrip("+")), slurm_limit_s(limit)))
    return rows


def check_partition(opts: SlurmOptions) -> str:
    """The partition the jobs go to, once its nodes can take a job of `opts`."""
    rows = _sinfo()
    names = sorted({r[0] for r in rows})
    part = opts.partition or next((r[0] for r in rows if r[1]), None)
    if part is None:
        raise InputError("--partition", "the cluster has no default partition; allowed: "
                         + ", ".join(names))
    nodes = [r for r in rows if r[0] == part]
    if not nodes:
        raise InputError("--partition", f"no partition {part!r}; allowed: {', '.join(names)}")
    cpus = max(r[2] for r in nodes)
    if opts.cores > cpus:
        raise InputError("--cores", f"expected 1 to {cpus} (the most CPUs of a node in "
                         f"partition {part}), got {opts.cores}")
    mib = max(r[3] for r in nodes)
    if math.ceil(opts.memory_bytes / 2**20) > mib:
        raise InputError("--memory", f"expected 256MiB to {mib}MiB (the most memory of a "
                         f"node in partition {part}), got {opts.memory!r}")
    limit = max(r[4] for r in nodes)
    if walltime_s(opts.walltime) > limit:
        raise InputError("--walltime", f"expected at most the time limit of partition "
                         f"{part} ({_hms(limit)}), got {opts.walltime!r}")
    return part


def _hms(seconds: float) -> str:
    d, rest = divmod(int(seconds), 86400)
    h, m, s = rest // 3600, rest % 3600 // 60, rest % 60
    return (f"{d}-" if d else "") + f"{h:02d}:{m:02d}:{s:02d}"


class SlurmPool(DaskPool):
    """A SLURMCluster owned by this process: `opts.jobs` batch jobs, each with `opts.cores`
    single-thread workers (one engine run per core). Closing it cancels the jobs."""

    def __init__(self, opts: SlurmOptions, limit: int | None):
        try:
            from dask_jobqueue import SLURMCluster
        except ImportError:
            raise InputError("--cluster", "slurm needs dask-jobqueue, which is not installed; "
                             f"install it with: {SLURM_INSTALL}") from None
        if shutil.which("sbatch") is None:
            raise InputError("--cluster", "slurm needs sbatch on PATH: run on a machine "
                             "that submits Slurm jobs (a login node)")
        self.opts = opts
        self.partition = check_partition(opts)
        # the scheduler's dashboard on loopback only (ssh -L to see it), none on workers;
        # a worker keeps an HTTP server (health, metrics) without a dashboard: loopback too
        self.cluster = SLURMCluster(
            queue=self.partition, cores=opts.cores, processes=opts.cores,
            memory=opts.memory, walltime=opts.walltime, interface=opts.interface,
            job_name="granbench",
            worker_extra_args=["--no-dashboard", "--dashboard-address", "127.0.0.1:0"],
            scheduler_options={"dashboard_address": "127.0.0.1:0"})
        try:
            self._test_only()
            self.cluster.scale(jobs=opts.jobs)
            super().__init__(self.cluster.scheduler_address, limit, field="--cluster")
        except BaseException:
            self.cluster.close()
            raise

    def _test_only(self) -> None:
        """sbatch's own verdict on the job script, without submitting it."""
        with tempfile.TemporaryDirectory() as tmp:
            script = Path(tmp) / "job.sh"
            script.write_text(self.cluster.job_script())
            p = subprocess.run(["sbatch", "--test-only", str(script)], capture_output=True,
                               text=True, timeout=60)
        if p.returncode != 0:
            why = (p.stderr.strip().splitlines() or ["no message"])[-1]
            raise InputError("--cluster", f"slurm: sbatch refuses the worker job ({why}); "
                             "check --partition, --cores, --memory and --walltime")

    def describe(self) -> str:
        o = self.opts
        port = self.cluster.scheduler_info.get("services", {}).get("dashboard")
        link = f"http://127.0.0.1:{port}/status" if port else "none (bokeh is not installed)"
        return (f"Slurm partition {self.partition}: {o.jobs} x {o.cores} cores, {o.memory}, "
                f"{o.walltime}; {super().describe()}; dashboard {link}")

    def close(self) -> None:
        try:
            super().close()
        finally:
            self.cluster.close()  # scancel every job

"""A real single-node Slurm (Debian's slurmctld, slurmd and munged) on loopback, for tests.

Everything it writes (munge key and socket, slurm.conf, state, spool, logs) is in one fresh
directory; `SLURM_CONF` in `Slurm.env` points the client commands (sbatch, sinfo...) at it, so
a system Slurm, if any, is neither used nor disturbed. It needs root: slurmd starts jobs as
their owners. Teardown cancels the jobs, stops the daemons it started and kills whatever job
step a daemon left behind, on every way out of `running_slurm()`. Should the test process be
killed outright, the daemons get SIGTERM from the kernel (parent-death signal) and a Dask
worker in a job ends by itself once its scheduler has been gone for its death timeout.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

PACKAGES = "slurmctld slurmd munge slurm-client"
PROGRAMS = ("slurmctld", "slurmd", "munged", "mungekey", "sbatch", "sinfo", "squeue", "scancel")
INSTALL = f"apt-get install -y --no-install-recommends {PACKAGES}"


def unavailable() -> str | None:
    """Why a Slurm cannot be started here (one line), or None."""
    if os.geteuid() != 0:
        return "a test Slurm needs root (slurmd runs jobs as their owner)"
    missing = [p for p in PROGRAMS if shutil.which(p, path=_path()) is None]
    if missing:
        return f"Slurm/munge not installed ({', '.join(missing)} missing); as root: {INSTALL}"
    return None


def _path() -> str:
    return os.environ.get("PATH", "") + os.pathsep + "/usr/sbin:/sbin"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _node_line() -> str:
    """This machine's CPUs, sockets and memory as slurmd measures them (`slurmd -C`)."""
    out = subprocess.run(["slurmd", "-C"], capture_output=True, text=True, timeout=30,
                         env={**os.environ, "PATH": _path()}).stdout
    first = out.splitlines()[0].split()
    keep = [w for w in first[1:] if not w.startswith("UpTime")]
    return "NodeName=localhost NodeAddr=127.0.0.1 " + " ".join(keep)


@dataclass
class Slurm:
    root: Path
    env: dict[str, str]  # PATH with sbin, SLURM_CONF
    partition: str = "debug"
    daemons: list[subprocess.Popen] = field(default_factory=list)

    def cmd(self, *args: str, timeout: float = 30) -> subprocess.CompletedProcess:
        return subprocess.run(list(args), capture_output=True, text=True, timeout=timeout,
                              env=self.env)

    def jobs(self) -> list[str]:
        return self.cmd("squeue", "-h", "-o", "%i").stdout.split()

    def log(self, name: str, lines: int = 15) -> str:
        path = self.root / name
        text = path.read_text(errors="replace") if path.exists() else "(no log)"
        return f"--- {name}\n" + "\n".join(text.splitlines()[-lines:])

    def leftovers(self) -> list[int]:
        """Live processes still holding a file of this Slurm (job steps keep slurmd's log
        open; daemons and jobs their own files)."""
        found = []
        for pid in (int(p) for p in os.listdir("/proc") if p.isdigit()):
            try:
                fds = os.listdir(f"/proc/{pid}/fd")
                links = [os.readlink(f"/proc/{pid}/fd/{fd}") for fd in fds]
                links.append(os.readlink(f"/proc/{pid}/cwd"))
            except OSError:  # gone, or not ours to read
                continue
            if pid != os.getpid() and any(x.startswith(str(self.root)) for x in links):
                found.append(pid)
        return found


def listening(pids: list[int]) -> set[str]:
    """The addresses these processes and their descendants listen on (TCP)."""
    import psutil

    procs = []
    for pid in pids:
        try:
            top = psutil.Process(pid)
            procs += [top, *top.children(recursive=True)]
        except psutil.Error:
            continue
    mine = {p.pid for p in procs}
    return {c.laddr.ip for c in psutil.net_connections("tcp")
            if c.status == psutil.CONN_LISTEN and c.pid in mine}


CONF = """ClusterName=granbench-test
SlurmctldHost=localhost
SlurmctldPort={ctld_port}
SlurmdPort={d_port}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={root}/munge.sock
# bind the daemons to localhost's address, not every interface
CommunicationParameters=NoInAddrAny,NoCtldInAddrAny
MpiDefault=none
MailProg=/bin/true
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
ReturnToService=2
StateSaveLocation={root}/state
SlurmdSpoolDir={root}/spool
SlurmctldPidFile={root}/slurmctld.pid
SlurmdPidFile={root}/slurmd.pid
SlurmctldLogFile={root}/slurmctld.log
SlurmdLogFile={root}/slurmd.log
{node}
PartitionName=debug Nodes=localhost Default=YES MaxTime=02:00:00 State=UP
"""


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the test process dies, even by SIGKILL."""
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG


def _start(slurm: Slurm, name: str, args: list[str]) -> None:
    """A daemon in the foreground, in a session of its own (its group is it and its
    helpers)."""
    with open(slurm.root / f"{name}.out", "w") as err:
        p = subprocess.Popen(args, env=slurm.env, stdout=subprocess.DEVNULL, stderr=err,
                             start_new_session=True, preexec_fn=_die_with_parent)
    slurm.daemons.append(p)


def _wait(what: str, ok, slurm: Slurm, timeout: float, logs: tuple[str, ...]) -> None:
    t0 = time.time()
    while not ok():
        dead = [p.args[0] for p in slurm.daemons if p.poll() is not None]
        if dead or time.time() - t0 > timeout:
            raise RuntimeError(f"test Slurm: {what} " + (f"({', '.join(dead)} exited)" if dead
                               else f"not after {timeout:.0f} s") + "\n"
                               + "\n".join(slurm.log(n) for n in logs))
        time.sleep(0.2)


def _up(slurm: Slurm) -> None:
    root = slurm.root
    for d in ("state", "spool"):
        (root / d).mkdir()
    key = root / "munge.key"
    made = subprocess.run(["mungekey", "-c", "-k", str(key)], capture_output=True, text=True,
                          env=slurm.env, timeout=30)
    if made.returncode != 0:
        raise RuntimeError(f"test Slurm: no munge key ({made.stderr.strip()})")
    _start(slurm, "munged", ["munged", "-F", f"--socket={root}/munge.sock",
                             f"--key-file={key}", f"--log-file={root}/munged.log",
                             f"--pid-file={root}/munged.pid", f"--seed-file={root}/munged.seed"])
    _wait("munged did not answer", lambda: (root / "munge.sock").exists(), slurm, 20,
          ("munged.out",))
    conf = root / "slurm.conf"
    conf.write_text(CONF.format(root=root, ctld_port=_free_port(), d_port=_free_port(),
                                node=_node_line()))
    _start(slurm, "slurmctld", ["slurmctld", "-D", "-f", str(conf)])
    _start(slurm, "slurmd", ["slurmd", "-D", "-N", "localhost", "-f", str(conf)])

    def idle() -> bool:
        state = slurm.cmd("sinfo", "-h", "-n", "localhost", "-o", "%T").stdout.strip()
        return state == "idle"

    _wait("the node is not idle", idle, slurm, 60, ("slurmctld.log", "slurmd.log"))


def _down(slurm: Slurm) -> None:
    """Jobs first (slurmd ends their steps), then the daemons, then whatever is left."""
    try:
        jobs = slurm.jobs() if slurm.daemons else []
        if jobs:
            slurm.cmd("scancel", *jobs)
        t0 = time.time()
        while (slurm.jobs() or steps(slurm)) and time.time() - t0 < 20:
            time.sleep(0.3)
    except (OSError, subprocess.TimeoutExpired):
        pass
    for p in reversed(slurm.daemons):  # slurmd, slurmctld, munged
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in reversed(slurm.daemons):
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    mine = os.getpgid(0)
    for pid in slurm.leftovers():  # a job step that outlived slurmd, and its job
        try:
            group = os.getpgid(pid)
            if group == mine:
                os.kill(pid, signal.SIGKILL)
            else:
                os.killpg(group, signal.SIGKILL)
        except OSError:
            pass
    t0 = time.time()  # SIGKILL is delivered, not yet done: wait for the processes to go
    while slurm.leftovers() and time.time() - t0 < 10:
        time.sleep(0.1)


def steps(slurm: Slurm) -> list[int]:
    """slurmstepd processes of this Slurm."""
    out = []
    for pid in slurm.leftovers():
        try:
            if Path(f"/proc/{pid}/cmdline").read_bytes().startswith(b"slurmstepd"):
                out.append(pid)
        except OSError:
            pass
    return out


@contextmanager
def running_slurm() -> Iterator[Slurm]:
    """A single-node Slurm with partition `debug`; torn down on the way out. Its directory
    is world-traversable (munged insists that its socket's directories are) and removed
    at the end."""
    root = Path(tempfile.mkdtemp(prefix="granbench-slurm-"))
    root.chmod(0o755)
    env = {**os.environ, "PATH": _path(), "SLURM_CONF": str(root / "slurm.conf")}
    slurm = Slurm(root, env)
    try:
        _up(slurm)
        yield slurm
    finally:
        try:
            _down(slurm)
        finally:
            left = slurm.leftovers()
            if not left:
                shutil.rmtree(root, ignore_errors=True)

"""What the fault experiments share: a small reference study, `granbench` as a user starts
it, and the engine processes still alive under a directory (found by their working
directory, so that other engines on the machine are never counted or touched)."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the checkout whose granbench is measured

# the small slider study the fault and fuzz benchmarks run (reference engine: seconds)
TINY_SLIDER_FIXED = """[fixed]
length_d = 12.0
width_d = 8.0
depth_d = 3.0
diameter_m = 6.0e-3
young_pa = 5.0e6
sigma_star = 9.0
shallow_ok = true
l_star = 6.0
max_time_s = 0.3
"""
STUDY = """[study]
name = "faults"
scene = "slider"
engine = "{engine}"
repeats = 2
theta_a = 28.0

""" + TINY_SLIDER_FIXED + """
[grid]
delta_theta_deg = {deltas}
p_star = [0.2, 5.0]
"""


def write_study(path: Path, engine: str = "reference", deltas: str = "[2.0, 3.0, 4.0]"
                ) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(STUDY.format(engine=engine, deltas=deltas))
    return path


def env(cache: Path, **extra: str) -> dict[str, str]:
    e = {**os.environ, "PYTHONPATH": str(ROOT), "GRANBENCH_CACHE": str(cache)}
    e.pop("GRANBENCH_WORKDIR", None)
    e.update(extra)
    return e


def start(args: list[str], environ: dict[str, str]) -> subprocess.Popen:
    """`python -m granbench ARGS` in a process group of its own (as a shell job: a signal
    to the group is what a terminal's Ctrl-C sends)."""
    return subprocess.Popen([sys.executable, "-m", "granbench", *args], cwd=ROOT, env=environ,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


@dataclass
class Done:
    code: int
    stdout: str
    stderr: str
    wall_s: float

    @property
    def lines(self) -> list[str]:
        return [s for s in self.stderr.strip().splitlines() if s.strip()]

    @property
    def traceback(self) -> bool:
        return "Traceback" in self.stderr or "Traceback" in self.stdout


def run(args: list[str], environ: dict[str, str], timeout_s: float = 900.0) -> Done:
    t0 = time.perf_counter()
    p = start(args, environ)
    out, err = p.communicate(timeout=timeout_s)
    return Done(p.returncode, out, err, time.perf_counter() - t0)


def engines_under(root: Path, name: str = "") -> list[int]:
    """Pids of processes whose working directory is inside root (engines run in their run
    directory), optionally only those whose command line contains `name`."""
    root_s = str(Path(root).resolve()) + os.sep
    out = []
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cwd = os.readlink(f"/proc/{entry.name}/cwd") + os.sep
            cmd = Path(f"/proc/{entry.name}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        if cwd.startswith(root_s) and name.encode() in cmd:
            out.append(int(entry.name))
    return out


def kill_all(pids: list[int]) -> None:
    """Clean up after a failed check, so that one experiment cannot disturb the next."""
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def snapshot(records: Path) -> dict[str, str]:
    """name -> sha256 of every record file."""
    if not records.is_dir():
        return {}
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in records.glob("*.json")}


def lost(before: dict[str, str], after: dict[str, str]) -> int:
    """Records that existed and are now missing or different (lost or recomputed)."""
    return sum(after.get(name) != h for name, h in before.items())


def damaged(records: Path) -> int:
    from granbench.study.store import parse_record

    if not records.is_dir():
        return 0
    return sum(parse_record(p.read_text(errors="replace")) is None
               for p in records.glob("*.json"))


def wait_for(cond, timeout_s: float, poll_s: float = 0.05) -> bool:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if cond():
            return True
        time.sleep(poll_s)
    return False


def launched_after(work: Path, t: float) -> int:
    """Engine launches (their stdout files) created after wall-clock time t."""
    if not work.is_dir():
        return 0
    return sum(p.stat().st_ctime > t for p in work.rglob("stdout.txt"))

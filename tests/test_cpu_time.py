"""A run's CPU time is its own engine's: counted per thread, whatever runs beside it."""

import sys
import threading
from pathlib import Path

from granbench import procs

BURN = "import time\nt = time.process_time()\nwhile time.process_time() - t < {s}: pass\n"
SLEEP = "import time\ntime.sleep({s})\n"


def _run(code: str, cwd: Path, out: dict, key: str) -> None:
    c0 = procs.cpu_seconds()
    proc = procs.spawn([sys.executable, "-c", code], cwd, None, None)
    rc, timed_out = procs.wait(proc, 60.0)
    out[key] = (procs.cpu_seconds() - c0, rc, timed_out)


def test_each_thread_counts_the_cpu_of_the_engines_it_reaped(tmp_path):
    out: dict = {}
    threads = [threading.Thread(target=_run, args=(BURN.format(s=0.4), tmp_path, out, "burn")),
               threading.Thread(target=_run, args=(SLEEP.format(s=0.4), tmp_path, out, "idle"))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    burn, idle = out["burn"], out["idle"]
    assert burn[1:] == (0, False) and idle[1:] == (0, False)
    assert 0.35 <= burn[0] < 1.5  # its own 0.4 s (plus the interpreter's start)
    assert idle[0] < 0.25  # not the other thread's
    assert not procs.live_pids()


def test_a_timed_out_engine_is_still_counted_and_a_failed_one_keeps_its_code(tmp_path):
    c0 = procs.cpu_seconds()
    proc = procs.spawn([sys.executable, "-c", BURN.format(s=30)], tmp_path, None, None)
    rc, timed_out = procs.wait(proc, 0.5)
    assert timed_out and rc is None and 0.2 <= procs.cpu_seconds() - c0 < 1.5
    proc = procs.spawn([sys.executable, "-c", "raise SystemExit(3)"], tmp_path, None, None)
    assert procs.wait(proc, 30.0) == (3, False)

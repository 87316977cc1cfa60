"""Run classification and process control, with real processes (no engine needed)."""

import sys
from pathlib import Path

from granbench.runner import RunStatus, classify, execute, read_marker


def run_py(tmp_path: Path, code: str, timeout: float = 20.0):
    out = execute([sys.executable, "-c", code], tmp_path, timeout)
    return out, classify(out, out.stdout() + out.stderr(), ("Traceback",))


def test_ok_needs_the_marker(tmp_path):
    out, (status, _) = run_py(tmp_path, "print('GRANBENCH_STATUS ok')")
    assert status is RunStatus.OK and out.returncode == 0
    _, (status, msg) = run_py(tmp_path, "print('done')")
    assert status is RunStatus.ENGINE_CRASH and "no status line" in msg


def test_unstable_wins_over_exit_status(tmp_path):
    _, (status, msg) = run_py(tmp_path, "import sys; print('GRANBENCH_STATUS unstable lost 3 "
                                        "atoms'); sys.exit(3)")
    assert status is RunStatus.UNSTABLE and msg == "lost 3 atoms"


def test_deck_error_pattern_and_crash(tmp_path):
    _, (status, msg) = run_py(tmp_path, "raise ValueError('bad')")
    assert status is RunStatus.DECK_ERROR
    _, (status, msg) = run_py(tmp_path, "import os; os.abort()")
    assert status is RunStatus.ENGINE_CRASH and "exit status" in msg


def test_timeout_kills_the_process_group(tmp_path):
    code = "import subprocess, time; subprocess.Popen(['sleep', '30']); time.sleep(30)"
    out, (status, msg) = run_py(tmp_path, code, timeout=0.5)
    assert status is RunStatus.TIMEOUT and out.returncode is None
    assert out.wall_s < 10


def test_marker_parsing():
    assert read_marker("x\nGRANBENCH_STATUS ok\n") == ("ok", "")
    assert read_marker("GRANBENCH_STATUS unstable ke 1e9 > 2") == ("unstable", "ke 1e9 > 2")
    assert read_marker("nothing") is None

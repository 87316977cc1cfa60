"""Reliability: engines die with granbench, Ctrl-C / SIGTERM stop a study cleanly, file-system
faults and damaged records are one line or repaired, study files are strictly checked, the
version probe ignores MPI banners. Engines here are small python processes (what the
reference engine is) unless marked."""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from granbench import procs
from granbench.bench import fuzz
from granbench.bench import harness as h
from granbench.cli import main
from granbench.engines.liggghts import Liggghts, parse_version
from granbench.errors import Fault, InputError, Interrupted
from granbench.runner import execute
from granbench.study import execute as study_exec
from granbench.study import spec, store
from granbench.study import tasks as study_tasks
from granbench.study.pools import LocalPool
from granbench.study.store import Store

ROOT = Path(__file__).resolve().parents[1]
SLEEPER = "import os, sys, time; open(sys.argv[1], 'w').write(str(os.getpid())); time.sleep(60)"
LINE = re.compile(r"interrupted: (\d+) done, (\d+) pending; run again to resume")


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as fh:  # a zombie is dead
        return fh.read().split(")")[-1].split()[0] != "Z"


def read_pid(path: Path, timeout: float = 20.0) -> int:
    assert h.wait_for(lambda: path.exists() and path.read_text().strip(), timeout)
    return int(path.read_text())


@pytest.fixture(autouse=True)
def _clean_stop():
    yield
    procs.reset()


# --- 1. orphans ---------------------------------------------------------------------------
def test_engine_dies_when_its_parent_is_killed(tmp_path):
    """The engine runs in its own session; kill -9 of the parent (in whose worker thread it
    was started, as in the pool) must still take it down."""
    pidfile = tmp_path / "engine.pid"
    parent = ("import sys, threading; from pathlib import Path; from granbench.runner import "
              "execute; t = threading.Thread(target=execute, args=([sys.executable, '-c', "
              f"{SLEEPER!r}, {str(pidfile)!r}], Path({str(tmp_path)!r}), 600)); t.start(); "
              "t.join()")
    p = subprocess.Popen([sys.executable, "-c", parent], cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    engine = read_pid(pidfile)
    assert alive(engine)
    p.kill()
    p.wait()
    assert h.wait_for(lambda: not alive(engine), 5.0), "the engine outlived its parent"


def test_process_group_is_killed_when_the_leader_exits(tmp_path):
    """A leader that exits 0 and leaves a child behind (as mpirun's helpers can)."""
    pidfile = tmp_path / "child.pid"
    code = ("import subprocess, sys; subprocess.Popen([sys.executable, '-c', "
            f"{SLEEPER!r}, {str(pidfile)!r}]); import time; time.sleep(1.0)")
    out = execute([sys.executable, "-c", code], tmp_path, 30)
    assert out.returncode == 0
    child = read_pid(pidfile, 1.0)
    assert h.wait_for(lambda: not alive(child), 2.0)


def test_stop_kills_a_running_engine_and_raises(tmp_path):
    pidfile = tmp_path / "e.pid"
    caught: list[BaseException] = []

    def work():
        try:
            execute([sys.executable, "-c", SLEEPER, str(pidfile)], tmp_path, 600)
        except BaseException as exc:  # noqa: BLE001 - Stopped is what is expected here
            caught.append(exc)

    t = threading.Thread(target=work)
    t.start()
    engine = read_pid(pidfile)
    t0 = time.perf_counter()
    procs.request_stop()
    t.join(5)
    assert not t.is_alive() and time.perf_counter() - t0 < 2.0
    assert len(caught) == 1 and isinstance(caught[0], procs.Stopped)
    assert not alive(engine) and procs.live_pids() == []
    with pytest.raises(procs.Stopped):  # nothing starts once stopping
        execute([sys.executable, "-c", "pass"], tmp_path, 10)


def test_run_directory_is_never_shared_with_a_live_process(tmp_path):
    base = tmp_path / "work" / "abc"
    pidfile = tmp_path / "e.pid"
    with procs.claim_dir(base) as d:
        assert d == base
        (d / "old-output").write_text("x")
        # an engine that outlives this attempt holds the directory's lock
        proc = procs.spawn([sys.executable, "-c", SLEEPER, str(pidfile)], d,
                           subprocess.DEVNULL, subprocess.DEVNULL)
    read_pid(pidfile)
    with procs.claim_dir(base) as d2:
        assert d2 == tmp_path / "work" / "abc.2"
    procs.end(proc)
    with procs.claim_dir(base) as d3:  # free again, and emptied of the dead attempt
        assert d3 == base and not (d3 / "old-output").exists()


# --- 2. Ctrl-C and SIGTERM ------------------------------------------------------------------
STUDY = """[study]
name = "tiny"
scene = "slider"
engine = "reference"
repeats = 2
theta_a = 28.0
""" + h.TINY_SLIDER_FIXED + """[grid]
delta_theta_deg = [3.0]
p_star = [0.2, 5.0]
"""


def fake_run_task(calls: list[str], slow: float | None = 5.0):
    """A run_task whose p_star = 0.2 runs finish at once and whose others run an engine-like
    process for `slow` seconds (None: finish at once too)."""

    def run_task(task, workroot, timeout_s, nprocs=1):
        calls.append(task.id)
        seconds = 0 if slow is None or task.point.get("p_star") == 0.2 else slow
        execute([sys.executable, "-c", f"import time; time.sleep({seconds})"],
                Path(workroot) / task.id, timeout_s)
        return {"id": task.id, "kind": task.kind, "engine": task.engine, "point": task.point,
                "params": {"seed": task.seed}, "status": "ok", "message": "ok",
                "engine_version": task.version, "summary": {}, "log_tail": "", "wall_s": 0.0}

    return run_task


def write(tmp_path: Path, text: str = STUDY, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_the_queue_and_keeps_finished_runs(tmp_path, monkeypatch, sig):
    calls: list[str] = []
    monkeypatch.setattr(study_tasks, "run_task", fake_run_task(calls, slow=60))
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    study = spec.load(write(tmp_path), out=str(tmp_path / "out"))

    def signal_later():
        h.wait_for(lambda: len(h.snapshot(tmp_path / "out" / "records")) >= 1, 30)
        h.wait_for(lambda: bool(procs.live_pids()), 10)
        os.kill(os.getpid(), sig)

    threading.Thread(target=signal_later, daemon=True).start()
    t0 = time.perf_counter()
    with pytest.raises(Interrupted) as info:
        study_exec.run_study(study, workers=1, quiet=True, log=lambda _m: None)
    assert time.perf_counter() - t0 < 30  # not the 60 s of the slow runs
    assert info.value.exit_code == 128 + sig
    assert str(info.value) == "interrupted: 1 done, 3 pending; run again to resume"
    assert len(Store(tmp_path / "out").records()) == 1
    assert len(calls) == 2  # one worker: the quick run and the one the signal ended
    assert procs.live_pids() == [] and not procs.stopping()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_real_study_interrupted(tmp_path, sig):
    """granbench run on the reference engine, signalled while an engine runs: exit 128+sig,
    exactly one line on stderr, no engine left behind."""
    study = write(tmp_path)
    out = tmp_path / "out"
    p = h.start(["run", str(study), "--out", str(out), "--workers", "2"],
                h.env(tmp_path / "cache"))
    assert h.wait_for(lambda: bool(h.engines_under(out)), 60)
    time.sleep(0.5)
    if sig == signal.SIGINT:
        os.killpg(p.pid, sig)  # a terminal's Ctrl-C goes to the whole job
    else:
        os.kill(p.pid, sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 128 + sig, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and LINE.fullmatch(lines[0]), err
    assert h.wait_for(lambda: not h.engines_under(out), 2.0)


def test_kill9_leaves_no_engine(tmp_path):
    out = tmp_path / "out"
    p = h.start(["run", str(write(tmp_path)), "--out", str(out), "--workers", "2"],
                h.env(tmp_path / "cache"))
    assert h.wait_for(lambda: bool(h.engines_under(out)), 60)
    os.kill(p.pid, signal.SIGKILL)
    p.communicate()
    assert h.wait_for(lambda: not h.engines_under(out), 3.0)


def test_local_pool_starts_nothing_after_a_stop(tmp_path):
    started: list[float] = []
    done: list[float] = []

    def fn(seconds):
        started.append(seconds)
        execute([sys.executable, "-c", f"import time; time.sleep({seconds})"], tmp_path, 60)
        return {"s": seconds}

    threading.Timer(2.0, procs.request_stop).start()
    t0 = time.perf_counter()
    LocalPool(2).run(fn, [0.1, 0.2, 30, 30, 30, 30], lambda t, r: done.append(t), print)
    assert time.perf_counter() - t0 < 10
    assert sorted(done) == [0.1, 0.2] and sorted(started) == [0.1, 0.2, 30, 30]


# --- 3. file-system faults ----------------------------------------------------------------
def run_cli(args, capsys) -> tuple[int, str]:
    code = main(args)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("where", ["file", "under-file"])
def test_out_that_cannot_be_a_directory(tmp_path, capsys, where):
    f = tmp_path / "f"
    f.write_text("x")
    out = f if where == "file" else f / "sub"
    code, err = run_cli(["run", str(write(tmp_path)), "--out", str(out)], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and str(out) in err


def test_disk_full_stops_the_study_with_one_line(tmp_path, monkeypatch, capsys):
    calls: list[str] = []
    monkeypatch.setattr(study_tasks, "run_task", fake_run_task(calls, slow=None))
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    real = store.atomic_write
    written: list[Path] = []

    def full_after_two(path, data):
        if path.parent.name == "records":
            if len(written) >= 2:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
            written.append(path)
        return real(path, data)

    monkeypatch.setattr(store, "atomic_write", full_after_two)
    code, err = run_cli(["run", str(write(tmp_path)), "--out", str(tmp_path / "out"),
                         "--workers", "1"], capsys)
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and "No space left on device" in err
    assert str(tmp_path / "out" / "records") in err
    assert len(Store(tmp_path / "out").records()) == 2 and not procs.live_pids()


def test_atomic_write_fsyncs_before_the_rename_and_cleans_up(tmp_path, monkeypatch):
    order: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (order.append("fsync"), real_fsync(fd)))
    monkeypatch.setattr(os, "replace", lambda a, b: (order.append("replace"),
                                                     real_replace(a, b)))
    store.atomic_write(tmp_path / "r.json", b"{}")
    assert order[:2] == ["fsync", "replace"] and (tmp_path / "r.json").read_bytes() == b"{}"

    def no_space(a, b):
        raise OSError(errno.ENOSPC, "No space left on device", str(b))

    monkeypatch.setattr(os, "replace", no_space)
    with pytest.raises(OSError):
        store.atomic_write(tmp_path / "s.json", b"{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]  # no temporary left


def test_damaged_records_are_passed_over_then_quarantined_and_redone(tmp_path, monkeypatch,
                                                                      capsys):
    calls: list[str] = []
    monkeypatch.setattr(study_tasks, "run_task", fake_run_task(calls, slow=None))
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    path, out = write(tmp_path), tmp_path / "out"
    assert run_cli(["run", str(path), "--out", str(out)], capsys)[0] == 0
    recs = sorted((out / "records").glob("*.json"))
    recs[0].write_bytes(b"")
    recs[1].write_bytes(recs[1].read_bytes()[:30])
    recs[2].write_text("[]")
    code, err = run_cli(["status", str(out)], capsys)
    assert code == 0 and "3 damaged record(s)" in err
    code, err = run_cli(["export", str(out), "--csv", str(tmp_path / "x.csv")], capsys)
    assert code == 0 and "damaged" in err
    calls.clear()
    assert run_cli(["run", str(path), "--out", str(out)], capsys)[0] == 0
    assert sorted(calls) == sorted(r.stem for r in recs[:3])  # exactly those redone
    assert len(list((out / "records" / "quarantine").iterdir())) == 3
    assert len(Store(out).records()) == 4 and not Store(out).damaged


def test_damaged_study_json_is_one_line(tmp_path, capsys):
    (tmp_path / "study.json").write_bytes(b"\x00\x01")
    code, err = run_cli(["status", str(tmp_path)], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "study.json" in err


def test_status_on_a_store_it_cannot_repair(tmp_path, monkeypatch, capsys):
    s = Store(tmp_path)
    s.write_text("study.json", json.dumps({"grid": {"p": [1, 2]}, "repeats": 1,
                                           "theta_a": 28.0, "engine": "reference"}))
    s.put({"id": "a", "kind": "slider", "engine": "reference", "status": "ok"})
    (tmp_path / "index.tsv").unlink()  # stale: status would rewrite it

    def read_only(self):
        raise OSError(errno.EROFS, "Read-only file system", str(tmp_path / ".lock"))

    monkeypatch.setattr(Store, "lock", read_only)
    code = main(["status", str(tmp_path)])
    assert code == 0 and capsys.readouterr().out.startswith("done 1  failed 0  pending 1")


# --- 4. study files ---------------------------------------------------------------------------
KEY_OF = {"non-utf8": "not UTF-8", "array-of-study": "s.toml: study:",
          "study-is-number": "s.toml: study:", "quoted-number": "fixed.young_pa",
          "quoted-bool": "fixed.glued", "name-number": "study.name",
          "name-dollar": "study.name", "out-number": "study.out", "out-table": "study.out",
          "fixed-and-grid": "grid.p_star", "duplicate-grid-value": "grid.p_star",
          "duplicate-int-float": "grid.p_star", "grid-1e5": "s.toml: grid:",
          "grid-1e7": "s.toml: grid:", "grid-nested": "grid.p_star",
          "tilt-string": "tilt.rate_deg_s", "tilt-array": "s.toml: tilt:",
          "engine-list": "study.engine", "scene-number": "study.scene",
          "theta-string": "study.theta_a", "young-inf": "young_pa"}


@pytest.mark.parametrize("case", fuzz.LISTED, ids=lambda c: c[0])
def test_listed_bad_study_files_are_one_line_naming_the_key(tmp_path, case):
    name, _, _ = case
    data = dict(fuzz.generate(len(fuzz.LISTED), 0, tmp_path / "out"))[name]
    path = tmp_path / "s.toml"
    path.write_bytes(data)
    with pytest.raises(InputError) as info:
        spec.load(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("s.toml")
    assert KEY_OF.get(name, "s.toml") in msg


def test_fuzzed_study_files_give_no_traceback(tmp_path):
    res = fuzz.run(120, 7, tmp_path)
    assert res["tracebacks"] == 0 and res["multi_line_errors"] == 0, res["examples"]
    assert res["listed_not_refused"] == [] and res["accepted"] > 0  # the valid ones pass


@pytest.mark.parametrize("value", ["nan", "inf", "0", "-5", "x"])
def test_timeout_must_be_finite_and_positive(tmp_path, capsys, value):
    with pytest.raises(SystemExit) as info:
        main(["run", str(write(tmp_path)), "--timeout", value])
    err = capsys.readouterr().err
    assert info.value.code == 2 and len(err.strip().splitlines()) == 1 and "--timeout" in err


# --- 5. run identity ---------------------------------------------------------------------
BANNER = "--------------------------------------------------------------------------\n" \
         "[host:12345] mca_base_component_repository_open: unable to open mca_btl_openib\n"
VERSION = "LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, compiled 2022-01-26 by buildd)\n"


def test_version_is_read_past_an_mpi_banner():
    assert parse_version(BANNER + VERSION + "Command line options:\n") == \
        "LIGGGHTS-PUBLIC 3.8.0"
    assert parse_version(BANNER) is None


@pytest.mark.parametrize("printed, expected", [(BANNER + VERSION, "LIGGGHTS-PUBLIC 3.8.0"),
                                               (BANNER, None)])
def test_unreadable_version_is_engine_not_found(tmp_path, monkeypatch, printed, expected):
    fake = tmp_path / "liggghts"
    fake.write_text(f"#!/bin/sh\n/bin/cat <<'EOF'\n{printed}EOF\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path))
    engine = Liggghts()
    found = engine.find()
    assert (found.version if found else None) == expected
    if expected is None:
        assert "does not report a version" in engine.missing_message()


# --- 7. Dask dashboards ----------------------------------------------------------------------
def test_dask_doc_binds_no_dashboard_to_all_interfaces():
    text = (ROOT / "docs" / "dask.md").read_text()
    commands, current = [], None
    for line in text.splitlines():
        if current is None and re.search(r"\bdask (scheduler|worker) ", line) \
                and not line.lstrip().startswith(("#", "`")):
            current = ""
        if current is not None:
            current += line.rstrip("\\") + " "
            if not line.endswith("\\"):
                commands.append(current)
                current = None
    assert len(commands) == 2  # the scheduler and the worker of "A cluster by hand"
    for cmd in commands:
        assert "--no-dashboard" in cmd or "--dashboard-address 127.0.0.1:" in cmd, cmd
    assert '"dashboard_address": "127.0.0.1:' in text and '"--no-dashboard"' in text


# --- LIGGGHTS --------------------------------------------------------------------------------
@pytest.mark.liggghts
@pytest.mark.skipif(Liggghts().locate() is None, reason="liggghts not installed")
def test_liggghts_dies_with_a_killed_granbench(tmp_path):
    study = write(tmp_path, STUDY.replace('engine = "reference"', 'engine = "liggghts"'))
    out = tmp_path / "out"
    p = h.start(["run", str(study), "--out", str(out), "--workers", "1"],
                h.env(tmp_path / "cache"))
    assert h.wait_for(lambda: bool(h.engines_under(out, "liggghts")), 120)
    os.kill(p.pid, signal.SIGKILL)
    p.communicate()
    assert h.wait_for(lambda: not h.engines_under(out), 3.0)


def test_fault_message_names_path_and_cause():
    exc = OSError(errno.EROFS, "Read-only file system", "/x/records/a.json")
    assert str(Fault.of(exc)) == "/x/records/a.json: Read-only file system"

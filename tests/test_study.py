"""Study files, the store, resume after kill -9, the lock, analysis and the report."""

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pandas as pd
import pytest

from granbench.bench.harness import TINY_SLIDER_FIXED
from granbench.engines import ENGINES
from granbench.errors import InputError
from granbench.study import spec, tasks
from granbench.study.analysis import wilson
from granbench.study.store import Store

ROOT = Path(__file__).resolve().parents[1]

TINY = """
[study]
name = "tiny"
scene = "slider"
engine = "liggghts"
repeats = 2
theta_a = 28.0
""" + TINY_SLIDER_FIXED + """[grid]
delta_theta_deg = [3.0]
p_star = [0.2, 5.0]
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("change, words", [
    (("repeats = 2", "repeats = 2\ncolour = 1"), "s.toml: study.colour: unknown key"),
    (("p_star = [0.2, 5.0]", "p_star = 0.5"), "s.toml: grid.p_star: expected a non-empty list"),
    (("p_star = [0.2, 5.0]", "p_star = [0.2, -5.0]"), "s.toml: p_star: -5.0 is out of range"),
    (("young_pa = 5.0e6", "young_pa = \"soft\""), "s.toml: fixed.young_pa: expected a number"),
    (("engine = \"liggghts\"", "engine = \"abaqus\""), "s.toml: study.engine: 'abaqus' is not"),
    (("scene = \"slider\"", "scene = \"lunch\""), "s.toml: study.scene: 'lunch' is not"),
    (("delta_theta_deg = [3.0]\np_star = [0.2, 5.0]", ""), "s.toml: grid: empty grid"),
    (("young_pa = 5.0e6", "yung_pa = 5.0e6"), "s.toml: fixed.yung_pa: not a slider parameter"),
    (("p_star = [0.2, 5.0]", 'p_star = [0.2, 5.0]\nbed_engine = ["own", "liggghts"]'),
     "s.toml: grid.bed_engine: set it in [fixed]: one engine pours every packing"),
    (("young_pa = 5.0e6", 'young_pa = 5.0e6\nbed_engine = "abaqus"'),
     "s.toml: bed_engine: 'abaqus' is not allowed; one of own, liggghts"),
    (("delta_theta_deg = [3.0]", "delta_theta_deg = [30.0]"), "s.toml: delta_theta_deg: theta"),
    (("repeats = 2", "repeats = 2\nnprocs = 0"), "s.toml: study.nprocs: 0; allowed: an integer "
     "in [1, 1024]"),
    (("repeats = 2", "repeats = 2\nnprocs = \"2\""), "s.toml: study.nprocs: '2'; allowed"),
    (("engine = \"liggghts\"\nrepeats = 2", "engine = \"reference\"\nrepeats = 2\nnprocs = 2"),
     "s.toml: study.nprocs: 2 for reference, which runs on one core; allowed: 1"),
])
def test_bad_study_files(tmp_path, change, words):
    path = write(tmp_path, TINY.replace(*change))
    with pytest.raises(InputError) as info:
        spec.load(path)
    assert str(info.value).startswith(words) and "\n" not in str(info.value)


def test_bad_study_file_through_the_cli_runs_nothing(tmp_path):
    path = write(tmp_path, TINY.replace("repeats = 2", "repeats = 0"))
    p = subprocess.run([sys.executable, "-m", "granbench", "run", str(path), "--out",
                        str(tmp_path / "out")], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert p.returncode == 2
    assert p.stderr.strip() == ("granbench: error: s.toml: study.repeats: expected an "
                                "integer in [1, 10000], got 0")
    assert not (tmp_path / "out").exists()


def test_wilson_interval():
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)


def run_cli(args, tmp_path, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "GRANBENCH_CACHE": str(tmp_path / "cache")}
    return subprocess.Popen([sys.executable, "-m", "granbench", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.mark.liggghts
def test_resume_after_kill_and_lock(tmp_path):
    study = write(tmp_path, TINY)
    out = tmp_path / "out"
    # kill -9 the study at several moments (while the bed is prepared, then just after the
    # first run finished); each time the store must stay whole
    for moment in ("early", "after-first"):
        proc = run_cli(["run", str(study), "--out", str(out), "--workers", "1"], tmp_path,
                       start_new_session=True)
        t0 = time.time()
        while time.time() - t0 < 120:
            time.sleep(0.2)
            n = len(list((out / "records").glob("*.json"))) if (out / "records").exists() else 0
            if (moment == "early" and time.time() - t0 > 2.0) or n >= 1:
                break
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        for rec in (out / "records").glob("*"):
            assert rec.suffix == ".json" or ".tmp" in rec.name
            if rec.suffix == ".json":
                json.loads(rec.read_text())  # every record is whole
    before = {p.name: p.stat().st_mtime_ns for p in (out / "records").glob("*.json")}
    assert before, "the kills came too late: nothing had finished"
    # a second run while one holds the lock is refused. The killed study's last engine start
    # may hold the lock a moment longer: a child between fork and exec has every descriptor
    # until its death signal lands (seen once under CI load); a lock kept for good still fails
    deadline = time.time() + 10.0
    while True:
        try:
            with Store(out).lock():
                p = run_cli(["run", str(study), "--out", str(out)], tmp_path)
                _, err = p.communicate(timeout=60)
                assert p.returncode == 2 and "locked" in err
            break
        except InputError:
            if time.time() > deadline:
                raise
            time.sleep(0.2)
    # resumed on 2 MPI ranks per run, one worker (2 cores / 2): the runs left are run so
    p = run_cli(["run", str(study), "--out", str(out), "--nprocs", "2"], tmp_path)
    stdout, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    records = Store(out).records()
    assert len(records) == 4 and len({r["id"] for r in records}) == 4  # 2 points x 2 packings
    # nothing finished was lost or redone
    assert all((out / "records" / n).stat().st_mtime_ns == t for n, t in before.items())
    assert {r["nprocs"] for r in records if f"{r['id']}.json" not in before} == {2}
    # each run carries its engine's CPU time (both MPI ranks: mpirun waits for them)
    assert all(0 < r["cpu_s"] < 3 * r["wall_s"] for r in records)
    with h5py.File(out / "study.h5") as h5:
        assert len(h5["records"]) == 4 and len(h5["slider"]["status"]) == 4
    status = run_cli(["status", str(out)], tmp_path)
    assert status.communicate(timeout=60)[0].strip() == "done 4  failed 0  pending 0"
    report = run_cli(["report", str(out)], tmp_path)
    assert report.communicate(timeout=120)[0].strip().endswith("index.html")
    export = run_cli(["export", str(out), "--csv", str(tmp_path / "runs.csv")], tmp_path)
    assert export.communicate(timeout=60)[0].strip().startswith("4 runs")
    runs = pd.read_csv(tmp_path / "runs.csv")
    assert set(runs.outcome) <= {"slid", "stopped", "undecided", "bed_failed"}
    assert set(runs.p_star) == {0.2, 5.0}
    phi = pd.read_csv(out / "report" / "phi.csv")  # undecided and failed beds counted apart
    assert (phi.n + phi.undecided + phi.bed_failed + phi.failed).sum() == 2 * len(phi)
    page = (out / "report" / "index.html").read_text()
    assert "data:image/png;base64," in page and "Sliding probability" in page
    assert (out / "report" / "diagram.png").stat().st_size > 10_000


@pytest.mark.parametrize("path", sorted((ROOT / "studies").glob("*.toml")), ids=lambda p: p.name)
def test_shipped_studies_are_valid(path):
    study = spec.load(path, engine="reference")
    assert study.points() and study.repeats >= 1


MULTI = TINY.replace('engine = "liggghts"', 'engines = ["liggghts", "yade"]')


@pytest.mark.parametrize("change, words", [
    (('engines = ["liggghts", "yade"]', 'engines = ["liggghts", "yade"]\nengine = "yade"'),
     "s.toml: study.engines: give either engine"),
    (('engines = ["liggghts", "yade"]', "engines = []"),
     "s.toml: study.engines: expected a non-empty list of engine names"),
    (('engines = ["liggghts", "yade"]', 'engines = "yade"'),
     "s.toml: study.engines: expected a non-empty list of engine names"),
    (('engines = ["liggghts", "yade"]', 'engines = ["liggghts", "abaqus"]'),
     "s.toml: study.engines: 'abaqus' is not allowed; one of " + ", ".join(ENGINES)),
    (('engines = ["liggghts", "yade"]', 'engines = ["yade", "liggghts", "yade"]'),
     "s.toml: study.engines: 'yade' is listed twice"),
])
def test_bad_engine_lists(tmp_path, change, words):
    path = write(tmp_path, MULTI.replace(*change))
    with pytest.raises(InputError) as info:
        spec.load(path)
    assert str(info.value).startswith(words) and "\n" not in str(info.value)


def test_engine_list_and_engine_option(tmp_path):
    path = write(tmp_path, MULTI)
    study = spec.load(path)
    assert study.engines == ("liggghts", "yade") and study.run_engines == ("liggghts", "yade")
    only = spec.load(path, engine="yade")
    assert only.run_engines == ("yade",)
    assert only.as_json()["engines"] == ["liggghts", "yade"]  # study.json keeps them all
    with pytest.raises(InputError) as info:
        spec.load(path, engine="reference")
    assert str(info.value) == ("s.toml: --engine: 'reference' is not one of the study's "
                               "engines: liggghts, yade")
    single = spec.load(write(tmp_path, TINY), engine="reference")  # a single engine: replaced
    assert single.engines == ("reference",) and single.as_json()["engine"] == "reference"
    # the avalanche angle is measured per engine and packing, each on its own run
    tilt = spec.load(write(tmp_path, MULTI.replace("theta_a = 28.0", 'theta_a = "tilt"')))
    ids = {tasks.tilt_task(tilt, e, s, "v1").id for e in tilt.engines for s in range(2)}
    assert len(ids) == 4


def test_bed_parameter_swept_with_tilt_is_refused(tmp_path):
    """Each packing gets one tilt run, on the first point's bed: a swept bed parameter would
    give every other value that bed's theta_a (a silently wrong Delta-theta)."""
    text = TINY.replace("theta_a = 28.0", 'theta_a = "tilt"').replace(
        "young_pa = 5.0e6\n", "").replace("p_star = [0.2, 5.0]",
                                          "p_star = [0.2, 5.0]\nyoung_pa = [5.0e6, 5.0e7]")
    with pytest.raises(InputError) as info:
        spec.load(write(tmp_path, text))
    assert str(info.value).startswith("s.toml: grid.young_pa: a bed parameter cannot be swept")
    # with a given theta_a the same sweep is a plain grid (no tilt to share)
    fixed = spec.load(write(tmp_path, text.replace('theta_a = "tilt"', "theta_a = 28.0")))
    assert len(fixed.points()) == 4
    # a plate parameter is not the bed's: swept with tilts as before
    plate = spec.load(write(tmp_path, TINY.replace("theta_a = 28.0", 'theta_a = "tilt"')
                            .replace("p_star = [0.2, 5.0]",
                                     "p_star = [0.2, 5.0]\nslider_friction = [0.3, 0.4]")))
    assert len(plate.points()) == 4


def test_bad_engine_list_through_the_cli_runs_nothing(tmp_path):
    path = write(tmp_path, MULTI.replace('"yade"]', '"yade", "yade"]'))
    p = subprocess.run([sys.executable, "-m", "granbench", "run", str(path), "--out",
                        str(tmp_path / "out")], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert p.returncode == 2
    assert p.stderr == "granbench: error: s.toml: study.engines: 'yade' is listed twice\n"
    assert not (tmp_path / "out").exists()
    p = run_cli(["run", str(write(tmp_path, MULTI.replace("theta_a = 28.0",
                                                          'theta_a = "tilt"'))),
                 "--dry-run"], tmp_path)
    first = p.communicate(timeout=60)[0].splitlines()[0]
    assert first.startswith("tiny: slider on liggghts, yade, 2 grid points x 2 packings x "
                            "2 engines = 8 runs + 4 tilt runs")


@pytest.mark.liggghts
@pytest.mark.yade
def test_multi_engine_study_and_engine_restriction(tmp_path):
    # a small bed so that YADE takes seconds; one packing, one grid point per engine
    study = write(tmp_path, MULTI.replace("repeats = 2", "repeats = 1")
                  .replace("length_d = 12.0", "length_d = 8.0")
                  .replace("l_star = 6.0", "l_star = 3.0")
                  .replace("width_d = 8.0", "width_d = 6.0")
                  .replace("depth_d = 3.0", "depth_d = 2.0")
                  .replace("max_time_s = 0.3", "max_time_s = 0.15\nrelax_s = 0.02")
                  .replace("p_star = [0.2, 5.0]", "p_star = [5.0]"))
    out = tmp_path / "out"
    p = run_cli(["run", str(study), "--out", str(out), "--engine", "liggghts"], tmp_path)
    assert p.communicate(timeout=300)[0].splitlines()[-1] == f"1 ok, 0 failed -> {out}"
    status = run_cli(["status", str(out)], tmp_path).communicate(timeout=60)[0]
    assert status.splitlines() == ["done 1  failed 0  pending 1",
                                   "  liggghts  done 1  failed 0  pending 0",
                                   "  yade      done 0  failed 0  pending 1"]
    first = {r.name: r.stat().st_mtime_ns for r in (out / "records").glob("*.json")}
    p = run_cli(["run", str(study), "--out", str(out)], tmp_path)
    stdout, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    records = Store(out).records()
    assert sorted(r["engine"] for r in records) == ["liggghts", "yade"]
    assert all(r["status"] == "ok" and r["point"] == {"delta_theta_deg": 3.0, "p_star": 5.0}
               for r in records)
    # the liggghts run was not redone; the two engines agree on the physics of the setup
    assert all((out / "records" / n).stat().st_mtime_ns == t for n, t in first.items())
    assert {r["summary"]["theta_deg"] for r in records} == {25.0}
    assert json.loads((out / "study.json").read_text())["engines"] == ["liggghts", "yade"]
    status = run_cli(["status", str(out)], tmp_path).communicate(timeout=60)[0]
    assert status.splitlines()[0] == "done 2  failed 0  pending 0"
    export = run_cli(["export", str(out), "--csv", str(tmp_path / "runs.csv")], tmp_path)
    assert export.communicate(timeout=60)[0].startswith("2 runs")
    assert sorted(pd.read_csv(tmp_path / "runs.csv").engine) == ["liggghts", "yade"]
    with h5py.File(out / "study.h5") as h5:
        assert sorted(v.decode() for v in h5["slider"]["engine"][:]) == ["liggghts", "yade"]


def _synthetic_study(root: Path, n: int) -> dict[str, dict]:
    """A 3-engine study directory with n records put through the store."""
    rng = random.Random(7)
    root.mkdir()
    (root / "study.json").write_text(json.dumps({
        "name": "synthetic", "scene": "slider", "engines": ["liggghts", "yade", "reference"],
        "repeats": 100, "theta_a": "tilt", "grid": {"p_star": list(range(12))}}))
    store = Store(root)
    truth = {}
    for i in range(n):
        r = {"id": f"{i:016x}", "kind": rng.choice(["slider"] * 12 + ["tilt"]),
             "engine": rng.choice(["liggghts", "yade", "reference"]),
             "status": rng.choice(["ok"] * 8 + ["unstable", "timeout"]), "params": {"seed": 0},
             "point": {}, "summary": {}, "engine_version": "v", "wall_s": 1.0}
        store.put(r)
        truth[r["id"]] = r
    return truth


def _crash_put(root: Path, record: dict) -> None:
    """What a kill -9 between the record's rename and its index line leaves."""
    tmp = root / "records" / f"{record['id']}.tmp1"
    tmp.write_text(json.dumps(record))
    os.replace(tmp, root / "records" / f"{record['id']}.json")


def _expected_status(truth: dict[str, dict]) -> list[str]:
    per_engine = 100 * (12 + 1)
    lines, total = [], {"ok": 0, "failed": 0}
    for e in ("liggghts", "yade", "reference"):
        ok = sum(r["engine"] == e and r["status"] == "ok" for r in truth.values())
        failed = sum(r["engine"] == e and r["status"] != "ok" for r in truth.values())
        total["ok"] += ok
        total["failed"] += failed
        lines.append(f"  {e:9s}  done {ok}  failed {failed}  pending {per_engine - ok - failed}")
    head = f"done {total['ok']}  failed {total['failed']}  " \
           f"pending {3 * per_engine - total['ok'] - total['failed']}"
    return [head, *lines]


def test_status_counts_thousands_of_records_after_crashes(tmp_path):
    root = tmp_path / "study"
    truth = _synthetic_study(root, 3000)
    # crashes: new records whose index line was never written, retried runs whose new
    # status never reached the index, index lines whose record is gone, a torn last line
    for i in range(3000, 3020):
        r = {**truth["0" * 16], "id": f"{i:016x}", "status": "ok"}
        _crash_put(root, r)
        truth[r["id"]] = r
    for rid in list(truth)[:20]:
        truth[rid] = {**truth[rid], "status": "ok" if truth[rid]["status"] != "ok" else "timeout"}
        _crash_put(root, truth[rid])
    for rid in list(truth)[20:30]:
        (root / "records" / f"{rid}.json").unlink()
        del truth[rid]
    with open(root / "index.tsv", "a") as fh:
        fh.write("ffffffffffffffff\tslider\tyade\tok\t12")
    store = Store(root)
    with store.lock():  # as while a run holds the directory: counted right, not repaired
        p = run_cli(["status", str(root)], tmp_path)
        stdout, err = p.communicate(timeout=60)
        assert p.returncode == 0, err
        assert stdout.splitlines() == _expected_status(truth)
        assert store.entries()[1]
    t0 = time.perf_counter()
    p = run_cli(["status", str(root)], tmp_path)
    stdout, err = p.communicate(timeout=60)
    t_cli = time.perf_counter() - t0
    t0 = time.perf_counter()
    store.counts()
    print(f"status of {len(truth)} records: {t_cli:.2f} s for the command (interpreter "
          f"start included), {time.perf_counter() - t0:.3f} s for the counting")
    assert p.returncode == 0, err
    assert stdout.splitlines() == _expected_status(truth)
    # status repaired the index (nobody held the directory): one line per record, and
    # counts that no longer need any record read
    assert not store.entries()[1] and not store.reconcile_index()
    assert sum(store.counts().values()) == len(truth)
    with open(root / "index.tsv") as fh:
        assert len(fh.readlines()) == len(truth)
    again = run_cli(["status", str(root)], tmp_path).communicate(timeout=60)[0]
    assert again.splitlines() == _expected_status(truth)

"""Study files, the store, resume after kill -9, the lock, analysis and the report."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pandas as pd
import pytest

from granbench.errors import InputError
from granbench.study import spec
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
[fixed]
length_d = 12.0
width_d = 8.0
depth_d = 3.0
diameter_m = 6.0e-3
young_pa = 5.0e6
sigma_star = 9.0
max_time_s = 0.3
[grid]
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
    (("young_pa = 5.0e6", "young_pa = \"soft\""), "s.toml: young_pa: expected a number"),
    (("engine = \"liggghts\"", "engine = \"abaqus\""), "s.toml: study.engine: 'abaqus' is not"),
    (("scene = \"slider\"", "scene = \"lunch\""), "s.toml: study.scene: 'lunch' is not"),
    (("delta_theta_deg = [3.0]\np_star = [0.2, 5.0]", ""), "s.toml: grid: empty grid"),
    (("young_pa = 5.0e6", "yung_pa = 5.0e6"), "s.toml: fixed.yung_pa: not a slider parameter"),
    (("delta_theta_deg = [3.0]", "delta_theta_deg = [30.0]"), "s.toml: delta_theta_deg: theta"),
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
    # a second run while one holds the lock is refused
    with Store(out).lock():
        p = run_cli(["run", str(study), "--out", str(out)], tmp_path)
        _, err = p.communicate(timeout=60)
        assert p.returncode == 2 and "locked" in err
    p = run_cli(["run", str(study), "--out", str(out)], tmp_path)
    stdout, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    records = Store(out).records()
    assert len(records) == 4 and len({r["id"] for r in records}) == 4  # 2 points x 2 packings
    # nothing finished was lost or redone
    assert all((out / "records" / n).stat().st_mtime_ns == t for n, t in before.items())
    with h5py.File(out / "study.h5") as h5:
        assert len(h5["records"]) == 4 and len(h5["slider"]["status"]) == 4
    status = run_cli(["status", str(out)], tmp_path)
    assert status.communicate(timeout=60)[0].strip() == "done 4  failed 0  pending 0"
    report = run_cli(["report", str(out)], tmp_path)
    assert report.communicate(timeout=120)[0].strip().endswith("index.html")
    export = run_cli(["export", str(out), "--csv", str(tmp_path / "runs.csv")], tmp_path)
    assert export.communicate(timeout=60)[0].strip().startswith("4 runs")
    runs = pd.read_csv(tmp_path / "runs.csv")
    assert set(runs.outcome) <= {"slid", "stopped"} and set(runs.p_star) == {0.2, 5.0}
    page = (out / "report" / "index.html").read_text()
    assert "data:image/png;base64," in page and "Sliding probability" in page
    assert (out / "report" / "diagram.png").stat().st_size > 10_000


@pytest.mark.parametrize("path", sorted((ROOT / "studies").glob("*.toml")), ids=lambda p: p.name)
def test_shipped_studies_are_valid(path):
    study = spec.load(path, engine="reference")
    assert study.points() and study.repeats >= 1

"""The heavy end on a longer bed against the drag study (granbench.study.longer_bed): the
per-P* difference, the paired heavy-side test, the steady count, and the checks that the two
studies are the same drag."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from granbench.errors import InputError
from granbench.study import longer_bed

ROOT = Path(__file__).resolve().parents[1]


def _runs(mu_of, packings: int, p_stars, undecided=(), seed: int = 0) -> pd.DataFrame:
    """Drag records: mu = mu_of(P*) + a per-packing offset + noise; `undecided` holds
    (P*, packing) pairs that never settled."""
    rng = np.random.default_rng(seed)
    bed = rng.normal(0.0, 0.02, packings)
    rows = []
    for p in p_stars:
        for k in range(packings):
            still = (p, k) in undecided
            rows.append({"engine": "liggghts", "status": "ok", "p_star": p, "seed": k,
                         "mu": mu_of(p) + bed[k] + rng.normal(0.0, 0.005),
                         "outcome": "undecided" if still else "steady", "wall_s": 300.0})
    return pd.DataFrame(rows)


def _rising(p: float) -> float:
    return 0.29 + 0.05 * np.log10(p) ** 2 if p >= 1 else 0.29


def test_difference_is_welch_and_a_rising_heavy_end_is_found():
    short = _runs(_rising, 6, [0.1, 1.0, 2.0, 20.0], undecided={(20.0, 0), (20.0, 1)}, seed=1)
    long = _runs(lambda p: _rising(p) + 0.03 * (p == 20.0), 6, [1.0, 2.0, 20.0], seed=2)
    f = longer_bed.bed_comparison(short, long, 6)
    assert [r["p_star"] for r in f["rows"]] == [1.0, 2.0, 20.0]
    r20 = f["rows"][-1]
    x = short[(short.p_star == 20) & (short.outcome == "steady")].mu
    y = long[long.p_star == 20].mu
    ci = stats.ttest_ind(y, x, equal_var=False).confidence_interval(0.95)
    assert r20["n_short"] == 4 and r20["undecided_short"] == 2 and r20["n_long"] == 6
    assert r20["lo"] == pytest.approx(ci.low) and r20["hi"] == pytest.approx(ci.high)
    assert r20["difference"] == pytest.approx(y.mean() - x.mean())
    assert f["heavy"]["p_star_lowest"] == 1.0 and f["heavy"]["higher"]
    assert f["all_steady"]


def test_a_flat_heavy_end_is_rarely_shown_higher():
    """No rise: over 40 seeds the one-sided test (on a minimum picked from the same data, so
    optimistic) says "higher" at most at a few times its nominal 5 %."""
    shown = 0
    for seed in range(40):
        flat = _runs(lambda p: 0.3, 6, [1.0, 2.0, 20.0], seed=seed)
        shown += longer_bed.bed_comparison(flat, flat, 6)["heavy"]["higher"]
    assert shown <= 6


def test_an_unsettled_or_missing_point_is_not_steady_and_nothing_untestable_gets_a_p():
    some = _runs(lambda p: 0.3, 6, [1.0, 2.0, 20.0], undecided={(2.0, 3)}, seed=3)
    f = longer_bed.bed_comparison(some, some, 6)
    assert not f["all_steady"]  # P* 2 has 5 steady packings of 6
    assert f["rows"][0]["difference"] == pytest.approx(0.0)
    done = _runs(lambda p: 0.3, 6, [1.0, 2.0], seed=4)
    g = longer_bed.bed_comparison(done, done, 6, grid=[1.0, 2.0, 20.0])
    assert g["missing_p_star"] == [20.0] and not g["all_steady"]
    one = _runs(_rising, 1, [1.0, 20.0], seed=5)  # one packing: no paired test
    h = longer_bed.bed_comparison(one, one, 1)["heavy"]
    assert not h["testable"] and not h["higher"] and np.isnan(h["p_heavy_higher"])
    assert "cannot be tested" in "\n".join(longer_bed.longer_lines(
        {**longer_bed.bed_comparison(one, one, 1), "study": "x", "length_d": 50.0,
         "short_length_d": 40.0, "transient_d": 12.5, "measure_d": 30.0}))


def _study(tmp: Path, name: str, **fixed) -> Path:
    """A copy of data/drag-long with some fixed values changed."""
    src = ROOT / "data" / "drag-long"
    dst = tmp / name
    shutil.copytree(src, dst)
    spec = json.loads((src / "study.json").read_text())
    spec["fixed"].update(fixed)
    spec["name"] = name
    (dst / "study.json").write_text(json.dumps(spec))
    return dst


def test_from_studies_refuses_another_drag(tmp_path):
    short = _study(tmp_path, "short", length_d=40.0, transient_d=2.5)
    longer = ROOT / "data" / "drag-long"
    f = longer_bed.from_studies(short, longer)
    assert f["length_d"] == 50.0 and f["short_length_d"] == 40.0 and f["rows"]
    faster = _study(tmp_path, "faster", speed_sqrt_gd=0.2)
    with pytest.raises(InputError, match="speed_sqrt_gd differ"):
        longer_bed.from_studies(short, faster)
    with pytest.raises(InputError, match="not longer"):
        longer_bed.from_studies(longer, short)
    other = _study(tmp_path, "other-engine")
    spec = json.loads((other / "study.json").read_text())
    (other / "study.json").write_text(json.dumps({**spec, "engine": "yade", "engines": ["yade"]}))
    with pytest.raises(InputError, match="same engines"):
        longer_bed.from_studies(short, other)
    # a key one file leaves out takes the scene's default: the same as writing it
    bare = _study(tmp_path, "bare", length_d=40.0, transient_d=2.5)
    spec = json.loads((bare / "study.json").read_text())
    del spec["fixed"]["n_windows"]
    (bare / "study.json").write_text(json.dumps(spec))
    assert longer_bed.from_studies(bare, longer)["rows"]


def test_report_draws_the_longer_bed_as_its_own_series(tmp_path):
    from granbench.study.report import write_report

    short = _study(tmp_path, "short", length_d=40.0, transient_d=2.5)
    write_report(short)
    alone = (short / "report" / "mu.png").read_bytes()
    write_report(short)
    assert (short / "report" / "mu.png").read_bytes() == alone  # the figure is reproducible
    write_report(short, longer=ROOT / "data" / "drag-long")
    assert (short / "report" / "mu.png").read_bytes() != alone  # and the series is drawn
    curve = pd.read_csv(short / "report" / "mu.csv")
    assert set(curve.engine) == {"liggghts"}  # mu.csv keeps the study's own curve


@pytest.mark.parametrize("cmd", [["findings", "data/point-load", "--longer", "data/drag-long"],
                                 ["report", "data/point-load", "--longer", "data/drag-long"],
                                 ["findings", "data/drag", "--longer", "data/point-load"],
                                 ["findings", "data/point-load", "--slower", "data/drag-slow"],
                                 ["findings", "data/drag", "--drag", "data/drag-long"]])
def test_cli_refuses_a_companion_study_of_the_wrong_scene_in_one_line(cmd):
    """Nothing printed on stdout before the error: the findings are not half written."""
    p = subprocess.run([sys.executable, "-m", "granbench", *cmd], cwd=ROOT,
                       capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert cmd[2] in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert p.stdout == ""

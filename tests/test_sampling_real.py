"""The real-surface sampling benchmark: its truth, its outcomes and its replay of a study."""

import math
from pathlib import Path

import numpy as np
import pytest

from granbench.bench import sampling_real as sr
from granbench.study import sampling

ROOT = Path(__file__).resolve().parents[1]


def rec(dt, p, outcome, seed=0):
    return {"kind": "slider", "status": "ok", "point": {"delta_theta_deg": dt, "p_star": p},
            "params": {"seed": seed}, "summary": {"outcome": outcome}}


def test_truth_is_the_rows_unimodal_fit_with_its_bed_failures():
    records = ([rec(5.0, 0.1, "stopped")] * 4 + [rec(5.0, 1.0, "slid")] * 3
               + [rec(5.0, 1.0, "stopped")] + [rec(5.0, 3.0, "bed_failed")] * 4
               + [rec(5.0, 10.0, "slid")] * 2 + [rec(5.0, 10.0, "stopped")] * 2
               + [rec(5.0, 20.0, "slid")] + [rec(5.0, 20.0, "stopped")] * 3
               + [rec(5.0, 30.0, "slid")] * 2 + [rec(5.0, 30.0, "stopped")] * 2)
    tallies = sr.tallies_of(records)
    assert tallies[(5.0, 3.0)] == sampling.Tally(4, 0, 0, 4)
    row = sr.truth_rows(tallies)[5.0]
    # P* 30 (2 of 4) rises above P* 20 (1 of 4) after the peak: pooled to 3 of 8; P* 3 (no
    # decided run) takes the fit between its neighbours
    between = 0.75 - 0.25 * math.log10(3.0)
    assert row.phi.tolist() == pytest.approx([0.0, 0.75, between, 0.5, 0.375, 0.375])
    assert row.bed.tolist() == [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    up, down = sr.true_crossings(row, 0.4)
    assert up == pytest.approx(-1 + 0.4 / 0.75)
    assert down == pytest.approx(1 + (0.5 - 0.4) / (0.5 - 0.375) * math.log10(2.0))


def test_outcomes_follow_phi_and_the_bed_failure_fraction():
    row = sr.Row(np.array([-1.0, 1.0]), np.array([0.2, 0.8]), np.array([0.5, 0.0]))
    world = sr.RealWorld({5.0: row}, rep=0, seed=1)
    key = sampling.key_of({"delta_theta_deg": 5.0, "p_star": 1.0})  # x = 0: phi 0.5, bed 0.25
    got = [world.outcome(key, s) for s in range(256)]
    assert abs(got.count("bed_failed") / 256 - 0.25) < 0.08
    decided = [o for o in got if o != "bed_failed"]
    assert abs(decided.count("slid") / len(decided) - 0.5) < 0.1
    assert got == [world.outcome(key, s) for s in range(256)]  # fixed per (point, packing)


def test_replaying_the_committed_study_spends_about_what_it_spent():
    """The surrogate is a fair stand-in only if the study's own design, replayed on it,
    behaves as it did on the engine: about the same runs (the truth is smoother, so a little
    fewer), far fewer than the full grid."""
    doc = sr.run(ROOT / "data" / "paper-fig3a", reps=4)
    assert doc["grid_runs"] == 72 * 16
    assert 0.75 * doc["study_runs"] < doc["adaptive_runs_mean"] < 1.1 * doc["study_runs"]
    assert doc["run_ratio_median"] > 2.0
    assert doc["true_crossings_per_surface"] >= 2
    for how in ("interp", "fit"):
        assert doc[how]["grid"]["crossings_true"] == 4 * doc["true_crossings_per_surface"]

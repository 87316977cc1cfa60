"""The Amontons-Coulomb line with the drag study's mu(P*) against slider outcomes: a known
curve and runs on both sides of it give the counts and the line by hand."""

import math

import pandas as pd
import pytest

from granbench.study import mobile_line as ml


def _curve() -> pd.DataFrame:
    return pd.DataFrame({"p_star": [0.1, 1.0, 10.0], "mu_mean": [0.40, 0.30, 0.50],
                         "mu_lo": [0.38, 0.28, 0.45], "mu_hi": [0.42, 0.32, 0.55]})


def test_mu_is_interpolated_in_log_p_and_not_extrapolated():
    mu, lo, hi = ml.mu_at(_curve(), math.sqrt(0.1 * 1.0))  # half-way in log10 P*
    assert (mu, lo, hi) == pytest.approx((0.35, 0.33, 0.37))
    assert math.isnan(ml.mu_at(_curve(), 20.0)[0]) and math.isnan(ml.mu_at(_curve(), 0.05)[0])


def test_runs_are_counted_on_each_side_of_the_line():
    theta_a = 30.0
    # P* 1: mu 0.30 -> dtheta_c = 30 - 16.70 = 13.3; P* 10: mu 0.5 -> 30 - 26.57 = 3.43
    runs = pd.DataFrame({
        "status": "ok", "p_star": [1.0, 1.0, 1.0, 10.0, 10.0, 10.0, 10.0, 30.0],
        "delta_theta_deg": [2.0, 8.0, 8.0, 2.0, 6.0, 8.0, 8.0, 2.0],
        "outcome": ["slid", "slid", "stopped", "slid", "stopped", "slid", "bed_failed",
                    "slid"]})
    m = ml.mobile_line(runs, _curve(), theta_a)
    by = {r["p_star"]: r for r in m["rows"]}
    assert by[1.0]["delta_theta_c_deg"] == pytest.approx(30 - math.degrees(math.atan(0.3)))
    # the higher friction bound gives the lower Delta-theta_c bound
    assert by[10.0]["lo"] < by[10.0]["delta_theta_c_deg"] < by[10.0]["hi"]
    assert (by[1.0]["runs_inside"], by[1.0]["slid_inside"], by[1.0]["runs_beyond"]) == (3, 2, 0)
    assert (by[10.0]["runs_inside"], by[10.0]["slid_inside"]) == (1, 1)
    assert (by[10.0]["runs_beyond"], by[10.0]["slid_beyond"]) == (2, 1)  # bed_failed left out
    assert math.isnan(by[30.0]["delta_theta_c_deg"])  # beyond the drag study's P*
    # agree: P* 1 two slid inside; P* 10 one slid inside, one stopped beyond
    assert (m["agree"], m["runs"]) == (4, 6)
    assert "4 of 6 decided runs" in ml.mobile_lines(m)[0]


def test_drag_must_be_a_drag_study(capsys):
    from pathlib import Path

    from granbench.cli import main

    fig3a = str(Path(__file__).resolve().parent.parent / "data" / "paper-fig3a")
    assert main(["findings", fig3a, "--drag", fig3a]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--drag" in err[0] and "not a drag study" in err[0]

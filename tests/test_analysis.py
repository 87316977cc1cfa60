"""P*_s with its bootstrap interval on synthetic binomial data from a known bell, the
point-load threshold curve, mu(P*) and its minimum, the ant-mass scale."""

import math

import numpy as np
import pandas as pd
import pytest

from granbench.study.analysis import (
    ant_mass_mg,
    p_star_s,
    peak_log_p,
    threshold_curve,
)

TRUE_P_S, WIDTH, HEIGHT = 0.6, 0.45, 0.9  # bell in log10 P*: HEIGHT exp(-x^2 / 2 WIDTH^2)
GRID = np.logspace(-1.3, 1.0, 9)


def bell(p: float, p_s: float = TRUE_P_S) -> float:
    return HEIGHT * math.exp(-(math.log10(p / p_s)) ** 2 / (2 * WIDTH**2))


def binomial_runs(rng: np.random.Generator, packings: int, p_s: dict[float, float]
                  ) -> pd.DataFrame:
    """One slider run per packing, grid P* and Delta-theta, slid with probability bell(P*)."""
    rows = [{"status": "ok", "seed": s, "p_star": p, "delta_theta_deg": dt,
             "outcome": "slid" if rng.random() < bell(p, ps) else "stopped"}
            for dt, ps in p_s.items() for s in range(packings) for p in GRID]
    return pd.DataFrame(rows)


def test_parabola_vertex_is_exact_for_a_parabola_between_grid_points():
    x = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    x_s, edge = peak_log_p(x, 1.0 - (x - 0.13) ** 2)
    assert x_s == pytest.approx(0.13, abs=1e-12) and not edge


def test_peak_on_the_grid_edge_is_flagged_and_nothing_slid_gives_nan():
    x = np.array([0.0, 1.0, 2.0])
    assert peak_log_p(x, np.array([0.1, 0.5, 0.9])) == (2.0, True)
    assert math.isnan(peak_log_p(x, np.zeros(3))[0])


def test_p_star_s_interval_covers_the_true_value_in_most_draws():
    rng = np.random.default_rng(7)
    draws, hits = 30, 0
    for i in range(draws):
        row = p_star_s(binomial_runs(rng, 16, {3.0: TRUE_P_S}), n_boot=300, seed=i).iloc[0]
        assert row.p_star_s_lo <= row.p_star_s <= row.p_star_s_hi
        hits += row.p_star_s_lo <= TRUE_P_S <= row.p_star_s_hi
    assert hits >= 0.75 * draws, f"true P*_s inside the 95 % interval in {hits}/{draws} draws"


def test_p_star_s_interval_shrinks_with_packings():
    rng = np.random.default_rng(11)

    def median_width(packings: int) -> float:
        rows = [p_star_s(binomial_runs(rng, packings, {3.0: TRUE_P_S}), n_boot=300,
                         seed=i).iloc[0] for i in range(12)]
        return float(np.median([math.log10(r.p_star_s_hi / r.p_star_s_lo) for r in rows]))

    few, many = median_width(8), median_width(128)
    assert many < 0.7 * few, (few, many)


def test_p_star_s_follows_each_delta_theta_and_flags_an_edge():
    rng = np.random.default_rng(3)
    table = binomial_runs(rng, 64, {2.0: 0.3, 5.0: 2.0, 8.0: 30.0})
    ps = p_star_s(table, n_boot=200).set_index("delta_theta_deg")
    assert ps.p_star_s[2.0] == pytest.approx(0.3, rel=0.35)
    assert ps.p_star_s[5.0] == pytest.approx(2.0, rel=0.35)
    assert not ps.at_edge[2.0] and ps.at_edge[8.0]  # the bell's top is beyond P* = 10
    assert ps.packings.eq(64).all()


def test_p_star_s_ignores_failed_runs_and_reports_no_sliding():
    table = pd.DataFrame({"status": ["ok", "ok", "unstable"], "seed": [0, 0, 1],
                          "p_star": [0.1, 1.0, 1.0], "delta_theta_deg": 4.0,
                          "outcome": ["stopped", "stopped", "slid"]})
    row = p_star_s(table, n_boot=50).iloc[0]
    assert math.isnan(row.p_star_s) and row.phi_max == 0.0 and row.packings == 1


def test_threshold_curve_over_packings():
    table = pd.DataFrame({
        "status": ["ok", "ok", "ok", "ok", "timeout"], "seed": [0, 1, 2, 0, 1],
        "delta_theta_deg": [2.0, 2.0, 2.0, 6.0, 6.0],
        "p_star": [0.2, 0.4, math.inf, 3.0, math.nan],
        "destabilized": [True, True, False, True, False]})
    c = threshold_curve(table).set_index("delta_theta_deg")
    assert c.p_star_mean[2.0] == pytest.approx(0.3)
    assert c.p_star_std[2.0] == pytest.approx(math.sqrt(0.02))
    assert (c.ok[2.0], c.destabilized[2.0], c.failed[6.0]) == (3, 2, 1)
    assert c.p_star_mean[6.0] == 3.0 and c.p_star_std[6.0] == 0.0


def test_ant_mass_scale_is_cubic_through_the_papers_point():
    assert ant_mass_mg(0.6) == pytest.approx(2.0)
    assert ant_mass_mg(1.2) == pytest.approx(16.0)
    assert ant_mass_mg(np.array([0.3]), p_ref=0.3, m_ref_mg=1.0) == pytest.approx([1.0])

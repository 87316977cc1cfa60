"""The whole-grid engine comparison: the logistic regression recovers a known Delta-theta shift,
rejects a true null at its stated rate, its interval covers; the power simulation and the study
sizing agree with the large-sample answer; theta_a pairs per packing; decided runs only."""

import json
import math

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
from scipy import stats
from scipy.special import expit
from test_compare import put_run

from granbench.cli import main
from granbench.study import agreement, power
from granbench.study.compare import compare_tables, write_compare
from granbench.study.store import Store

TRUTH = power.Truth(const=2.5, b_dt=-0.8, b_p=0.5, b_pp=-1.0)  # phi from 0.85 to 0.06
DT, PS = [1.0, 2.0, 3.0, 4.0, 6.0], [0.3, 1.0, 3.0]


def outcomes(design: pd.DataFrame, shifts: dict, seed: int) -> pd.DataFrame:
    move = design.engine.map(shifts).fillna(0.0).to_numpy()
    p = expit(TRUTH.logit(design, move))
    return design.assign(y=(np.random.default_rng(seed).random(len(design)) < p).astype(float))


def test_regression_recovers_a_known_shift():
    design = power.grid_design(DT, PS, ["liggghts", "reference", "yade"], 30)
    fit = agreement.fit_grid(outcomes(design, {"yade": 1.5, "liggghts": -1.0}, 3),
                             baseline="reference")
    assert fit.baseline == "reference" and fit.lr_df == 2 and fit.lr_p < 1e-6
    assert fit.params["delta_theta"] == pytest.approx(TRUTH.b_dt, rel=0.15)
    s = fit.shifts.set_index("engine")
    for engine, true in (("yade", 1.5), ("liggghts", -1.0)):
        assert s.shift_lo[engine] < true < s.shift_hi[engine]
        assert s.shift_deg[engine] == pytest.approx(true, abs=0.5)
        assert s.robust_lo[engine] < true < s.robust_hi[engine]  # 90 beds: robust given
    assert s.shift_deg["yade"] > 0 > s.shift_deg["liggghts"]  # yade slides more: as if higher


def test_no_shift_is_rejected_at_the_stated_rate():
    """Many synthetic studies of one law: the LR test rejects in about alpha of them."""
    design = power.grid_design(DT, PS, ["liggghts", "yade"], 8)
    n, rejected, covered = 400, 0, 0
    for seed in range(n):
        fit = agreement.fit_grid(outcomes(design, {}, seed))
        rejected += fit.lr_p < 0.05
        row = fit.shifts.iloc[0]
        covered += row.shift_lo <= 0.0 <= row.shift_hi
    # two-sided binomial test of the rejection count against alpha; 0.05 of 400 = 20
    assert stats.binomtest(rejected, n, 0.05).pvalue > 0.01, rejected
    assert stats.binomtest(covered, n, 0.95).pvalue > 0.01, covered


def test_shift_interval_covers_at_its_level():
    design = power.grid_design(DT, PS, ["liggghts", "yade"], 10)
    n, covered, est = 300, 0, []
    for seed in range(n):
        row = agreement.fit_grid(outcomes(design, {"yade": 2.0}, 1000 + seed)).shifts.iloc[0]
        covered += row.shift_lo <= 2.0 <= row.shift_hi
        est.append(row.shift_deg)
    assert stats.binomtest(covered, n, 0.95).pvalue > 0.01, covered
    assert np.median(est) == pytest.approx(2.0, abs=0.15)


def wald_detectable(design: pd.DataFrame, alpha: float = 0.05, target: float = 0.8,
                    truth: power.Truth = TRUTH) -> float:
    """Large-sample answer: (z_{1-alpha/2} + z_power) se(c) / |b_dt|, se from the Fisher
    information of the design at the null model."""
    engines = sorted(design.engine.unique())
    terms = agreement.Terms.of(design)
    x = np.column_stack([agreement.covariates(design, terms),
                         agreement.engine_columns(design.engine.to_numpy(), engines)])
    p = expit(truth.logit(design))
    info = x.T @ (x * (p * (1 - p))[:, None])
    se = math.sqrt(np.linalg.inv(info)[-1, -1])
    return (stats.norm.ppf(1 - alpha / 2) + stats.norm.ppf(target)) * se / abs(truth.b_dt)


def test_power_by_simulation_matches_the_large_sample_answer():
    design = power.grid_design(DT, PS, ["liggghts", "yade"], 12)
    assert power.rejection_rate(TRUTH, design, 0.0, n_sim=300, seed=1) <= 0.05 + 3 * math.sqrt(
        0.05 * 0.95 / 300)
    small = power.rejection_rate(TRUTH, design, 0.5, n_sim=200)
    large = power.rejection_rate(TRUTH, design, 1.5, n_sim=200)
    assert small < large and large > 0.9
    detect = power.detectable_shift(TRUTH, design, n_sim=200, seed=2)
    assert detect == pytest.approx(wald_detectable(design), rel=0.2)
    assert power.rejection_rate(TRUTH, design, detect, n_sim=200, seed=2) >= 0.8


def test_sizing_finds_the_fewest_packings_and_scales_as_one_over_shift_squared():
    engines = ["liggghts", "yade"]
    one = power.size_study(TRUTH, DT, PS, engines, shift=1.0, n_sim=200)
    assert one.runs_per_engine == one.packings * len(DT) * len(PS) and one.power >= 0.8
    fewer = power.grid_design(DT, PS, engines, one.packings - 1)
    assert power.rejection_rate(TRUTH, fewer, 1.0, n_sim=200) < 0.8
    two = power.size_study(TRUTH, DT, PS, engines, shift=2.0, n_sim=200)
    assert 2.5 <= one.packings / two.packings <= 6.5  # n ~ 1 / shift^2
    # the large-sample answer for the same size is within 20 % of 1 deg
    assert wald_detectable(power.grid_design(DT, PS, engines, one.packings)) == pytest.approx(
        1.0, rel=0.2)


def test_fit_truth_refuses_a_model_that_cannot_size_anything():
    design = power.grid_design(DT, PS, ["liggghts"], 60)
    t = power.fit_truth(outcomes(design, {}, 5))
    assert t.b_dt == pytest.approx(TRUTH.b_dt, rel=0.2)
    grid = design.drop_duplicates(["delta_theta_deg", "p_star"])  # the curvature in P* is
    assert expit(t.logit(grid)) == pytest.approx(expit(TRUTH.logit(grid)), abs=0.06)  # loose
    assert power.fit_truth(design.assign(y=1.0)) is None  # a single outcome
    one_dt = outcomes(design[design.delta_theta_deg == 2.0], {}, 5)
    assert power.fit_truth(one_dt) is None  # no Delta-theta slope to convert shifts


def test_theta_a_pairs_per_packing():
    rng = np.random.default_rng(4)
    base = 27.0 + rng.normal(0, 1.5, 12)  # packings differ a lot; engines by 0.4 deg
    tilts = pd.DataFrame({"engine": ["liggghts"] * 12 + ["yade"] * 12, "status": "ok",
                          "seed": list(range(12)) * 2,
                          "theta_a_deg": np.r_[base, base + 0.4 + rng.normal(0, 0.1, 12)]})
    pairs = agreement.theta_a_pairs(tilts).iloc[0]
    assert (pairs.engine_a, pairs.engine_b, pairs.pairs) == ("liggghts", "yade", 12)
    assert pairs.diff_lo < -0.4 < pairs.diff_hi and pairs.t_p < 1e-6 and pairs.wilcoxon_p < 0.01
    table = agreement.theta_a_table(tilts).set_index("engine")
    # per engine the packing scatter hides the 0.4 deg: the intervals overlap
    assert table.mean_lo["yade"] < table.mean_hi["liggghts"]
    expect = stats.t.interval(0.95, 11, loc=base.mean(), scale=base.std(ddof=1) / math.sqrt(12))
    assert (table.mean_lo["liggghts"], table.mean_hi["liggghts"]) == pytest.approx(expect)


def test_only_decided_runs_enter(tmp_path):
    root = tmp_path / "s"
    store = Store(root)
    root.mkdir()
    (root / "study.json").write_text('{"scene": "slider", "name": "s", "grid": {}}')
    outcomes_of = {"slid": 3, "stopped": 2, "undecided": 4, "bed_failed": 1}
    seed = 0
    for engine in ("liggghts", "reference"):
        for outcome, k in outcomes_of.items():
            for _ in range(k):
                seed += 1
                put_run(store, "slider", engine, seed, {"delta_theta_deg": 2.0, "p_star": 1.0},
                        "ok", {"outcome": outcome}, 1.0)
        put_run(store, "slider", engine, 999, {"delta_theta_deg": 2.0, "p_star": 1.0},
                "timeout", {}, 1.0)
    c = compare_tables(store)
    pts = c.points.set_index("engine")
    assert pts.n["liggghts"] == 5 and pts.phi["liggghts"] == pytest.approx(0.6)
    assert (pts.undecided["liggghts"], pts.bed_failed["liggghts"]) == (4, 1)
    assert pts.failed["liggghts"] == 1
    counts = agreement.decided_runs(store.table("slider"))[1].set_index("engine")
    assert counts.loc["reference"].tolist() == [5, 4, 1, 1]


def slider_study(root, shift: float, packings: int, seed: int) -> Store:
    store = Store(root)
    root.mkdir(parents=True)
    (root / "study.json").write_text(json.dumps({
        "scene": "slider", "name": "s", "engines": ["liggghts", "reference"],
        "grid": {"delta_theta_deg": DT, "p_star": PS}}))
    design = power.grid_design(DT, PS, ["liggghts", "reference"], packings)
    data = outcomes(design, {"liggghts": shift}, seed)
    for r in data.itertuples():
        put_run(store, "slider", r.engine, int(r.seed),
                {"delta_theta_deg": r.delta_theta_deg, "p_star": r.p_star}, "ok",
                {"outcome": "slid" if r.y else "stopped"}, 1.0)
    return store


def test_compare_reports_the_grid_test(tmp_path):
    store = slider_study(tmp_path / "shifted", 2.0, 8, seed=11)
    c = compare_tables(store, n_sim=100)
    g = c.grid_test.iloc[0]
    assert (g.engine, g.baseline) == ("liggghts", "reference")
    assert not g.agree and g.lr_p < 0.01 and g.shift_lo < 2.0 < g.shift_hi
    assert 0.3 < g.detectable_shift_deg < 2.0 and g.power_sims == 100
    page = write_compare(store.root, c).read_text()
    assert "Whole-grid test" in page and "disagree at alpha 0.05" in page
    grid = pd.read_csv(store.root / "compare" / "grid_test.csv")
    assert {"lr_p", "shift_deg", "shift_lo", "shift_hi", "detectable_shift_deg"} <= set(
        grid.columns)


def test_logit_and_glm_agree_on_the_lr_statistic():
    """The LR statistic is the one statsmodels' Logit reports for the same nesting."""
    design = power.grid_design(DT, PS, ["liggghts", "yade"], 6)
    data = outcomes(design, {"yade": 1.0}, 21)
    fit = agreement.fit_grid(data)
    x = agreement.covariates(data, agreement.Terms.of(data))
    full = sm.Logit(data.y, np.column_stack([x, data.engine.eq("yade")])).fit(disp=0)
    reduced = sm.Logit(data.y, x).fit(disp=0)
    assert fit.lr_stat == pytest.approx(2 * (full.llf - reduced.llf), rel=1e-6)


def test_plan_compare_sizes_a_study_from_a_pilot(tmp_path, capsys):
    pilot = slider_study(tmp_path / "pilot", 0.0, 6, seed=31)
    planned = tmp_path / "plan.toml"
    planned.write_text('[study]\nname = "plan"\nscene = "slider"\nengines = ["liggghts", '
                       '"yade"]\nrepeats = 2\ntheta_a = "tilt"\nout = "x"\n[grid]\n'
                       'delta_theta_deg = [1.0, 3.0]\np_star = [0.3, 3.0]\n')
    assert main(["plan-compare", str(pilot.root), "--study", str(planned), "--shift", "2",
                 "--sims", "100"]) == 0
    out = capsys.readouterr().out
    assert "decided pilot runs" in out and "liggghts, yade" in out
    words = out.split("packings per engine")[0].split()
    k = int(words[-1])
    truth = power.fit_truth(agreement.decided_runs(pilot.table("slider"))[0])
    design = power.grid_design([1.0, 3.0], [0.3, 3.0], ["liggghts", "yade"], k)
    assert wald_detectable(design, truth=truth) == pytest.approx(2.0, rel=0.25)


@pytest.mark.parametrize("args, field", [
    (["--shift", "0"], "--shift"), (["--power", "1.5"], "--power"),
    (["--alpha", "0.5"], "--alpha"), ([], "--study")])
def test_plan_compare_bad_input_is_one_line(tmp_path, capsys, args, field):
    pilot = slider_study(tmp_path / "pilot", 0.0, 1, seed=1)
    (pilot.root / "study.json").write_text('{"scene": "slider", "name": "s", "engine": '
                                           '"liggghts", "grid": {}}')
    assert main(["plan-compare", str(pilot.root), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"granbench: error: {field}:")


BED_TRUTH = power.Truth(const=2.1, b_dt=-1.28, b_p=2.7, b_pp=6.3, b_a=1.26, ta_centre=30.0,
                        ta_sd=4.0)  # fitted on a LIGGGHTS pilot: the outcome follows theta


def test_packing_theta_a_term_keeps_the_null_rate_where_beds_differ():
    """Beds whose theta_a scatters by 4 deg: counting their runs as independent without the
    theta_a term rejects one law far too often; with the term the rate is alpha."""
    n, with_term, without = 200, 0, 0
    for seed in range(n):
        design = power.grid_design(DT, PS, ["liggghts", "yade"], 10, BED_TRUTH, seed)
        p = expit(BED_TRUTH.logit(design))
        data = design.assign(y=(np.random.default_rng(seed).random(len(design)) < p) * 1.0)
        fit = agreement.fit_grid(data)
        assert fit.terms.theta_a and fit.params["theta_a"] == pytest.approx(1.26, abs=1.0)
        with_term += fit.lr_p < 0.05
        without += agreement.fit_grid(data.drop(columns="theta_a_deg")).lr_p < 0.05
    assert stats.binomtest(with_term, n, 0.05).pvalue > 0.01, with_term
    assert without > 3 * 0.05 * n, without


def test_theta_a_joins_each_run_to_its_own_packing():
    decided = pd.DataFrame({"engine": ["a", "a", "b"], "seed": [0, 1, 0], "y": [1.0, 0, 1]})
    tilts = pd.DataFrame({"engine": ["a", "a", "b", "b"], "seed": [0, 1, 0, 1],
                          "status": ["ok"] * 4, "theta_a_deg": [30.0, 25.0, 28.0, 31.0]})
    joined = agreement.with_theta_a(decided, tilts)
    assert joined.theta_a_deg.tolist() == [30.0, 25.0, 28.0]
    failed = tilts.assign(status=["ok", "timeout", "ok", "ok"])
    assert "theta_a_deg" not in agreement.with_theta_a(decided, failed)  # not for some only


def test_perfect_separation_gives_no_verdict(tmp_path):
    root = tmp_path / "sep"
    store = slider_study(root, 0.0, 1, seed=0)
    for r in store.records():  # liggghts always slides, the reference never: separated
        store.put({**r, "summary": {"outcome": "slid" if r["engine"] == "liggghts"
                                    else "stopped"}})
    c = compare_tables(store, n_sim=50)
    g = c.grid_test.iloc[0]
    assert g.separated and math.isnan(g.lr_p) and g.agree is None
    assert "no verdict" in write_compare(root, c).read_text()
    design = power.grid_design(DT, PS, ["liggghts", "yade"], 1)
    y = design.engine.eq("liggghts").to_numpy(float)
    base = agreement.covariates(design, agreement.Terms.of(design))
    extra = agreement.engine_columns(design.engine.to_numpy(), ["liggghts", "yade"])
    assert math.isnan(agreement.lr_test(y, base, extra)[2])  # a simulated study: no rejection

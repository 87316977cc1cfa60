"""Engine comparison of a study directory: per point and engine, agreement flags, theta_a and
wall time per engine, the page; on synthetic records written through the store."""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granbench.errors import InputError
from granbench.study.compare import compare_tables, fisher_exact, write_compare
from granbench.study.report import write_report
from granbench.study.store import Store, run_id

VERSIONS = {"liggghts": "3.8.0", "reference": "0.1", "yade": "2023.02a"}


def put_run(store: Store, kind: str, engine: str, seed: int, point: dict, status: str,
            summary: dict, wall_s: float) -> None:
    params = {**point, "seed": seed}
    store.put({"id": run_id(kind, engine, VERSIONS[engine], params), "kind": kind,
               "engine": engine, "engine_version": VERSIONS[engine], "point": point,
               "params": params, "status": status, "message": "", "summary": summary,
               "log_tail": "", "wall_s": wall_s})


def synthetic_study(root: Path, phi_of: dict, packings: int = 8, scene: str = "slider",
                    grid: dict | None = None, seed: int = 0) -> Store:
    """A study directory as `granbench run` leaves it: study.json, tilt and scene records.
    phi_of[engine](point) gives the sliding probability (slider), or for other scenes the
    summary of a run (a dict)."""
    rng = np.random.default_rng(seed)
    grid = grid or {"delta_theta_deg": [2.0, 5.0], "p_star": [0.2, 0.6, 3.0]}
    keys = sorted(grid)
    (root / "study.json").parent.mkdir(parents=True, exist_ok=True)
    (root / "study.json").write_text(json.dumps({
        "path": "synthetic.toml", "name": root.name, "scene": scene, "engine": "auto",
        "repeats": packings, "theta_a": "tilt", "out": str(root),
        "fixed": {"sigma_star": 30.0}, "grid": grid, "tilt": {}}))
    store = Store(root)
    points = [dict(zip(keys, v, strict=True)) for v in
              pd.MultiIndex.from_product([grid[k] for k in keys]).tolist()]
    for engine, fn in phi_of.items():
        for s in range(packings):
            theta = 27.0 + rng.normal(0, 0.5) + (1.0 if engine == "reference" else 0.0)
            put_run(store, "tilt", engine, s, {}, "ok", {"theta_a_deg": theta},
                    2.0 if engine == "liggghts" else 5.0)
            for point in points:
                if scene == "slider":
                    slid = rng.random() < fn(point)
                    summary = {"outcome": "slid" if slid else "stopped", **point}
                else:
                    summary = fn(point, rng)
                put_run(store, scene, engine, s, point, "ok", summary,
                        1.0 if engine == "liggghts" else 3.0)
    return store


def bell(point: dict) -> float:
    return 0.9 * math.exp(-(math.log10(point["p_star"] / 0.6)) ** 2 / 0.2) \
        * (1.0 if point["delta_theta_deg"] < 4 else 0.5)


def test_fisher_exact_known_values():
    # the tea-tasting table 3/4 against 1/4: p = 0.4857 (two-sided)
    assert fisher_exact(3, 4, 1, 4) == pytest.approx(0.4857, abs=1e-4)
    assert fisher_exact(8, 8, 0, 8) == pytest.approx(2 / math.comb(16, 8), rel=1e-12)
    assert fisher_exact(2, 5, 2, 5) == pytest.approx(1.0)
    assert math.isnan(fisher_exact(0, 0, 1, 2))


def test_same_physics_agrees_and_different_physics_is_flagged(tmp_path):
    store = synthetic_study(tmp_path / "s", {"liggghts": bell, "reference": bell,
                                             "yade": lambda p: 1.0 - bell(p)}, packings=16)
    c = compare_tables(store)
    assert c.kind == "slider" and c.keys == ["delta_theta_deg", "p_star"]
    assert len(c.points) == 3 * 6 and set(c.points.engine) == {"liggghts", "reference", "yade"}
    assert (c.points.phi_lo <= c.points.phi).all() and (c.points.phi <= c.points.phi_hi).all()
    pairs = c.agreement.set_index(["engine_a", "engine_b"])
    same = pairs.loc[("liggghts", "reference")]
    assert same.agree.mean() >= 5 / 6 and (same.test == "Fisher exact").all()
    opposite = pairs.loc[("liggghts", "yade")]
    # where the two laws differ strongly (P* = 0.6, Delta-theta = 2: 0.9 against 0.1)
    worst = opposite[(opposite.p_star == 0.6) & (opposite.delta_theta_deg == 2.0)]
    assert not worst.agree.iloc[0] and worst.p_value.iloc[0] < 1e-3
    assert not c.points[(c.points.p_star == 0.6) & (c.points.delta_theta_deg == 2.0)
                        ].agree.any()


def test_theta_a_and_wall_time_per_engine(tmp_path):
    store = synthetic_study(tmp_path / "s", {"liggghts": bell, "reference": bell})
    c = compare_tables(store)
    th = c.theta_a.set_index("engine")
    assert th.packings.eq(8).all()
    assert th.mean_deg["reference"] - th.mean_deg["liggghts"] == pytest.approx(1.0, abs=0.6)
    assert (th.std_deg > 0).all() and (th.min_deg <= th.mean_deg).all()
    t = c.timing.set_index(["engine", "kind"])
    assert t.loc[("liggghts", "slider")].runs == 8 * 6
    assert t.loc[("liggghts", "slider")].median_wall_s == 1.0
    assert t.loc[("reference", "all")].total_wall_s == pytest.approx(8 * 6 * 3.0 + 8 * 5.0)
    assert c.versions == {"liggghts": "3.8.0", "reference": "0.1"}


def test_point_load_thresholds_compared_as_means(tmp_path):
    def threshold(shift: float):
        return lambda point, rng: {"p_star": float(shift * (1 + point["delta_theta_deg"])
                                                   * rng.lognormal(0, 0.1)),
                                   "destabilized": True, **point}
    store = synthetic_study(tmp_path / "s", {"liggghts": threshold(1.0),
                                             "reference": threshold(3.0)},
                            scene="point-load", grid={"delta_theta_deg": [1.0, 4.0]})
    c = compare_tables(store)
    assert c.value == "p_star" and c.keys == ["delta_theta_deg"]
    assert (c.agreement.test == "Welch t").all() and not c.agreement.agree.any()
    assert c.points.set_index(["engine", "delta_theta_deg"]).p_star[("reference", 4.0)] \
        == pytest.approx(15.0, rel=0.15)


def test_drag_runs_without_a_steady_state_are_not_averaged(tmp_path):
    """A drag run with no steady state still has a mu (its start-up's): compare counts it as
    undecided, and the means hold the steady runs only."""
    def drag(mu: float):
        def run(point, rng):
            steady = rng.random() < 0.75
            return {"mu": mu + rng.normal(0, 0.01) if steady else 5.0,
                    "outcome": "steady" if steady else "undecided", **point}
        return run
    store = synthetic_study(tmp_path / "s", {"liggghts": drag(0.30), "yade": drag(0.32)},
                            scene="drag", grid={"p_star": [0.1, 3.0]}, packings=12, seed=3)
    c = compare_tables(store)
    assert c.value == "mu"
    pts = c.points.set_index(["engine", "p_star"])
    assert (pts.undecided > 0).any() and (pts.n + pts.undecided == 12).all()
    assert pts.mu[("liggghts", 0.1)] == pytest.approx(0.30, abs=0.01)
    assert pts.mu[("yade", 3.0)] == pytest.approx(0.32, abs=0.01)
    assert not c.agreement.agree.any()  # 0.02 apart, read to +-0.005


def test_write_compare_page_png_and_csv(tmp_path):
    root = tmp_path / "s"
    synthetic_study(root, {"liggghts": bell, "reference": bell}, packings=3)
    page = write_compare(root)
    assert page == root / "compare" / "index.html"
    text = page.read_text()
    assert "data:image/png;base64," in text and "Fisher exact" in text
    assert "liggghts 3.8.0" in text and "reference 0.1" in text and "Wall time" in text
    assert (root / "compare" / "compare.png").stat().st_size > 10_000
    pts = pd.read_csv(root / "compare" / "points.csv")
    assert set(pts.columns) >= {"engine", "delta_theta_deg", "p_star", "phi", "phi_lo",
                                "phi_hi", "agree"}
    assert len(pd.read_csv(root / "compare" / "timing.csv")) == 2 * 2 + 2


def test_single_engine_has_no_pairs(tmp_path):
    c = compare_tables(synthetic_study(tmp_path / "s", {"liggghts": bell}, packings=2))
    assert c.agreement.empty and c.points.agree.isna().all()


def test_report_compares_engines_only_when_there_are_several(tmp_path):
    one = write_report(synthetic_study(tmp_path / "one", {"reference": bell}).root).read_text()
    assert "Engine comparison" not in one and "reference 0.1 (56 runs" in one
    two = write_report(synthetic_study(tmp_path / "two", {"liggghts": bell,
                                                          "reference": bell}).root)
    assert "Engine comparison" in two.read_text()
    phi = pd.read_csv(two.parent / "phi.csv")
    assert set(phi.engine) == {"liggghts", "reference"} and len(phi) == 2 * 6
    ps = pd.read_csv(two.parent / "p_star_s.csv")
    assert len(ps) == 2 * 2 and (ps.p_star_s_lo <= ps.p_star_s).all()
    assert (two.parent / "diagram.png").exists() and (two.parent / "diagram-reference.png"
                                                      ).exists()


@pytest.mark.parametrize("scene, grid", [
    ("slider", {"delta_theta_deg": [2.0], "p_star": [0.2, 1.0]}),
    ("point-load", {"delta_theta_deg": [2.0, 4.0]}),
    ("drag", {"p_star": [0.2, 1.0]})])
def test_reports_of_studies_whose_runs_all_failed(tmp_path, scene, grid):
    root = tmp_path / scene
    fn = (lambda p: 0.0) if scene == "slider" else (lambda p, rng: {})
    synthetic_study(root, {"liggghts": fn}, packings=2, scene=scene, grid=grid)
    for r in Store(root).records():  # every scene run failed: no summary
        if r["kind"] == scene:
            Store(root).put({**r, "status": "timeout", "summary": {}})
    text = write_report(root).read_text()
    assert "timeout" in text and "(4 failed)" in text.replace("\n", " ")


def test_directory_without_runs_is_one_line_error(tmp_path):
    root = tmp_path / "empty"
    synthetic_study(root, {}, packings=1)
    with pytest.raises(InputError, match=r"^DIR: .*empty: no slider runs recorded yet$"):
        compare_tables(Store(root))
    with pytest.raises(InputError, match=r"^DIR: .*empty: no slider runs recorded yet$"):
        write_report(root)
    with pytest.raises(InputError, match="not a study directory"):
        write_report(tmp_path / "nowhere")


def _drag_runs(offset: float, rng, packings: int = 6) -> pd.DataFrame:
    rows = []
    for engine, shift in (("reference", 0.0), ("yade", offset)):
        for s in range(packings):
            for p, mu in ((0.1, 0.40), (0.6, 0.36), (3.0, 0.42)):
                rows.append({"engine": engine, "seed": s, "p_star": p,
                             "mu": mu + shift + rng.normal(0, 0.02)})
    return pd.DataFrame(rows)


def test_the_whole_grid_mean_test_finds_an_offset_and_holds_its_level():
    from granbench.study.mean_agreement import mean_grid_test

    rng = np.random.default_rng(5)
    g = mean_grid_test(_drag_runs(0.03, rng), ["p_star"], "mu", baseline="reference")
    r = g.iloc[0]
    assert r.engine == "yade" and r.offset_lo < 0.03 < r.offset_hi and r.f_p < 0.01
    assert not r.agree and r.n_beds == 12 and r.robust_lo == r.robust_lo
    # no offset: the F test rejects at about its level (200 studies: 10 expected)
    rejected = sum(not mean_grid_test(_drag_runs(0.0, rng), ["p_star"], "mu").iloc[0].agree
                   for _ in range(200))
    assert 2 <= rejected <= 20


def test_a_drag_comparison_carries_the_whole_grid_mean_test(tmp_path):
    def drag(mu: float):
        return lambda point, rng: {"mu": mu + rng.normal(0, 0.01), "outcome": "steady",
                                   **point}
    store = synthetic_study(tmp_path / "s", {"liggghts": drag(0.30), "reference": drag(0.30)},
                            scene="drag", grid={"p_star": [0.1, 3.0]}, packings=6, seed=4)
    c = compare_tables(store)
    assert len(c.mean_test) == 1 and c.mean_test.iloc[0].baseline == "reference"
    assert c.mean_test.iloc[0].offset_lo < 0 < c.mean_test.iloc[0].offset_hi
    page = write_compare(tmp_path / "s", c).read_text()
    assert "engine offset (OLS)" in page and (tmp_path / "s" / "compare" / "mean_test.csv").exists()


def _paired_runs(offset: float, rng, packings: int = 6, bed_sd: float = 0.05) -> pd.DataFrame:
    """Drag-like runs whose packings differ much more than the engines (bed_sd against run
    noise 0.01): every engine on the same bed of packing s."""
    bed = rng.normal(0, bed_sd, packings)
    rows = []
    for engine, shift in (("reference", 0.0), ("yade", offset)):
        for s in range(packings):
            for p, mu in ((0.1, 0.40), (0.6, 0.36), (3.0, 0.42)):
                rows.append({"engine": engine, "seed": s, "p_star": p, "bed_engine": "liggghts",
                             "mu": mu + shift + bed[s] + rng.normal(0, 0.01)})
    return pd.DataFrame(rows)


def test_paired_beds_take_the_packing_out_of_the_offsets_interval():
    """On shared beds a level per packing removes the bed spread: the offset's interval
    narrows several-fold and still holds the truth; the test holds its level without an
    offset. Beds an engine poured for itself are not paired."""
    from granbench.study.mean_agreement import mean_grid_test, paired_beds

    rng = np.random.default_rng(8)
    runs = _paired_runs(0.02, rng)
    assert paired_beds(runs)
    assert not paired_beds(runs.assign(bed_engine=runs.engine))  # each its own pour
    assert not paired_beds(runs.drop(columns="bed_engine"))  # records before bed_engine
    plain = mean_grid_test(runs, ["p_star"], "mu").iloc[0]
    pair = mean_grid_test(runs, ["p_star"], "mu", paired=True).iloc[0]
    assert pair.packing_term and "packing_term" not in plain
    assert pair.offset_lo < 0.02 < pair.offset_hi and pair.f_p < 0.01  # found
    assert plain.f_p > 0.01  # lost in the bed spread without the packing term
    assert (pair.offset_hi - pair.offset_lo) < (plain.offset_hi - plain.offset_lo) / 3
    rejected = sum(not mean_grid_test(_paired_runs(0.0, rng), ["p_star"], "mu",
                                      paired=True).iloc[0].agree for _ in range(200))
    assert 2 <= rejected <= 20  # about alpha = 0.05 of 200

"""The committed studies (data/<study>/: study.json + records.jsonl.gz) rebuild without an engine
into exactly the findings and tables the README quotes (docs/<study>/): a default or code change
that moves a number fails here until `make paper-report` regenerates them."""

import json
import math
from pathlib import Path

import pandas as pd
import pytest

from granbench.study.analysis import sliding_probability
from granbench.study.findings import from_study
from granbench.study.mobile_line import from_studies
from granbench.study.store import Store

ROOT = Path(__file__).resolve().parent.parent
STUDIES = ["paper-fig3a", "fig3a-travel", "fig3a-long", "sinkage-stiffness"]
WITH_DRAG = {"paper-fig3a", "fig3a-long"}  # `make fig3a-report` etc.: findings --drag data/drag


def _close(a, b, path="") -> None:
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        if a is None or b is None:
            assert a is b, path
        elif math.isnan(float(a)):
            assert math.isnan(float(b)), path
        else:
            assert float(a) == pytest.approx(float(b), rel=1e-9, abs=1e-12), path
    else:
        assert a == b, path


def _rebuilds(findings: dict, table: pd.DataFrame, docs: Path, csv: str) -> None:
    """findings and a table recomputed from the committed records equal docs/<study>/'s
    findings.json and the columns of <csv> they share."""
    _close(json.loads(json.dumps(findings, default=float)),
           json.loads((docs / "findings.json").read_text()))
    committed = pd.read_csv(docs / csv)
    pd.testing.assert_frame_equal(table.reset_index(drop=True),
                                  committed[table.columns].reset_index(drop=True),
                                  check_dtype=False)


@pytest.mark.parametrize("study", STUDIES)
def test_committed_study_rebuilds_its_findings_and_phi_table(study):
    data, docs = ROOT / "data" / study, ROOT / "docs" / study
    assert (data / "records.jsonl.gz").exists(), "the study's records are committed packed"
    assert not (data / "records").is_dir() or not list((data / "records").glob("*.json")), \
        "loose records: run `granbench pack` before committing"
    f = from_study(data)
    if study in WITH_DRAG:  # with the drag study's mu(P*) line
        f["mobile_line"] = from_studies(data, ROOT / "data" / "drag", f["theta_a_deg"])
    runs = Store(data).table("slider")
    grid = json.loads((data / "study.json").read_text())["grid"]
    keys = ["delta_theta_deg", "p_star"] + sorted(set(grid) - {"delta_theta_deg", "p_star"})
    _rebuilds(f, sliding_probability(runs, keys), docs, "phi.csv")


def test_committed_drag_study_rebuilds_its_findings_and_mu_table():
    """data/drag (with data/drag-slow, the quasi-static check, and data/drag-long, the heavy
    end on a longer bed) -> docs/drag/findings.json and mu.csv exactly (`make drag-report`)."""
    from granbench.study import friction, longer_bed

    data, docs = ROOT / "data" / "drag", ROOT / "docs" / "drag"
    slow, long = ROOT / "data" / "drag-slow", ROOT / "data" / "drag-long"
    for d in (data, slow, long):
        assert (d / "records.jsonl.gz").exists(), f"{d}: records are committed packed"
    f = friction.from_study(data, slow)
    f["longer"] = longer_bed.from_studies(data, long)
    _rebuilds(f, friction.mu_curve(Store(data).table("drag")), docs, "mu.csv")


def test_committed_point_load_study_rebuilds_its_findings_and_threshold_table():
    """data/point-load -> docs/point-load/findings.json and threshold.csv exactly (`make
    point-load-report`)."""
    from granbench.study import threshold

    data, docs = ROOT / "data" / "point-load", ROOT / "docs" / "point-load"
    assert (data / "records.jsonl.gz").exists(), "the study's records are committed packed"
    _rebuilds(threshold.from_study(data),
              threshold.threshold_curve(Store(data).table("point-load")), docs,
              "threshold.csv")


def test_exports_carry_the_quantity_the_outcome_and_the_layers(tmp_path):
    """`granbench export`: one tidy row per run with the study's quantity and outcome class
    as columns, and the runs that measured theta_a (the 2D layers' point-tilt runs) beside the
    point-load runs."""
    from granbench.cli import main

    for study, quantity, kinds in (("point-load", "p_star_threshold", {"point-load",
                                                                        "point-tilt"}),
                                   ("drag", "mu", {"drag"})):
        out = tmp_path / f"{study}.csv"
        assert main(["export", str(ROOT / "data" / study), "--csv", str(out)]) == 0
        table = pd.read_csv(out)
        assert set(table.kind) == kinds and {quantity, "outcome"} <= set(table.columns)
        runs = table[table.kind == study]
        assert runs.outcome.notna().all() and runs[quantity].notna().any()
    table = pd.read_csv(tmp_path / "point-load.csv")
    layers = table[table.kind == "point-tilt"]
    assert len(layers) == 20 and layers.theta_a_deg.between(15, 30).all()


@pytest.mark.parametrize("study", ["drag-engines", "point-load-engines",
                                   "point-load-engines-paired"])
def test_committed_engine_comparison_rebuilds_its_tables(study):
    """`make drag-engines-report` / `point-load-engines-report`: the per-point means and the
    whole-grid offsets recomputed from data/<study> equal docs/<study>/."""
    from granbench.study.compare import compare_tables

    c = compare_tables(Store(ROOT / "data" / study))
    docs = ROOT / "docs" / study
    for table, csv in ((c.points, "points.csv"), (c.mean_test, "mean_test.csv")):
        committed = pd.read_csv(docs / csv)
        pd.testing.assert_frame_equal(table.reset_index(drop=True).drop(columns="agree"),
                                      committed.drop(columns="agree")[
                                          [k for k in table.columns if k != "agree"]],
                                      check_dtype=False)


def test_committed_comparisons_rebuild_the_agreement_table():
    """`make agreement-report` (and `compare-report`): the engines' agreement table recomputed
    from data/compare and data/drag-engines equals docs/agreement.csv, and the slider grid's
    per-point table equals docs/compare/points.csv."""
    from granbench.study.agreement_table import agreement_table
    from granbench.study.compare import compare_tables

    roots = [ROOT / "data" / d for d in ("compare", "compare-paired", "point-load-engines",
                                         "point-load-engines-paired", "drag-engines")
             if (ROOT / "data" / d / "study.json").exists()]
    committed = pd.read_csv(ROOT / "docs" / "agreement.csv")
    committed["unit"] = committed.unit.fillna("")  # an empty unit reads back as NaN
    pd.testing.assert_frame_equal(agreement_table(roots).reset_index(drop=True),
                                  committed, check_dtype=False)
    for study in ("compare", "compare-paired"):
        c = compare_tables(Store(ROOT / "data" / study), n_sim=20)
        points = pd.read_csv(ROOT / "docs" / study / "points.csv")
        pd.testing.assert_frame_equal(c.points.drop(columns="agree").reset_index(drop=True),
                                      points.drop(columns="agree"), check_dtype=False)
        pairs = pd.read_csv(ROOT / "docs" / study / "theta_a_pairs.csv")
        pd.testing.assert_frame_equal(c.theta_pairs.reset_index(drop=True), pairs,
                                      check_dtype=False)

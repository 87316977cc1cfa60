"""The engines' agreement table: rows from slider, point-load and drag comparisons."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from test_compare import bell, synthetic_study

from granbench.cli import main
from granbench.study.agreement_table import agreement_table, markdown, markdown_wide

ROOT = Path(__file__).resolve().parents[1]


def test_slider_rows_carry_theta_a_offsets_and_the_phi_shift(tmp_path):
    # the synthetic reference packings tilt 1 deg higher than the same LIGGGHTS packings
    synthetic_study(tmp_path / "s", {"liggghts": bell, "reference": bell}, packings=12)
    t = agreement_table([tmp_path / "s"]).set_index(["quantity", "engine"])
    lig = t.loc[("theta_a (3D tilt)", "liggghts")]
    ref = t.loc[("theta_a (3D tilt)", "reference")]
    assert lig.baseline == "reference" and lig.n == 12
    assert lig.offset == pytest.approx(lig.value - ref.value)  # paired over the same packings
    assert lig.offset_lo < -1.0 < lig.offset_hi and lig.grid_p < 0.05
    assert ref.offset != ref.offset  # the baseline has no offset
    shift = t.loc[("phi shift", "liggghts")]
    assert shift.baseline == "reference" and shift.lo <= shift.value <= shift.hi
    assert 0.0 <= shift.grid_p <= 1.0
    assert t.loc[("phi shift", "reference")].value == 0.0


def test_drag_rows_are_the_whole_grid_mean_test_of_the_committed_study():
    t = agreement_table([ROOT / "data/drag-engines"]).set_index("engine")
    m = pd.read_csv(ROOT / "docs/drag-engines/mean_test.csv").set_index("engine")
    for e in ("liggghts", "yade"):
        assert t.loc[e, "offset"] == pytest.approx(m.loc[e, "offset"])
        assert t.loc[e, "offset_lo"] == pytest.approx(m.loc[e, "offset_lo"])
        assert t.loc[e, "grid_p"] == pytest.approx(m.loc[e, "f_p"])
    points = pd.read_csv(ROOT / "docs/drag-engines/points.csv")
    assert t.loc["yade", "value"] == pytest.approx(points[points.engine == "yade"].mu.mean())
    text = markdown(agreement_table([ROOT / "data/drag-engines"]))
    assert "| drag mu | drag-engines | reference | " in text and "(baseline)" in text


def test_cli_agreement_writes_csv_and_refuses_a_directory_without_a_study(tmp_path, capsys):
    synthetic_study(tmp_path / "s", {"liggghts": bell, "reference": bell})
    assert main(["agreement", str(tmp_path / "s"), "--csv", str(tmp_path / "a.csv")]) == 0
    assert "| theta_a (3D tilt) | s | liggghts |" in capsys.readouterr().out
    assert len(pd.read_csv(tmp_path / "a.csv")) == 4
    (tmp_path / "empty").mkdir()
    assert main(["agreement", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("granbench: error: ") and err.count("\n") == 1


def test_point_load_rows_offset_against_the_reference(tmp_path):
    def threshold(scale: float):
        return lambda point, rng: {"p_star": float(scale * (1 + point["delta_theta_deg"])
                                                   * rng.lognormal(0, 0.1)),
                                   "destabilized": True, **point}
    synthetic_study(tmp_path / "s", {"liggghts": threshold(1.0), "reference": threshold(1.5)},
                    scene="point-load", grid={"delta_theta_deg": [1.0, 4.0]})
    t = agreement_table([tmp_path / "s"])
    t = t[t.quantity == "point-load threshold P*"].set_index("engine")
    # thresholds 2 and 5 against 3 and 7.5: the grid means 3.5 and 5.25, offset -1.75
    assert t.loc["reference", "value"] == pytest.approx(5.25, rel=0.1)
    assert t.loc["liggghts", "offset"] == pytest.approx(-1.75, rel=0.2)
    assert t.loc["liggghts", "offset_hi"] < 0 and t.loc["liggghts", "grid_p"] < 0.01


def test_the_wide_table_has_a_column_per_engine_and_offsets_against_the_baseline(tmp_path):
    synthetic_study(tmp_path / "s", {"liggghts": bell, "reference": bell}, packings=12)
    t = agreement_table([tmp_path / "s"])
    lines = markdown_wide(t).splitlines()
    assert lines[0] == "| quantity (study) | liggghts | reference | whole-grid p |"
    theta = next(x for x in lines if x.startswith("| theta_a (3D tilt) (s) |"))
    lig, ref = theta.split(" | ")[1:3]
    off = t[(t.quantity == "theta_a (3D tilt)") & (t.engine == "liggghts")].offset.iloc[0]
    assert f"paired {off:+.3g} [" in lig and "paired" not in ref
    shift = next(x for x in lines if x.startswith("| phi shift (s), offset from the baseline |"))
    assert shift.split(" | ")[2] == "0 (baseline)"

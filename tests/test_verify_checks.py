"""Verification rows say what they check: equalities with a tolerance, one-sided bounds that
print as bounds (never as a relative error that passes), drifts, and engines that must agree."""

import json

import pytest

from granbench.cli import main
from granbench.verify import suite
from granbench.verify.checks import (
    AGREE,
    DRIFT,
    EQUAL,
    KINDS,
    LAW_GAP,
    LOWER,
    UPPER,
    Check,
    Row,
    judge,
    line,
)


def const(x):
    return lambda _m: x


def row_of(check: Check, value: float) -> Row:
    expected = check.expected({})
    rel, limit, ok = judge(check, value, expected)
    return Row("c", check.quantity, "e", check.check, value, expected, limit, rel, ok,
               check.tolerance, check.tolerance_kind)


def test_upper_bound_judged_on_its_side_only():
    c = Check("omega_r", const(0.455406), 0.01, UPPER)
    far_below = row_of(c, 0.16322)  # co4 at tan 0.2: 64 % "error", but within the bound
    assert far_below.passed and far_below.rel_error is None
    assert far_below.limit == pytest.approx(0.455406 * 1.01)
    assert row_of(c, 0.455406 * 1.009).passed
    above = row_of(c, 0.455406 * 1.011)  # just past the slack fails, however close
    assert not above.passed and above.rel_error is None


def test_lower_bound_and_drift():
    low = Check("q", const(2.0), 0.05, LOWER)
    assert row_of(low, 100.0).passed and row_of(low, 1.91).passed
    assert not row_of(low, 1.89).passed
    drift = Check("energy_drift", const(0.0), 1e-4, DRIFT)
    assert row_of(drift, 6e-5).passed and not row_of(drift, 1.1e-4).passed
    assert row_of(drift, 6e-5).limit == 1e-4


def test_equal_relative_and_absolute():
    rel = Check("q", const(10.0), 0.01)
    assert row_of(rel, 10.09).passed and not row_of(rel, 9.89).passed
    assert row_of(rel, 9.89).rel_error == pytest.approx(0.011)
    absolute = Check("q", const(0.0), 0.01, EQUAL, "abs")
    assert row_of(absolute, -0.009).passed and not row_of(absolute, 0.011).passed


def test_bound_row_cannot_carry_or_print_a_relative_error():
    for kind in (UPPER, LOWER, DRIFT):
        with pytest.raises(ValueError, match="no relative error"):
            Row("co4-tan0.2", "omega_r", "yade", kind, 0.163, 0.455, 0.46, 0.64, True, 0.01)
    text = line(row_of(Check("omega_r", const(0.455406), 0.01, UPPER), 0.16322))
    assert "0.16322 <= 0.45996" in text.replace("  ", " ").replace("  ", " ")
    assert "0.64" not in text and "= 0.455406" not in text  # no equality, no relative error
    assert text.split()[-2:] == ["-", "yes"]
    failing = line(row_of(Check("omega_r", const(0.455406), 0.01, UPPER), 0.5))
    assert failing.endswith("NO") and "<= 0.45996" in failing


def test_equal_row_prints_expected_tolerance_and_error():
    text = line(row_of(Check("restitution", const(0.4), 0.01), 0.402))
    assert "= 0.4 +-1 %" in text and "0.005" in text and text.endswith("yes")


def test_check_kinds_are_closed():
    with pytest.raises(ValueError):
        Check("q", const(1.0), 0.01, "max")
    with pytest.raises(ValueError):
        Check("q", const(1.0), 0.01, AGREE)  # made across engines, not per run
    with pytest.raises(ValueError):
        Row("c", "q", "e", "rel", 1.0, 1.0, None, 0.0, True, 0.01)
    with pytest.raises(ValueError, match="names the engine"):
        Row("c", "q", "e", AGREE, 1.0, 1.0, None, 0.0, True, 0.01)


def test_every_item_says_what_it_checks():
    limit = 3.5 * suite.OBLIQUE_MU * (1 + suite.OBLIQUE_E)
    for item in suite.ITEMS:
        assert item.checks and all(c.check in KINDS for c in item.checks)
        if item.name.startswith("co4-"):
            tan = float(item.name.removeprefix("co4-tan"))
            sticking = tan < 1.2 * limit
            assert {c.check for c in item.checks} == ({UPPER} if sticking else {EQUAL})
            assert item.agree == (("omega_r", "vt_out") if sticking else ())
    kinds = {c.check for i in suite.ITEMS for c in i.checks}
    assert kinds == {EQUAL, UPPER, DRIFT}
    assert suite.item("gas-energy").checks[0].check == DRIFT
    assert suite.item("incline-pair-holds").checks[0].check == UPPER


def test_agree_rows_per_engine_pair():
    item = suite.item("co4-tan0.2")
    measured = {"liggghts": {"omega_r": 0.16322, "vt_out": 0.134614},
                "reference": {"omega_r": 0.16322 * 1.004, "vt_out": 0.134614},
                "yade": {"omega_r": 0.158392, "vt_out": 0.136453}}
    rows = suite.agree_rows(item, measured, {e: "" for e in measured})
    assert len(rows) == 3 * 2 and all(r.check == AGREE for r in rows)
    by = {(r.engine, r.against, r.quantity): r for r in rows}
    assert by[("liggghts", "reference", "omega_r")].passed
    assert by[("liggghts", "reference", "omega_r")].rel_error == pytest.approx(0.004, rel=0.01)
    bad = by[("liggghts", "yade", "omega_r")]
    assert not bad.passed and bad.rel_error == pytest.approx(0.0300, abs=2e-4)
    assert "liggghts vs yade" in line(bad) and line(bad).endswith("NO")
    # an engine whose run failed: the pair fails and says why
    failed = suite.agree_rows(item, {"liggghts": measured["liggghts"], "yade": {}},
                              {"liggghts": "", "yade": "timeout: 300 s"})
    assert [r.passed for r in failed] == [False, False]
    assert all("yade: timeout" in r.note for r in failed)
    assert suite.agree_rows(item, {"liggghts": measured["liggghts"]}, {"liggghts": ""}) == []


def test_agree_rows_pair_engines_on_the_same_tangential_history():
    """YADE keeps the incremental Mindlin history, LIGGGHTS the total one: they are compared
    only with a partner on their own law (the reference run in it), never with each other."""
    item = suite.item("co4-tan0.2")
    measured = {"liggghts": {"omega_r": 0.16322, "vt_out": 0.134614},
                "reference": {"omega_r": 0.16322, "vt_out": 0.134614},
                "yade": {"omega_r": 0.158392, "vt_out": 0.136453},
                "reference/incremental": {"omega_r": 0.158450, "vt_out": 0.136520}}
    history = {"liggghts": "total", "reference": "total", "yade": "incremental",
               "reference/incremental": "incremental"}
    rows = suite.agree_rows(item, measured, {e: "" for e in measured}, history)
    agree = {(r.engine, r.against) for r in rows if r.check == AGREE}
    assert agree == {("liggghts", "reference"), ("reference/incremental", "yade")}
    assert all(r.passed for r in rows if r.check == AGREE)
    # the two pairs of engines (not twin runs) across the laws: their gap, never judged
    gaps = [r for r in rows if r.check == LAW_GAP]
    assert len(gaps) == 2 * 2 and all(r.note.endswith("Mindlin history") for r in gaps)
    by = {(r.engine, r.against, r.quantity): r for r in gaps}
    assert by[("liggghts", "yade", "omega_r")].rel_error == pytest.approx(0.0300, abs=2e-4)
    assert "  info  (total vs incremental" in line(by[("liggghts", "yade", "omega_r")])
    # the same values on one law (no history given) fail across the formulations
    assert not all(r.passed for r in suite.agree_rows(item, measured, {e: "" for e in measured}))


def test_an_engine_with_two_histories_partners_the_others(monkeypatch, tmp_path):
    """run_suite runs the reference (which keeps either history) once more in YADE's, and
    pairs every engine with those on its own law; the measurement is stubbed (no engine):
    spin 0.163 on the total history, 0.158 on the incremental one."""
    from granbench.engines import get_engine

    asked = []

    def fake(engine, item, rundir, timeout_s):
        h = item.params.tangential_history
        asked.append((engine.name, h))
        own = engine.descriptor.tangential_history[0] if h == "native" else h
        v = 0.163 if own == "total" else 0.158
        return {"omega_r": v, "vt_out": v, "restitution": 0.98}, ""

    monkeypatch.setattr(suite, "_measure_run", fake)
    engines = (get_engine(n) for n in ("liggghts", "yade", "reference"))  # a generator
    rows = suite.run_suite(engines, tmp_path, ["co4-tan0.2"])
    assert ("reference", "incremental") in asked
    assert ("liggghts", "incremental") not in asked and ("yade", "total") not in asked
    agree = {(r.engine, r.against) for r in rows if r.check == AGREE}
    assert agree == {("liggghts", "reference"), ("reference/incremental", "yade")}
    assert all(r.passed for r in rows if r.check == AGREE)
    gaps = {(r.engine, r.against) for r in rows if r.check == LAW_GAP}
    assert ("liggghts", "yade") in gaps and ("reference", "yade") in gaps


def test_engines_declare_the_tangential_history_they_keep():
    from granbench.engines import ENGINES, get_engine

    for name in ENGINES:
        kept = get_engine(name).descriptor.tangential_history
        assert kept and set(kept) <= {"total", "incremental"}, name
    assert get_engine("yade").descriptor.tangential_history == ("incremental",)
    assert get_engine("liggghts").descriptor.tangential_history == ("total",)
    assert set(get_engine("reference").descriptor.tangential_history) == {"total",
                                                                            "incremental"}


def test_an_engine_refuses_a_history_it_cannot_keep(tmp_path):
    import dataclasses

    from granbench.engines import get_engine
    from granbench.errors import InputError
    from granbench.pipeline import render_deck
    from granbench.verify.cases import impact_context

    p = dataclasses.replace(suite.item("co4-tan0.2").params, tangential_history="incremental")
    with pytest.raises(InputError, match="tangential_history.*liggghts"):
        render_deck(get_engine("liggghts"), "impact", impact_context(p), tmp_path, {})
    assert not any(tmp_path.iterdir())  # refused before anything was written


def test_verify_json_rows_carry_their_check(tmp_path, capsys):
    out = tmp_path / "verify.json"
    assert main(["verify", "--engine", "reference", "--case", "co4-tan0.2",
                 "--json", str(out), "--workdir", str(tmp_path / "w")]) == 0
    text = capsys.readouterr().out
    rows = json.loads(out.read_text())
    assert [(r["quantity"], r["check"]) for r in rows] == [("omega_r", UPPER),
                                                           ("vt_out", UPPER)]
    for r in rows:  # the reference's spin is far below its bound: a pass, with no "error"
        assert r["passed"] and r["rel_error"] is None and r["value"] <= r["limit"]
    assert "<=" in text and "need two engines" in text


def test_rocking_period_is_read_from_interpolated_zero_crossings():
    import numpy as np
    import pandas as pd

    from granbench.verify import measure

    t = np.linspace(0.0, 0.01, 401)
    x = 3e-6 + 1e-8 * np.exp(-50.0 * t) * np.cos(2 * np.pi * t / 1.17e-3 + 0.3)
    df = pd.DataFrame({"time": t, "x": x, "vx": np.gradient(x, t)})
    assert measure.rocking_period(df) == pytest.approx(1.17e-3, rel=2e-3)
    with pytest.raises(measure.MeasureError):
        measure.rocking_period(df.assign(x=3e-6 + 1e-9 * t))

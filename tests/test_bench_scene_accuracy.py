"""The scene-level accuracy benchmark: its aggregation on hand-made tables (paired and
re-prepared knobs, a failed run, a tilt that never avalanched, both rules for a good value),
its knob definitions, its command line, and the quick configuration on the real LIGGGHTS
(tilt and point-load, about 20 s)."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from granbench.bench import scene_accuracy as sa
from granbench.bench import scene_knobs as sk
from granbench.bench.__main__ import main
from granbench.engines.liggghts import ENGINE as LIGGGHTS
from granbench.scenes.bed import BedParams
from granbench.scenes.point_load import BED_FIELDS

PAIRED = sk.Knob("timestep_fraction", (0.2, 0.1, 0.05), 0.05, paired=True)
UNPAIRED = sk.Knob("young_pa", (1e6, 1e7, 3e7), 3e7, paired=False)


def row(knob: sk.Knob, value: Any, seed: int, q: float, wall: float, status: str = "ok"
        ) -> dict[str, Any]:
    return {"scene": "tilt", "engine": "liggghts", "quantity": "theta_a_deg",
            "knob": knob.name, "value": value, "seed": seed, "status": status,
            "quantity_value": q if status == "ok" else math.nan, "wall_s": wall,
            "prepare_wall_s": 0.0, "shared": False}


def summary(rows: list[dict[str, Any]], knob: sk.Knob, default: Any) -> dict[str, Any]:
    return sa.summarise_knob(rows, knob, default, "tilt", "theta_a_deg", "liggghts")


def point(s: dict[str, Any], value: Any) -> dict[str, Any]:
    return next(p for p in s["points"] if p["value"] == value)


# packings whose theta_a scatters by degrees: the pairing must cancel it
PACKINGS = [25.0, 30.0, 33.0, 28.0]


def paired_table() -> list[dict[str, Any]]:
    rows = []
    for seed, q in enumerate(PACKINGS):
        rows.append(row(PAIRED, 0.05, seed, q, 4.0))
        rows.append(row(PAIRED, 0.1, seed, q + 0.1 + 0.01 * seed, 2.0))  # 0.1..0.13 high
        # 0.2: accurate on seeds 0 and 1, never avalanched on seed 2, blew up on seed 3
        if seed < 2:
            rows.append(row(PAIRED, 0.2, seed, q + 0.05, 1.0))
    rows.append(row(PAIRED, 0.2, 2, math.nan, 1.5))
    rows.append(row(PAIRED, 0.2, 3, math.nan, 0.2, status="unstable"))
    return rows


def test_paired_errors_failed_and_nan_runs() -> None:
    s = summary(paired_table(), PAIRED, default=0.1)
    ref, mid, coarse = point(s, 0.05), point(s, 0.1), point(s, 0.2)
    assert s["paired"] and s["reference_value"] == pytest.approx(sum(PACKINGS) / 4)
    # the reference against itself: exactly 0 with no error
    assert ref["error"] == 0.0 and ref["sem"] == 0.0 and ref["resolution"] == 0.0
    # paired: the mean of the differences, whose spread (0.01 per seed) is all the SE
    assert mid["error"] == pytest.approx(0.115)
    diffs = [0.1 + 0.01 * k for k in range(4)]
    sd = math.sqrt(sum((d - 0.115) ** 2 for d in diffs) / 3)
    assert mid["sem"] == pytest.approx(sd / 2)
    assert mid["rel_error"] == pytest.approx(0.115 / s["reference_value"])
    assert mid["resolution"] == pytest.approx(2 * mid["sem"] / s["reference_value"])
    # the failed run and the NaN theta_a are counted, never used as values
    assert (coarse["n_ok"], coarse["n_failed"], coarse["n_nan"]) == (2, 1, 1)
    assert coarse["n_pairs"] == 2 and coarse["error"] == pytest.approx(0.05)
    assert coarse["statuses"] == {"ok": 3, "unstable": 1}
    assert coarse["wall_s"] == pytest.approx((1.0 + 1.0 + 1.5) / 3)  # ok runs only
    # 0.2 is cheaper and more accurate than 0.1 on the runs that worked, but a value that
    # fails is neither on the front nor good
    assert s["pareto_values"] == [0.1, 0.05] and 0.2 not in s["good_values"]
    # 0.1: 0.4 % off with a resolution of 0.04 %: good by the 1 % rule, at half the cost
    assert s["good_values"] == [0.1, 0.05]
    assert (s["cheapest_value"], s["rule"]) == (0.1, "1pct")
    assert s["default_cost_ratio"] == pytest.approx(1.0) and s["meets_target"]


def test_paired_reference_failure_drops_that_pair_only() -> None:
    rows = [r for r in paired_table() if not (r["value"] == 0.05 and r["seed"] == 0)]
    rows.append(row(PAIRED, 0.05, 0, math.nan, 9.0, status="timeout"))
    s = summary(rows, PAIRED, default=0.1)
    mid = point(s, 0.1)
    assert mid["n_pairs"] == 3 and mid["error"] == pytest.approx(0.12)
    assert point(s, 0.05)["n_failed"] == 1
    assert s["reference_value"] == pytest.approx(sum(PACKINGS[1:]) / 3)
    # the default is still good, the reference itself (which failed once) is not
    assert s["good_values"] == [0.1] and s["meets_target"]


def test_unpaired_errors_and_the_best_reachable_rule() -> None:
    rows = []
    for seed in range(4):
        rows.append(row(UNPAIRED, 3e7, seed, [29.0, 31.0, 30.0, 30.0][seed], 10.0))
        rows.append(row(UNPAIRED, 1e7, seed, [28.0, 32.0, 30.5, 29.5][seed], 6.0))
        rows.append(row(UNPAIRED, 1e6, seed, [35.0, 36.0, 34.0, 35.0][seed], 2.0))
    s = summary(rows, UNPAIRED, default=1e7)
    assert not s["paired"]
    ref, mid, soft = point(s, 3e7), point(s, 1e7), point(s, 1e6)
    assert ref["error"] == 0.0 and ref["sem"] == 0.0
    assert mid["n_pairs"] is None and mid["error"] == pytest.approx(0.0)
    m_r, s_r = sa.mean_sem([29.0, 31.0, 30.0, 30.0])
    m_m, s_m = sa.mean_sem([28.0, 32.0, 30.5, 29.5])
    assert mid["sem"] == pytest.approx(math.hypot(s_r, s_m))
    assert soft["error"] == pytest.approx(35.0 - 30.0)
    # 1 % of 30 deg is not resolved (2 SE ~ 3 %): the best bound is the default's own, so it
    # is good as the best reachable; 1e6 (17 % off, a measured bias) is not good however cheap
    assert mid["resolution"] > sk.TARGET
    assert s["best_bound"] == pytest.approx(mid["rel_error"] + mid["resolution"])
    assert s["good_values"] == [1e7, 3e7]
    assert (s["cheapest_value"], s["rule"]) == (1e7, "best_reachable")
    assert s["pareto_values"] == [1e6, 1e7, 3e7]  # 3e7 ties 1e7 on error: not dominated
    assert s["meets_target"]


def test_default_that_is_not_good_misses_the_target_even_when_cheaper() -> None:
    rows = [r for r in paired_table() if r["value"] != 0.2]
    rows = [{**r, "quantity_value": r["quantity_value"] + 1.0} if r["value"] == 0.1 else r
            for r in rows]  # the default 3-4 % off with a tiny SE
    s = summary(rows, PAIRED, default=0.1)
    assert s["cheapest_value"] == 0.05 and s["default_cost_ratio"] == pytest.approx(0.5)
    assert not s["default_good"] and not s["meets_target"]


def test_no_reference_run_no_cheapest_value() -> None:
    rows = [r if r["value"] != 0.05 else {**r, "status": "engine_crash",
                                          "quantity_value": math.nan}
            for r in paired_table()]
    s = summary(rows, PAIRED, default=0.1)
    assert math.isnan(s["reference_value"]) and s["cheapest_value"] is None
    assert s["rule"] is None and not s["meets_target"]


def test_pareto_front() -> None:
    pts = [{"value": 1, "wall_s": 1.0, "rel_error": 0.1},
           {"value": 2, "wall_s": 2.0, "rel_error": 0.01},
           {"value": 3, "wall_s": 3.0, "rel_error": 0.05},  # dominated by 2
           {"value": 4, "wall_s": 4.0, "rel_error": 0.0},
           {"value": 5, "wall_s": 0.5, "rel_error": math.nan}]
    assert sa.pareto(pts) == [1, 2, 4]


@pytest.mark.parametrize("size", ["full", "quick"])
def test_knob_definitions(size: str) -> None:
    specs = sk.specs(size, list(sa.SCENES))
    # drag and slider have a full configuration only (on the scene tests' small beds)
    assert [s.scene for s in specs] == (["tilt", "point-load"] if size == "quick"
                                        else ["tilt", "point-load", "drag", "slider"])
    bed = {f.name for f in dataclasses.fields(BedParams)}
    bed_keys = {"tilt": bed, "drag": bed, "slider": bed, "point-load": set(BED_FIELDS)}
    for spec in specs:
        for knob in spec.knobs:
            assert spec.default(knob) in knob.values and knob.reference in knob.values
            # a knob re-prepares the packing exactly when it is part of the packing's key
            # (the time step and the skin are, but pairing keeps the packing prepared at the
            # default)
            if knob.name not in ("timestep_fraction", "skin_d"):
                assert knob.paired == (knob.name not in bed_keys[spec.scene]), knob
            for value in knob.values:
                spec.params(1, knob, value)  # every value is a valid scene
    if size == "quick":
        assert all(len(s.knobs) == 1 and len(s.knobs[0].values) == 2 for s in specs)
    else:
        tilt, point_load, drag, slider = specs
        # every quantity: the time step and the skin; the 3D beds: stiffness, restitution,
        # depth and width too; plus each scene's own rates
        common = {"timestep_fraction", "skin_d"}
        bed3d = common | {"young_pa", "restitution", "depth_d", "width_d"}
        assert {k.name for k in drag.knobs} == bed3d | {"speed_sqrt_gd"}
        assert {k.name for k in slider.knobs} == bed3d
        assert {k.name for k in tilt.knobs} == bed3d | {"rate_deg_s", "theta_start_deg",
                                                        "rolling_friction"}
        assert {k.name for k in point_load.knobs} == common | {"p_star_rate", "n_disks"}
        layer = point_load.params(0, point_load.knobs[2], 4000)  # the paper's layer
        assert layer.width_d == sk.PAPER_WIDTH_D


@pytest.mark.parametrize("argv", [["stability", "--scene", "tilt"],
                                  ["accuracy", "--scene", "tilt", "--seeds", "0"]])
def test_bad_scene_options_are_refused(argv: list[str], capsys) -> None:
    assert main(argv) == 2
    assert "--s" in capsys.readouterr().err


@pytest.mark.liggghts
@pytest.mark.skipif(LIGGGHTS.locate() is None, reason="liggghts not installed")
def test_quick_scene_accuracy_on_liggghts(tmp_path: Path) -> None:
    out, work = tmp_path / "out", tmp_path / "work"
    assert main(["accuracy", "--scene", "all", "--quick", "--engine", "liggghts",
                 "--out", str(out), "--work", str(work)]) == 0
    table = pd.read_csv(out / "scene_accuracy.csv")
    doc = json.loads((out / "scene_accuracy.json").read_text())
    png = (out / "scene_accuracy.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000

    specs = sk.specs("quick", list(sa.SCENES))
    expected = {(s.scene, k.name, float(v), seed) for s in specs for k in s.knobs
                for v in k.values for seed in range(sk.QUICK_SEEDS)}
    got = {(r.scene, r.knob, float(r.value), int(r.seed)) for r in table.itertuples()}
    assert got == expected and len(table) == len(expected)
    assert (table.status == "ok").all() and (table.engine == "liggghts").all()
    # paired: one packing per seed and scene, prepared once (the bed cache holds 2 + 2)
    assert len(list((work / "cache" / "beds").glob("*.csv"))) == 2 * sk.QUICK_SEEDS
    assert (table[~table.shared].prepare_wall_s == 0.0).all()
    assert (table.groupby(["scene", "seed"]).n_grains.nunique() == 1).all()

    for key in ("configuration", "target", "seeds", "base", "engines", "load_before",
                "load_after", "wall_s", "summary"):
        assert key in doc, key
    assert doc["configuration"] == "quick" and doc["seeds"] == sk.QUICK_SEEDS
    assert doc["engines"]["liggghts"].startswith("LIGGGHTS")
    assert {s["scene"] for s in doc["summary"]} == {"tilt", "point-load"}
    for s in doc["summary"]:
        for key in ("scene", "quantity", "engine", "knob", "paired", "default", "reference",
                    "reference_value", "reference_sem", "points", "pareto_values", "rule",
                    "cheapest_value", "cheapest_wall_s", "default_wall_s",
                    "default_cost_ratio", "meets_target"):
            assert key in s, key
        assert s["paired"] and s["rule"] in ("1pct", "best_reachable")
        ref = next(p for p in s["points"] if p["value"] == s["reference"])
        assert ref["error"] == 0.0 and ref["resolution"] == 0.0  # exactly, by pairing
        other = next(p for p in s["points"] if p["value"] != s["reference"])
        for key in ("value", "n_ok", "n_failed", "mean", "error", "rel_error", "rel_sem",
                    "resolution", "wall_s"):
            assert key in other, key
        # the summary's paired error is the mean of the per-seed differences in the table
        mine = table[(table.scene == s["scene"]) & (table.knob == s["knob"])]
        q = mine.pivot(index="seed", columns="value", values="quantity_value")
        diff = (q[other["value"]] - q[s["reference"]]).mean()
        assert other["error"] == pytest.approx(diff, abs=1e-12)
        assert other["n_ok"] == sk.QUICK_SEEDS and other["n_failed"] == 0


def test_a_cheap_value_hidden_by_its_noise_is_not_good() -> None:
    # the pattern of the full sweep: 0.1 tracks the reference within a few tenths of a degree
    # on every packing, 0.2 decorrelates (errors of +-2 deg with a mean near 0): its error is
    # not resolved, but neither is it shown small, so the cheapest GOOD value is 0.1
    rows = []
    for seed, q in enumerate(PACKINGS):
        rows.append(row(PAIRED, 0.05, seed, q, 4.0))
        rows.append(row(PAIRED, 0.1, seed, q + [0.4, -0.3, 0.6, 0.1][seed], 2.0))
        rows.append(row(PAIRED, 0.2, seed, q + [2.0, -2.5, 1.5, -1.0][seed], 1.0))
    s = summary(rows, PAIRED, default=0.1)
    coarse, mid = point(s, 0.2), point(s, 0.1)
    assert coarse["rel_error"] < coarse["resolution"]  # "indistinguishable" from 0 ...
    assert sa.bound(coarse) > sa.bound(mid)  # ... but shown to stay only under a wider bound
    assert s["best_bound"] == pytest.approx(sa.bound(mid)) and s["rule"] == "best_reachable"
    assert s["good_values"] == [0.1, 0.05] and s["cheapest_value"] == 0.1
    assert s["meets_target"] and s["default_cost_ratio"] == pytest.approx(1.0)

"""The slider scene on all three engines (reference, LIGGGHTS, YADE): the same small cases must
end in the same outcome class.

What is compared, and why the outcome class. Each engine prepares its own bed (its own
integrator settles the same poured cloud into another arrangement of the ~380 grains), and the
81-sphere plate meets that bed's bumps one by one. How far a plate goes before it stops is the
distance to the first hollow deep enough to hold it (measured 0.5-1.1 d for the heavy plate
across the engines), and when a sliding plate reaches l* depends on the bumps it rattled over
(0.20-0.38 s here): at this size both are a property of the particular bed, not of the contact
law, and even on one same bed they are chaotic (on the reference's 3 d bed the reference and
LIGGGHTS plates at 55 deg agreed to 0.1 mm for 0.14 s, then parted after a bump, one stuck,
one slid). Whether the plate slides or stops is what the physics fixes when the case is far
from its threshold: the heavy plate (P* = 5) at 10 deg stops on the free bed; on glued grains
the plate with the default contact friction (0.30, the paper's glued-bead friction 0.40)
stops at 8 deg and slides at 35 deg, and the frictionless one slides at 30 deg; a free bed
inclined to 55 deg fails by itself (bed_failed) and the frictionless plate followed 0.02 s only
is undecided. Those outcome classes are asserted here; distances and times are printed
(pytest -s) for the record.

Marked liggghts and yade; skipped unless both are installed. One cache for the module: each
engine's bed is prepared once and reused by its three cases (~2 min in all, most of it the
reference's and YADE's beds).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import pytest
from slider_checks import BED_FAIL_CASE, SLIDER_L_STAR

from granbench.engines import liggghts, reference, yade
from granbench.scenes.bed import prepare_bed
from granbench.scenes.run import run_scene
from granbench.scenes.slider import SliderParams

ENGINES = {"reference": reference.ENGINE, "liggghts": liggghts.ENGINE, "yade": yade.ENGINE}

pytestmark = [
    pytest.mark.liggghts,
    pytest.mark.yade,
    pytest.mark.skipif(liggghts.ENGINE.locate() is None, reason="liggghts not installed"),
    pytest.mark.skipif(yade.ENGINE.locate() is None, reason="yade (python3 + yade-double) "
                       "missing"),
]

# the engines' own slider tests' small case (tests/test_*_scenes.py); depth 4 d as YADE's
SLIDER = dict(length_d=12.0, width_d=8.0, depth_d=4.0, diameter_m=6e-3, young_pa=5e6,
              sigma_star=9.0, max_time_s=0.5, l_star=SLIDER_L_STAR, shallow_ok=True)


def at_once(theta: float) -> dict[str, float]:
    """Glued grains cannot creep: gravity turns to theta at once, no rest, no incline."""
    return dict(theta_a_deg=theta, delta_theta_deg=0.0, theta_start_deg=theta,
                incline_rest_s=0.0)


# name: (overrides, glued bed, expected outcome). The heavy plate is followed up to 1 s: YADE's
# stopped at 0.49 s, too close to 0.5 s to tell from time running out.
CASES: dict[str, tuple[dict[str, float], bool, str]] = {
    "heavy-10deg": (dict(theta_a_deg=28.0, delta_theta_deg=18.0, p_star=5.0, max_time_s=1.0),
                    False, "stopped"),
    "glued-8deg": (dict(**at_once(8.0), sigma_star=16.0, max_time_s=1.0), True, "stopped"),
    "glued-35deg": (dict(**at_once(35.0), sigma_star=16.0, max_time_s=1.0), True, "slid"),
    "glued-30deg-mu0": (dict(**at_once(30.0), slider_friction=0.0), True, "slid"),
    "bed-55deg": (BED_FAIL_CASE, False, "bed_failed"),
    "glued-30deg-mu0-0.02s": (dict(**at_once(30.0), slider_friction=0.0, max_time_s=0.02),
                              True, "undecided"),
}
TIMEOUT_S = 300.0


def _run(engine, p: SliderParams, glued: bool, out: Path) -> dict[str, Any]:
    # glued: the prepared bed with every grain frozen, only the plate moves
    r = run_scene("slider", engine, dataclasses.replace(p, glued=glued), out, timeout_s=TIMEOUT_S)
    assert r.run.ok, f"{engine.name}: {r.run.message}\n{r.run.log_tail}"
    return {**r.summary, "t_end": float(r.tables["series"].time.iloc[-1])}


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    """{engine: {case: summary + t_end + wall_s, "bed_wall_s": s}}, every run done once."""
    root = tmp_path_factory.mktemp("cross-engine")
    out: dict[str, dict[str, Any]] = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRANBENCH_CACHE", str(root / "cache"))
        for name, engine in ENGINES.items():
            row: dict[str, Any] = {}
            t0 = time.perf_counter()
            bed = prepare_bed(engine, SliderParams(**SLIDER), root / name / "bed", TIMEOUT_S)
            assert bed.run.ok, f"{name}: {bed.run.message}\n{bed.run.log_tail}"
            row["bed_wall_s"] = time.perf_counter() - t0
            for case, (over, glued, _) in CASES.items():
                t0 = time.perf_counter()
                s = _run(engine, SliderParams(**{**SLIDER, **over}), glued, root / name / case)
                row[case] = {**s, "wall_s": time.perf_counter() - t0}
            out[name] = row
    print("\nslider cross-engine (outcome, distance, time at the end, wall):")
    for name, row in out.items():
        cells = [f"bed {row['bed_wall_s']:.1f} s"] + [
            f"{case}: {row[case]['outcome']} {row[case]['distance_d']:.2f} d "
            f"{row[case]['t_end']:.3f} s ({row[case]['wall_s']:.1f} s)" for case in CASES]
        print(f"  {name:9s} " + "; ".join(cells))
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_same_outcome_class_on_every_engine(results: dict[str, dict[str, Any]], case: str
                                            ) -> None:
    expected = CASES[case][2]
    got = {name: row[case]["outcome"] for name, row in results.items()}
    detail = {name: (row[case]["outcome"], round(row[case]["distance_d"], 2))
              for name, row in results.items()}
    assert set(got.values()) == {expected}, f"{case}: {detail}"
    for name, row in results.items():
        s = row[case]
        max_time = CASES[case][0].get("max_time_s", SLIDER["max_time_s"])
        if expected in ("slid", "bed_failed"):  # ended at its criterion, before max_time
            assert s["t_end"] < max_time, (name, s)
        elif expected == "stopped":  # within a couple of grains (the first hollow that holds it)
            assert 0.0 <= s["distance_d"] < 2.0, (name, s)
        else:  # undecided: ran to max_time, short of l*
            assert s["t_end"] > 0.5 * max_time and s["distance_d"] < SLIDER_L_STAR, (name, s)

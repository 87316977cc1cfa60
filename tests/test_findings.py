"""`granbench findings` and the packed store on synthetic studies with a known answer, the slider
outcome classes from series, and phi counting decided runs only (no engine)."""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granbench.cli import main
from granbench.scenes.slider import SliderParams, slider_outcome
from granbench.study.analysis import sliding_probability
from granbench.study.findings import from_study
from granbench.study.store import Store

D = 2.2e-3
P_GRID = [0.1, 0.3, 1.0, 3.0, 10.0]
# a bounded window: phi is 1 at P* 0.3 - 1 and 0 at the ends, at every Delta-theta
WINDOW = {0.1: 0.0, 0.3: 1.0, 1.0: 1.0, 3.0: 0.0, 10.0: 0.0}
TRACK = 0.5  # track depth / (P* d) of every run


def _record(i: int, kind: str, point: dict, summary: dict, seed: int, status: str = "ok"
            ) -> dict:
    return {"id": f"{kind}{i:05d}", "kind": kind, "engine": "liggghts",
            "engine_version": "3.8.0", "status": status, "point": point,
            "params": {"seed": seed}, "summary": summary, "wall_s": 1.0, "message": "",
            "log_tail": ""}


def synthetic_study(root: Path, packings: int = 8, extra_undecided: int = 0) -> Store:
    """A slider study whose answer is known: WINDOW (deterministic), tracks TRACK P* d, theta_a
    30 deg on every packing; `extra_undecided` undecided and as many bed_failed runs at the
    lightest P* (they must change nothing but the counts)."""
    root.mkdir(parents=True, exist_ok=True)
    spec = {"name": "synthetic", "scene": "slider", "engines": ["liggghts"],
            "engine": "liggghts", "repeats": packings, "theta_a": "tilt",
            "fixed": {"diameter_m": D, "sigma_star": 30.0},
            "grid": {"delta_theta_deg": [2.0, 5.0], "p_star": P_GRID}}
    (root / "study.json").write_text(json.dumps(spec))
    store = Store(root)
    i = 0
    for s in range(packings):
        store.put(_record(i := i + 1, "tilt", {}, {"theta_a_deg": 30.0}, s))
        for dt in (2.0, 5.0):
            for p in P_GRID:
                out = "slid" if WINDOW[p] else "stopped"
                store.put(_record(i := i + 1, "slider", {"delta_theta_deg": dt, "p_star": p},
                                  {"outcome": out, "track_depth_m": TRACK * p * D,
                                   "distance_d": 10.0 if out == "slid" else 1.0}, s))
    for k in range(extra_undecided):
        for out in ("undecided", "bed_failed"):
            store.put(_record(i := i + 1, "slider", {"delta_theta_deg": 2.0, "p_star": 0.1},
                              {"outcome": out, "track_depth_m": 0.0}, k))
    return store


def test_findings_recover_the_known_window_track_and_arrest(tmp_path):
    synthetic_study(tmp_path / "s")
    f = from_study(tmp_path / "s")
    for w in f["window"]:
        assert w["bounded"] and w["phi_max"] == 1.0
        assert w["p_light_lower"] < 0.01 and w["p_heavy_lower"] < 0.01
    for r in f["p_star_s"]:  # the flat top 0.3 - 1: its middle in log P*, not at an edge
        assert 0.3 <= r["p_star_s"] <= 1.0 and not r["at_edge"]
    assert f["track"]["ratio"] == pytest.approx(TRACK, rel=1e-9)
    for r in f["rim"]:  # phi falls from 1 (P* 1) to 0 (P* 3) through 0.4 at 10^0.6 log3
        assert r["kind"] == "crossing"
        assert r["arrest_p_star"] == pytest.approx(10 ** (0.6 * math.log10(3.0)), rel=1e-9)
        assert r["rim_derived"] > r["rim_published"]
    assert f["theta_a_deg"] == 30.0 and f["amontons"]["delta_theta_c_deg"] == pytest.approx(
        30.0 - math.degrees(math.atan(0.40)))


def test_a_swept_material_key_gets_its_own_findings_and_the_tracks_compared(tmp_path, capsys):
    """A grid sweeping the grains' stiffness: pooled, a window at one stiffness and none at
    the other would read as a half-full window; per value each is its own, and the tracks are
    compared per P* (the stiff grains here sink half as deep)."""
    root = tmp_path / "s"
    root.mkdir()
    (root / "study.json").write_text(json.dumps({
        "name": "stiff", "scene": "slider", "engine": "liggghts", "repeats": 4,
        "theta_a": 29.0, "fixed": {"diameter_m": D, "sigma_star": 30.0},
        "grid": {"young_pa": [1e7, 1e8], "delta_theta_deg": [5.0], "p_star": P_GRID}}))
    store, i = Store(root), 0
    rng = np.random.default_rng(0)
    for young, ratio in ((1e7, TRACK), (1e8, TRACK / 2)):
        for s in range(4):
            for p in P_GRID:
                out = "slid" if young == 1e7 and WINDOW[p] else "stopped"
                depth = ratio * p * D * (1 + 0.05 * rng.standard_normal())
                store.put(_record(i := i + 1, "slider", {"delta_theta_deg": 5.0, "p_star": p,
                                                         "young_pa": young},
                                  {"outcome": out, "track_depth_m": depth,
                                   "distance_d": 10.0 if out == "slid" else 1.0}, s))
    f = from_study(root)
    assert f["swept"] == ["young_pa"] and "window" not in f
    soft, stiff = f["by"]
    assert soft["values"] == {"young_pa": 1e7} and soft["window"][0]["bounded"]
    assert not stiff["window"][0]["bounded"] and stiff["window"][0]["phi_max"] == 0.0
    assert soft["track"]["ratio"] == pytest.approx(TRACK, rel=0.05)
    assert stiff["track"]["ratio"] == pytest.approx(TRACK / 2, rel=0.05)
    diff = {r["p_star"]: r for r in f["track_difference"]}
    assert diff[10.0]["ratio"] == pytest.approx(0.5, rel=0.1) and diff[10.0]["welch_p"] < 1e-3
    assert main(["findings", str(root)]) == 0
    text = capsys.readouterr().out
    assert "young_pa = 1e+07:" in text and "track depth at P* 10:" in text


def test_undecided_and_failed_beds_are_counted_apart_never_as_stopped(tmp_path):
    plain = from_study(synthetic_study(tmp_path / "a").root)
    noisy = from_study(synthetic_study(tmp_path / "b", extra_undecided=3).root)
    assert noisy["counts"]["undecided"] == 3 and noisy["counts"]["bed_failed"] == 3
    assert noisy["counts"]["n"] == plain["counts"]["n"]
    assert noisy["window"] == plain["window"]
    # every record ran 1 s: 8 tilts and 80 slider runs (half slid, half stopped), then the 6
    # extra runs by their own classes
    k = noisy["cost"]
    assert k["tilts"] == 8 and k["slider_runs"] == 86
    assert k["engine_hours"] == pytest.approx(94 / 3600) and k["tilt_hours"] == 8 / 3600
    assert k["hours_by_outcome"] == pytest.approx({"slid": 32 / 3600, "stopped": 48 / 3600,
                                                   "undecided": 3 / 3600,
                                                   "bed_failed": 3 / 3600})
    runs = pd.DataFrame([{"status": "ok", "p_star": 1.0, "outcome": o}
                         for o in ("slid", "undecided", "undecided", "bed_failed")])
    phi = sliding_probability(runs, ["p_star"]).iloc[0]
    assert (phi.n, phi.slid, phi.phi, phi.undecided, phi.bed_failed) == (1, 1, 1.0, 2, 1)


def test_pack_keeps_every_record_and_the_cli_reads_the_packed_form(tmp_path, capsys):
    store = synthetic_study(tmp_path / "s", packings=3)
    before = store.records()
    assert main(["pack", str(store.root)]) == 0
    assert not list(store.records_dir.glob("*.json"))
    packed = Store(store.root)
    assert packed.records() == [{**r} for r in before]
    assert all(packed.has(r["id"]) for r in before)
    assert sum(packed.counts().values()) == len(before)
    capsys.readouterr()
    assert main(["findings", str(store.root), "--json", str(tmp_path / "f.json")]) == 0
    text = capsys.readouterr().out
    assert "P*_s" in text and "track depth" in text
    doc = json.loads((tmp_path / "f.json").read_text())
    assert set(doc) >= {"window", "p_star_s", "track", "rim", "amontons"}


def test_findings_refuse_a_directory_that_is_not_a_slider_study(tmp_path, capsys):
    assert main(["findings", str(tmp_path)]) == 2
    assert "no study.json" in capsys.readouterr().err


def _series(xs, t_end, bed=0.0, dt=0.005):
    t = np.arange(len(xs)) * dt
    t = t * (t_end / t[-1]) if t[-1] else t
    return pd.DataFrame({"time": t, "x": xs, "y": 0.0, "z": 0.01, "vx": 0.0, "vy": 0.0,
                         "vz": 0.0, "bed_disp": np.linspace(0.0, bed, len(xs))})


@pytest.mark.parametrize("xs, t_end, bed, expected", [
    (np.linspace(0, 11 * D, 50), 0.3, 0.0, "slid"),        # moved l* = 10 d
    (np.linspace(0, 2 * D, 50), 0.3, 0.0, "stopped"),      # ended early: the criterion held
    (np.linspace(0, 2 * D, 50), 3.0, 0.0, "undecided"),    # ran to max_time_s = 3 s
    (np.linspace(0, 11 * D, 50), 0.3, 0.6 * D, "bed_failed"),  # the bed moved 0.6 d > 0.5 d
])
def test_slider_outcome_classes(xs, t_end, bed, expected):
    p = SliderParams(diameter_m=D)
    assert slider_outcome(_series(xs, t_end, bed), p, 0.0)["outcome"] == expected


def test_a_flat_phi_has_no_maximum_to_locate():
    from granbench.study.findings import findings, lines

    runs = pd.DataFrame([{"status": "ok", "seed": s, "delta_theta_deg": 4.0, "p_star": p,
                          "outcome": "slid", "track_depth_m": 0.0, "distance_d": 10.0}
                         for s in range(4) for p in P_GRID])
    f = findings(runs, 29.0, 30.0, 0.4, D)
    assert f["p_star_s"][0]["flat"] and not f["window"][0]["bounded"]
    assert f["rim"][0]["kind"] == "above_grid"
    assert any("no maximum" in line for line in lines(f))


def test_l_star_is_judged_by_the_plates_that_still_stop_near_it():
    """Every stopped plate stopped before l* by construction, so its percentiles say nothing;
    the plates still moving at 0.8 l* that stop before l* do. Stops that end at 3 d pass;
    the same stops spread up to l* fail, although their 95th percentile is below l* too."""
    from granbench.study.travel import travel

    def runs(stops):
        rows = [{"status": "ok", "outcome": "stopped", "distance_d": d} for d in stops]
        rows += [{"status": "ok", "outcome": "slid", "distance_d": 10.0}] * 40
        return pd.DataFrame(rows)

    early = travel(runs(np.linspace(0.5, 3.0, 40)), 10.0)
    # 0 of 40 past 8 d stopped, but 40 plates cannot put the interval under 5 %
    assert early["l_star_ok"] is None and early["late_stops"] == 0
    assert early["passed_late"] == 40 and early["late_hi"] > 0.05
    more = travel(pd.concat([runs(np.linspace(0.5, 3.0, 40))] * 3), 10.0)
    assert more["l_star_ok"] is True and more["late_hi"] < 0.05  # 0 of 120
    late = travel(runs(np.linspace(0.5, 9.9, 40)), 10.0)
    assert late["q95_d"] < 10.0  # what the old rule read: it could not fail
    assert not late["l_star_ok"] and late["late_stops"] == 8
    assert late["late_fraction"] == pytest.approx(8 / 48)
    assert late["late_lo"] < 8 / 48 < late["late_hi"]


def test_phi_at_a_shorter_l_star_comes_from_each_runs_travel():
    from granbench.study.travel import phi_by_travel

    rows = [{"status": "ok", "outcome": "stopped", "distance_d": d, "delta_theta_deg": 10.0}
            for d in (1.0, 6.0, 8.0, 9.0)]
    rows += [{"status": "ok", "outcome": "slid", "distance_d": 10.0,
              "delta_theta_deg": 10.0}] * 4
    rows += [{"status": "ok", "outcome": "undecided", "distance_d": 3.0,
              "delta_theta_deg": 10.0}]  # not decided: in no phi
    (r,) = phi_by_travel(pd.DataFrame(rows), 10.0)
    assert r["n"] == 8
    assert r["phi"] == {"5": 7 / 8, "7.5": 6 / 8, "10": 4 / 8}
    assert r["slid"] == {"5": 7, "7.5": 6, "10": 4}


def test_the_stopping_rate_is_recovered_from_censored_travels():
    """Plates that stop after an exponential travel (rate 0.05 per d beyond 2 d), cut at
    l* = 20 d: the constant-rate fit gets the rate back inside its interval, the late fit
    agrees, and phi at the paper's box length follows from it; no stops give rate 0 with a
    finite upper bound."""
    from granbench.study.travel import PAPER_BOX_M, stopping_rate

    rng = np.random.default_rng(5)
    dist = 2.0 + rng.exponential(1 / 0.05, 400)
    rows = [{"status": "ok", "delta_theta_deg": 10.0, "outcome": "stopped" if d < 20 else "slid",
             "distance_d": min(d, 20.0)} for d in dist]
    rows += [{"status": "ok", "delta_theta_deg": 4.0, "outcome": "slid", "distance_d": 20.0}
             for _ in range(30)]
    r4, r10 = stopping_rate(pd.DataFrame(rows), 20.0, 2.2e-3)
    assert r10["rate_lo"] < 0.05 < r10["rate_hi"] and r10["rate"] == pytest.approx(0.05, rel=0.2)
    assert r10["rate_lo_late"] < 0.05 < r10["rate_hi_late"]
    box = PAPER_BOX_M / 2.2e-3
    assert r10["phi_box"] == pytest.approx(math.exp(-r10["rate"] * (box - 2.0)))
    assert r10["phi_box_lo"] < r10["phi_box"] < r10["phi_box_hi"]
    assert r4["stops"] == 0 and r4["rate"] == 0.0 and 0 < r4["rate_hi"] < 0.01
    assert r4["phi_box"] == 1.0 and r4["phi_box_lo"] < 1.0


def test_travel_measures_refuse_what_they_cannot_judge():
    from granbench.study.travel import stopping_rate, travel

    no_distance = pd.DataFrame([{"status": "ok", "outcome": "slid"}] * 5)
    assert travel(no_distance, 10.0)["l_star_ok"] is None
    rows = pd.DataFrame([{"status": "ok", "outcome": "stopped", "distance_d": 0.5,
                          "delta_theta_deg": 14.0}] * 4)
    (r,) = stopping_rate(rows, 10.0, 2.2e-3)  # nobody got past 2 d
    assert r["moving"] == 0 and math.isnan(r["rate"]) and math.isnan(r["rate_lo"])
    assert (r["phi_box"], r["phi_box_lo"], r["phi_box_hi"]) == (0.0, 0.0, 0.0)
    assert stopping_rate(rows, 1.5, 2.2e-3) == []  # l* inside the start-up: no rate

"""Drag friction: the steady-state rule and profiles of drag_outcome on synthetic series, and
mu(P*), its minimum, the ends test, the transient and the speed check on synthetic stores
whose answer is known (no engine)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granbench.cli import main
from granbench.scenes.drag import SERIES, DragParams, drag_outcome
from granbench.scenes.grains import GRAVITY
from granbench.study import friction
from granbench.study.store import Store

P_GRID = [0.05, 0.1, 0.3, 0.6, 1.0, 2.0, 5.0, 20.0]
D = 2.2e-3


def true_mu(p: float, p_min: float = 0.6) -> float:
    return 0.35 + 0.05 * (math.log10(p) - math.log10(p_min)) ** 2


# --- drag_outcome on a synthetic series -----------------------------------------------------

def _series(p: DragParams, force_ratio, sink_d=lambda x: 0.0) -> pd.DataFrame:
    """A drag series at V with the drive force given as a ratio of the weight against the
    travel in d; 3 settle samples first (time < 0)."""
    d, v = p.diameter_m, p.speed_m_s
    weight = p.mass_kg * GRAVITY
    ds = d / p.samples_per_d
    n = int(round((p.transient_d + p.measure_d) * p.samples_per_d)) + 2
    x = np.arange(n) * ds
    rows = [dict(time=-k * ds / v, x=0.0, y=0.0, z=0.01, vx=0.0, vy=0.0, vz=0.0,
                 fx_drive=0.0, fz_contact=weight) for k in (3, 2, 1)]
    for xi in x:
        mid = max(xi - 0.5 * ds, 0.0) / d
        rows.append(dict(time=xi / v, x=xi, y=0.0, z=0.01 + sink_d(xi / d) * d, vx=v, vy=0.0,
                         vz=0.0, fx_drive=force_ratio(mid) * weight, fz_contact=weight))
    return pd.DataFrame(rows)[list(SERIES)]


P = DragParams(transient_d=2.5, measure_d=30.0, n_windows=6)


def test_a_steady_drag_gives_its_mu_and_per_d_profiles():
    rng = np.random.default_rng(1)
    noise = rng.normal(0.0, 0.05, 2000)
    s = _series(P, lambda x: 0.42 + noise[int(x * 20) % 2000] + (0.3 if x < 2 else 0.0),
                lambda x: -0.01 * min(x, 5.0))
    out = drag_outcome(s, P, 0.01)
    assert out["outcome"] == "steady"
    assert out["mu"] == pytest.approx(0.42, abs=0.01)
    assert abs(out["mu_drift"]) < P.steady_drift_mu
    prof = out["mu_profile"]
    assert len(prof) == 33  # one value per d of travel, start-up included
    assert prof[0] == pytest.approx(0.72, abs=0.05) and prof[10] == pytest.approx(0.42, abs=0.05)
    assert out["sink_profile_d"][20] == pytest.approx(-0.05, abs=1e-3)


def test_a_drag_whose_force_still_grows_is_undecided():
    s = _series(P, lambda x: 0.2 + 0.01 * x)  # +0.3 over the 30 d measured: no steady state
    out = drag_outcome(s, P, 0.01)
    assert out["outcome"] == "undecided"
    assert out["mu_drift"] == pytest.approx(0.30, abs=0.01) and out["mu_drift_p"] < 0.05
    # the same growth within the tolerance is steady
    loose = DragParams(transient_d=2.5, measure_d=30.0, n_windows=6, steady_drift_mu=0.5)
    assert drag_outcome(s, loose, 0.01)["outcome"] == "steady"


def test_a_drag_cut_short_is_undecided():
    s = _series(P, lambda x: 0.4)
    short = s[s.x <= 20 * P.diameter_m]
    assert drag_outcome(short, P, 0.01)["outcome"] == "undecided"


# --- the study's findings on a synthetic store -------------------------------------------------

def _record(i: int, point: dict, summary: dict, seed: int, status: str = "ok") -> dict:
    return {"id": f"drag{i:05d}", "kind": "drag", "engine": "liggghts",
            "engine_version": "3.8.0", "status": status, "point": point,
            "params": {"seed": seed}, "summary": summary, "wall_s": 1.0, "message": "",
            "log_tail": ""}


def synthetic(root: Path, packings: int = 6, mu=true_mu, speed: float = 0.1,
              shift: float = 0.0, undecided: int = 0, jitter: float = 0.0) -> Store:
    """A drag study whose answer is known: mu = mu(P*) + a packing offset (+-0.01) + shift;
    profiles with a 3 d start-up at 1.5 mu; the plate 0.05 P* d below the surface."""
    root.mkdir(parents=True, exist_ok=True)
    spec = {"name": "synthetic-drag", "scene": "drag", "engines": ["liggghts"],
            "engine": "liggghts", "repeats": packings, "theta_a": None,
            "fixed": {"diameter_m": D, "speed_sqrt_gd": speed}, "grid": {"p_star": P_GRID}}
    (root / "study.json").write_text(json.dumps(spec))
    store = Store(root)
    rng = np.random.default_rng(int(speed * 1000))
    i = 0
    for s in range(packings):
        off = 0.01 * (s - (packings - 1) / 2) / packings
        for p in P_GRID:
            m = mu(p) + off + shift + 0.002 * math.sin(7 * s + p) + jitter * rng.normal()
            prof = [1.5 * m] * 3 + [m] * 30
            store.put(_record(i := i + 1, {"p_star": p}, {
                "outcome": "steady", "mu": m, "mu_window_std": 0.01, "p_star": p,
                "track_depth_m": 0.05 * p * D, "mu_profile": prof,
                "sink_profile_d": [-0.01 * p] * 33}, s))
    for k in range(undecided):  # absurd values: they must change nothing but the counts
        store.put(_record(i := i + 1, {"p_star": 0.05}, {"outcome": "undecided", "mu": 5.0,
                                                         "p_star": 0.05}, k))
    return store


def test_the_minimum_is_found_with_an_interval_that_holds_it(tmp_path):
    store = synthetic(tmp_path / "s", undecided=3)
    runs = store.table("drag")
    curve = friction.mu_curve(runs)
    assert list(curve.n) == [6] * 8 and curve.undecided.iloc[0] == 3
    assert ((curve.mu_lo < curve.mu_mean) & (curve.mu_mean < curve.mu_hi)).all()
    m = friction.minimum(runs)
    assert m["p_star_min"] == pytest.approx(0.6, rel=0.25)
    assert m["lo"] <= 0.6 <= m["hi"] and m["paper_inside"] and not m["at_edge"]
    e = friction.ends(runs)
    assert e["bounded"] and e["p_light_higher"] < 1e-3 and e["p_heavy_higher"] < 1e-3


def test_a_monotone_mu_is_not_called_a_minimum(tmp_path):
    store = synthetic(tmp_path / "s", mu=lambda p: 0.5 - 0.02 * math.log10(p))
    runs = store.table("drag")
    m, e = friction.minimum(runs), friction.ends(runs)
    assert m["at_edge"] and m["p_star_min"] == pytest.approx(20.0) and m["edge_fraction"] == 1.0
    assert not e["bounded"] and e["p_heavy_higher"] == 1.0


def test_transient_sinkage_and_track_ratio_are_measured_from_the_profiles(tmp_path):
    runs = synthetic(tmp_path / "s").table("drag")
    rows = friction.transient(runs)
    # 3 d at 1.5 mu: the 3 d smoothing is within 10 % from the third d on
    assert [r["transient_d"] for r in rows] == [3.0] * 8
    assert all(r["startup_ratio"] == pytest.approx(1.5) for r in rows)
    # the second half of the travel is past the start-up: the run's own mu
    assert [r["mu_second_half"] for r in rows] == pytest.approx(
        friction.mu_curve(runs).mu_mean.to_list(), abs=0.01)
    assert all(r["sink_ratio"] == pytest.approx(0.01) for r in rows)
    f = friction.drag_findings(runs, D)
    assert f["track"]["ratio"] == pytest.approx(0.05, rel=1e-6)


def test_halving_the_speed_is_checked_against_the_interval(tmp_path):
    fast = synthetic(tmp_path / "fast").table("drag")
    same = friction.speed_check(fast, synthetic(tmp_path / "same", speed=0.05).table("drag"))
    moved = friction.speed_check(fast, synthetic(tmp_path / "moved", speed=0.05, shift=0.05,
                                                 jitter=0.005).table("drag"))
    assert len(same) == 8 and all(r["verdict"] == "within" and r["within"] for r in same)
    assert all(r["test"] == "paired" and r["pairs"] == 6 for r in moved)
    assert all(r["verdict"] == "moved" and not r["within"] for r in moved)
    assert all(r["lo"] < 0.05 < r["hi"] for r in moved)
    # against mu's own 95 % interval: the same speed stays inside it, a change of 0.05 with
    # little noise does not
    assert all(r["mu_half"] > 0 for r in same + moved)
    assert all(r["below_mu_half"] == (abs(r["difference"]) < r["mu_half"]) for r in same)
    assert all(not r["below_mu_half"] and not r["shown_below_mu_half"] for r in moved
               if r["mu_half"] < 0.04)
    # a slower study on other packings is compared unpaired (Welch)
    other = synthetic(tmp_path / "other", speed=0.05, shift=0.05, jitter=0.005).table("drag")
    welch = friction.speed_check(fast, other.assign(seed=other.seed + 100))
    assert all(r["test"] == "welch" and r["lo"] < 0.05 < r["hi"] for r in welch)


def test_the_speed_verdict_is_an_equivalence_test(tmp_path):
    """Noise that leaves the 90 % interval inside the 0.01 margin shows `within`, also when
    the small change is significant; two noisy packings are `inconclusive`; a change beyond
    the margin is `moved`, never `within`."""
    fast = synthetic(tmp_path / "fast").table("drag")
    # 6 pairs, paired noise 0.002 and a real but small change of 0.003
    small = friction.speed_check(fast, synthetic(tmp_path / "small", speed=0.05, shift=0.003,
                                                 jitter=0.002).table("drag"))
    assert all(r["verdict"] == "within" for r in small)
    assert any(r["lo"] > 0 for r in small)  # significant, still within: equivalence wins
    assert all(r["hi90"] < friction.SPEED_MARGIN_MU for r in small)
    # 2 pairs and noise 0.02: neither shown nor excluded, and the count it would take is said
    few = friction.speed_check(fast, synthetic(tmp_path / "few", packings=2, speed=0.05,
                                               jitter=0.02).table("drag"))
    assert all(r["pairs"] == 2 for r in few)
    assert sum(r["verdict"] == "inconclusive" for r in few) >= 6
    assert all(r["pairs_needed"] is None or r["pairs_needed"] > 2 for r in few
               if r["verdict"] == "inconclusive")
    # a change of 0.02 (twice the margin) with little noise: moved, and no count would help
    big = friction.speed_check(fast, synthetic(tmp_path / "big", speed=0.05, shift=0.02,
                                               jitter=0.002).table("drag"))
    assert all(r["verdict"] == "moved" and r["pairs_needed"] is None for r in big)
    # a wider margin declared in advance turns the same data into `within`
    assert all(r["verdict"] == "within" for r in friction.speed_check(
        fast, synthetic(tmp_path / "big2", speed=0.05, shift=0.02, jitter=0.002)
        .table("drag"), margin=0.05))


def test_cli_findings_of_a_drag_study_with_the_slower_one(tmp_path, capsys):
    synthetic(tmp_path / "fast")
    synthetic(tmp_path / "slow", speed=0.05)
    out = tmp_path / "f.json"
    assert main(["findings", str(tmp_path / "fast"), "--slower", str(tmp_path / "slow"),
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "minimum of mu at P* 0.6" in text and "a minimum" in text and "WITHIN" in text
    f = json.loads(out.read_text())
    assert {"curve", "minimum", "ends", "track", "transient", "speed"} <= set(f)
    # a slower study that differs in anything but the speed is refused
    other = synthetic(tmp_path / "other", speed=0.05)
    spec = json.loads((other.root / "study.json").read_text())
    spec["fixed"]["diameter_m"] = 6e-3
    (other.root / "study.json").write_text(json.dumps(spec))
    assert main(["findings", str(tmp_path / "fast"), "--slower", str(other.root)]) == 2
    assert "diameter_m differ" in capsys.readouterr().err
    # a slider study has no --slower
    synthetic(tmp_path / "sl")
    spec = json.loads((tmp_path / "sl" / "study.json").read_text())
    (tmp_path / "sl" / "study.json").write_text(json.dumps({**spec, "scene": "slider"}))
    assert main(["findings", str(tmp_path / "sl"), "--slower", str(tmp_path / "slow")]) == 2
    assert "--slower" in capsys.readouterr().err

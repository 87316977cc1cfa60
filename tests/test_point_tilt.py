"""The 2D layer's own avalanche angle (scene point-tilt) and the point-load runs that use it:
pure parts, the tilt and the bed_failed class on every engine (small layers), a point-load study
with theta_a = "tilt" end to end on LIGGGHTS, and the threshold findings on a synthetic store."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granbench.cli import main
from granbench.engines import get_engine
from granbench.params import validate
from granbench.scenes import point_load as pl
from granbench.scenes import point_tilt as pt
from granbench.study import threshold
from granbench.study.store import Store

# small and fast, as tests/test_point_load.py
SMALL = dict(n_disks=300, width_d=20.0, timestep_fraction=0.3, relax_s=0.1)
ENGINES = ["reference", pytest.param("liggghts", marks=[pytest.mark.liggghts]),
           pytest.param("yade", marks=[pytest.mark.yade]),
           pytest.param("lammps", marks=[pytest.mark.lammps])]


def test_crossing_time_interpolates_the_first_crossing_after_the_rest():
    s = pd.DataFrame({"time": [-1.0, 0.0, 1.0, 2.0, 3.0], "load": 0.0,
                      "slope_deg": [9.0, 0.30, 0.32, 0.40, 0.20]})
    assert pt.crossing_time(s, 0.05) == pytest.approx(1.375)  # the rest row is ignored
    assert math.isnan(pt.crossing_time(s.iloc[:3], 0.05))


def test_the_rest_is_measured_from_the_arrival_at_theta():
    """With a gradual approach the layer's elastic response to the tilt (rows -3 -> -1) is
    not counted as movement during the rest (-1 -> 0); with gravity turned at once (one row
    before t = 0) the whole change is the rest's."""
    s = pd.DataFrame({"time": [-3.0, -1.0, 0.0, 1.0], "load": 0.0,
                      "slope_deg": [0.0, 0.08, 0.10, 0.5]})
    assert pl.moved_during_rest(s) == pytest.approx(0.02)
    assert pl.moved_before_start(s) == pytest.approx(0.10)
    assert pl.moved_during_rest(s.drop(index=1)) == pytest.approx(0.10)


def test_area_fraction_of_a_square_lattice():
    r, n = 0.5, 10  # unit cells, 10 x 10 disks of radius 0.5 touching: pi / 4
    xs, zs = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5)
    bed = pd.DataFrame({"x": xs.ravel(), "z": zs.ravel(), "radius": r})
    surface = pd.DataFrame({"x": np.arange(n) + 0.5, "z": np.full(n, n - 0.5)})
    # below the surface centres (height n - 0.5) the lattice holds n^2 disks: pi/4 n/(n - 0.5)
    assert pt.area_fraction(bed, float(n), surface) == pytest.approx(
        math.pi / 4 * n / (n - 0.5))


def test_bad_input_names_the_field():
    from granbench import catalog
    from granbench.errors import InputError

    with pytest.raises(InputError) as exc:
        catalog.params_for("point-tilt", {"theta_start_deg": "10", "theta_max_deg": "5"})
    assert exc.value.field == "theta_max_deg" and "allowed: (10" in str(exc.value)
    with pytest.raises(InputError) as exc:  # the flow angle cannot come before the criterion
        catalog.params_for("point-tilt", {"flow_deg": "0.01"})
    assert exc.value.field == "flow_deg" and "allowed: [0.05, 20]" in str(exc.value)


def _engine(name: str):
    eng = get_engine(name)
    if eng.find() is None:
        pytest.skip(f"{name} not installed")
    return eng


@pytest.mark.parametrize("name", ENGINES)
def test_the_layer_tilts_to_its_own_avalanche_angle(name, tmp_path, monkeypatch):
    """Gravity turns from 0 to theta_start, the layer rests, then gravity turns at the rate
    until the fitted slope moved flow_deg (it flows): theta_a lies between theta_start and
    theta_max, the 0.05 deg criterion fired first (theta_creep <= theta_a), the run stopped
    at the first sample past flow_deg, and the slope had not moved by the criterion when the
    tilt began (measured on these 300-disk layers: 0.01-0.05 deg)."""
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    p = validate(pt.PointTiltParams(**SMALL, rate_deg_s=20.0))
    r = pt.run_point_tilt(_engine(name), p, tmp_path / name, timeout_s=300)
    assert r.run.ok, r.run.message + "\n" + r.run.log_tail
    s = r.summary
    print(name, s)
    assert p.theta_start_deg < s["theta_creep_deg"] <= s["theta_a_deg"] < p.theta_max_deg, s
    assert s["outcome"] in ("avalanche", "bed_failed")
    assert (s["outcome"] == "bed_failed") == (abs(s["rest_slope_change_deg"]) > 0.05)
    series = r.tables["series"]
    after = series[series.time >= 0]
    dev = (after.slope_deg - after.slope_deg.iloc[0]).abs().to_numpy()
    assert dev[-1] > p.flow_deg and (dev[:-1] <= p.flow_deg).all()
    assert 0.70 < s["packing_fraction"] < 0.92  # disordered disks: ~0.8


@pytest.mark.parametrize("name", ENGINES)
def test_a_layer_tilted_beyond_its_avalanche_angle_is_bed_failed(name, tmp_path, monkeypatch):
    """theta_a given as 60 deg, Delta-theta 5: the approach to 55 deg makes the layer flow
    before any load (on the reference the heap then rests against the wall by t = 0), so the
    run is bed_failed and has no threshold (P* of the layer's slope criterion would otherwise
    be read as a threshold). Every engine writes the slope on arrival at theta (the second
    row before t = 0)."""
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    p = validate(pl.PointLoadParams(**SMALL, p_star_rate=50.0, theta_a_deg=60.0,
                                    delta_theta_deg=5.0, approach_rate_deg_s=50.0))
    r = pl.run_point_load(_engine(name), p, tmp_path / name, timeout_s=300)
    assert r.run.ok, r.run.message + "\n" + r.run.log_tail
    s = r.summary
    before = r.tables["series"].query("time < 0").sort_values("time")
    assert len(before) == 2 and before.time.iloc[1] == pytest.approx(-s["relax_s"], rel=1e-6)
    assert s["outcome"] == "bed_failed" and abs(s["relax_slope_change_deg"]) > p.flow_deg, s
    assert math.isnan(s["p_star_threshold"])


def test_point_load_study_measures_each_layers_theta_a(tmp_path, monkeypatch, capsys):
    """theta_a = "tilt": one point-tilt run per packing, and every point-load run of that
    packing at theta = its theta_a - Delta-theta; findings and the report read them."""
    _engine("liggghts")
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    study = tmp_path / "s.toml"
    study.write_text(textwrap.dedent("""
        [study]
        scene = "point-load"
        engine = "liggghts"
        repeats = 2
        theta_a = "tilt"
        [fixed]
        n_disks = 300
        width_d = 20.0
        timestep_fraction = 0.3
        relax_s = 0.1
        p_star_rate = 50.0
        [grid]
        delta_theta_deg = [2.0, 5.0]
        """))
    out = tmp_path / "out"
    assert main(["run", str(study), "--out", str(out), "--workers", "2"]) == 0
    store = Store(out)
    tilts, runs = store.table("point-tilt"), store.table("point-load")
    assert len(tilts) == 2 and (tilts.status == "ok").all()
    assert len(runs) == 4 and (runs.status == "ok").all()
    theta = dict(zip(tilts.seed, tilts.theta_a_deg, strict=True))
    for r in runs.itertuples():
        assert r.theta_deg == pytest.approx(theta[r.seed] - r.delta_theta_deg)
    assert main(["findings", str(out), "--json", str(tmp_path / "f.json")]) == 0
    text = capsys.readouterr().out
    assert "layers (point-tilt): theta_a" in text and "over 2 packings" in text
    f = json.loads((tmp_path / "f.json").read_text())
    assert f["layers"]["packings"] == 2 and len(f["curve"]) == 2
    assert main(["report", str(out)]) == 0
    assert "point-tilt" in (out / "report" / "index.html").read_text()


def _synthetic(root: Path, slope: float, noise: float = 0.3, seed: int = 0) -> Store:
    root.mkdir(parents=True, exist_ok=True)
    (root / "study.json").write_text(json.dumps({
        "name": "synthetic-point", "scene": "point-load", "engines": ["liggghts"],
        "engine": "liggghts", "repeats": 20, "theta_a": "tilt", "fixed": {},
        "grid": {"delta_theta_deg": [1.0, 2.0, 4.0, 6.0, 8.0]}}))
    store, rng, i = Store(root), np.random.default_rng(seed), 0
    for s in range(20):
        store.put({"id": f"t{s:03d}", "kind": "point-tilt", "engine": "liggghts",
                   "engine_version": "3.8.0", "status": "ok", "point": {},
                   "params": {"seed": s}, "summary": {"theta_a_deg": 20.0 + 0.5 * rng.normal(),
                                                      "packing_fraction": 0.82,
                                                      "outcome": "avalanche"},
                   "wall_s": 1.0, "message": "", "log_tail": ""})
        for dt in (1.0, 2.0, 4.0, 6.0, 8.0):
            i += 1
            failed = dt == 1.0 and s < 5  # a quarter of the layers moved at Delta-theta 1
            p = 1.0 + slope * dt + noise * rng.normal()
            store.put({"id": f"p{i:04d}", "kind": "point-load", "engine": "liggghts",
                       "engine_version": "3.8.0", "status": "ok",
                       "point": {"delta_theta_deg": dt}, "params": {"seed": s},
                       "summary": {"outcome": "bed_failed" if failed else "destabilized",
                                   "destabilized": True, "p_star": 99.0 if failed else p,
                                   "delta_theta_deg": dt},
                       "wall_s": 1.0, "message": "", "log_tail": ""})
    return store


def test_threshold_findings_recover_a_known_trend_and_ignore_failed_beds(tmp_path):
    rising = threshold.from_study(_synthetic(tmp_path / "up", slope=0.5).root)
    assert rising["trend"]["falls_towards_theta_a"] and rising["trend"]["rho"] > 0.8
    first = rising["curve"][0]
    assert first["bed_failed"] == 5 and first["destabilized"] == 15
    assert first["p_star_mean"] == pytest.approx(1.5, abs=0.3)  # the 99s are not in it
    assert first["p_star_lo"] < first["p_star_mean"] < first["p_star_hi"]
    assert rising["layers"]["packings"] == 20
    assert rising["layers"]["theta_a_deg"] == pytest.approx(20.0, abs=0.4)
    assert rising["counts"]["bed_failed"] == 5
    flat = threshold.from_study(_synthetic(tmp_path / "flat", slope=0.0).root)
    assert not flat["trend"]["falls_towards_theta_a"]

"""Scene point-load (2D): pure parts (slope fit, threshold, P*, input errors) and the real
engines on a small layer (the threshold exists at every angle); YADE's
disks (2D mass, inertia, out-of-plane constraint), its run from the command line, and the three
engines on one layer."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granbench import contact
from granbench.engines import get_engine
from granbench.errors import InputError
from granbench.params import validate, with_overrides
from granbench.pipeline import run_case
from granbench.scenes import point_load as pl
from granbench.scenes.grains import GRAVITY

# small and fast: 300 disks in a 20 d box, dt at 0.3 Rayleigh steps, a quick ramp
SMALL = dict(n_disks=300, width_d=20.0, timestep_fraction=0.3, relax_s=0.1,
             p_star_rate=50.0)
ROOT = Path(__file__).resolve().parents[1]
ANGLES = (15.0, 10.0, 5.0)  # Delta-theta [deg]: theta 11, 16, 21 below theta_a = 26


@pytest.mark.parametrize("angle", [-30.0, 0.0, 10.0, 45.0])
def test_slope_fit_recovers_a_known_angle(angle):
    rng = np.random.default_rng(1)
    x = np.sort(rng.uniform(0.0, 0.2, 50))
    z = 0.05 + math.tan(math.radians(angle)) * x
    assert pl.fit_slope_deg(x, z) == pytest.approx(angle, abs=1e-9)
    bumpy = z + rng.uniform(-1e-4, 1e-4, x.size)  # grain-scale roughness: close
    assert pl.fit_slope_deg(x, bumpy) == pytest.approx(angle, abs=0.05)


def test_fit_needs_two_distinct_x():
    with pytest.raises(ValueError):
        pl.fit_slope_deg([0.1, 0.1], [0.0, 1.0])


def test_threshold_interpolates_the_first_crossing():
    s = pd.DataFrame({"time": [0.0, 1.0, 2.0, 3.0], "load": [0.0, 1.0, 2.0, 3.0],
                      "slope_deg": [0.30, 0.32, 0.40, 0.20]})
    # |dev| 0, 0.02, 0.10 -> 0.05 crossed at 1 + 0.03/0.08
    assert pl.threshold(s, 0.05) == pytest.approx(1.375)
    assert math.isnan(pl.threshold(s.iloc[:2], 0.05))
    down = s.assign(slope_deg=[0.3, 0.3, 0.3, 0.2])  # a decrease counts too
    assert pl.threshold(down, 0.05) == pytest.approx(2.5)


def test_p_star_and_force_rate():
    p = validate(pl.PointLoadParams())
    d, t = p.diameter_m, p.thickness_m
    f = 6 * d * t * p.density_kg_m3 * GRAVITY * d  # P* = 1 by definition
    assert p.p_star_of(f) == pytest.approx(1.0)
    assert p.force_rate * p.n_loaded * p.p_star_of(1.0) == pytest.approx(p.p_star_rate)
    assert p.theta_deg == pytest.approx(21.0)


@pytest.mark.parametrize(("key", "value", "words"), [
    ("delta_theta_deg", "0", "theta_a"), ("delta_theta_deg", "-2", "theta_a"),
    ("delta_theta_deg", "26", "theta_a"), ("p_star_rate", "-1", "must be > 0"),
    ("n_disks", "50", "allowed"), ("max_relax_s", "0.01", "relax_s")])
def test_bad_input_is_one_line(key, value, words):
    with pytest.raises(InputError) as exc:
        with_overrides(pl.PointLoadParams(), {key: value})
    text = str(exc.value)
    assert key in text and words in text and "\n" not in text


def test_too_many_loaded_grains_is_refused():
    bed = pl.initial_disks(validate(pl.PointLoadParams(**SMALL)))
    surface = pl.surface_grains(bed, 20 * 2.2e-3, 2.2e-3)
    assert len(pl.choose_load(surface, 20 * 2.2e-3, 6)) == 6
    with pytest.raises(InputError) as exc:
        pl.choose_load(surface, 20 * 2.2e-3, len(surface))
    assert "n_loaded" in str(exc.value) and "\n" not in str(exc.value)


def test_load_grains_are_adjacent_at_mid_width():
    bed = pl.initial_disks(validate(pl.PointLoadParams(**SMALL)))
    lx, d = 20 * 2.2e-3, 2.2e-3
    surface = pl.surface_grains(bed, lx, d)
    ids = pl.choose_load(surface, lx, 6)
    k = surface.index[surface.id.isin(ids)]
    assert list(k) == list(range(k[0], k[0] + 6))  # consecutive along the surface
    assert abs(surface.x[k].mean() - lx / 2) < 2 * d


def _engine_thresholds(name, tmp_path):
    eng = get_engine(name)
    if eng.find() is None:
        pytest.skip(f"{name} not installed")
    out = {}
    for dth in ANGLES:
        p = validate(pl.PointLoadParams(**SMALL, delta_theta_deg=dth))
        r = pl.run_point_load(eng, p, tmp_path / f"{name}-{dth:g}", timeout_s=120)
        assert r.run.ok, r.run.message
        assert r.summary["destabilized"], r.summary
        # the rest at theta: at least relax_s, then until KE < relax_ke_ratio m g d per disk
        # (or max_relax_s); its length is the first series row, at negative time
        rest = r.summary["relax_s"]
        assert p.relax_s - 1e-3 <= rest <= p.max_relax_s + 1e-3, r.summary
        assert r.summary["relaxed"] or rest > p.max_relax_s - 1e-3, r.summary
        # the approach (gravity turned from 0 at approach_rate_deg_s) comes before the rest
        assert r.summary["approach_s"] == pytest.approx(
            (p.theta_a_deg - dth) / p.approach_rate_deg_s, abs=p.dt)
        assert r.tables["series"].time.iloc[0] == pytest.approx(
            -(rest + r.summary["approach_s"]))
        out[dth] = r.summary["p_star"]
    return out


@pytest.mark.parametrize("name", ["reference", "liggghts",
                                  pytest.param("yade", marks=[pytest.mark.yade]),
                                  pytest.param("lammps", marks=[pytest.mark.lammps])])
def test_threshold_at_each_angle(name, tmp_path, monkeypatch):
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))  # one packing, fresh
    binary = {"liggghts": "liggghts", "lammps": "lmp"}.get(name)
    if binary and shutil.which(binary) is None:
        pytest.skip(f"{name} not installed")
    ps = _engine_thresholds(name, tmp_path)
    print(name, ps)
    assert all(math.isfinite(v) and v > 0 for v in ps.values())
    # No trend in Delta-theta is asserted: one 300-disk packing is one noisy sample. At
    # Delta-theta 15/10/5 seed 0 gave reference 5.42/3.69/2.93, LIGGGHTS 6.68/10.41/5.77, YADE
    # 18.93/12.23/17.68 and, once its collider's bounds were set from the skin (which changes
    # only the order of operations), 3.14/4.44/11.90; seeds 1-3 did not keep first > last
    # either (reference seed 3: 2.44/5.89/7.32). The layer's own avalanche angle is below
    # 21 deg (theta at Delta-theta 5), so the last angle creeps. The trend
    # needs packings (studies/point-load.toml).


# --- YADE: the 2D disks, the scene end to end, and the same layer on every engine ---------------

needs_yade = pytest.mark.skipif(get_engine("yade").locate() is None,
                                reason="yade (python3 + yade-double) missing")


def _disks(xs, zs, r):
    n = len(xs)
    return pd.DataFrame({"id": np.arange(1, n + 1), "x": xs, "y": np.zeros(n), "z": zs,
                         "radius": np.full(n, r), "frozen": np.zeros(n, dtype=bool)})


def _disk_params():
    # thickness 2 d: a sphere's mass would be 1/3 of the disk's (4/3 pi r^3 vs pi r^2 2d)
    return validate(pl.PointLoadParams(**SMALL, thickness_d=2.0))


@pytest.mark.parametrize("name", [pytest.param("yade", marks=[pytest.mark.yade]),
                                  pytest.param("lammps", marks=[pytest.mark.lammps])])
@pytest.mark.parametrize("model", ["hooke", "hertz"])
def test_disk_rests_at_its_2d_weight(tmp_path, model, name):
    """Disks on the base (point_bed): each sinks by its weight's overlap with the 2D mass
    m = rho pi r^2 t (hooke m g / kn_wall, hertz (3 m g / (4 E* sqrt(r)))^(2/3)), and the
    out-of-plane coordinate stays exactly 0 (YADE: blocked DOF; LAMMPS: enforce2d). Measured:
    within 2e-4 on YADE (a sphere's mass, a third of these disks', would sink 52 % (hertz) or
    67 % (hooke) less): LAMMPS' read_data gives a sphere's mass, which the deck resets."""
    if get_engine(name).find() is None:
        pytest.skip(f"{name} not installed")
    p = validate(dataclasses.replace(_disk_params(), model=model))
    r = p.diameter_m / 2
    grains = _disks([0.25 * p.lx, 0.5 * p.lx, 0.75 * p.lx], [r + 1e-4, r + 3e-4, r + 5e-4], r)
    ctx = pl.bed_context(p, grains)
    run, tables = run_case(get_engine(name), "point_bed", ctx, tmp_path, timeout_s=120,
                           inputs={"grains": grains})
    assert run.ok, run.message + "\n" + run.log_tail
    g = tables["grains"]
    sink = r - g.z.to_numpy()
    weight = float(pl.disk_mass(r, p)) * GRAVITY
    if model == "hooke":
        expected = weight / ctx["hooke_kn_wall"]
    else:  # a grain on a wall of its own material
        e_eff = contact.effective_modulus(p.young_pa, p.poisson)
        expected = (3 * weight / (4 * e_eff * math.sqrt(r))) ** (2 / 3)
    assert sink == pytest.approx(np.full(3, expected), rel=1e-3)
    assert (g.y == 0.0).all() and (g.vy == 0.0).all()
    assert g.x.to_numpy() == pytest.approx(grains.x.to_numpy(), abs=1e-9)  # no drift


@pytest.mark.parametrize("name", [pytest.param("yade", marks=[pytest.mark.yade]),
                                  pytest.param("liggghts", marks=[pytest.mark.liggghts]),
                                  pytest.param("lammps", marks=[pytest.mark.lammps]),
                                  "reference"])
def test_disks_roll_with_a_disk_inertia(tmp_path, name):
    """Three disks on the base, gravity tilted to 10 deg (point_load's rest, no load): rolling
    without slip (tan 10 deg < 3 mu) they accelerate at g sin / (1 + I/(m r^2)) = 2/3 g sin
    for a disk (5/7 g sin for a sphere's inertia: 13 % less KE), so after the rest T the
    translational KE is sum 1/2 m (2/3 g sin T)^2 with the 2D masses. Measured: within
    0.05 % on all four engines (LIGGGHTS' and LAMMPS' 2D disks too roll with I = m r^2/2);
    asserted to 0.5 %, under the 13 % a sphere's inertia would give."""
    if get_engine(name).find() is None:
        pytest.skip(f"{name} not installed")
    p = _disk_params()
    r, th = p.diameter_m / 2, math.radians(10.0)
    m = float(pl.disk_mass(r, p))
    z0 = r - m * GRAVITY * math.cos(th) / p.material_context()["hooke_kn_wall"]
    grains = _disks([0.2 * p.lx, 0.4 * p.lx, 0.6 * p.lx], [z0] * 3, r)
    ctx = pl.load_context(validate(pl.PointLoadParams(**{**SMALL, "thickness_d": 2.0},
                                                      delta_theta_deg=16.0)),
                          grains, [1], [2, 3])
    rest = round(0.05 / p.dt)
    ctx.update(theta_deg=10.0, relax_steps=rest, relax_min_steps=rest, ke_relaxed=-1.0,
               relax_check_every=rest, steps=10, sample_every=10, check_every=10,
               force_rate=0.0, approach_steps=0)  # gravity turned at once
    run, tables = run_case(get_engine(name), "point_load", ctx, tmp_path, timeout_s=120,
                           inputs={"grains": grains})
    assert run.ok, run.message + "\n" + run.log_tail
    s = pl.contract_series(tables["series"])
    t_rest = rest * p.dt
    assert s.time.iloc[0] == pytest.approx(-t_rest)
    v = 2.0 / 3.0 * GRAVITY * math.sin(th) * t_rest
    ke0 = float(s[s.time == 0.0].ke.iloc[0])
    assert ke0 == pytest.approx(3 * 0.5 * m * v**2, rel=0.005)
    assert s.load.max() == 0.0


@pytest.mark.yade
@needs_yade
def test_yade_point_load_from_the_command_line(tmp_path):
    """`granbench run-scene point-load --engine yade`: a finite positive threshold reached by
    the slope criterion (not the P* limit), the load growing as force_rate t, the layer
    poured in the plane (y = 0 in the raw YADE output)."""
    env = dict(os.environ, GRANBENCH_CACHE=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    sets = [a for k, v in SMALL.items() for a in ("--set", f"{k}={v}")]
    out = tmp_path / "out"
    q = subprocess.run([sys.executable, "-m", "granbench", "run-scene", "point-load",
                        "--engine", "yade", *sets, "-o", str(out)], capture_output=True,
                       text=True, env=env, timeout=600)
    assert q.returncode == 0, q.stdout + q.stderr
    res = json.loads((out / "result.json").read_text())
    assert res["status"] == "ok" and res["engine"] == "yade", res
    summ = res["summary"]
    p = validate(pl.PointLoadParams(**SMALL))
    assert summ["destabilized"] and 0.0 < summ["p_star"] < p.p_star_max, summ
    assert summ["relaxed"], summ
    series = pd.read_csv(out / "series.csv")
    after = series[series.time >= 0]
    # the run stopped at the first sample past the criterion, well before the P* limit
    dev = (after.slope_deg - after.slope_deg.iloc[0]).abs().to_numpy()
    assert dev[-1] > p.criterion_deg and (dev[:-1] <= p.criterion_deg).all()
    assert after.p_star.iloc[-1] < p.p_star_max
    assert after.load.to_numpy() == pytest.approx(p.force_rate * p.n_loaded
                                                  * after.time.to_numpy(), rel=1e-9, abs=1e-15)
    raw = np.loadtxt(out / "bed" / "out_grains.txt", ndmin=2)  # id x y z vx vy vz radius
    assert len(raw) == p.n_disks and (raw[:, 2] == 0.0).all() and (raw[:, 5] == 0.0).all()


# Delta-theta 10 on the seed-0 layer settled by the reference engine
CROSS_DTH = 10.0
CROSS_TOL = 0.35


@pytest.mark.yade
@pytest.mark.liggghts
@pytest.mark.lammps
def test_engines_agree_on_the_same_layer(tmp_path, monkeypatch):
    """One settled layer (seed 0, reference engine), loaded on YADE, LIGGGHTS, the reference
    and LAMMPS at Delta-theta 10 deg: (max - min) / mean of the four P* < 0.35.

    Why 0.35: the engines differ in details far below the grain scale (YADE: leapfrog steps,
    dashpots sized for the mean disk mass, a Coulomb cap on the elastic shear force only),
    and a layer near its stability limit amplifies them as a change of packing would; the
    engines must differ less than packings do. Measured on 300-disk layers at Delta-theta 10,
    loaded on LIGGGHTS: P* over 7 packings (seeds 1-4 settled by LIGGGHTS, seed 0 settled by
    each engine) 3.8 to 11.6, coefficient of variation 0.37. The three engines on one layer
    differed by 3 to 25 % (7 layers); on this one P* = 3.94 / 3.80 / 3.69 (YADE, LIGGGHTS,
    reference: 7 %) when first measured, and 3.50 / 3.93 / 3.46 / 3.39 (the same three and
    LAMMPS: 15 %) as the scene runs now. Each run also starts its load relaxed and ends by
    the slope criterion."""
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    engines = {n: get_engine(n) for n in ("yade", "liggghts", "reference", "lammps")}
    missing = [n for n, e in engines.items() if e.find() is None]
    if missing:
        pytest.skip(f"not installed: {missing}")
    p = validate(pl.PointLoadParams(**SMALL, delta_theta_deg=CROSS_DTH))
    layer = pl.prepare_layer(engines["reference"], p, tmp_path / "layer", 300)
    assert layer.run.ok, layer.run.message
    bed = layer.tables["bed"]
    surface = pl.surface_grains(bed, p.lx, p.fit_bin_d * p.diameter_m)
    load_ids = pl.choose_load(surface, p.lx, p.n_loaded)
    fit_ids = [int(i) for i in surface.id if int(i) not in set(load_ids)]
    ctx = pl.load_context(p, bed, load_ids, fit_ids)
    m_g_d = float(pl.disk_mass(p.diameter_m / 2, p)) * GRAVITY * p.diameter_m
    ps = {}
    for name, eng in engines.items():
        run, tables = run_case(eng, "point_load", ctx, tmp_path / name, timeout_s=300,
                               inputs={"grains": bed})
        assert run.ok, f"{name}: {run.message}\n{run.log_tail}"
        s = pl.contract_series(tables["series"])
        start = s[s.time >= 0].iloc[0]
        assert start.ke / len(bed) / m_g_d < p.relax_ke_ratio, name
        ps[name] = float(p.p_star_of(pl.threshold(s, p.criterion_deg)))
        assert 0.0 < ps[name] < p.p_star_max, (name, ps)
    print("P* on one layer", ps)
    values = list(ps.values())
    assert (max(values) - min(values)) / np.mean(values) < CROSS_TOL, ps

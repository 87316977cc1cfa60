"""The drag scene (a plate dragged at imposed velocity on a horizontal bed: mu(P*)) on every
engine (the registry's): bad input, the imposed-velocity drive against Coulomb's law, and the
scene end to end on one small case per engine.

The small case: an 8 x 6 d box, bed 3 d deep (~150 soft 6 mm grains), the slider scene's
Sigma* = 9 plate at P* = 0.6, dragged at 0.2 sqrt(g d) over 0.5 d of start-up and 3 d of
measurement (0.44 s of drag). Fast and inertial (I = 0.26) to keep the file within minutes:
the numbers it gives are not the paper's quasi-static mu, only the same case on every engine.

One cache for the module: LIGGGHTS prepares the beds of seeds 0, 1, 2 (the spread over
packings); every other engine drags on LIGGGHTS' seed-0 bed, and every test reads the same
runs (~2-3 min in all on 2 busy cores).
"""

from __future__ import annotations

import math
import shutil
import statistics
import time
from typing import Any

import numpy as np
import pytest

from granbench import catalog
from granbench.engines import ENGINES as NAMES
from granbench.engines import get_engine
from granbench.errors import InputError
from granbench.reference import cases, particles
from granbench.reference.contacts import ContactLaw, Material
from granbench.reference.drag import driven
from granbench.reference.simulation import Simulation
from granbench.scenes import drag
from granbench.scenes.bed import bed_key
from granbench.scenes.run import run_scene
from granbench.scenes.stage import cache_dir

ENGINES = {name: get_engine(name) for name in NAMES}
SMALL = dict(length_d=8.0, width_d=6.0, depth_d=3.0, diameter_m=6e-3, young_pa=5e6,
             sigma_star=9.0, p_star=0.6, speed_sqrt_gd=0.2, transient_d=0.5, measure_d=3.0,
             max_time_s=1.5, n_windows=3, lap_ok=True)
LIGGGHTS_SEEDS = (0, 1, 2)
TIMEOUT_S = 300.0


def _installed(name: str) -> bool:
    return ENGINES[name].locate() is not None


def engine_param(name: str) -> Any:
    marks = [] if name == "reference" else [
        getattr(pytest.mark, name),
        pytest.mark.skipif(not _installed(name), reason=f"{name} not installed")]
    return pytest.param(name, marks=marks, id=name)


# --- bad input: one line naming the field and what is allowed ---------------------------------

@pytest.mark.parametrize("overrides, field, allowed", [
    ({"speed_sqrt_gd": "-0.1"}, "speed_sqrt_gd", "(0, 10]"),
    ({"speed_sqrt_gd": "0"}, "speed_sqrt_gd", "(0, 10]"),
    ({"sigma_star": "40", "length_d": "12", "width_d": "8"}, "sigma_star", "[4, 16]"),
    ({"measure_d": "0"}, "measure_d", "[0.01, 10000]"),
    ({"n_windows": "1"}, "n_windows", "[2, 1000]"),
    ({"speed_sqrt_gd": "0.001", "max_time_s": "10", "transient_d": "1", "measure_d": "3"},
     "max_time_s", "allowed: [59.9, 1e4] s"),
    ({"lateral": "walls", "measure_d": "20", "length_d": "30"}, "measure_d", "<= 18.76 d"),
    ({"measure_d": "40"}, "measure_d", "<= 32.52 d"),
    ({"steady_drift_mu": "-1"}, "steady_drift_mu", "[0, 10]"),
    ({"p_star": "-1"}, "p_star", "(0.001, 1000]"),
])
def test_bad_input_is_one_line_naming_the_field(overrides: dict[str, str], field: str,
                                                allowed: str) -> None:
    with pytest.raises(InputError) as exc:
        catalog.params_for("drag", overrides)
    text = str(exc.value)
    assert exc.value.field == field and text.startswith(field + ": ")
    assert allowed in text and "\n" not in text


def test_context_phases_start_at_sample_boundaries() -> None:
    p = drag.DragParams(**SMALL)
    ctx, tables = catalog.entry("drag").build(p)
    n = ctx["sample_every"]
    assert ctx["relax_steps"] % n == 0 and ctx["settle_steps"] % n == 0
    # one sample per 1/samples_per_d d of travel
    assert n * ctx["dt"] * ctx["drive_speed"] == pytest.approx(p.diameter_m / p.samples_per_d,
                                                               rel=0.02)
    assert ctx["drag_distance"] == pytest.approx(3.5 * p.diameter_m)
    assert ctx["theta_deg"] == 0.0 and len(tables["slider"]) == ctx["n_slider"]


# --- the drive itself: a plate sliding on a plane pulls with mu M g ------------------------------

def test_driven_plate_on_a_plane_needs_coulomb_friction_times_its_weight() -> None:
    """A 3 x 3 plate of spheres settles on a plane wall (wall friction 0.3), then its x velocity
    is imposed: once every contact slides, the drive force is mu M g (Coulomb), the vertical
    contact force M g, and vx stays exactly the imposed value."""
    mat = Material(5e6, 0.25)
    law = ContactLaw.between("hertz", mat, mat, 0.3, 0.3, 0.0)
    r, k, mass, g = 1e-3, 3, 1e-3, 9.81
    grid = (np.arange(k) - (k - 1) / 2) * 2 * r
    x, y = (c.ravel() for c in np.meshgrid(grid, grid, indexing="ij"))
    p = particles.spheres(np.vstack([x + 5e-3, y + 5e-3, np.full(x.size, 0.999 * r)]), r,
                          2500.0)
    p.mass[:], p.inertia[:] = mass / x.size, 0.0
    sim = Simulation(p, law, 5e-6, walls=[cases.base_wall(law)], gravity=np.array([0, 0, -g]),
                     rigid=[list(range(x.size))], box_lo=[0, 0, -1e-2], box_hi=[1e-1, 1e-2, 1e-2],
                     skin=2e-4)
    body = driven(sim.bodies[0], 0.0)
    sim.bodies[0] = body
    for _ in range(800):  # settles with vx held at 0
        sim.step()
        assert body.vel[0] == 0.0
    body.speed = 0.01
    body.vel[0] = 0.01
    for _ in range(800):
        sim.step()
        assert body.vel[0] == 0.01
    f = sim.f.sum(axis=1)  # contacts + gravity
    assert -f[0] / (mass * g) == pytest.approx(0.3, rel=1e-3)
    assert (f[2] + mass * g) / (mass * g) == pytest.approx(1.0, rel=1e-3)


# --- the scene end to end ------------------------------------------------------------------------

def _share_bed(p: drag.DragParams, source: str, target: str) -> None:
    """Put `source`'s prepared bed in the cache as `target`'s: the same grains for both."""
    beds = cache_dir() / "beds"
    key = {n: bed_key(p, n, ENGINES[n].find().version) for n in (source, target)}
    shutil.copy(beds / f"{key[source]}.csv", beds / f"{key[target]}.csv")


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, int], Any]:
    """{(engine, seed): SceneResult} with wall times: LIGGGHTS on LIGGGHTS_SEEDS, each on the
    bed it prepares, then every other engine on LIGGGHTS' seed-0 bed (one cache: the bed is
    reused; without LIGGGHTS each prepares its own)."""
    root = tmp_path_factory.mktemp("drag")
    out: dict[tuple[str, int], Any] = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRANBENCH_CACHE", str(root / "cache"))
        jobs = [("liggghts", s) for s in LIGGGHTS_SEEDS] + [(n, 0) for n in ENGINES
                                                             if n != "liggghts"]
        for name, seed in jobs:
            if not _installed(name):
                continue
            p = drag.DragParams(**SMALL, seed=seed)
            if name != "liggghts" and ("liggghts", 0) in out:
                _share_bed(p, "liggghts", name)
            t0 = time.perf_counter()
            r = run_scene("drag", ENGINES[name], p, root / f"{name}-{seed}", TIMEOUT_S)
            assert r.run.ok, f"{name} seed {seed}: {r.run.message}\n{r.run.log_tail}"
            r.summary["wall_s"] = time.perf_counter() - t0
            out[(name, seed)] = r
    print("\ndrag, small case (mu, window std, mu_level, wall incl. bed when prepared):")
    for (name, seed), r in out.items():
        s = r.summary
        print(f"  {name:9s} seed {seed}: mu {s['mu']:.3f} +- {s['mu_window_std']:.3f} "
              f"(n {s['n_samples']}), mu_level {s['mu_level']:.3f}, N/Mg "
              f"{s['normal_ratio']:.3f}, bed reused {s['bed_reused']}, {s['wall_s']:.1f} s")
    return out


ENGINE_PARAMS = [engine_param(n) for n in ENGINES]


@pytest.mark.parametrize("name", ENGINE_PARAMS)
def test_mu_of_a_small_bed_is_granular_friction(runs: dict, name: str) -> None:
    s = runs[(name, 0)].summary
    assert 0.2 < s["mu"] < 1.0, s
    # averaged over the 3 d measured: 3 x 20 samples of one interval each
    assert s["n_samples"] in (60, 61) and s["n_windows"] == 3
    assert s["mu_std"] > 0.0 and math.isfinite(s["mu_window_std"])
    # the plate is carried by the grains: the mean vertical contact force is its weight
    assert s["normal_ratio"] == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("name", ENGINE_PARAMS)
def test_drive_velocity_is_imposed(runs: dict, name: str) -> None:
    r = runs[(name, 0)]
    series, p = r.tables["series"], drag.DragParams(**SMALL)
    assert list(series.columns) == list(drag.SERIES)
    settle, moving = series[series.time < 0], series[series.time > 0]
    # created at rest above the bed at (lx/4, ly/2), x held during the settling
    first = series.iloc[0]
    assert first.x == pytest.approx(0.25 * p.lx) and first.y == pytest.approx(0.5 * p.ly)
    assert len(settle) >= 2 and (settle.vx == 0.0).all()
    assert settle.x.max() - settle.x.min() < 1e-9 * p.lx
    # during the drag vx is V to rounding, and x advances at V (periodic x unwrapped)
    assert np.abs(moving.vx / p.speed_m_s - 1.0).max() < 1e-9
    x0 = float(series[series.time >= 0].x.iloc[0])
    assert np.allclose(moving.x - x0, p.speed_m_s * moving.time, rtol=1e-6, atol=1e-9)
    # the other degrees of freedom are free: the plate rides up and down over the grains
    assert moving.vz.abs().max() > 1e-4 * p.speed_m_s


@pytest.mark.parametrize("name", ENGINE_PARAMS)
def test_run_stops_once_the_measured_distance_is_dragged(runs: dict, name: str) -> None:
    s = runs[(name, 0)].summary
    p = drag.DragParams(**SMALL)
    need = p.transient_d + p.measure_d
    # stopped at the first sample past the distance (one sample = 0.05 d), long before max time
    assert need <= s["travel_d"] <= need + 1.5 / p.samples_per_d
    assert s["drag_time_s"] == pytest.approx(s["travel_d"] * p.diameter_m / p.speed_m_s,
                                             rel=1e-6)
    assert s["drag_time_s"] < 0.5 * p.max_time_s


@pytest.mark.liggghts
@pytest.mark.yade
@pytest.mark.skipif(not (_installed("liggghts") and _installed("yade")),
                    reason="needs liggghts and yade")
def test_engines_agree_within_the_spread_over_packings(runs: dict) -> None:
    """The reference and YADE drag on LIGGGHTS' seed-0 bed (the same grains, each engine
    relaxing them under its own integrator before the plate comes): their mu must lie within
    the spread that packings give. The yardstick is LIGGGHTS' std over seeds 0, 1, 2, each on
    its own bed: measured 0.34, 0.27, 0.48 (std 0.11; seeds 0..7: mean 0.31, std 0.12). On a
    3 d plate dragged 3 d one ploughed grain or one bump of the track moves mu that much,
    and the engines' plates part ways after the first bump, so agreement on one bed is a
    property of the mean force, not of the trajectory. Tolerance: 1 std of the seed spread
    (at least 0.1); measured on the shared bed: LIGGGHTS 0.338, reference 0.313, YADE 0.314.
    (Dragged 1.5 d, each engine on a bed of its own gave 0.30 / 0.61 / 0.36: the packing
    dominates.)"""
    lig = [runs[("liggghts", s)].summary["mu"] for s in LIGGGHTS_SEEDS]
    spread = statistics.stdev(lig)
    tol = max(spread, 0.1)
    got = {name: runs[(name, 0)].summary["mu"] for name in ENGINES if (name, 0) in runs}
    assert all(runs[(n, 0)].summary["bed_reused"] for n in got if n != "liggghts")
    for name, mu in got.items():
        assert abs(mu - got["liggghts"]) <= tol, (
            f"{name}: mu {mu:.3f} vs LIGGGHTS {got['liggghts']:.3f} on the same bed; "
            f"LIGGGHTS seeds {[round(v, 3) for v in lig]} (tolerance {tol:.3f})")

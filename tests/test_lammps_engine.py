"""The LAMMPS adapter: its keyword solutions (pure), a selection of verification items on the
real `lmp` (single-contact runs, seconds each), and the tilt and slider scenes on the small
beds of the LIGGGHTS scene tests (6 x 4 d and 12 x 8 d, 6 mm soft grains; the drag scene runs
in tests/test_drag.py with every engine).

The real-binary tests are marked `lammps` and skipped when `lmp` is not installed
(`apt-get install -y --no-install-recommends lammps`; CI installs it).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from slider_checks import (
    GLUED_CASES,
    SLIDER_L_STAR,
    check_glued,
    check_heavy,
    free_run,
    glued_params,
    glued_run,
)

from granbench import contact
from granbench.engines.lammps import (
    ENGINE,
    pair_coeffs,
    parse_version,
    tsuji_keyword,
    tsuji_poly,
    typical_contact_radius,
)
from granbench.errors import InputError
from granbench.scenes.run import run_scene
from granbench.scenes.slider import SliderParams
from granbench.scenes.tilt import TiltParams
from granbench.verify import suite

no_lmp = pytest.mark.skipif(ENGINE.locate() is None,
                            reason="lmp not installed (Debian package lammps)")


# --- keyword solutions ----------------------------------------------------------------------

@pytest.mark.parametrize("alpha", [0.0, 0.03, 0.57, 1.2728, 1.3357, 2.5])
def test_tsuji_keyword_inverts_lammps_polynomial(alpha: float) -> None:
    # beyond the polynomial's [0, 1] image too: e = 0.25 Hertz needs alpha 1.336 (keyword < 0)
    # and no damping needs a keyword just above 1 (the polynomial gives 3e-4 at 1)
    assert tsuji_poly(tsuji_keyword(alpha)) == pytest.approx(alpha, abs=1e-12)
    assert (tsuji_keyword(alpha) > 1.0) == (alpha == 0.0)


def _ctx(**over) -> dict:
    ctx = {"model": "hertz", "young": 5e6, "poisson": 0.25, "wall_young": 5e6,
           "wall_poisson": 0.25, "damping_ratio": 0.2, "friction": 0.5, "radius": 3e-3,
           "density": 2500.0, "gravity": 9.81, "theta_deg": 0.0, "slider_friction": 0.4,
           "hooke_kn": 1e4, "hooke_kn_wall": 2e4}
    return {**ctx, **over}


def test_wall_gets_the_modulus_its_formula_turns_into_e_star() -> None:
    ctx = _ctx()
    _, wall = pair_coeffs(ctx, 1e-5, 1e-5, 3)
    e_w = contact.effective_modulus(5e6, 0.25, 5e6, 0.25)
    # fix wall/gran hertz/material computes E / (2 (1 - nu)) from what it is given
    assert wall["stiffness"] / (2.0 * (1.0 - wall["poisson"])) == pytest.approx(e_w, rel=1e-12)
    assert wall["kt"] == pytest.approx(8.0 * contact.effective_shear_modulus(5e6, 0.25, 5e6,
                                                                             0.25))


def test_tangential_damping_is_liggghts_gamma_t() -> None:
    # x_gammat alpha sqrt(m* 4/3 E* a) with alpha = sqrt(5) beta must be
    # 2 sqrt(5/6) beta sqrt(8 G* a m*)
    rows, _ = pair_coeffs(_ctx(), 1e-5, 1e-5, 2)
    e_p, g_p = contact.effective_modulus(5e6, 0.25), contact.effective_shear_modulus(5e6, 0.25)
    beta = 0.2
    lammps = rows[0]["xgammat"] * math.sqrt(5.0) * beta * math.sqrt(4.0 / 3.0 * e_p)
    assert lammps == pytest.approx(2 * math.sqrt(5 / 6) * beta * math.sqrt(8 * g_p), rel=1e-12)


def test_plate_grain_friction_is_its_own() -> None:
    rows, _ = pair_coeffs(_ctx(), 1e-5, 1e-5, 3)
    friction = {(r["i"], r["j"]): r["friction"] for r in rows}
    assert friction == {(1, 1): 0.5, (1, 2): 0.5, (1, 3): 0.4, (2, 2): 0.5, (2, 3): 0.5,
                        (3, 3): 0.5}


def test_rolling_stiffness_from_the_static_contact_or_the_bed() -> None:
    import pandas as pd

    ctx = _ctx()
    e_p = contact.effective_modulus(5e6, 0.25)
    a_pair, a_wall = typical_contact_radius(ctx, None, e_p, e_p / 2)
    r, m = 3e-3, contact.sphere_mass(3e-3, 2500.0)
    # the sphere at rest on the wall: 4/3 E* sqrt(R) d^1.5 = m g
    d = a_wall**2 / r
    assert 4 / 3 * (e_p / 2) * math.sqrt(r) * d**1.5 == pytest.approx(m * 9.81, rel=1e-9)
    # a bed: the mean of its own contacts (two pairs overlapping 1 and 3 um, one apart)
    grains = pd.DataFrame({"x": [0.0, 6e-3 - 1e-6, 12e-3 - 4e-6, 30e-3], "y": 0.0,
                           "z": 0.01, "radius": r})
    a_bed, _ = typical_contact_radius(ctx, grains, e_p, e_p)
    assert a_bed == pytest.approx(0.5 * (math.sqrt(r / 2 * 1e-6) + math.sqrt(r / 2 * 3e-6)))
    assert a_bed != pytest.approx(a_pair)


def test_version_line_and_refused_cases(tmp_path: Path) -> None:
    line = "Large-scale Atomic/Molecular Massively Parallel Simulator - 29 Sep 2021 - Update 2"
    assert parse_version("banner\n" + line + "\n") == "29 Sep 2021 Update 2"
    assert parse_version("no such line") is None
    with pytest.raises(InputError) as exc:
        ENGINE.render("sinter", {}, tmp_path)
    assert "sinter" in str(exc.value) and "point_load" in str(exc.value)


def test_2d_decks_make_disks_and_3d_decks_keep_spheres(tmp_path: Path) -> None:
    """Rendering only (no binary): a 2D layer deck resets read_data's sphere mass to the
    areal density rho t and rotates disks (nve/sphere disc) in LAMMPS' x-y plane, with the
    contract's z as y in the data file; a 3D bed deck has neither. A 2D case without
    dimension 2 is refused in one line."""
    import numpy as np
    import pandas as pd

    from granbench.params import validate
    from granbench.scenes import bed, point_load

    for d in ("2d", "3d", "bad"):
        (tmp_path / d).mkdir()
    p = validate(point_load.PointLoadParams(n_disks=40, width_d=10.0))
    grains = pd.DataFrame({"id": [1, 2], "x": [0.004, 0.01], "y": 0.0, "z": [0.0011, 0.003],
                           "radius": p.diameter_m / 2, "frozen": [False, False]})
    deck = ENGINE.render("point_bed", point_load.bed_context(p, grains), tmp_path / "2d",
                         {"grains": grains}).read_text()
    assert "dimension       2" in deck and "nve/sphere disc" in deck
    rho_t = p.density_kg_m3 * p.thickness_m
    assert f"set             group all density/disc {rho_t!r}" in deck
    assert "gravity" in deck and "vector 0.0 -1.0 0.0" in deck
    atoms = (tmp_path / "2d" / "grains.data").read_text().split("Atoms")[1].split()
    assert np.allclose([float(v) for v in atoms[4:7]], [0.004, 0.0011, 0.0])  # x, y = z, 0
    b = validate(bed.BedParams(length_d=6.0, width_d=4.0, depth_d=2.0))
    cloud = grains.assign(y=0.002, z=[0.004, 0.008])
    deck3 = ENGINE.render("bed", bed.bed_context(b, cloud), tmp_path / "3d",
                          {"grains": cloud}).read_text()
    assert "disc" not in deck3 and "nve/sphere" in deck3
    with pytest.raises(InputError) as exc:
        ENGINE.render("point_bed", {**point_load.bed_context(p, grains), "dimension": 3},
                      tmp_path / "bad", {"grains": grains})
    assert exc.value.field == "dimension" and "allowed: 2" in str(exc.value)


# --- verification items on the real binary ------------------------------------------------------

ITEMS = ["co1-hertz-pair", "co2-hertz-wall", "co3-hertz-e0.25", "co3-hooke-e0.40",
         "co4-tan1.5", "incline-rolling-friction-rolls", "incline-rolling-stiffness-rocks",
         "incline-pair-slides", "column-static-overlaps"]


@pytest.mark.lammps
@no_lmp
@pytest.mark.parametrize("name", ITEMS)
def test_verification_item_passes(name: str, tmp_path: Path) -> None:
    item = suite.item(name)
    measured, note = suite._measure_run(ENGINE, item, tmp_path / name, 300.0)
    rows = suite.check_rows(item, "lammps", measured, note)
    assert rows and all(r.passed for r in rows), [(r.quantity, r.value, r.expected, r.note)
                                              for r in rows]


# --- scenes -------------------------------------------------------------------------------------

SMALL = dict(length_d=6.0, width_d=4.0, depth_d=3.0, diameter_m=6e-3, young_pa=5e6)
SLIDER = dict(length_d=12.0, width_d=8.0, depth_d=3.0, diameter_m=6e-3, young_pa=5e6,
              sigma_star=9.0, max_time_s=0.5, l_star=SLIDER_L_STAR, shallow_ok=True)


@pytest.fixture(scope="module")
def shared(tmp_path_factory: pytest.TempPathFactory):
    """One cache (one bed per box) for the module."""
    root = tmp_path_factory.mktemp("lammps-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRANBENCH_CACHE", str(root))
        yield root


@pytest.mark.lammps
@no_lmp
def test_tilt_avalanches(shared: Path, tmp_path: Path) -> None:
    p = TiltParams(**SMALL)
    r = run_scene("tilt", ENGINE, p, tmp_path / "tilt", timeout_s=300)
    assert r.run.ok, r.run.message + "\n" + r.run.log_tail
    # measured 36.4 deg (LIGGGHTS on its own bed of this box: 36.5)
    assert p.theta_start_deg < r.summary["theta_a_deg"] < p.theta_max_deg
    series = r.tables["series"]
    assert list(series.columns) == ["time", "theta_deg", "ke", "surface_disp"]
    assert series.theta_deg.to_numpy() == pytest.approx(
        p.theta_start_deg + p.rate_deg_s * series.time.to_numpy(), rel=1e-9)
    assert series.surface_disp.iloc[-1] > p.avalanche_disp_d * p.diameter_m
    assert (series.surface_disp.iloc[:-1] <= p.avalanche_disp_d * p.diameter_m).all()


@pytest.mark.lammps
@no_lmp
@pytest.mark.parametrize("theta, mu, sigma_star, outcome", GLUED_CASES)
def test_slider_on_glued_grains(shared: Path, tmp_path: Path, theta: float, mu: float,
                                sigma_star: float, outcome: str) -> None:
    p = glued_params(SLIDER, theta, mu, sigma_star)
    s, series = glued_run(ENGINE, p, tmp_path)
    check_glued(s, series, p, outcome)


@pytest.mark.lammps
@no_lmp
def test_heavy_slider_stops_on_a_gentle_slope(shared: Path, tmp_path: Path) -> None:
    p = SliderParams(**{**SLIDER, "max_time_s": 1.0}, theta_a_deg=28.0, delta_theta_deg=18.0,
                     p_star=5.0)
    s, series = free_run(ENGINE, p, tmp_path)
    # measured: 0.34 d, track 1.5 mm, the surface away from it crept 0.11 d
    check_heavy(s, series, p)
    assert 0.0 <= s["distance_d"] < 2.0 and 0.0 < s["track_depth_m"] < p.diameter_m


# --- the speed benchmark's bookkeeping (a tiny bed: the figures come from the benchmark) ------

@pytest.mark.lammps
@no_lmp
def test_engine_speed_counts_particle_steps_per_engine_cpu_second(tmp_path: Path,
                                                                  monkeypatch) -> None:
    import json

    from granbench.bench import engine_speed

    monkeypatch.setitem(engine_speed.SIZES, "quick", (200, 300))
    out = tmp_path / "speed.json"
    assert engine_speed.main(["--engine", "lammps", "--repeats", "2", "--out", str(out),
                              "--work", str(tmp_path / "w")]) == 0
    res = json.loads(out.read_text())
    row = res["engines"]["lammps"]
    assert [r["status"] for r in row["runs"]] == ["ok", "ok"]
    cpu = sorted(r["cpu_s"] for r in row["runs"])
    assert 0.0 < cpu[0] and row["cpu_s_median"] == pytest.approx(sum(cpu) / 2)
    assert row["particle_steps_per_cpu_s"] == pytest.approx(200 * 300 / row["cpu_s_median"])
    assert engine_speed.main(["--engine", "lammps", "--repeats", "0", "--out", str(out)]) == 2

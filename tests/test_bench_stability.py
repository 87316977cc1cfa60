"""The stability benchmark's quick configuration on the real engines (granbench.bench).

A packed frictionless box of ~60 grains is swept in dt on every installed engine and both
contact models; the elastic gas is swept on every engine; the overhead is measured once.

Why the bracket on the measured limit: below the damped critical step of the linearised
contact network (theory.network_step) every vibration mode decays, so the largest step
classified ok cannot be below it (0.9: the network changes a little while the box relaxes;
the quick sweep brackets the limit to 25 %). Above the undamped limit 2 / w_max the
top mode grows by a factor > 1.3 per step and the 400-step run blows up well before its end;
between the two limits the growth can be slow and a contact opening (no tension) can stop it,
so the deck may still see a resting bed. Hence 0.9 dt_c <= largest ok <= 1.5 x 2 / w_max, a
window of about 0.9 to 2.2 dt_c at the damping ratios here (zeta ~0.4).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granbench import contact
from granbench.bench import overhead, probes, stability, theory
from granbench.bench.__main__ import main
from granbench.engines import ENGINES as NAMES
from granbench.engines import get_engine

ENGINES = [pytest.param(name, marks=pytest.mark.skipif(get_engine(name).find() is None,
                                                       reason=f"{name} not installed"))
           for name in NAMES]
_SWEEPS: dict[tuple[str, str], dict] = {}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("bench")


@pytest.fixture(scope="module")
def bed(workdir: Path) -> Iterator[pd.DataFrame]:
    mp = pytest.MonkeyPatch()
    mp.setenv("GRANBENCH_CACHE", str(workdir / "cache"))
    try:
        yield probes.prepare_box("quick", workdir)
    finally:
        mp.undo()


def sweep(name: str, model: str, bed: pd.DataFrame, workdir: Path) -> dict:
    if (name, model) not in _SWEEPS:
        _SWEEPS[name, model] = stability.stability_sweep(get_engine(name), model, "quick",
                                                         workdir, bed=bed)
    return _SWEEPS[name, model]


def test_network_step_of_one_pair_is_the_pair_formula() -> None:
    r, rho, young, nu, delta = 1e-3, 2500.0, 1e7, 0.25, 2e-6
    grains = pd.DataFrame({"x": [0.0, 2 * r - delta], "y": 0.0, "z": 1.0, "radius": r})
    mat = theory.Material("hertz", young, nu, young, nu, rho, 0.3, 0.0, 0.0)
    net = theory.network_step(grains, mat)
    m_eff = contact.sphere_mass(r, rho) / 2
    k = 2 * contact.effective_modulus(young, nu) * math.sqrt(r / 2 * delta)
    assert net.dt_c_undamped == pytest.approx(2 * math.sqrt(m_eff / k), rel=1e-9)
    assert net.dt_c == pytest.approx(theory.pair_step(m_eff, k, math.sqrt(5 / 6) * 0.3),
                                     rel=1e-6)
    assert net.zeta_top == pytest.approx(math.sqrt(5 / 6) * 0.3, rel=1e-6)


@pytest.mark.parametrize("model", ["hertz", "hooke"])
@pytest.mark.parametrize("name", ENGINES)
def test_box_sweep_classifies_and_brackets_the_network_step(name: str, model: str,
                                                            bed: pd.DataFrame,
                                                            workdir: Path) -> None:
    res = sweep(name, model, bed, workdir)
    s, pts = res["summary"], pd.DataFrame(res["points"])
    tiny = pts[pts.fraction == 0.01].iloc[0]
    assert tiny.status == "ok" and tiny.max_overlap_d < 0.01, tiny.message
    # far above critical (10 Rayleigh steps, 7-10 x dt_c): the deck's own verdict
    far = pts[pts.fraction == 10.0].iloc[0]
    assert far.status == "unstable", far.message
    # never a blown-up state passed as a result below the theoretical step
    below = pts[(pts.fraction * s["rayleigh_s"] <= s["network_dt_c_s"]) & (pts.status == "ok")]
    assert len(below) >= 1 and not below.suspect.any()
    lo = s["largest_ok_dt_s"]
    assert 0.9 * s["network_dt_c_s"] <= lo <= 1.5 * s["network_dt_c_undamped_s"], s
    assert s["smallest_failed_fraction"] / s["largest_ok_fraction"] <= 1.25 + 1e-9


@pytest.mark.parametrize("name", ENGINES)
def test_gas_energy_drift_is_second_order_and_blow_up_is_unstable(name: str,
                                                                   workdir: Path) -> None:
    res = stability.gas_sweep(get_engine(name), "quick", workdir)
    s, pts = res["summary"], pd.DataFrame(res["points"]).set_index("fraction")
    assert pts.loc[0.01, "status"] == "ok" and pts.loc[0.01, "energy_error"] < 1e-4
    assert pts.loc[4.0, "status"] == "unstable", pts.loc[4.0, "message"]
    # velocity Verlet: energy error over a fixed time ~ dt^2 (Hertz onset: a bit steeper)
    assert 1.5 <= s["drift_exponent"] <= 3.0, s
    assert not s["suspect"]


def test_overhead_fraction_is_sane(tmp_path: Path) -> None:
    name = "liggghts" if get_engine("liggghts").find() is not None else "reference"
    res = overhead.measure(get_engine(name), "quick", tmp_path / "work", repeats=2)
    assert res["all_ok"]
    med = res["median_s"]
    assert all(v >= 0 for v in med.values()) and med["launch"] > 0
    assert res["bare_engine_s"] > 0 and 0 < res["fixed_cost_s"] < 3.0
    assert res["fraction_of_30s_run"] == pytest.approx(res["fixed_cost_s"] / 30.0)
    assert res["fraction_of_30s_run"] < 0.1


def test_command_line_writes_overhead_json(tmp_path: Path) -> None:
    name = "liggghts" if get_engine("liggghts").find() is not None else "reference"
    rc = main(["overhead", "--quick", "--engine", name, "--out", str(tmp_path / "out"),
               "--work", str(tmp_path / "work")])
    assert rc == 0
    doc = pd.read_json(tmp_path / "out" / "overhead.json", typ="series")
    assert doc["configuration"] == "quick" and doc["engines"][0]["engine"] == name


def test_unknown_engine_is_refused_in_one_line(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["stability", "--engine", "nosuch"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--engine" in err and "liggghts" in err


def test_crossing_interpolates_in_log_log() -> None:
    young = pd.Series([1e5, 1e7])
    overlap = pd.Series([0.1, 0.1 * 100 ** (-2 / 3)])  # delta ~ E^(-2/3)
    e1 = stability._crossing(young, overlap)
    assert e1 == pytest.approx(1e5 * 10**1.5, rel=1e-9)
    assert np.isfinite(e1)


def test_overstep_merge_keeps_the_rest_of_stability_json(tmp_path: Path) -> None:
    (tmp_path / "stability.json").write_text('{"configuration": "full", "box": [1]}')
    from granbench.bench import overstep

    rows = [{"scene": "tilt", "timestep_fraction": f, "rest_ke_per_mgd": v}
            for f, v in ((0.2, 1e-12), (0.6, 1e-5), (0.8, None))]
    sep = overstep.separation(rows)
    assert sep["separates"] and sep["n_over"] == 1 and sep["trusted_max"] == 1e-12
    # a trusted rest above an over-stepped one: no separation
    assert not overstep.separation(rows + [{"scene": "tilt", "timestep_fraction": 0.3,
                                            "rest_ke_per_mgd": 2e-5}])["separates"]
    overstep.merge(tmp_path, {"rows": rows})
    doc = json.loads((tmp_path / "stability.json").read_text())
    assert doc["box"] == [1] and doc["overstep"]["rows"][1]["rest_ke_per_mgd"] == 1e-5

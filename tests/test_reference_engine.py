"""The reference engine adapter: deck = JSON context, subprocess run, status protocol, table."""

from __future__ import annotations

import json

import pytest

from granbench import contact, contract
from granbench.engines.reference import ENGINE, Reference
from granbench.pipeline import run_case
from granbench.reference.output import COLUMNS
from granbench.runner import RunStatus

R, RHO, E, NU = 1e-3, 2500.0, 5e7, 0.25


def incline_ctx(**over):
    ctx = {"case": "incline", **contract.words("free", ("particles",)), "body": "pair",
           "model": "hertz", "natoms": 2, "radius": R,
           "density": RHO, "young": E, "poisson": NU, "restitution": 0.5,
           "damping_ratio": contact.damping_ratio("hertz", 0.5), "friction": 0.3,
           "rolling_friction": 0.0, "wall_young": E, "wall_poisson": NU, "hooke_kn": 200.0,
           "hooke_kn_wall": 400.0, "char_velocity": 1.0, "gravity": 9.81, "theta_deg": 30.0,
           "dt": 0.3 * contact.rayleigh_time_step(R, RHO, E, NU), "steps": 500,
           "dump_every": 100, "check_every": 50, "ke_max": 1e-3,
           "box_lo": [-1.0, -1.0, -R], "box_hi": [1.0, 1.0, 1.0], "seed": 10007}
    ctx.update(over)
    return ctx


def test_descriptor_and_version():
    d = ENGINE.descriptor
    assert isinstance(ENGINE, Reference) and d.name == "reference"
    assert d.deck_name == "deck.json" and d.template_ext == ".json"
    found = ENGINE.find()
    assert found is not None and found.version


def test_run_ok_and_table(tmp_path):
    ctx = incline_ctx()
    result, tables = run_case(ENGINE, "incline", ctx, tmp_path / "run", timeout_s=120)
    assert result.status is RunStatus.OK, (result.message, result.log_tail)
    deck = json.loads((tmp_path / "run" / "deck.json").read_text())
    assert deck["theta_deg"] == 30.0 and deck["case"] == "incline"
    df = tables["particles"]
    assert list(df.columns) == list(COLUMNS)
    assert sorted(df["step"].unique()) == [0, 100, 200, 300, 400, 500]
    assert sorted(df["id"].unique()) == [1, 2]
    last = df[df["step"] == 500]
    assert (last["vx"] > 0).all() and last["mass"].iloc[0] == pytest.approx(
        contact.sphere_mass(R, RHO))


def test_a_time_step_past_its_limit_is_refused(tmp_path):
    """(An unstable run is the engine contract's: tests/test_engine_contract.py.)"""
    dt_r = contact.rayleigh_time_step(R, RHO, E, NU)
    refused = incline_ctx(dt=2 * dt_r)
    result, _ = run_case(ENGINE, "incline", refused, tmp_path / "r", timeout_s=120)
    assert result.status is RunStatus.DECK_ERROR
    assert "dt:" in result.message and "allowed" in result.message

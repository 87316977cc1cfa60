"""The LIGGGHTS adapter against the real /usr/bin/liggghts (each run takes about a second).

Marked `liggghts`; skipped when the binary is not installed.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
from pathlib import Path
from typing import Any

import pytest

from granbench import contact, contract
from granbench.engines.liggghts import ENGINE, Liggghts
from granbench.errors import InputError
from granbench.pipeline import run_case
from granbench.runner import RunStatus

pytestmark = [
    pytest.mark.liggghts,
    pytest.mark.skipif(ENGINE.locate() is None, reason="liggghts not installed"),
]

R, RHO, E, NU, V = 0.01, 2800.0, 48e9, 0.2, 10.0  # Chung & Ooi test 1
MASS = 4.0 / 3.0 * math.pi * R**3 * RHO
T_C = 4.0339e-5  # Hertz contact time of test 1 [s]
CONTRACT = ["step", "time", "id", "x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz", "fx", "fy",
            "fz", "radius", "mass"]


def impact_context(**overrides: Any) -> dict[str, Any]:
    dt = T_C / 50.0
    ctx: dict[str, Any] = dict(
        natoms=2, ke_max=1.1 * MASS * V**2, box_lo=[-0.1, -0.1, -0.1], box_hi=[0.1, 0.1, 0.1],
        dt=dt, steps=153, dump_every=5, check_every=20, seed=10007, model="hertz", radius=R,
        density=RHO, young=E, poisson=NU, restitution=1.0, friction=0.3, rolling_friction=0.0,
        wall_young=E, wall_poisson=NU, hooke_kn=1e8, hooke_kn_wall=1e8, char_velocity=V,
        gravity=0.0, theta_deg=0.0, geometry="pair", gap=2e-5, speed=V, tangential_speed=0.0,
        **contract.words("free", ("particles",)))
    ctx.update(overrides)
    ctx.setdefault("damping_ratio", contact.damping_ratio(ctx["model"], ctx["restitution"]))
    return ctx


def incline_context(**overrides: Any) -> dict[str, Any]:
    r = 1e-3
    ctx = impact_context(natoms=1, radius=r, density=2500.0, young=5e7, poisson=0.25,
                         wall_young=5e7, wall_poisson=0.25, restitution=0.5, friction=0.3,
                         dt=5e-6, steps=8000, dump_every=200, check_every=1000, gravity=9.81,
                         theta_deg=30.0, body="sphere", ke_max=1e-3,
                         box_lo=[-0.5, -0.5, -r], box_hi=[0.5, 0.5, 0.5])
    for impact_only in ("geometry", "gap", "speed", "tangential_speed"):
        del ctx[impact_only]
    ctx.update(overrides)
    ctx["damping_ratio"] = contact.damping_ratio(ctx["model"], ctx["restitution"])
    return ctx


class BrokenDeck(Liggghts):
    """The real adapter, with a line appended to the rendered deck."""

    def __init__(self, line: str):
        self.line = line

    def render(self, case: str, context: dict[str, Any], rundir: Path, inputs=None) -> Path:
        deck = super().render(case, context, rundir, inputs)
        text = deck.read_text().replace('print           "GRANBENCH_STATUS ok"', self.line)
        deck.write_text(text + '\nprint "GRANBENCH_STATUS ok"\n')
        return deck


def test_version() -> None:
    found = ENGINE.find()
    assert found is not None and found.version.startswith("LIGGGHTS-PUBLIC 3.8")


def test_good_impact_is_ok_with_contract_columns(tmp_path: Path) -> None:
    result, tables = run_case(ENGINE, "impact", impact_context(), tmp_path)
    assert result.status is RunStatus.OK, result.message + "\n" + result.log_tail
    df = tables["particles"]
    assert set(CONTRACT) <= set(df.columns)
    assert df["id"].tolist()[:2] == [1, 2] and df["step"].dtype.kind == "i"
    steps = sorted(set(df["step"]))
    assert steps[0] == 0 and steps[-1] == 153 and steps[1] == 5  # every dump_every + the last
    assert df["time"].iloc[-1] == pytest.approx(153 * T_C / 50.0)
    assert df["mass"].iloc[0] == pytest.approx(MASS)
    # the spheres met and bounced back elastically
    overlap = 2 * R - df[df.id == 2].x.to_numpy() + df[df.id == 1].x.to_numpy()
    assert overlap.max() == pytest.approx(274e-6, rel=0.02)
    assert df[df.id == 1].vx.iloc[-1] == pytest.approx(-V, rel=1e-3)
    assert "thermo" in tables and tables["thermo"]["block"].nunique() > 1


def test_unknown_command_is_deck_error(tmp_path: Path) -> None:
    result, tables = run_case(BrokenDeck("no_such_command 1 2"), "impact", impact_context(),
                              tmp_path)
    assert result.status is RunStatus.DECK_ERROR
    assert "ERROR" in result.message and "no_such_command" in result.message
    assert tables == {}


def test_missing_file_is_deck_error(tmp_path: Path) -> None:
    result, _ = run_case(BrokenDeck("include missing_file.in"), "impact", impact_context(),
                         tmp_path)
    assert result.status is RunStatus.DECK_ERROR and "ERROR" in result.message


def test_huge_timestep_is_unstable_in_parallel(tmp_path: Path) -> None:
    result, _ = run_case(ENGINE, "impact", impact_context(dt=T_C / 50.0 * 100), tmp_path,
                         nprocs=2)
    assert result.status is RunStatus.UNSTABLE, result.message + "\n" + result.log_tail


def test_missing_binary_names_what_it_looked_for(tmp_path: Path) -> None:
    """(The status itself is the engine contract's: tests/test_engine_contract.py.)"""
    engine = Liggghts()
    engine.__dict__["descriptor"] = dataclasses.replace(ENGINE.descriptor,
                                                        binary="liggghts-not-installed")
    result, _ = run_case(engine, "impact", impact_context(), tmp_path)
    assert "liggghts-not-installed" in result.message and "apt-get" in result.message


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="mpirun missing")
def test_parallel_run(tmp_path: Path) -> None:
    result, tables = run_case(ENGINE, "impact", impact_context(), tmp_path, nprocs=2)
    assert result.status is RunStatus.OK, result.message + "\n" + result.log_tail
    assert "on 2 procs" in result.log_tail
    df = tables["particles"]
    assert df.groupby("step").size().eq(2).all() and df["step"].max() == 153
    assert df[df.id == 1].vx.iloc[-1] == pytest.approx(-V, rel=1e-3)


def test_hooke_wall_stiffness_is_hooke_kn_wall(tmp_path: Path) -> None:
    # contact time of an elastic linear spring: pi sqrt(m / kn_wall)
    kn = 2.0e7
    t_c = math.pi * math.sqrt(MASS / kn)
    ctx = impact_context(model="hooke", geometry="wall", natoms=1, hooke_kn_wall=kn,
                         hooke_kn=1.5 * kn, wall_young=1000 * E, dt=t_c / 200, steps=300,
                         dump_every=1, gap=0.0, ke_max=0.6 * MASS * V**2)
    result, tables = run_case(ENGINE, "impact", ctx, tmp_path)
    assert result.status is RunStatus.OK, result.message + "\n" + result.log_tail
    p = tables["particles"]
    touching = p[p.z < R]
    assert len(touching) * ctx["dt"] == pytest.approx(t_c, rel=0.02)


def test_rigid_pair_slides_without_rolling(tmp_path: Path) -> None:
    ctx = incline_context(body="pair", natoms=2, theta_deg=30.0)
    result, tables = run_case(ENGINE, "incline", ctx, tmp_path)
    assert result.status is RunStatus.OK, result.message + "\n" + result.log_tail
    df = tables["particles"]
    p1, p2 = df[df.id == 1], df[df.id == 2]
    assert (p2.x.to_numpy() - p1.x.to_numpy()) == pytest.approx(2e-3, rel=1e-6)
    assert abs(p1.wy.iloc[-1]) < 1e-3  # no rolling
    th = math.radians(30.0)
    a = 9.81 * (math.sin(th) - 0.3 * math.cos(th))
    t = p1.time.to_numpy()
    late = t > 0.01
    slope = (p1.vx.to_numpy()[late][-1] - p1.vx.to_numpy()[late][0]) / (t[late][-1] - t[late][0])
    assert slope == pytest.approx(a, rel=1e-3)


def test_damped_rebound_has_no_tension_and_the_contract_restitution(tmp_path: Path) -> None:
    # LIGGGHTS' keyword is not e: it is the number whose beta is damping_ratio
    ctx = impact_context(geometry="wall", natoms=1, restitution=0.5, steps=1000, dump_every=1,
                         check_every=100, dt=T_C / 500, gap=0.0)
    result, tables = run_case(ENGINE, "impact", ctx, tmp_path)
    assert result.status is RunStatus.OK, result.message + "\n" + result.log_tail
    deck = (tmp_path / "deck.in").read_text()
    commands = [ln for ln in deck.splitlines() if not ln.startswith("#")]
    assert sum(ln.endswith("limitForce on") for ln in commands) == 2  # pair style and wall
    keyword = contact.restitution_keyword_for(ctx["damping_ratio"])
    assert f"coefficientRestitution peratomtypepair 2 {keyword!r}" in deck
    p = tables["particles"]
    assert (p.fz >= 0).all()  # the wall never pulls
    assert p.vz.iloc[-1] / V == pytest.approx(0.5, rel=0.01)


def test_restitution_below_liggghts_floor_is_refused(tmp_path: Path) -> None:
    # e = 0.2 with no tension needs coefficientRestitution 0.034; LIGGGHTS requires > 0.05
    with pytest.raises(InputError, match=r"restitution: 0.2 is below .* \[0.21\d\d, 1\]"):
        run_case(ENGINE, "impact", impact_context(restitution=0.2), tmp_path)
    assert not (tmp_path / "deck.in").exists()

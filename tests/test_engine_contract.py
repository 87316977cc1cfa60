"""The engine contract, one suite for every engine granbench knows (engines/*.toml): the same
case and the same checks, so an adapter added tomorrow is held to them without a test file of
its own. Engine-specific behaviour (LIGGGHTS' thermo blocks, YADE's sockets, LAMMPS' keyword
conversions, the reference's dt refusal) stays in the per-engine files."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from granbench import catalog, contact
from granbench.engines import ENGINES, get_engine
from granbench.engines.base import Engine, Found
from granbench.parse.yade_output import COLUMNS
from granbench.pipeline import run_case
from granbench.runner import RunStatus


def impact(**overrides) -> dict:
    """The verification suite's head-on pair (10 mm glass-like spheres at 10 m/s each way,
    elastic, 620 steps), with overrides."""
    entry = catalog.entry("impact")
    ctx, _ = entry.build(catalog.params_for("impact", {}))
    return {**ctx, **overrides}


@pytest.fixture(params=ENGINES)
def engine(request) -> Engine:
    eng = get_engine(request.param)
    assert eng.find() is not None, eng.missing_message()  # `make setup` installs every engine
    return eng


def test_a_good_run_is_ok_with_the_contract_columns(engine, tmp_path: Path) -> None:
    ctx = impact()
    result, tables = run_case(engine, "impact", ctx, tmp_path)
    assert result.status is RunStatus.OK, result.message + "\n" + result.log_tail
    df = tables["particles"]
    assert set(COLUMNS) <= set(df.columns)
    assert sorted(set(df["id"])) == [1, 2] and df["step"].dtype.kind == "i"
    steps = sorted(set(df["step"]))
    assert steps[0] == 0 and steps[-1] == ctx["steps"]
    assert df["time"].max() == pytest.approx(ctx["steps"] * ctx["dt"], rel=1e-9)
    mass = contact.sphere_mass(ctx["radius"], ctx["density"])
    assert df["mass"].iloc[0] == pytest.approx(mass, rel=1e-6)
    # the pair met and bounced back elastically (restitution 1)
    last = df[df.step == ctx["steps"]].set_index("id")
    assert last.vx[1] == pytest.approx(-ctx["speed"], rel=1e-2)
    assert last.vx[2] == pytest.approx(ctx["speed"], rel=1e-2)


def test_a_time_step_far_past_stability_is_unstable_never_ok(engine, tmp_path: Path) -> None:
    # 200 contact times per step: the spheres pass through each other or blow up
    ctx = impact(dt=impact()["dt"] * 2000, steps=200, check_every=1, dump_every=100,
                 unsafe_skip_dt_check=True)
    result, tables = run_case(engine, "impact", ctx, tmp_path)
    assert result.status is RunStatus.UNSTABLE, result.message + "\n" + result.log_tail
    assert tables == {}


def test_a_run_past_its_time_limit_is_a_timeout(engine, tmp_path: Path) -> None:
    ctx = impact(steps=100_000_000, dump_every=100_000_000, check_every=100_000,
                 box_lo=[-1e9] * 3, box_hi=[1e9] * 3, ke_max=1e9)
    result, tables = run_case(engine, "impact", ctx, tmp_path, timeout_s=3.0)
    assert result.status is RunStatus.TIMEOUT, result.message
    assert tables == {} and result.wall_s < 30.0


def test_a_missing_binary_is_engine_not_found_with_the_install_line(engine,
                                                                   tmp_path: Path) -> None:
    missing = type(engine)()
    missing.__dict__["descriptor"] = dataclasses.replace(
        engine.descriptor, binary=f"{engine.name}-not-installed")
    missing.locate = lambda: None  # the reference's binary is this interpreter
    result, tables = run_case(missing, "impact", impact(), tmp_path)
    assert result.status is RunStatus.ENGINE_NOT_FOUND and tables == {}
    assert engine.name in result.message and engine.descriptor.install in result.message


def test_a_process_killed_by_a_signal_is_a_crash(engine, tmp_path: Path) -> None:
    class Killed(type(engine)):  # type: ignore[misc, valid-type]
        def command(self, found: Found, deck: Path, nprocs: int = 1) -> list[str]:
            return ["sh", "-c", "echo starting; kill -SEGV $$"]

    result, tables = run_case(Killed(), "impact", impact(), tmp_path)
    assert result.status is RunStatus.ENGINE_CRASH, result.message
    assert tables == {} and not math.isnan(result.wall_s)

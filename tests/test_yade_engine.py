"""The YADE adapter against the real yade module (Debian's python3 + /usr/bin/yade-double).

Each run takes a few seconds (importing yade costs ~1.5 s). Marked `yade`; skipped when yade is
not installed.
"""

from __future__ import annotations

import math
import os
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from granbench import contact, contract
from granbench.engines.yade import ENGINE, Yade
from granbench.parse.yade_output import COLUMNS
from granbench.pipeline import run_case
from granbench.runner import RunStatus
from granbench.verify import physics

pytestmark = [
    pytest.mark.yade,
    pytest.mark.skipif(ENGINE.locate() is None, reason="yade (python3 + yade-double) missing"),
]

R, RHO, E, NU, V = 0.01, 2800.0, 48e9, 0.2, 10.0  # Chung & Ooi test 1
MASS = 4.0 / 3.0 * math.pi * R**3 * RHO
T_C = 4.03e-5  # Hertz contact time of test 1 [s]


def impact_context(**overrides: Any) -> dict[str, Any]:
    dt = T_C / 100.0
    ctx: dict[str, Any] = dict(
        natoms=2, ke_max=4.0 * MASS * V**2, box_lo=[-0.1, -0.1, -0.1], box_hi=[0.1, 0.1, 0.1],
        dt=dt, steps=250, dump_every=50, check_every=10, seed=10007, model="hertz", radius=R,
        density=RHO, young=E, poisson=NU, restitution=1.0, friction=0.3, rolling_friction=0.0,
        wall_young=E, wall_poisson=NU, hooke_kn=1e8, hooke_kn_wall=1e8, char_velocity=V,
        gravity=0.0, theta_deg=0.0, geometry="pair", gap=1e-6, speed=V, tangential_speed=0.0,
        **contract.words("free", ("particles",)))
    ctx.update(overrides)
    ctx.setdefault("damping_ratio", contact.damping_ratio(ctx["model"], ctx["restitution"]))
    return ctx


class ScriptYade(Yade):
    """The real adapter, but with a hand-written script instead of a rendered template."""

    def __init__(self, source: str):
        self.source = source

    def render(self, case: str, context: dict[str, Any], rundir: Path, inputs=None) -> Path:
        deck = rundir / self.descriptor.deck_name
        deck.write_text(self.source)
        return deck


def test_good_impact_is_ok_with_contract_columns(tmp_path: Path) -> None:
    result, tables = run_case(ENGINE, "impact", impact_context(), tmp_path)
    assert result.status is RunStatus.OK, result.message + "\n" + result.log_tail
    assert result.engine_version.startswith("yade 2023")
    df = tables["particles"]
    assert tuple(df.columns) == COLUMNS
    assert sorted(df["step"].unique()) == [0, 50, 100, 150, 200, 250]
    assert sorted(df["id"].unique()) == [1, 2]
    last = df[df["step"] == 250].set_index("id")
    # elastic head-on impact: the spheres swap velocities
    assert last.loc[1, "vx"] == pytest.approx(-V, rel=1e-3)
    assert last.loc[2, "vx"] == pytest.approx(V, rel=1e-3)
    assert df["mass"].iloc[0] == pytest.approx(MASS)
    assert (tmp_path / "yadeimport.py").resolve() == Path(ENGINE.module).resolve()


# --- no listening sockets -------------------------------------------------------------------
def _listening_inodes() -> set[str]:
    """Socket inodes in LISTEN state (TCP state 0A) from /proc/net/tcp and tcp6."""
    inodes: set[str] = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            parts = row.split()
            if len(parts) > 9 and parts[3] == "0A":
                inodes.add(parts[9])
    return inodes


def _processes_in(cwd: Path) -> list[int]:
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                if Path(os.readlink(f"/proc/{entry}/cwd")) == cwd:
                    pids.append(int(entry))
            except OSError:
                pass
    return pids


def _socket_inodes(pid: int) -> set[str]:
    out = set()
    try:
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:["):
                out.add(link[8:-1])
    except OSError:
        pass
    return out


class ListenWatcher:
    """Polls, while a run goes on, for listening TCP sockets owned by processes whose working
    directory is the run directory."""

    def __init__(self, rundir: Path):
        self.rundir = rundir.resolve()
        self.seen_pids: set[int] = set()
        self.listening: set[str] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)

    def _poll(self) -> None:
        while not self._stop.is_set():
            pids = _processes_in(self.rundir)
            self.seen_pids.update(pids)
            owned = set().union(*(_socket_inodes(p) for p in pids)) if pids else set()
            self.listening |= owned & _listening_inodes()
            time.sleep(0.05)

    def __enter__(self) -> ListenWatcher:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def test_watcher_detects_a_listening_child(tmp_path: Path) -> None:
    """Control for the check below: a child that listens (as /usr/bin/yade's prompt and XMLRPC
    server do) is seen."""
    import subprocess
    import sys

    code = ("import socket, time; s = socket.socket(); s.bind(('127.0.0.1', 0)); s.listen();"
            " time.sleep(1.5)")
    with ListenWatcher(tmp_path) as w:
        subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True)
    assert w.seen_pids and w.listening


def test_yade_run_opens_no_listening_socket(tmp_path: Path) -> None:
    # long enough (~3 s after the import) for any server thread to be up
    ctx = impact_context(steps=600_000, dump_every=600_000, check_every=100_000,
                         box_lo=[-10.0, -10.0, -10.0], box_hi=[10.0, 10.0, 10.0])
    with ListenWatcher(tmp_path) as w:
        result, _ = run_case(ENGINE, "impact", ctx, tmp_path, timeout_s=120)
    assert result.status is RunStatus.OK, result.message
    assert w.seen_pids, "the watcher never saw the yade process"
    assert not w.listening, f"yade run opened listening sockets {w.listening}"


# --- failures ---------------------------------------------------------------------------------
def test_script_error_is_deck_error_with_the_error_line(tmp_path: Path) -> None:
    engine = ScriptYade("from yadeimport import *\nO.dt = 1e-6\nundefined_name_xyz + 1\n")
    result, tables = run_case(engine, "impact", impact_context(), tmp_path)
    assert result.status is RunStatus.DECK_ERROR
    assert result.message.startswith("NameError")
    assert "undefined_name_xyz" in result.message
    assert tables == {}


def test_yade_attribute_error_is_deck_error(tmp_path: Path) -> None:
    engine = ScriptYade("from yadeimport import *\nFrictMat(youngg=1.0)\n")
    result, _ = run_case(engine, "impact", impact_context(), tmp_path)
    assert result.status is RunStatus.DECK_ERROR
    assert "youngg" in result.message


def test_signal_is_engine_crash(tmp_path: Path) -> None:
    engine = ScriptYade("import os, signal\nfrom yadeimport import *\n"
                        "os.kill(os.getpid(), signal.SIGSEGV)\n")
    result, _ = run_case(engine, "impact", impact_context(), tmp_path)
    assert result.status is RunStatus.ENGINE_CRASH
    assert "SIGSEGV" in result.message


# --- many-body cases (the verify suite checks the physics; here the table's form) -------------
def test_gas_frames_are_synchronous_and_conserve_energy(tmp_path: Path) -> None:
    p = physics.GasParams(steps=2000)
    grains = physics.gas_grains(p)
    ctx = physics.gas_context(p, grains)
    result, tables = run_case(ENGINE, "gas", ctx, tmp_path, inputs={"grains": grains})
    assert result.status is RunStatus.OK, result.message + "\n" + result.log_tail
    df = tables["particles"]
    assert sorted(df.step.unique())[:2] == [0, 20] and df.step.max() == 2000
    first = df[df.step == 0].sort_values("id")
    # frame 0 is the table itself: velocities at t = 0, not half a step later
    assert first[["vx", "vy", "vz"]].to_numpy() == pytest.approx(
        grains[["vx", "vy", "vz"]].to_numpy(), abs=1e-15)
    assert df.time.to_numpy() == pytest.approx((df.step * ctx["dt"]).to_numpy(), rel=1e-12)
    energy = physics.gas_energy(df, p)
    assert abs(energy / energy.iloc[0] - 1.0).max() < 1e-4


def test_column_settles_on_the_wall_at_the_hertz_overlaps(tmp_path: Path) -> None:
    p = physics.ColumnParams(n_spheres=3)
    result, tables = run_case(ENGINE, "column", physics.column_context(p), tmp_path,
                              inputs={"grains": physics.column_grains(p)})
    assert result.status is RunStatus.OK, result.message + "\n" + result.log_tail
    # the wall contact too (YADE's Mindlin alone would take R* = R/2 there: 26 % more overlap)
    assert physics.column_overlaps(tables["particles"]) == pytest.approx(
        physics.column_expected(p), rel=1e-3)


def test_hooke_huge_timestep_on_wall_is_unstable(tmp_path: Path) -> None:
    k = 1e8
    t_lin = math.pi * math.sqrt(MASS / k)
    ctx = impact_context(model="hooke", geometry="wall", natoms=1, hooke_kn_wall=k,
                         restitution=0.9, dt=t_lin, steps=200, dump_every=100, check_every=1)
    result, _ = run_case(ENGINE, "impact", ctx, tmp_path)
    assert result.status is RunStatus.UNSTABLE, result.message


def test_parallel_command_passes_threads_to_the_module() -> None:
    from granbench.engines.base import Found

    found = Found("/usr/bin/python3", "yade")
    assert ENGINE.command(found, Path("/x/script.py"), 2) == [
        "/usr/bin/python3", "script.py", "-j", "2"]
    assert ENGINE.command(found, Path("/x/script.py"), 1) == ["/usr/bin/python3", "script.py"]

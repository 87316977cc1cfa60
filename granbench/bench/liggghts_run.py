"""Run one LIGGGHTS deck on one core, repeatedly, and check that it simulated the intended bed.

Shared by the 2D and 3D benches (reference_bench.py, bed3d.py). A deck must end
with `run {settle}` then `run {steps}` and print thermo `step atoms ke v_mtot`: the atom
count and the total mass of every thermo row and every loop line are checked, so a bed that
lost atoms or got the wrong density fails loudly instead of reporting a flattering speed.
"""

from __future__ import annotations

import math
import os
import re
import resource
import shutil
import subprocess
import tempfile
from pathlib import Path


class LiggghtsBedError(RuntimeError):
    """The LIGGGHTS bed is not the reference's (atoms lost, wrong mass, failed run)."""


LOOP_RE = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with "
                     r"(\d+) atoms")


def thermo_rows(log: str) -> list[tuple[int, int, float, float]]:
    """(step, atoms, ke, total mass) from the thermo lines."""
    rows = []
    for m in re.finditer(r"^\s*(\d+)\s+(\d+)\s+(\S+)\s+(\S+)\s*$", log, re.M):
        rows.append((int(m.group(1)), int(m.group(2)), float(m.group(3)),
                     float(m.group(4))))
    return rows


def _run_once(exe: str, deck: str, data: str) -> tuple[str, float]:
    """The log text and the child's CPU seconds (user + system) of one LIGGGHTS process."""
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory() as tmp:
        Path(tmp, "deck.in").write_text(deck)
        Path(tmp, "bed.data").write_text(data)
        p = subprocess.run([exe, "-in", "deck.in", "-log", "log.lammps", "-screen",
                            "screen.txt"], cwd=tmp, capture_output=True, text=True,
                           env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=1800)
        log_path = Path(tmp, "log.lammps")
        log = log_path.read_text(errors="replace") if log_path.exists() else ""
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise LiggghtsBedError(f"liggghts exit {p.returncode}: {log[-1500:]}")
    return log, (c1.ru_utime + c1.ru_stime) - (c0.ru_utime + c0.ru_stime)


def _check(log: str, n: int, mass: float, runs: int) -> list[tuple[str, ...]]:
    loops = LOOP_RE.findall(log)
    rows = thermo_rows(log)
    atoms = {a for _s, a, _k, _m in rows} | {int(lp[3]) for lp in loops}
    if len(loops) != runs or atoms != {n}:
        raise LiggghtsBedError(f"LIGGGHTS bed has atom counts {sorted(atoms)}, expected "
                               f"{n} throughout ({len(loops)} runs, expected {runs})")
    masses = [m for _s, _a, _k, m in rows]
    if not masses or max(abs(m / mass - 1.0) for m in masses) > 1e-6:
        raise LiggghtsBedError(f"LIGGGHTS total mass {masses[:1]} kg, the grains weigh "
                               f"{mass:.6g} kg")
    return loops


def time_deck(deck: str, data: str, n: int, mass: float, settle: int, steps: int, reps: int,
              baseline_deck: str | None = None) -> dict | None:
    """Best-of-reps timing of the deck's last run; None without LIGGGHTS.

    baseline_deck: the same deck without the timed run. Its CPU time (setup, read_data, the
    settling run) subtracted from the full process's gives the CPU time of the timed loop
    alone: the loop line reports only wall time, which a shared machine inflates."""
    exe = shutil.which("liggghts")
    if exe is None:
        return None
    best, cpu_best, base_best, loop_line, ke_end = math.inf, math.inf, math.inf, "", None
    for _ in range(reps):
        log, cpu = _run_once(exe, deck, data)
        loops = _check(log, n, mass, 2)
        t, _procs, nsteps, _atoms = loops[-1]
        if int(nsteps) != steps:
            raise LiggghtsBedError(f"timed run did {nsteps} steps, expected {steps}")
        if float(t) < best:
            best, loop_line = float(t), " ".join(loops[-1])
        cpu_best = min(cpu_best, cpu)
        ke_end = thermo_rows(log)[-1][2]
        if baseline_deck is not None:
            blog, bcpu = _run_once(exe, baseline_deck, data)
            _check(blog, n, mass, 1)
            base_best = min(base_best, bcpu)
    out = {"n": n, "atoms_checked": True, "steps": steps, "settle_steps": settle,
           "best_loop_wall_s": best, "particle_steps_per_s": n * steps / best,
           "process_cpu_s_incl_settle": cpu_best,
           "particle_steps_per_cpu_s_incl_settle": n * (settle + steps) / cpu_best,
           "loop": loop_line, "procs": 1, "kinetic_energy_end_J": ke_end,
           "limitForce": "on"}
    if baseline_deck is not None:
        loop_cpu = cpu_best - base_best  # best minus best: the two least-disturbed runs
        out["baseline_process_cpu_s"] = base_best
        out["loop_cpu_s_by_subtraction"] = loop_cpu
        # the difference of two processes' CPU times is noisy (a first full run measured
        # 0.39 s of loop CPU against 0.32 s of loop wall); a single-threaded loop cannot
        # use more CPU than its wall time, so the estimate is capped there
        loop_cpu = min(loop_cpu, best)
        out["loop_cpu_s"] = loop_cpu
        out["particle_steps_per_cpu_s"] = n * steps / loop_cpu if loop_cpu > 0 else None
    return out

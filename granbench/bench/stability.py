"""Timestep and stiffness stress tests of every engine.

`stability_sweep(engine, model)`: the packed frictionless box (granbench.bench.probes) relaxing
for a fixed number of steps, dt swept from 0.01 to 30 Rayleigh steps of the smallest grain
(the dt unit for both models), then bisected between the largest step classified ok and the
smallest that was not. Every run's class is the deck's own verdict; for ok runs the max
overlap / d and the kinetic-energy growth (max KE of the run / that of the smallest step)
are recorded. The measured limit is compared with the exact critical step of the linearised
contact network of the relaxed box (granbench.bench.theory.network_step), with the isolated
pair estimate and with the Rayleigh step. An ok run whose KE grew 1e4-fold or whose max
overlap tripled would be a blow-up passed as a result: it is listed under `suspect`.

`gas_sweep`: the elastic gas over a fixed simulated time, dt in units of the Hertz contact
time at the fastest approach: relative energy drift per dt and its fitted exponent.
`stiffness_sweep`: the resting column, Young's modulus over decades at dt = 0.1 Rayleigh step:
overlaps against the analytic static ones and the modulus below which they pass 1 % of d.
`long_run`: 10^6 (or as asked) steps of the gas at dt = t_c / 50: energy drift.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from granbench.bench import probes, theory
from granbench.engines.base import Engine
from granbench.verify import physics

BOX_GRID = {"quick": (0.01, 1.5, 2.0, 10.0),
            "full": (0.01, 0.1, 0.5, 1.0, 1.4, 2.0, 3.0, 10.0, 30.0)}
BOX_STEPS = {"quick": 400, "full": 1500}
BISECT_TOL = {"quick": 0.25, "full": 0.03}  # stop when hi / lo <= 1 + tol
GAS_GRID = {"quick": (0.01, 0.02, 0.04, 4.0),
            "full": (0.005, 0.01, 0.02, 0.04, 0.08, 0.16, 0.32, 0.64, 1.0, 2.0, 4.0)}
GAS_TIME = {"quick": 30.0, "full": 200.0}  # simulated time in contact times
GAS_FIT_MAX = 0.04  # the drift exponent is fitted on dt <= this (asymptotic regime)
E_GRID = {"quick": (1e5, 1e7, 1e9), "full": (1e4, 1e5, 1e6, 1e7, 1e9, 1e11)}
SUSPECT_KE_GROWTH, SUSPECT_OVERLAP = 1e4, 3.0


@dataclass
class Point:
    """One run of a sweep."""

    engine: str
    case: str
    model: str
    phase: str  # coarse | bisect
    fraction: float  # dt / unit
    unit: str
    dt: float
    status: str
    message: str
    wall_s: float
    energy_error: float = math.nan  # gas: max |E/E0 - 1|
    ke_growth: float = math.nan  # box: max KE / max KE at the smallest step
    max_overlap_d: float = math.nan
    suspect: bool = False


def _box_point(engine: Engine, model: str, p, bed: pd.DataFrame, fraction: float,
               unit: float, steps: int, workdir: Path, phase: str
               ) -> tuple[Point, pd.DataFrame | None, float]:
    dt = fraction * unit
    ctx = probes.box_context(p, bed, dt, steps)
    out = probes.run_probe(engine, probes.Probe("bed", ctx, {"grains": bed}),
                           workdir / f"{engine.name}-box-{model}-{fraction:.6g}", timeout_s=300.0)
    pt = Point(engine.name, "box", model, phase, fraction, "rayleigh", dt, out.status,
               out.message, out.wall_s)
    if out.status != "ok":
        return pt, None, math.nan
    final = out.tables["grains"]
    pt.max_overlap_d = theory.overlap_stats(final, (p.lx, p.ly))["max_overlap_d"]
    return pt, final, float(out.tables["series"]["ke"].max())


def stability_sweep(engine: Engine, model: str, size: str = "quick",
                    workdir: Path = Path("bench-work"), bed: pd.DataFrame | None = None
                    ) -> dict[str, Any]:
    """Box sweep + bisection for one engine and contact model (see module doc)."""
    p = probes.box_params(size, model)
    bed = probes.prepare_box(size, workdir) if bed is None else bed
    units = probes.box_units(p)
    unit, steps = units["rayleigh"], BOX_STEPS[size]
    points: list[Point] = []
    ref_ke = ref_ov = math.nan
    net = None
    for fraction in BOX_GRID[size]:
        pt, final, ke = _box_point(engine, model, p, bed, fraction, unit, steps, workdir,
                                   "coarse")
        if net is None and final is not None:  # the smallest step: the reference state
            ref_ke, ref_ov = ke, pt.max_overlap_d
            state = final.merge(bed[["id", "frozen"]], on="id")
            net = theory.network_step(state, theory.Material.of(
                probes.box_context(p, bed, unit, steps)), state.frozen.to_numpy(),
                (p.lx, p.ly))
        _grade(pt, ke, ref_ke, ref_ov)
        points.append(pt)
    lo, hi = _bracket(points)
    while lo is not None and hi is not None and hi / lo > 1 + BISECT_TOL[size]:
        mid = math.sqrt(lo * hi)
        pt, _final, ke = _box_point(engine, model, p, bed, mid, unit, steps, workdir, "bisect")
        _grade(pt, ke, ref_ke, ref_ov)
        points.append(pt)
        lo, hi = (mid, hi) if pt.status == "ok" else (lo, mid)
    summary: dict[str, Any] = {
        "engine": engine.name, "case": "box", "model": model, "n_grains": len(bed),
        "steps_per_run": steps, "unit": "rayleigh step of the smallest grain",
        "rayleigh_s": unit, "pair_s": units["pair"],
        "largest_ok_fraction": lo, "smallest_failed_fraction": hi,
        "largest_ok_dt_s": lo * unit if lo else None,
        "suspect": [asdict(q) for q in points if q.suspect],
    }
    quiet = [q.fraction for q in points if q.status == "ok" and q.ke_growth <= 2.0]
    summary["largest_quiet_fraction"] = max(quiet) if quiet else None
    if net is not None and lo is not None:
        summary.update(
            network_dt_c_s=net.dt_c, network_dt_c_undamped_s=net.dt_c_undamped,
            network_zeta_top=net.zeta_top, network_contacts=net.n_contacts,
            ratio_to_network=lo * unit / net.dt_c,
            ratio_to_network_undamped=lo * unit / net.dt_c_undamped,
            ratio_to_pair=lo * unit / units["pair"], ratio_to_rayleigh=lo)
    return {"summary": summary, "points": [asdict(q) for q in points]}


def _grade(pt: Point, ke: float, ref_ke: float, ref_ov: float) -> None:
    if pt.status != "ok":
        return
    pt.ke_growth = ke / ref_ke if ref_ke > 0 else math.nan
    pt.suspect = bool(pt.ke_growth > SUSPECT_KE_GROWTH
                      or pt.max_overlap_d > SUSPECT_OVERLAP * ref_ov)


def _bracket(points: list[Point]) -> tuple[float | None, float | None]:
    """(largest ok fraction below the first failure, the first failure)."""
    ordered = sorted(points, key=lambda q: q.fraction)
    lo = hi = None
    for q in ordered:
        if q.status == "ok":
            lo = q.fraction
        else:
            hi = q.fraction
            break
    return lo, hi


def gas_sweep(engine: Engine, size: str = "quick", workdir: Path = Path("bench-work"),
              bisect: bool = False) -> dict[str, Any]:
    """Energy drift of the elastic gas vs dt over a fixed simulated time (see module doc)."""
    p = probes.gas_params(size)
    t_c = probes.gas_contact_time(p)
    total = GAS_TIME[size]
    points: list[Point] = []

    def run(fraction: float, phase: str) -> Point:
        steps = max(20, round(total / fraction))
        out = probes.run_probe(engine, probes.gas_probe(p, dt=fraction * t_c, steps=steps),
                               workdir / f"{engine.name}-gas-{fraction:.6g}", timeout_s=600.0)
        pt = Point(engine.name, "gas", "hertz", phase, fraction, "contact_time",
                   fraction * t_c, out.status, out.message, out.wall_s)
        if out.status == "ok":
            pt.energy_error = probes.gas_drift(out.tables, p)
            pt.suspect = pt.energy_error > 0.5  # the deck's ke_max allows +50 % only
        return pt

    for fraction in GAS_GRID[size]:
        points.append(run(fraction, "coarse"))
    lo, hi = _bracket(points)
    while bisect and lo is not None and hi is not None and hi / lo > 1 + BISECT_TOL[size]:
        mid = math.sqrt(lo * hi)
        pt = run(mid, "bisect")
        points.append(pt)
        lo, hi = (mid, hi) if pt.status == "ok" else (lo, mid)
    fit = [(q.fraction, q.energy_error) for q in points
           if q.status == "ok" and q.fraction <= GAS_FIT_MAX and q.energy_error > 0]
    exponent = None
    if len(fit) >= 2:
        x, y = np.log([f for f, _ in fit]), np.log([e for _, e in fit])
        exponent = float(np.polyfit(x, y, 1)[0])
    grains = physics.gas_grains(p)
    v_fast = 2.0 * float(np.sqrt((grains[["vx", "vy", "vz"]] ** 2).sum(axis=1)).max())
    pair = theory.hertz_pair_step(p.radius_m, p.density_kg_m3, p.young_pa, p.poisson, v_fast)
    summary = {"engine": engine.name, "case": "gas", "model": "hertz", "n_grains": len(grains),
               "unit": "hertz contact time at the fastest approach", "contact_time_s": t_c,
               "simulated_contact_times": total, "drift_exponent": exponent,
               "fit_points": len(fit), "largest_ok_fraction": lo,
               "smallest_failed_fraction": hi, "pair_dt_c_fraction": pair / t_c,
               "ratio_to_pair": lo * t_c / pair if lo else None,
               "suspect": [asdict(q) for q in points if q.suspect]}
    return {"summary": summary, "points": [asdict(q) for q in points]}


def stiffness_sweep(engine: Engine, size: str = "quick", workdir: Path = Path("bench-work"),
                    n_spheres: int = 10) -> dict[str, Any]:
    """Resting-column overlaps vs Young's modulus at dt = 0.1 Rayleigh step."""
    rows = []
    for young in E_GRID[size]:
        p = physics.ColumnParams(n_spheres=n_spheres, young_pa=young)
        probe = probes.column_probe(p, periods=30.0)
        out = probes.run_probe(engine, probe, workdir / f"{engine.name}-column-{young:g}",
                               timeout_s=900.0)
        d = 2 * p.radius_m
        exp = physics.column_expected(p)
        row = {"engine": engine.name, "young_pa": young, "steps": probe.context["steps"],
               "status": out.status, "wall_s": out.wall_s,
               "expected_max_overlap_d": exp.max() / d,
               "expected_mean_overlap_d": exp.mean() / d}
        if out.status == "ok":
            ov = physics.column_overlaps(out.tables["particles"])
            row.update(max_overlap_d=ov.max() / d, mean_overlap_d=ov.mean() / d,
                       overlap_rel_error=float(np.abs(ov / exp - 1).max()))
        rows.append(row)
    table = pd.DataFrame(rows)
    summary = {"engine": engine.name, "case": "column", "n_spheres": n_spheres,
               "dt": "0.1 rayleigh step", "rule": "overlap < 1 % of d"}
    for stat in ("max", "mean"):
        summary[f"young_at_1pct_{stat}_expected"] = _crossing(
            table.young_pa, table[f"expected_{stat}_overlap_d"])
        if f"{stat}_overlap_d" in table:
            ok = table.dropna(subset=[f"{stat}_overlap_d"])
            summary[f"young_at_1pct_{stat}"] = _crossing(ok.young_pa, ok[f"{stat}_overlap_d"])
    summary["worst_overlap_rel_error"] = (float(table.overlap_rel_error.max())
                                          if "overlap_rel_error" in table else None)
    return {"summary": summary, "rows": table.to_dict(orient="records")}


def _crossing(young: pd.Series, overlap: pd.Series, level: float = 0.01) -> float | None:
    """E where the overlap / d passes `level` (log-log interpolation between samples)."""
    x, y = np.log(np.asarray(young, float)), np.log(np.asarray(overlap, float))
    for k in range(len(x) - 1):
        if (y[k] - math.log(level)) * (y[k + 1] - math.log(level)) <= 0 and y[k] != y[k + 1]:
            t = (math.log(level) - y[k]) / (y[k + 1] - y[k])
            return float(math.exp(x[k] + t * (x[k + 1] - x[k])))
    return None


def long_run(engine: Engine, steps: int, workdir: Path = Path("bench-work"),
             size: str = "full") -> dict[str, Any]:
    """The gas at dt = t_c / 50 for `steps` steps: energy drift and wall time."""
    p = probes.gas_params(size)
    out = probes.run_probe(engine, probes.gas_probe(p, steps=steps),
                           workdir / f"{engine.name}-long-{steps}", timeout_s=3600.0)
    res = {"engine": engine.name, "case": "gas", "steps": steps, "status": out.status,
           "message": out.message, "wall_s": out.wall_s, "n_grains": p.n_side**3,
           "dt_fraction_of_contact_time": p.timestep_fraction}
    if out.status == "ok":
        energy = physics.gas_energy(out.tables["particles"], p)
        rel = energy / energy.iloc[0] - 1.0
        res.update(energy_drift_max=float(np.abs(rel).max()), energy_drift_end=float(rel.iloc[-1]),
                   drift_per_step=float(rel.iloc[-1]) / steps)
    return res

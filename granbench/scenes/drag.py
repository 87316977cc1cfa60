"""Scene `drag`: the slider plate dragged at an imposed slow velocity on a horizontal bed
(the paper's mu(P*) measurement).

The plate is the slider scene's (slider_spheres: side sqrt(Sigma*) d, mass M = P* rho d Sigma,
plate-grain friction `slider_friction`; its fields are copied from SliderParams). The deck lets the
bed rest `relax_s` (bed only), creates the plate at rest `gap_d` d above the highest grain
under its footprint (lifted if the bed rose meanwhile), lets it settle `settle_s` with its x
velocity held at 0, then holds its x velocity at V = speed_sqrt_gd sqrt(g d) (y, z and the
rotations stay free) and records the x force the drive exerts. It stops once the plate has
travelled transient_d + measure_d diameters.

mu = mean drive force / (M g) over the samples whose interval lies between transient_d and
transient_d + measure_d of travel; its spread is reported two ways: the std of the samples
(each the drive force averaged over one sampling interval, d / samples_per_d of travel) and
the std of the means of `n_windows` equal windows. `mu_level` is mu less the mean slope of the
plate's track over the window (dz/dx of its centre between the window's ends): the drive's
work minus the potential energy it gave the plate, per M g and distance. On a bed a few grains
deep the plate rides bumps of ~0.1 d over a few d, which moves mu by +-0.1 (measured).

Steady state: the measured travel is cut into `n_windows` equal windows; a straight line
through their means (scipy's linregress) gives the drift of mu over the measured travel. A run
whose drift exceeds `steady_drift_mu` with p < 0.05, or that ran out of time before the full
travel, is `undecided` (outcome), not a number: mu_curve counts `steady` runs only. The summary
also keeps `mu_profile` (the mean drive ratio over each d of travel from the drag start,
transient included) and `sink_profile_d` (the plate's height change over the same d), so that
the transient can be measured, and mu re-windowed, from the committed records.

One lap: on a periodic bed the plate reaches the grains it ploughed once it travelled
L - sqrt(Sigma*) d; the travel is refused beyond L - sqrt(Sigma*) - 2 d unless `lap_ok`.

How quasi-static: the summary gives V / sqrt(g d) and the inertial number of the layer the
plate shears, I = (V / d) d / sqrt(P / rho) = (V / sqrt(g d)) / sqrt(P*) (shear rate V / d:
the sheared layer is about one grain thick). I < 1e-3 is quasi-static; the paper's 0.5 mm/s on
d = 2.2 mm beads is V / sqrt(g d) = 3.4e-3, I = 1e-3 .. 1e-2 for P* = 10 .. 0.1. The default
0.05 (I = 0.065 at P* = 0.6) is a compromise: at the default size (40 x 12 x 6 d with a 6 d
bed, 32.5 d of travel) a LIGGGHTS run is about 590k steps; it is not quasi-static, and mu may
carry a rate term: `granbench findings DIR --slower DIR2` tests whether halving the speed moves
mu by more than its interval.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from granbench import contact, contract
from granbench.engines.base import Engine
from granbench.errors import InputError
from granbench.params import fields_of, param
from granbench.pipeline import run_case
from granbench.scenes.bed import BedParams, bed_for, initial_grains
from granbench.scenes.grains import GRAVITY
from granbench.scenes.slider import (
    PlateSize,
    SliderParams,
    plate_inputs,
    plate_start,
    slider_spheres,
    sole_count,
    sole_pitch_min,
)
from granbench.scenes.stage import Scene, SceneResult, poured_by

# the series every engine returns (YADE's is converted from its one-particle table)
SERIES = ("time", "x", "y", "z", "vx", "vy", "vz", "fx_drive", "fz_contact")


def _slider_field(name: str) -> Any:
    """A copy of SliderParams' field `name` (default, doc, range)."""
    f = fields_of(SliderParams)[name]
    return dataclasses.field(default=f.default, metadata=f.metadata)


@dataclass(frozen=True)
class DragParams(BedParams, PlateSize):
    # a Sigma* = 30 plate (5.5 d wide) dragged 33 d within one lap of a periodic bed
    length_d: float = param(40.0, "box length L/d (drag direction, x)", lo=4.0, hi=2000.0)
    width_d: float = param(12.0, "box width W/d (y)", lo=4.0, hi=2000.0)
    # the plate is the slider scene's: same fields, same defaults and ranges
    p_star: float = _slider_field("p_star")
    sigma_star: float = _slider_field("sigma_star")
    slider_friction: float = _slider_field("slider_friction")
    sole_pitch_d: float = _slider_field("sole_pitch_d")
    speed_sqrt_gd: float = param(0.05, "drag velocity V / sqrt(g d) (paper: 3.4e-3)", lo=0.0,
                                 lo_open=True, hi=10.0)
    transient_d: float = param(2.5, "start-up travel left out of mu (in d)", lo=0.0, hi=1e4)
    measure_d: float = param(30.0, "travel over which mu is averaged (in d)", lo=0.01, hi=1e4)
    n_windows: int = param(6, "windows of the measured travel for the spread of mu", lo=2,
                           hi=1000)
    samples_per_d: float = param(20.0, "series samples per d of travel (each the mean drive "
                                 "force over its interval)", lo=1.0, hi=1e4)
    relax_s: float = param(0.05, "bed rest before deposition (and after leveling)", unit="s",
                           lo=0.0, hi=10.0)
    settle_s: float = param(0.05, "plate settling at rest before the drag", unit="s", lo=0.0,
                            hi=10.0)
    gap_d: float = _slider_field("gap_d")
    max_time_s: float = param(60.0, "longest drag time", unit="s", lo=1e-3, hi=1e4)
    steady_drift_mu: float = param(0.05, "largest drift of mu over the measured travel (the "
                                   "windows' straight line) for a steady run", lo=0.0, hi=10.0)
    lap_ok: bool = param(False, "allow a drag longer than one lap of the periodic bed, onto "
                         "the plate's own track (deliberate small tests)")

    @property
    def speed_m_s(self) -> float:
        return self.speed_sqrt_gd * math.sqrt(GRAVITY * self.diameter_m)

    @property
    def travel_m(self) -> float:
        return (self.transient_d + self.measure_d) * self.diameter_m

    @property
    def inertial_number(self) -> float:
        return self.speed_sqrt_gd / math.sqrt(self.p_star)

    def check(self) -> None:
        super().check()
        limit = (0.5 * min(self.length_d, self.width_d)) ** 2
        n = sole_count(self.sigma_star, self.sole_pitch_d)
        if n * n > 40_000:  # as the slider scene
            raise InputError("sole_pitch_d", f"the sole would have {n * n} spheres; at most "
                             f"40000: allowed pitch >= {sole_pitch_min(self.sigma_star):.3g} d "
                             f"at Sigma* = {self.sigma_star:g}")
        if self.sigma_star > limit:
            raise InputError("sigma_star", f"a slider of Sigma* = {self.sigma_star:g} does not "
                             f"fit the {self.length_d:g} x {self.width_d:g} d box; allowed: "
                             f"[4, {limit:g}] (side at most half the box)")
        t_drag = self.travel_m / self.speed_m_s
        if t_drag > self.max_time_s:
            raise InputError("max_time_s", f"{self.max_time_s:g} s is shorter than the drag "
                             f"({t_drag:.4g} s for {self.transient_d + self.measure_d:g} d at "
                             f"{self.speed_sqrt_gd:g} sqrt(g d)); allowed: [{t_drag:.4g}, 1e4] s")
        lap = self.length_d - math.sqrt(self.sigma_star) - 2.0
        travel = self.transient_d + self.measure_d
        if self.lateral == "periodic" and not self.lap_ok and travel > lap:
            raise InputError("measure_d", f"transient_d + measure_d = {travel:g} d would bring "
                             f"the plate round onto its own track on a {self.length_d:g} d long "
                             f"bed; allowed: transient_d + measure_d <= {max(lap, 0.0):.4g} d "
                             "(L - sqrt(Sigma*) - 2; a longer bed, or lap_ok = true)")
        if self.lateral == "walls":
            room = 0.75 * self.length_d - 0.5 * math.sqrt(self.sigma_star) - 1.0
            if self.transient_d + self.measure_d > room:
                raise InputError("measure_d", f"transient_d + measure_d = "
                                 f"{self.transient_d + self.measure_d:g} d would drive the "
                                 f"plate into the x wall; allowed with lateral = walls: "
                                 f"transient_d + measure_d <= {max(room, 0.0):.4g} d")


def drag_context(p: DragParams, bed: pd.DataFrame, surface_z: float) -> dict[str, Any]:
    """The engine-contract context of case `drag` (docs/engine-contract.md)."""
    d = p.diameter_m
    plate, r_s, x0, y0, z0 = plate_start(p, bed, surface_z)
    m_g = contact.sphere_mass(d / 2, p.density_kg_m3)
    lz = float((bed.z + bed.radius).max()) + 6 * d
    walls = p.lateral == "walls"
    v = p.speed_m_s
    sample = max(1, round(d / (p.samples_per_d * v) / p.dt))
    # phases start at multiples of sample_every: each sample is the mean over one interval
    steps_relax = math.ceil(p.relax_s / p.dt / sample) * sample
    steps_settle = math.ceil(p.settle_s / p.dt / sample) * sample
    steps_drag = math.ceil(p.max_time_s / p.dt / sample) * sample
    v_ref = 10.0 * math.sqrt(GRAVITY * d) + v  # far above anything a slow drag stirs up
    return {
        "case": "drag", **contract.words("packed_bed", ("series",), SERIES, plate=True),
        **p.material_context(), "natoms": len(bed) + len(plate),
        "n_grains": len(bed), "lateral": p.lateral, "lx": p.lx, "ly": p.ly, "lz": lz,
        "theta_deg": 0.0, "slider_mass": p.mass_kg, "slider_weight": p.mass_kg * GRAVITY,
        "slider_friction": p.slider_friction, "slider_x0": x0, "slider_y0": y0,
        "slider_z0": z0, "slider_radius": r_s, "n_slider": len(plate),
        "relax_steps": steps_relax, "settle_steps": steps_settle, "drag_steps": steps_drag,
        "steps": steps_relax + steps_settle + steps_drag, "sample_every": sample,
        "check_every": sample, "drive_speed": v, "drag_distance": p.travel_m,
        "ke_max": (len(bed) * m_g + p.mass_kg) * v_ref**2,
        "box_lo": [-d if walls else -1e9, -d if walls else -1e9, -d],
        "box_hi": [p.lx + d if walls else 1e9, p.ly + d if walls else 1e9, lz + 50 * d],
        "grains_file": "grains.txt", "slider_file": "slider.txt",
    }


def drag_series(tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """The SERIES table from an engine's output: LIGGGHTS and the reference write it; YADE
    writes the plate as a one-particle table (fx fy fz: the contact force on the plate, mean
    over the interval; the drive force is its opposite)."""
    if "series" in tables:
        s = tables["series"]
    else:
        pt = tables["particles"]
        s = pt.assign(fx_drive=-pt["fx"], fz_contact=pt["fz"])
    missing = [c for c in SERIES if c not in s.columns]
    if missing:
        raise ValueError(f"drag series lacks columns {', '.join(missing)}")
    return s[list(SERIES)].sort_values("time").reset_index(drop=True)


def drag_outcome(series: pd.DataFrame, p: DragParams, surface_z: float) -> dict[str, Any]:
    """mu and its spread, the imposed velocity as measured, and how quasi-static the run is."""
    d, v, weight = p.diameter_m, p.speed_m_s, p.mass_kg * GRAVITY
    s = series.sort_values("time")
    drag = s[s.time >= -1e-12]  # time 0 = the drag start
    moving = drag.iloc[1:]
    x_start = float(drag.x.iloc[0])
    travel = drag.x.to_numpy() - x_start
    ds = d / p.samples_per_d
    # each sample is the mean over the interval before it: select by the interval's middle
    mid = travel[1:] - 0.5 * np.diff(travel)
    lo, hi = p.transient_d * d, (p.transient_d + p.measure_d) * d
    pick = (mid >= lo) & (mid <= hi)
    ratio = moving.fx_drive.to_numpy()[pick] / weight
    # the drive's work also lifts the plate over the bed's undulation: over a few d that
    # biases mu by the mean slope, dz / dx between the window's ends (energy balance)
    rows = np.nonzero(pick)[0]
    z = drag.z.to_numpy()
    slope = ((z[rows[-1] + 1] - z[rows[0]]) / (travel[rows[-1] + 1] - travel[rows[0]])
             if rows.size else math.nan)
    wins = np.array_split(ratio, p.n_windows) if ratio.size >= p.n_windows else []
    means = np.array([w.mean() for w in wins])
    drift, drift_p = _drift(means, p.measure_d)
    complete = travel[-1] >= (p.transient_d + p.measure_d) * d * (1.0 - 1e-9)
    steady = complete and ratio.size > 0 and not (abs(drift) > p.steady_drift_mu
                                                  and drift_p < 0.05)
    vx = moving.vx.to_numpy()
    settle = s[s.time < -1e-12]
    sole = float(drag.z.iloc[-1]) - float(slider_spheres(p).radius.iloc[0])  # type: ignore
    return {
        "outcome": "steady" if steady else "undecided",
        "mu": float(ratio.mean()) if ratio.size else math.nan,
        "mu_drift": drift, "mu_drift_p": drift_p,
        **_profiles(mid, moving.fx_drive.to_numpy() / weight, moving.z.to_numpy(),
                    float(drag.z.iloc[0]), d),
        "mu_std": float(ratio.std(ddof=1)) if ratio.size > 1 else math.nan,
        "mu_window_std": float(means.std(ddof=1)) if means.size > 1 else math.nan,
        "n_windows": int(means.size), "n_samples": int(ratio.size),
        "mu_level": float(ratio.mean() - slope) if ratio.size else math.nan,
        "track_slope": float(slope),
        "normal_ratio": float(moving.fz_contact.to_numpy()[pick].mean() / weight)
        if ratio.size else math.nan,
        "travel_d": float(travel[-1] / d), "drag_time_s": float(drag.time.iloc[-1]),
        "vx_max_rel_dev": float(np.abs(vx / v - 1.0).max()) if vx.size else math.nan,
        "settle_vx_max": float(settle.vx.abs().max()) if len(settle) else 0.0,
        "track_depth_m": max(0.0, surface_z - sole), "sample_travel_d": ds / d,
        "speed_m_s": v, "speed_sqrt_gd": p.speed_sqrt_gd,
        "inertial_number": p.inertial_number, "drive_time_per_d_over_sqrt_d_g":
        1.0 / p.speed_sqrt_gd, "p_star": p.p_star, "sigma_star": p.sigma_star,
        "slider_mass_kg": p.mass_kg,
    }


def _drift(means: np.ndarray, measure_d: float) -> tuple[float, float]:
    """The change of mu over the measured travel from a straight line through the windows'
    means, and the line's two-sided p-value (nan with fewer than 3 windows)."""
    if means.size < 3 or not np.all(np.isfinite(means)):
        return math.nan, math.nan
    x = (np.arange(means.size) + 0.5) * measure_d / means.size
    fit = stats.linregress(x, means)
    return float(fit.slope * measure_d), float(fit.pvalue)


def _profiles(mid: np.ndarray, ratio: np.ndarray, z: np.ndarray, z0: float, d: float
              ) -> dict[str, list[float]]:
    """Per d of travel from the drag start: the mean drive ratio and the plate's mean height
    change (in d, negative: it sank). Bins with no sample are nan."""
    if not mid.size:
        return {"mu_profile": [], "sink_profile_d": []}
    k = np.floor(mid / d).astype(int)
    n = int(k.max()) + 1
    count = np.bincount(k, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = np.bincount(k, weights=ratio, minlength=n) / count
        dz = (np.bincount(k, weights=z, minlength=n) / count - z0) / d
    return {"mu_profile": [round(float(v), 5) if np.isfinite(v) else None for v in mu],
            "sink_profile_d": [round(float(v), 5) if np.isfinite(v) else None for v in dz]}


def run_drag(engine: Engine, p: DragParams, outdir: Path, timeout_s: float = 3600.0,
             prepared: SceneResult | None = None, nprocs: int = 1) -> SceneResult:
    """Prepared horizontal bed -> plate dragged at drive_speed -> mu over the steady travel."""
    prepared = bed_for(engine, p, outdir, timeout_s, nprocs, prepared)
    if not prepared.run.ok:
        return prepared
    bed, surface = prepared.tables["bed"], prepared.summary["surface_height_m"]
    ctx = drag_context(p, bed, surface)
    run, tables = run_case(engine, "drag", ctx, outdir / "drag", timeout_s, nprocs,
                           params=dataclasses.asdict(p), inputs=plate_inputs(p, bed))
    if not run.ok:
        return SceneResult("drag", run)
    series = drag_series(tables)
    summary = drag_outcome(series, p, surface)
    summary["bed_reused"] = prepared.summary["reused"]
    summary |= poured_by(prepared)
    return SceneResult("drag", run, summary, {"series": series})


def _build(p: DragParams) -> tuple[dict[str, Any], dict[str, pd.DataFrame]]:
    grains = initial_grains(p)
    return drag_context(p, grains, p.depth_d * p.diameter_m), plate_inputs(p, grains)


SCENE = Scene("drag", DragParams,
              "drag a slider at imposed velocity on a horizontal bed: mu(P*)", run_drag, _build,
              series=SERIES, outcomes=("steady", "undecided"), sweep=True,
              quantity=("mu", "friction coefficient mu"))

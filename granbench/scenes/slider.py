"""Scene `slider`: a rigid flat slider gently deposited on a bed tilted at theta_a - dtheta.

User-facing numbers are the paper's: Delta-theta [deg], P* = M g / (Sigma rho g d) and
Sigma* = Sigma / d^2. Inside, SI: the slider is a square plate of side a = sqrt(Sigma*) d, its
sole one layer of overlapping spheres of diameter d spaced `sole_pitch_d` d (the sole's bumps are
0.016 d high at the default pitch: a flat plate, as the paper's), moving as one rigid body of mass
M = P* rho d Sigma.

Friction. The paper measured 0.40 as the slider's friction on glued beads: a macroscopic number,
bed roughness included. `slider_friction` is the plate-grain contact friction; the default 0.30
reproduces the paper's 0.40 on glued grains (default sizes, LIGGGHTS, packings 0 and 1: the plate
stopped at 19 deg and slid at 23 deg, or crept 8.9 d and stopped there; tan = 0.34-0.42). With
0.20 it slid at 19 deg on both packings.
A sole of touching d/2 spheres was tried first: the grain tops nest between its spheres and the
plate stopped on glued grains up to 45 deg.

The bed is brought to theta as the paper's box is, inclined rather than turned at once (turned
at once 3 deg below theta_a, a dense bed flowed by itself and carried every slider 30 d): gravity
turns at once to `theta_start_deg` (far below theta_a), the bed rests `incline_rest_s` there,
then gravity turns at `incline_rate_deg_s` to theta and the bed relaxes `relax_s`. The deck then
places the slider at rest `gap_d` d above the highest grain under it and follows it until it
stops (it stays within `stop_speed_d_s` x `stop_time_s` d of one point for `stop_time_s`: a
mean speed below `stop_speed_d_s` d/s, which the contact jitter of a resting plate does not
reset) or has slid `l_star` d down the slope.

Outcomes: `slid` (moved l* d), `stopped` (the stop criterion held), `undecided` (max_time_s ran
out while it still moved) or `bed_failed`: the surface grains off the plate's path
(mark_far_surface) moved more than `bed_fail_d` d down-slope on average since the end of the
rest (the tilt scene's avalanche criterion), during the incline, the relaxation or the
slide. Only slid and stopped runs are decided: phi counts those.

The plate never meets its own track on a periodic bed: l* is at most L - a - 2 d, so a plate
is decided before its front comes round to where its back started.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from granbench import contact, contract
from granbench.engines.base import Engine
from granbench.errors import InputError
from granbench.params import param
from granbench.pipeline import run_case
from granbench.scenes.bed import BedParams, bed_for, initial_grains
from granbench.scenes.grains import GRAVITY
from granbench.scenes.rest import rest_keys
from granbench.scenes.stage import Scene, SceneResult, poured_by


class PlateSize:
    """The plate's side and mass from Sigma* and P* (for SliderParams and the drag scene's
    parameters, which carry the same fields)."""

    sigma_star: float
    p_star: float
    diameter_m: float
    density_kg_m3: float

    @property
    def side_m(self) -> float:
        return math.sqrt(self.sigma_star) * self.diameter_m

    @property
    def mass_kg(self) -> float:
        """M = P* rho d Sigma (from P = M g / Sigma = P* rho g d)."""
        return self.p_star * self.density_kg_m3 * self.diameter_m * self.side_m**2


# the series the slider deck writes: the plate centre [m] and velocity [m/s], the far
# surface's largest displacement [m]
SLIDER_SERIES = ("time", "x", "y", "z", "vx", "vy", "vz", "bed_disp")

@dataclass(frozen=True)
class SliderParams(BedParams, PlateSize):
    # a bigger box than the bed default: the paper's Sigma* = 30 plate (5.5 d wide) must fit
    length_d: float = param(30.0, "box length L/d (down-slope, x)", lo=4.0, hi=2000.0)
    width_d: float = param(12.0, "box width W/d (y)", lo=4.0, hi=2000.0)
    theta_a_deg: float = param(28.0, "avalanche angle of the bed (from the tilt scene)",
                               unit="deg", lo=1.0, hi=89.0)
    delta_theta_deg: float = param(3.0, "Delta-theta = theta_a - theta", unit="deg", lo=0.0,
                                   hi=89.0)
    p_star: float = param(0.6, "P* = M g / (Sigma rho g d)", lo=1e-3, lo_open=True, hi=1e3)
    sigma_star: float = param(30.0, "Sigma* = Sigma / d^2", lo=4.0, hi=1e5)
    slider_friction: float = param(0.30, "plate-grain contact friction (0.30 gives the "
                                   "paper's glued-bead friction 0.40)", lo=0.0, hi=10.0)
    sole_pitch_d: float = param(0.25, "spacing of the sole's spheres (diameter d), in d", lo=0.1,
                                hi=1.0)
    l_star: float = param(10.0, "slid when the slider moved this far down-slope (in d)",
                          lo=0.1, hi=1e4)
    stop_speed_d_s: float = param(0.05, "stopped once its mean speed over stop_time_s stayed "
                                  "below this (it moved less than stop_speed x stop_time from "
                                  "where it was), in d per second", lo=1e-6, hi=100.0)
    stop_time_s: float = param(0.05, "... for this long", unit="s", lo=1e-4, hi=10.0)
    relax_s: float = param(0.05, "bed relaxation at theta before deposition", unit="s",
                           lo=0.0, hi=10.0)
    max_time_s: float = param(3.0, "longest followed time", unit="s", lo=1e-3, hi=100.0)
    gap_d: float = param(0.05, "deposition gap above the surface (in d)", lo=0.0, hi=2.0)
    glued: bool = param(False, "freeze every grain (the paper's glued-bead friction test)")
    theta_start_deg: float = param(15.0, "gravity turns at once to this angle (or to theta if "
                                   "lower), then inclines to theta", unit="deg", lo=0.0, hi=60.0)
    incline_rest_s: float = param(0.1, "rest at theta_start before inclining (the bed creeps "
                                  "when gravity turns at once)", unit="s", lo=0.0, hi=10.0)
    # 20 deg/s: the tilt scene's theta_a at 20 deg/s is within 0.14 +- 5.3 % of 5 deg/s on 12
    # LIGGGHTS packings, so an incline at that rate does not bring a bed down early
    incline_rate_deg_s: float = param(20.0, "rate at which gravity turns from theta_start to "
                                      "theta", unit="deg/s", lo=0.1, hi=1000.0)
    shallow_ok: bool = param(False, "allow a bed shallower than the plate's track needs or "
                             "too short to watch its surface off the plate's path "
                             "(deliberate small tests)")
    bed_fail_d: float = param(0.5, "bed_failed when the surface away from the plate's path "
                              "moved this far down-slope on average (in d)", lo=1e-3, hi=100.0)

    @property
    def theta_deg(self) -> float:
        return self.theta_a_deg - self.delta_theta_deg

    @property
    def mobile_d(self) -> float:
        """Mobile bed under the surface, in d: the rough base's frozen layer (about 1 d) or
        the grains below mobile_depth_d never move."""
        below = self.depth_d - (1.0 if self.base == "rough" else 0.0)
        return min(below, self.mobile_depth_d) if self.mobile_depth_d > 0 else below

    @property
    def start_deg(self) -> float:
        return min(self.theta_start_deg, self.theta_deg)

    @property
    def incline_s(self) -> float:
        return (self.theta_deg - self.start_deg) / self.incline_rate_deg_s

    def check(self) -> None:
        super().check()
        if self.theta_deg <= 0.0:
            raise InputError("delta_theta_deg", f"theta = theta_a - Delta-theta must stay "
                             f"above 0; allowed: [0, {self.theta_a_deg:g}) deg")
        limit = (0.5 * min(self.length_d, self.width_d)) ** 2
        n = sole_count(self.sigma_star, self.sole_pitch_d)
        if n * n > 40_000:
            raise InputError("sole_pitch_d", f"the sole would have {n * n} spheres; at most "
                             f"40000: allowed pitch >= {sole_pitch_min(self.sigma_star):.3g} d "
                             f"at Sigma* = {self.sigma_star:g}")
        need = TRACK_RATIO * self.p_star + TRACK_MARGIN_D
        if not self.shallow_ok and self.mobile_d < need:
            raise InputError("depth_d", f"a plate of P* = {self.p_star:g} sinks about "
                             f"{TRACK_RATIO:g} P* d and needs {need:.3g} d of mobile bed "
                             f"below the surface, this bed has {self.mobile_d:.3g}; allowed: "
                             f"depth_d >= {need + self.depth_d - self.mobile_d:.3g} (or "
                             "shallow_ok = true)")
        strip = self.length_d - math.sqrt(self.sigma_star) - self.l_star - 4.0
        if not self.shallow_ok and strip < FAR_STRIP_D:
            raise InputError("length_d", f"{self.length_d:g} d leaves {max(strip, 0.0):.3g} d "
                             "of surface off the plate's path to watch for bed failure; "
                             f"allowed: length_d >= {self.length_d - strip + FAR_STRIP_D:.3g} "
                             "(sqrt(Sigma*) + l* + 8; or shallow_ok = true)")
        lap = self.length_d - math.sqrt(self.sigma_star) - 2.0
        if self.l_star > lap:
            raise InputError("l_star", f"{self.l_star:g} d would bring the plate round onto its "
                             f"own track on a {self.length_d:g} d long bed; allowed: "
                             f"(0, {max(lap, 0.0):.3g}] (L - sqrt(Sigma*) - 2)")
        if self.sigma_star > limit:
            raise InputError("sigma_star", f"a slider of Sigma* = {self.sigma_star:g} does not "
                             f"fit the {self.length_d:g} x {self.width_d:g} d box; allowed: "
                             f"[4, {limit:g}] (side at most half the box)")


# The sizing rule: a plate sinks about TRACK_RATIO P* d (the paper's track depth, 0.4 P / rho g)
# and the rim in front of it is pushed out of the grains beside and under the track, so the
# mobile bed must reach TRACK_MARGIN_D d below it.
TRACK_RATIO = 0.4
TRACK_MARGIN_D = 2.0
# the strip of surface off the plate's path (beyond 2 d margins) whose motion is bed failure
FAR_STRIP_D = 4.0
# the paper's glued-bead friction, which the default slider_friction reproduces (docstring)
GLUED_BED_FRICTION = 0.40
SOLE_RADIUS_D = 0.5  # sole spheres of diameter d: a pitch of d/4 leaves bumps of 0.016 d


def sole_count(sigma_star: float, pitch_d: float) -> int:
    """Spheres per side of the sole: centres span a - d (the outer edges at +-a/2)."""
    return max(2, round((math.sqrt(sigma_star) - 1.0) / pitch_d) + 1)


def sole_pitch_min(sigma_star: float) -> float:
    return (math.sqrt(sigma_star) - 1.0) / 199.0


def slider_spheres(p: SliderParams) -> pd.DataFrame:
    """Sole spheres (radius d/2) relative to the plate centre (x, y; z = 0), on a square grid
    whose outer edges are the plate's side a."""
    r = SOLE_RADIUS_D * p.diameter_m
    n = sole_count(p.sigma_star, p.sole_pitch_d)
    g = np.linspace(-(p.side_m / 2 - r), p.side_m / 2 - r, n)
    x, y = (c.ravel() for c in np.meshgrid(g, g, indexing="ij"))
    return pd.DataFrame({"x": x, "y": y, "z": 0.0, "radius": r})


def plate_centre(p: Any) -> tuple[float, float]:
    """Where the plate is laid (x0, y0): a quarter of the box from x = 0, mid-width."""
    return 0.25 * p.lx, 0.5 * p.ly


def plate_start(p: Any, bed: pd.DataFrame, surface_z: float
                ) -> tuple[pd.DataFrame, float, float, float, float]:
    """The sole spheres, their radius and the plate's start (x0, y0, z0): a quarter of the box
    from x = 0, mid-width, `gap_d` d above the highest grain under its footprint. `p` is a
    SliderParams or any parameters with the same plate fields (the drag scene's)."""
    plate = slider_spheres(p)
    r_s = float(plate.radius.iloc[0])
    x0, y0 = plate_centre(p)
    half = p.side_m / 2 + r_s
    under = bed[(abs(bed.x - x0) < half) & (abs(bed.y - y0) < half)]
    top = float((under.z + under.radius).max()) if len(under) else surface_z
    return plate, r_s, x0, y0, top + p.gap_d * p.diameter_m + r_s


def slider_context(p: SliderParams, bed: pd.DataFrame, surface_z: float) -> dict[str, Any]:
    d = p.diameter_m
    plate, r_s, x0, y0, z0 = plate_start(p, bed, surface_z)
    m_g = contact.sphere_mass(d / 2, p.density_kg_m3)
    lz = float((bed.z + bed.radius).max()) + 6 * d
    walls = p.lateral == "walls"
    steps_relax = math.ceil(p.relax_s / p.dt)
    steps_rest = math.ceil(p.incline_rest_s / p.dt)
    steps_incline = math.ceil(p.incline_s / p.dt)
    steps = steps_rest + steps_incline + steps_relax + math.ceil(p.max_time_s / p.dt)
    v_free = GRAVITY * p.max_time_s
    sample = max(1, round(0.005 / p.dt))
    return {
        "case": "slider",
        **contract.words("packed_bed", ("series",), SLIDER_SERIES, plate=True),
        **p.material_context(), "natoms": len(bed) + len(plate),
        "n_grains": len(bed), "lateral": p.lateral, "lx": p.lx, "ly": p.ly, "lz": lz,
        "theta_deg": p.theta_deg, "slider_mass": p.mass_kg,
        "slider_friction": p.slider_friction, "slider_x0": x0, "slider_y0": y0,
        "slider_z0": z0, "slider_radius": r_s, "n_slider": len(plate),
        "theta_start_deg": p.start_deg, "incline_rest_steps": steps_rest,
        "incline_steps": steps_incline, "bed_fail_disp": p.bed_fail_d * d,
        "relax_steps": steps_relax, "steps": steps, "sample_every": sample,
        "check_every": sample, "slide_limit": p.l_star * d,
        "stop_distance": p.stop_speed_d_s * d * p.stop_time_s,
        "stop_steps": math.ceil(p.stop_time_s / p.dt),
        "ke_max": (len(bed) * m_g + p.mass_kg) * v_free**2 + 1e-300,
        "box_lo": [-d if walls else -1e9, -d if walls else -1e9, -d],
        "box_hi": [p.lx + d if walls else 1e9, p.ly + d if walls else 1e9, lz + 50 * d],
        "grains_file": "grains.txt", "slider_file": "slider.txt", **rest_keys(p, len(bed)),
    }


def mark_far_surface(p: SliderParams, bed: pd.DataFrame, surface_z: float) -> pd.DataFrame:
    """Flag `surface` the grains whose bed failure the slider cannot cause: mobile grains within
    one diameter of the surface outside the plate's path (its footprint from its start to l*
    further down-slope, widened by 2 d at both ends, periodic in x). Only on beds too short to
    leave such a strip (small tests, shallow_ok) the strips more than 2 d beside the footprint
    stand in: a heavy plate drags the grains next to it (on 12 x 8 d beds the surface within
    1.5 d of a P* >= 2 plate moved 0.5 d while the plate's far surface stayed below 0.2 d)."""
    d = p.diameter_m
    x0, y0 = plate_centre(p)
    lo, hi = x0 - p.side_m / 2 - 2 * d, x0 + p.side_m / 2 + (p.l_star + 2) * d
    rel = np.mod(bed.x.to_numpy() - lo, p.lx)  # periodic: position past the path's back end
    top = (bed.z.to_numpy() > surface_z - d) & ~bed.frozen.to_numpy(bool)
    far = top & (rel > hi - lo)
    if not far.any():
        far = top & (np.abs(bed.y.to_numpy() - y0) > p.side_m / 2 + 2 * d)
    return bed.assign(surface=far)


def slide_friction(series: pd.DataFrame, theta_deg: float, diameter_m: float) -> float:
    """The plate's effective friction while it slid: tan theta - a / (g cos theta), with a the
    down-slope acceleration of a quadratic fit of x(t) over the samples from where it had
    moved 0.5 d (past the landing) to the last; NaN with fewer than 5 such samples. A plate
    of constant Coulomb friction mu accelerates uniformly: this is its mu."""
    s = series.sort_values("time")
    x, t = s.x.to_numpy(float), s.time.to_numpy(float)
    moving = (x - x[0]) > 0.5 * diameter_m if len(x) else np.zeros(0, bool)
    if moving.sum() < 5:
        return math.nan
    accel = 2.0 * float(np.polyfit(t[moving], x[moving], 2)[0])
    th = math.radians(theta_deg)
    return math.tan(th) - accel / (GRAVITY * math.cos(th))


def slider_outcome(series: pd.DataFrame, p: SliderParams, surface_z: float
                   ) -> dict[str, Any]:
    """The outcome (module docstring: slid, stopped, undecided or bed_failed), the distance [m]
    and in d, the track depth [m] (how far the sole sank below the bed surface) and the bed's
    largest displacement away from the plate [d]."""
    s = series.sort_values("time")
    d = p.diameter_m
    dist = float(s.x.iloc[-1] - s.x.iloc[0])
    sole = float(s.z.iloc[-1]) - SOLE_RADIUS_D * d  # the sole's lowest point
    bed_disp = float(s.bed_disp.max()) if "bed_disp" in s and len(s) else 0.0
    sample_dt = float(s.time.diff().median()) if len(s) > 1 else 0.0
    if bed_disp > p.bed_fail_d * d:
        outcome = "bed_failed"
    elif dist >= p.l_star * d:
        outcome = "slid"
    elif float(s.time.iloc[-1]) >= p.max_time_s - 1.5 * sample_dt:
        outcome = "undecided"  # time ran out before the stop criterion held
    else:
        outcome = "stopped"
    return {"outcome": outcome, "distance_m": dist, "bed_disp_d": bed_disp / d,
            "mu_slide": (slide_friction(s, p.theta_deg, d) if outcome == "slid"
                         else math.nan),
            "distance_d": dist / p.diameter_m, "track_depth_m": max(0.0, surface_z - sole),
            "theta_deg": p.theta_deg, "p_star": p.p_star, "sigma_star": p.sigma_star,
            "delta_theta_deg": p.delta_theta_deg}


def run_slider(engine: Engine, p: SliderParams, outdir: Path, timeout_s: float = 3600.0,
               prepared: SceneResult | None = None, nprocs: int = 1) -> SceneResult:
    """Prepared bed (glued when p.glued) -> plate deposited at theta -> slid, stopped,
    undecided or bed_failed."""
    prepared = bed_for(engine, p, outdir, timeout_s, nprocs, prepared)
    if not prepared.run.ok:
        return prepared
    bed, surface = prepared.tables["bed"], prepared.summary["surface_height_m"]
    if p.glued:
        bed = bed.assign(frozen=True)
    bed = mark_far_surface(p, bed, surface)
    ctx = slider_context(p, bed, surface)
    run, tables = run_case(engine, "slider", ctx, outdir / "slider", timeout_s, nprocs,
                           params=dataclasses.asdict(p), inputs=plate_inputs(p, bed))
    if not run.ok:
        return SceneResult("slider", run)
    summary = slider_outcome(tables["series"], p, surface)
    summary["bed_reused"] = prepared.summary["reused"]
    summary |= poured_by(prepared)
    return SceneResult("slider", run, summary, {"series": tables["series"]})


def plate_inputs(p: SliderParams, grains: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """The tables a slider or drag deck reads: the bed's grains and the plate's spheres."""
    return {"grains": grains, "slider": slider_spheres(p)}


def _build(p: SliderParams) -> tuple[dict[str, Any], dict[str, pd.DataFrame]]:
    grains = initial_grains(p)
    return slider_context(p, grains, p.depth_d * p.diameter_m), plate_inputs(p, grains)


SCENE = Scene("slider", SliderParams,
              "deposit a slider on a bed tilted at theta_a - Delta-theta", run_slider, _build,
              series=SLIDER_SERIES,
              outcomes=("slid", "stopped", "undecided", "bed_failed"), sweep=True,
              theta_a="tilt", base=BedParams, quantity=("phi", "sliding probability"))

"""Scene `slider`: a rigid flat slider gently deposited on a bed tilted at theta_a - dtheta.

User-facing numbers are the paper's: Delta-theta [deg], P* = M g / (Sigma rho g d) and
Sigma* = Sigma / d^2. Inside, SI: the slider is a square plate of side a = sqrt(Sigma*) d made
of one layer of touching spheres of diameter d/2 (fine enough to act as a flat sole on grains
of diameter d), moving as one rigid body of mass M = P* rho d Sigma, with slider-grain friction
`slider_friction` (0.40 in the paper, measured on glued beads).

The deck tilts gravity to theta at once, lets the bed relax for `relax_s`, places the slider
at rest `gap_d` d above the highest grain under it, and follows it until it stops (speed below
`stop_speed_d_s` d/s for `stop_time_s`) or has slid `l_star` d down the slope.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from granbench import contact
from granbench.errors import InputError
from granbench.params import param
from granbench.scenes.bed import BedParams
from granbench.scenes.grains import GRAVITY


@dataclass(frozen=True)
class SliderParams(BedParams):
    # a bigger box than the bed default: the paper's Sigma* = 30 plate (5.5 d wide) must fit
    length_d: float = param(30.0, "box length L/d (down-slope, x)", lo=4.0, hi=2000.0)
    width_d: float = param(12.0, "box width W/d (y)", lo=4.0, hi=2000.0)
    theta_a_deg: float = param(28.0, "avalanche angle of the bed (from the tilt scene)",
                               unit="deg", lo=1.0, hi=89.0)
    delta_theta_deg: float = param(3.0, "Delta-theta = theta_a - theta", unit="deg", lo=0.0,
                                   hi=89.0)
    p_star: float = param(0.6, "P* = M g / (Sigma rho g d)", lo=1e-3, lo_open=True, hi=1e3)
    sigma_star: float = param(30.0, "Sigma* = Sigma / d^2", lo=4.0, hi=1e5)
    slider_friction: float = param(0.40, "slider-grain friction", lo=0.0, hi=10.0)
    l_star: float = param(10.0, "slid when the slider moved this far down-slope (in d)",
                          lo=0.1, hi=1e4)
    stop_speed_d_s: float = param(0.05, "stopped below this speed (in d per second)", lo=1e-6,
                                  hi=100.0)
    stop_time_s: float = param(0.05, "... held for this long", unit="s", lo=1e-4, hi=10.0)
    relax_s: float = param(0.05, "bed relaxation at theta before deposition", unit="s",
                           lo=0.0, hi=10.0)
    max_time_s: float = param(3.0, "longest followed time", unit="s", lo=1e-3, hi=100.0)
    gap_d: float = param(0.05, "deposition gap above the surface (in d)", lo=0.0, hi=2.0)
    glued: bool = param(False, "freeze every grain (the paper's glued-bead friction test)")

    @property
    def theta_deg(self) -> float:
        return self.theta_a_deg - self.delta_theta_deg

    @property
    def side_m(self) -> float:
        return math.sqrt(self.sigma_star) * self.diameter_m

    @property
    def mass_kg(self) -> float:
        """M = P* rho d Sigma (from P = M g / Sigma = P* rho g d)."""
        return self.p_star * self.density_kg_m3 * self.diameter_m * self.side_m**2

    def check(self) -> None:
        super().check()
        if self.theta_deg <= 0.0:
            raise InputError("delta_theta_deg", f"theta = theta_a - Delta-theta must stay "
                             f"above 0; allowed: [0, {self.theta_a_deg:g}) deg")
        limit = (0.5 * min(self.length_d, self.width_d)) ** 2
        if self.sigma_star > limit:
            raise InputError("sigma_star", f"a slider of Sigma* = {self.sigma_star:g} does not "
                             f"fit the {self.length_d:g} x {self.width_d:g} d box; allowed: "
                             f"[4, {limit:g}] (side at most half the box)")


def slider_spheres(p: SliderParams) -> pd.DataFrame:
    """Plate spheres relative to the plate centre (x, y; z = 0), radius d/4."""
    r = p.diameter_m / 4
    n = max(2, round(p.side_m / (2 * r)))
    g = (np.arange(n) - (n - 1) / 2) * (p.side_m / n)
    x, y = (c.ravel() for c in np.meshgrid(g, g, indexing="ij"))
    return pd.DataFrame({"x": x, "y": y, "z": 0.0, "radius": r})


def slider_context(p: SliderParams, bed: pd.DataFrame, surface_z: float) -> dict[str, Any]:
    d = p.diameter_m
    plate = slider_spheres(p)
    r_s = float(plate.radius.iloc[0])
    # start above the highest grain under the footprint, a quarter of the box from the top
    x0, y0 = 0.25 * p.lx, 0.5 * p.ly
    half = p.side_m / 2 + r_s
    under = bed[(abs(bed.x - x0) < half) & (abs(bed.y - y0) < half)]
    top = float((under.z + under.radius).max()) if len(under) else surface_z
    z0 = top + p.gap_d * d + r_s
    m_g = contact.sphere_mass(d / 2, p.density_kg_m3)
    lz = float((bed.z + bed.radius).max()) + 6 * d
    walls = p.lateral == "walls"
    steps_relax = math.ceil(p.relax_s / p.dt)
    steps = steps_relax + math.ceil(p.max_time_s / p.dt)
    v_free = GRAVITY * p.max_time_s
    sample = max(1, round(0.005 / p.dt))
    return {
        "case": "slider", **p.material_context(), "natoms": len(bed) + len(plate),
        "n_grains": len(bed), "lateral": p.lateral, "lx": p.lx, "ly": p.ly, "lz": lz,
        "theta_deg": p.theta_deg, "slider_mass": p.mass_kg,
        "slider_friction": p.slider_friction, "slider_x0": x0, "slider_y0": y0,
        "slider_z0": z0, "slider_radius": r_s, "n_slider": len(plate),
        "relax_steps": steps_relax, "steps": steps, "sample_every": sample,
        "check_every": sample, "slide_limit": p.l_star * d,
        "stop_speed": p.stop_speed_d_s * d, "stop_steps": math.ceil(p.stop_time_s / p.dt),
        "ke_max": (len(bed) * m_g + p.mass_kg) * v_free**2 + 1e-300,
        "box_lo": [-d if walls else -1e9, -d if walls else -1e9, -d],
        "box_hi": [p.lx + d if walls else 1e9, p.ly + d if walls else 1e9, lz + 50 * d],
        "grains_file": "grains.txt", "slider_file": "slider.txt",
    }


def slider_outcome(series: pd.DataFrame, p: SliderParams, surface_z: float
                   ) -> dict[str, Any]:
    """slid / stopped, the distance [m] and in d, and the track depth [m] (how far the sole
    sank below the bed surface)."""
    s = series.sort_values("time")
    dist = float(s.x.iloc[-1] - s.x.iloc[0])
    sole = float(s.z.iloc[-1]) - p.diameter_m / 4
    slid = dist >= p.l_star * p.diameter_m
    return {"outcome": "slid" if slid else "stopped", "distance_m": dist,
            "distance_d": dist / p.diameter_m, "track_depth_m": max(0.0, surface_z - sole),
            "theta_deg": p.theta_deg, "p_star": p.p_star, "sigma_star": p.sigma_star,
            "delta_theta_deg": p.delta_theta_deg}

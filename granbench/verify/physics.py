"""Two many-body verification cases every engine runs: an elastic gas and a resting column.

`gas`: 64 spheres (e = 1, mu = 0, Hertz) in a periodic cube with random velocities; total
energy (kinetic + elastic energy stored in the overlaps) must be conserved to 1e-4 over 10^4
steps at dt = t_contact / 50.
`column`: N spheres stacked on the z = 0 wall under gravity settle to the analytic static Hertz
overlaps delta_i = (3 F_i / (4 E* sqrt(R*)))^(2/3), F_i the weight resting on contact i.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from granbench import contact, contract
from granbench.params import param
from granbench.verify.cases import GRAVITY, SEED


@dataclass(frozen=True)
class GasParams:
    n_side: int = param(4, "spheres per cube side (n_side^3 spheres)", lo=2, hi=20)
    radius_m: float = param(1e-3, "sphere radius", unit="m", lo=1e-5, hi=1.0)
    young_pa: float = param(5e7, "Young's modulus", unit="Pa", lo=1e3, hi=1e13)
    poisson: float = param(0.25, "Poisson ratio", lo=0.0, hi=0.5, hi_open=True)
    density_kg_m3: float = param(2500.0, "density", unit="kg/m3", lo=1.0, hi=1e5)
    solid_fraction: float = param(0.15, "solid volume fraction", lo=0.001, hi=0.4)
    speed_m_s: float = param(1.0, "rms speed per component", unit="m/s", lo=1e-4, hi=100.0)
    steps: int = param(10000, "number of steps", lo=10, hi=10_000_000)
    timestep_fraction: float = param(0.02, "dt / contact time at the fastest approach",
                                     lo=1e-4, hi=0.1)


@dataclass(frozen=True)
class ColumnParams:
    n_spheres: int = param(5, "spheres in the column", lo=1, hi=100)
    radius_m: float = param(1e-3, "sphere radius", unit="m", lo=1e-5, hi=1.0)
    young_pa: float = param(5e7, "Young's modulus (spheres and wall)", unit="Pa", lo=1e3,
                            hi=1e13)
    poisson: float = param(0.25, "Poisson ratio", lo=0.0, hi=0.5, hi_open=True)
    density_kg_m3: float = param(2500.0, "density", unit="kg/m3", lo=1.0, hi=1e5)
    restitution: float = param(0.3, "restitution (damps the settling)", lo=0.14, hi=1.0)
    duration_s: float = param(0.05, "settling time", unit="s", lo=1e-3, hi=10.0)
    timestep_fraction: float = param(0.1, "dt / Rayleigh time step", lo=1e-4, hi=0.5)


def _common(radius: float, young: float, poisson: float, density: float, e: float
            ) -> dict[str, Any]:
    m = contact.sphere_mass(radius, density)
    e_eff = contact.effective_modulus(young, poisson)
    kn = 16.0 / 15.0 * math.sqrt(radius / 2) * e_eff * (
        15.0 * (m / 2) / (16.0 * math.sqrt(radius / 2) * e_eff)) ** 0.2
    return {"model": "hertz", "radius": radius, "density": density, "young": young,
            "poisson": poisson, "restitution": e,
            "damping_ratio": contact.damping_ratio("hertz", e), "friction": 0.0,
            "rolling_friction": 0.0, "wall_young": young, "wall_poisson": poisson,
            "hooke_kn": kn, "hooke_kn_wall": 2 * kn, "char_velocity": 1.0, "seed": SEED}


def gas_box(p: GasParams) -> float:
    n = p.n_side**3
    return (n * 4.0 / 3.0 * math.pi * p.radius_m**3 / p.solid_fraction) ** (1.0 / 3.0)


def gas_grains(p: GasParams) -> pd.DataFrame:
    """A cubic lattice with Gaussian velocities of zero total momentum."""
    lbox = gas_box(p)
    a = lbox / p.n_side
    g = (np.arange(p.n_side) + 0.5) * a
    x, y, z = (c.ravel() for c in np.meshgrid(g, g, g, indexing="ij"))
    rng = np.random.default_rng(SEED)
    v = rng.normal(0.0, p.speed_m_s, (x.size, 3))
    v -= v.mean(axis=0)
    return pd.DataFrame({"id": np.arange(1, x.size + 1), "x": x, "y": y, "z": z,
                         "radius": p.radius_m, "frozen": 0, "vx": v[:, 0], "vy": v[:, 1],
                         "vz": v[:, 2]})


def gas_context(p: GasParams, grains: pd.DataFrame) -> dict[str, Any]:
    m = contact.sphere_mass(p.radius_m, p.density_kg_m3)
    v_fast = 2.0 * float(np.sqrt((grains[["vx", "vy", "vz"]] ** 2).sum(axis=1)).max())
    t_c = contact.hertz_impact(p.radius_m / 2, m / 2,
                               contact.effective_modulus(p.young_pa, p.poisson),
                               v_fast)["contact_time"]
    lbox = gas_box(p)
    ke0 = 0.5 * m * float((grains[["vx", "vy", "vz"]] ** 2).to_numpy().sum())
    return {"case": "gas", **contract.words("periodic_cube", ("particles",)),
            **_common(p.radius_m, p.young_pa, p.poisson, p.density_kg_m3, 1.0),
            "natoms": len(grains), "lbox": lbox, "gravity": 0.0, "theta_deg": 0.0,
            "dt": p.timestep_fraction * t_c, "steps": p.steps,
            "dump_every": max(1, p.steps // 100), "check_every": max(1, p.steps // 20),
            "ke_max": 1.5 * ke0, "box_lo": [-1e9] * 3, "box_hi": [1e9] * 3,
            "grains_file": "grains.txt"}


def column_context(p: ColumnParams) -> dict[str, Any]:
    dt = p.timestep_fraction * contact.rayleigh_time_step(p.radius_m, p.density_kg_m3,
                                                          p.young_pa, p.poisson)
    steps = math.ceil(p.duration_s / dt)
    m = contact.sphere_mass(p.radius_m, p.density_kg_m3)
    h = 2 * p.radius_m * p.n_spheres
    return {"case": "column", **contract.words("free", ("particles",)),
            **_common(p.radius_m, p.young_pa, p.poisson, p.density_kg_m3, p.restitution),
            "natoms": p.n_spheres, "gravity": GRAVITY, "theta_deg": 0.0, "dt": dt,
            "steps": steps, "dump_every": max(1, steps // 100),
            "check_every": max(1, steps // 20),
            "ke_max": p.n_spheres * m * GRAVITY * h * 2,
            "box_lo": [-h, -h, -p.radius_m], "box_hi": [h, h, 3 * h],
            "grains_file": "grains.txt"}


def column_grains(p: ColumnParams) -> pd.DataFrame:
    """Spheres just touching, centres at z = R (2i + 1)."""
    n = p.n_spheres
    return pd.DataFrame({"id": np.arange(1, n + 1), "x": 0.0, "y": 0.0,
                         "z": p.radius_m * (2 * np.arange(n) + 1), "radius": p.radius_m,
                         "frozen": 0, "vx": 0.0, "vy": 0.0, "vz": 0.0})


def column_expected(p: ColumnParams) -> np.ndarray:
    """Static overlaps [m]: wall contact first, then each sphere-sphere contact upwards."""
    m = contact.sphere_mass(p.radius_m, p.density_kg_m3)
    loads = m * GRAVITY * np.arange(p.n_spheres, 0, -1)  # on the wall: all n spheres
    e_pair = contact.effective_modulus(p.young_pa, p.poisson)
    e_wall = contact.effective_modulus(p.young_pa, p.poisson, p.young_pa, p.poisson)
    r_pair, r_wall = p.radius_m / 2, p.radius_m
    out = np.empty(p.n_spheres)
    out[0] = (3 * loads[0] / (4 * e_wall * math.sqrt(r_wall))) ** (2 / 3)
    out[1:] = (3 * loads[1:] / (4 * e_pair * math.sqrt(r_pair))) ** (2 / 3)
    return out


def column_overlaps(df: pd.DataFrame) -> np.ndarray:
    last = df[df.time == df.time.max()].sort_values("z")
    z, r = last.z.to_numpy(), last.radius.to_numpy()
    return np.concatenate([[r[0] - z[0]], r[1:] + r[:-1] - np.diff(z)])


def gas_energy(df: pd.DataFrame, p: GasParams) -> pd.Series:
    """Total energy per frame: kinetic (translation + rotation) + Hertz elastic energy
    2/5 K delta^(5/2), K = 4/3 E* sqrt(R*), with minimum-image periodic distances."""
    lbox = gas_box(p)
    k_h = 4.0 / 3.0 * contact.effective_modulus(p.young_pa, p.poisson) * math.sqrt(
        p.radius_m / 2)
    inertia = 0.4 * df.mass * df.radius**2
    ke = 0.5 * df.mass * (df.vx**2 + df.vy**2 + df.vz**2) + 0.5 * inertia * (
        df.wx**2 + df.wy**2 + df.wz**2)
    out = {}
    for t, frame in df.assign(ke=ke).groupby("time"):
        xyz = frame[["x", "y", "z"]].to_numpy()
        d = xyz[:, None, :] - xyz[None, :, :]
        d -= lbox * np.round(d / lbox)
        dist = np.sqrt((d**2).sum(axis=-1))
        rr = frame.radius.to_numpy()
        ov = rr[:, None] + rr[None, :] - dist
        iu = np.triu_indices(len(frame), 1)
        ov = np.clip(ov[iu], 0.0, None)
        out[t] = float(frame.ke.sum() + (0.4 * k_h * ov**2.5).sum())
    return pd.Series(out).sort_index()

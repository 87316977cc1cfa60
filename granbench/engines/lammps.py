"""LAMMPS adapter (Debian `lammps`, GRANULAR + RIGID): render an `.in` deck, run `lmp`, read its
dump and log. LAMMPS is LIGGGHTS' core, so the data file, dump, log and series formats are the
LIGGGHTS ones and are read by the same parsers; what differs is the contact law's keywords.

The contact law is LIGGGHTS' (granbench.reference.contacts), written with `pair_style granular`
and `fix wall/gran granular` (one pair_coeff per pair of types, see `pair_coeffs`):
  hertz  -> `hertz/material E damp nu`: LAMMPS' stiffness 4/3 E* sqrt(R* d) with E* mixed as
            LIGGGHTS does. The wall fix computes E/(2(1-nu)) (not E/(2(1-nu^2))) from what it
            is given, so it gets the modulus that makes that expression the sphere-wall E*.
  damping-> `damping tsuji` (gamma_n = alpha sqrt(m* k_n a) with k_n a = 4/3 E* a): LIGGGHTS'
            2 sqrt(5/6) beta sqrt(2 E* a m*) is alpha = sqrt(5) beta (hooke: alpha = 2 beta).
            LAMMPS turns the number it reads into alpha by a polynomial in a restitution
            coefficient; granbench passes the root of that polynomial (`tsuji_keyword`), which
            lies outside [0, 1] for alpha > 1.2728 or alpha = 0.
  tangential -> `mindlin NULL` (k_t = 8 G* a) for particle pairs; the wall fix's NULL is wrong,
            so it gets 8 G* explicitly. Tangential damping x_gammat = sqrt(4 G*/E*), which makes
            x_gammat gamma_n LIGGGHTS' 2 sqrt(5/6) beta sqrt(8 G* a m*). hooke: linear_history
            k_t = k_n, x_gammat = 1 (LIGGGHTS' hooke). `tangential_history = "incremental"`
            (verification only) gives `mindlin/force`: the force, not the displacement, is
            kept and grown by k_t per increment (YADE's history).
  no tension -> `limit_damping`.
  rolling epsd2 -> `rolling sds k_roll 0 mu_r`: the torque k_roll R*^2 theta, capped at
            mu_r R* F_n, is epsd2's with its spring k_t R*^2, except that k_roll is a constant
            where epsd2's k_t = 8 G* a grows with the overlap. k_roll = 8 G* a0, a0 the contact
            radius sqrt(R* d) of the case's typical contact (`typical_contact_radius`). No
            rolling dashpot, as epsd2.
2D (point_bed, point_load): LIGGGHTS' x-y plane; read_data gives a disk a sphere's mass, which
the deck resets with `set density/disc` to rho t, and `nve/sphere disc` gives I = m r^2 / 2.
Differences that remain (docs/engines.md): LAMMPS caps spring + dashpot in the tangential
direction where LIGGGHTS caps the spring and drops the dashpot, the wall fix puts the tangential
torque at R where LIGGGHTS puts it at R - d/2, and k_roll is one number per pair of types.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import brentq
from scipy.spatial import cKDTree

from granbench import contact
from granbench.engines.base import Engine, output_of_command
from granbench.engines.liggghts import (
    DATA_FILE,
    Liggghts,
    _domain,
    _materials,
    grain_groups,
    planar,
    plate_atoms,
    plate_table,
    to_xy,
    with_grains,
    write_data_file,
)
from granbench.errors import InputError

_VERSION = re.compile(r"Massively Parallel Simulator - (.+?)\s*$")
# the decks there are (point_bed / point_load: the 2D layer scenes, LIGGGHTS' x-y plane)
CASES = ("impact", "incline", "gas", "column", "bed", "tilt", "slider", "drag", "point_bed",
         "point_load")


def tsuji_poly(cor: float) -> float:
    """LAMMPS' conversion of the `damping tsuji` number into the damping prefactor alpha."""
    return (1.2728 - 4.2783 * cor + 11.087 * cor**2 - 22.348 * cor**3 + 27.467 * cor**4
            - 18.022 * cor**5 + 4.8218 * cor**6)


def tsuji_keyword(alpha: float) -> float:
    """The number LAMMPS turns into alpha (the polynomial falls monotonically on [-5, 1.1])."""
    return float(brentq(lambda c: tsuji_poly(c) - alpha, -5.0, 1.1, xtol=1e-15, rtol=1e-15))


def _hertz_overlap(force: float, r_eff: float, e_eff: float) -> float:
    """Static Hertz overlap under `force`: 4/3 E* sqrt(R*) d^(3/2) = F."""
    return (3.0 * force / (4.0 * e_eff * math.sqrt(r_eff))) ** (2.0 / 3.0)


def typical_contact_radius(ctx: dict[str, Any], grains: pd.DataFrame | None, e_pair: float,
                           e_wall: float) -> tuple[float, float]:
    """(a0 grain-grain, a0 grain-wall) [m] for the constant rolling stiffness: the mean contact
    radius sqrt(R* d) of the overlapping pairs of a prepared bed (and of its grains on the base),
    else the static contact under one grain's weight (exact for a sphere at rest on a plane)."""
    r = float(ctx["radius"])
    m = contact.sphere_mass(r, float(ctx["density"]))
    if ctx.get("dimension") == 2:  # a disk of thickness t
        m = math.pi * r * r * float(ctx["density"]) * float(ctx["thickness"])
    g = float(ctx.get("gravity", 0.0)) or 9.81
    weight = m * g * math.cos(math.radians(float(ctx.get("theta_deg", 0.0))))
    a_pair = math.sqrt(r / 2 * _hertz_overlap(weight, r / 2, e_pair))
    a_wall = math.sqrt(r * _hertz_overlap(weight, r, e_wall))
    if grains is None or len(grains) < 2:
        return a_pair, a_wall
    xyz = grains[["x", "y", "z"]].to_numpy(float)
    rad = grains["radius"].to_numpy(float)
    pairs = cKDTree(xyz).query_pairs(2.0 * float(rad.max()), output_type="ndarray")
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        d = rad[i] + rad[j] - np.linalg.norm(xyz[i] - xyz[j], axis=1)
        touch = d > 0
        if touch.any():
            reff = rad[i] * rad[j] / (rad[i] + rad[j])
            a_pair = float(np.sqrt(reff[touch] * d[touch]).mean())
    dw = rad - xyz[:, 2]
    if (dw > 0).any():
        a_wall = float(np.sqrt(rad[dw > 0] * dw[dw > 0]).mean())
    return a_pair, a_wall


def pair_coeffs(ctx: dict[str, Any], a_pair: float, a_wall: float, ntypes: int
                ) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """pair_coeff values for every pair of atom types (1 grains, 2 wall material, 3 plate: the
    grains' material, `slider_friction` with the grains) and the wall fix's values."""
    nu, beta = float(ctx["poisson"]), float(ctx["damping_ratio"])
    e_p = contact.effective_modulus(ctx["young"], nu)
    g_p = contact.effective_shear_modulus(ctx["young"], nu)
    e_w = contact.effective_modulus(ctx["young"], nu, ctx["wall_young"], ctx["wall_poisson"])
    g_w = contact.effective_shear_modulus(ctx["young"], nu, ctx["wall_young"],
                                          ctx["wall_poisson"])
    mu = float(ctx["friction"])
    if ctx["model"] == "hooke":
        damping = tsuji_keyword(2.0 * beta)
        pair = {"normal": "hooke", "stiffness": ctx["hooke_kn"], "damping": damping,
                "tangential": "linear_history", "kt": ctx["hooke_kn"], "xgammat": 1.0,
                "kroll": ctx["hooke_kn"]}
        wall = {"normal": "hooke", "stiffness": ctx["hooke_kn_wall"], "damping": damping,
                "tangential": "linear_history", "kt": ctx["hooke_kn_wall"], "xgammat": 1.0,
                "kroll": ctx["hooke_kn_wall"]}
    else:
        damping = tsuji_keyword(math.sqrt(5.0) * beta)
        # the total history (LIGGGHTS') is `mindlin`; `mindlin/force` keeps the force (YADE's)
        law = "mindlin/force" if ctx.get("tangential_history") == "incremental" else "mindlin"
        pair = {"normal": "hertz/material", "stiffness": float(ctx["young"]), "damping": damping,
                "tangential": law, "kt": "NULL", "xgammat": math.sqrt(4.0 * g_p / e_p),
                "kroll": 8.0 * g_p * a_pair}
        wall = {"normal": "hertz/material", "stiffness": 2.0 * (1.0 - nu) * e_w,
                "damping": damping, "poisson": nu, "tangential": law, "kt": 8.0 * g_w,
                "xgammat": math.sqrt(4.0 * g_w / e_w), "kroll": 8.0 * g_w * a_wall}
    wall["friction"] = mu
    rows = []
    for i in range(1, ntypes + 1):
        for j in range(i, ntypes + 1):
            f = float(ctx["slider_friction"]) if (i, j) == (1, 3) else mu
            rows.append({**pair, "i": i, "j": j, "friction": f})
    return rows, wall


def derived(ctx: dict[str, Any], grains: pd.DataFrame | None) -> dict[str, Any]:
    """Deck values Jinja cannot compute: the contact coefficients, gravity, domain, skin."""
    e_p = contact.effective_modulus(ctx["young"], ctx["poisson"])
    e_w = contact.effective_modulus(ctx["young"], ctx["poisson"], ctx["wall_young"],
                                    ctx["wall_poisson"])
    a_pair, a_wall = typical_contact_radius(ctx, grains, e_p, e_w)
    ntypes = _materials(ctx, 1.0, 1.0)["lig_ntypes"]
    pairs, wall = pair_coeffs(ctx, a_pair, a_wall, ntypes)
    th = math.radians(ctx.get("theta_deg", 0.0))
    grav = ([math.sin(th), -math.cos(th), 0.0] if ctx.get("dimension") == 2  # the x-y plane
            else [math.sin(th), 0.0, -math.cos(th)])
    out: dict[str, Any] = {"lmp_ntypes": ntypes, "lmp_pairs": pairs, "lmp_wall": wall,
                           "lmp_a_pair": a_pair, "lmp_a_wall": a_wall, "lmp_grav_dir": grav,
                           "lmp_gravity": float(ctx.get("gravity", 0.0))}
    out.update(_lmp(_domain(ctx)))
    return out


def _lmp(keys: dict[str, Any]) -> dict[str, Any]:
    """The shared LIGGGHTS-core helpers name their keys lig_*: the LAMMPS templates read lmp_*."""
    return {"lmp_" + k.removeprefix("lig_"): v for k, v in keys.items()}


def parse_version(text: str) -> str | None:
    for line in text.splitlines():
        m = _VERSION.search(line)
        if m:
            return m.group(1).replace(" - ", " ").strip()
    return None


class Lammps(Liggghts):
    """Runs and parses as LIGGGHTS (same core, same output formats); renders its own keywords."""

    name = "lammps"

    def version_of(self, path: str) -> str | None:
        """The date line of `lmp -h` ('... Simulator - 29 Sep 2021 - Update 2')."""
        return parse_version(output_of_command([path, "-log", "none", "-nocite", "-h"]) or "")

    def render(self, case: str, context: dict[str, Any], rundir: Path,
               inputs: Mapping[str, pd.DataFrame] | None = None) -> Path:
        if case not in CASES:
            raise InputError("case", f"{case!r} has no LAMMPS deck; allowed with lammps: "
                             + ", ".join(CASES))
        ctx, grains = with_grains(context, inputs or {})
        if case.startswith("point_") and ctx.get("dimension") != 2:
            raise InputError("dimension", f"{ctx.get('dimension')!r} is not allowed for "
                             f"{case} with lammps; allowed: 2")
        if ctx.get("dimension") == 2:
            # the contract's x-z plane as LAMMPS' x-y plane (as LIGGGHTS); the typical
            # contacts are measured on the contract table (z up), the deck gets x-y
            flat = planar(ctx)
            ctx["box_lo"], ctx["box_hi"] = flat.pop("box_lo"), flat.pop("box_hi")
            ctx.update(derived(ctx, grains))
            ctx.update(_lmp(flat))
            # LAMMPS' read_data makes a sphere's mass 4/3 pi r^3 rho in 2D too: the deck
            # resets it with `set density/disc` to this areal density (m = pi r^2 rho t)
            ctx["lmp_areal_density"] = float(ctx["density"]) * float(ctx["thickness"])
            grains = to_xy(grains)
        else:
            ctx.update(derived(ctx, grains))
        if grains is not None:
            ctx.update(_lmp(grain_groups(grains)))
            ctx["lmp_data_file"] = DATA_FILE
            write_data_file(Path(rundir) / DATA_FILE, grains, ctx["density"],
                            ctx["lmp_dom_lo"], ctx["lmp_dom_hi"], ctx["lmp_ntypes"])
        if "slider_file" in ctx:
            ctx.update(_lmp(plate_atoms(plate_table(inputs or {}), ctx,
                                        int(grains["id"].max()) if grains is not None else 0)))
        return Engine.render(self, case, ctx, rundir)


ENGINE = Lammps()

"""LIGGGHTS-PUBLIC adapter: render an `.in` deck, run `liggghts`, read its dump and log.

Keyword mapping (one physical meaning -> LIGGGHTS; see granbench.material):
  E      -> `youngsModulus peratomtype` (type 1 spheres, type 2 wall material, type 3 the
            slider plate: the grains' material, only its friction with the grains differs)
  nu     -> `poissonsRatio peratomtype`
  e      -> `coefficientRestitution peratomtypepair`
  mu     -> `coefficientFriction peratomtypepair` (sphere-sphere and sphere-wall)
  mu_r   -> `coefficientRollingFriction peratomtypepair` with `rolling_friction epsd2`
  hooke  -> `characteristicVelocity scalar`; LIGGGHTS derives kn from E*, R*, m* and it, so for
            hooke the Young's moduli written are the ones giving exactly hooke_kn / hooke_kn_wall.
  frozen -> a `fix freeze` group that is not integrated (LIGGGHTS then takes the other grain's
            mass as m* in contacts with it, as for a wall)
Grain tables (gas, column, bed, tilt, slider, drag) become a `read_data` file, written at render
time because its header holds the simulation box, which only the context knows. The slider's
plate table (slider, drag) becomes `create_atoms` lines (lig_plate): the plate appears only
after the bed relaxed.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from granbench import contact
from granbench.engines.base import Engine, output_of_command
from granbench.errors import InputError
from granbench.parse.liggghts_dump import frame_table, frames_table, read_frames
from granbench.parse.liggghts_log import read_series, read_thermo
from granbench.runner import ProcessOutcome, RunStatus, classify, tail

# ERROR texts that mean the integration blew up rather than a bad deck
_UNSTABLE_ERRORS = ("Lost atoms", "Non-numeric atom coords", "Out of range atoms",
                    "Neighbor list overflow")
_VERSION = re.compile(r"LIGGGHTS \(Version ([^,)]+)")


def hooke_kn_liggghts(y_eff: float, r_eff: float, m_eff: float, v_char: float) -> float:
    """LIGGGHTS normal_model_hooke.h:
    kn = 16/15 sqrt(R*) Y* (15 m* V^2 / (16 sqrt(R*) Y*))^(1/5)."""
    s = math.sqrt(r_eff)
    return 16.0 / 15.0 * s * y_eff * (15.0 * m_eff * v_char**2 / (16.0 * s * y_eff)) ** 0.2


def hooke_y_eff(kn: float, r_eff: float, m_eff: float, v_char: float) -> float:
    """The Y* for which LIGGGHTS' hooke gives stiffness kn (inverse of hooke_kn_liggghts)."""
    return (kn / (16.0 / 15.0 * r_eff**0.4 * (15.0 * m_eff * v_char**2 / 16.0) ** 0.2)) ** 1.25


# global_properties.cpp refuses coefficientRestitution <= 0.05
RESTITUTION_KEYWORD_FLOOR = 0.05


def derived(ctx: dict[str, Any]) -> dict[str, Any]:
    """Deck values that need math Jinja does not have: moduli, gravity vector, domain, skin.
    Scenes have no single `radius`: render() puts the grains' mean radius there first."""
    r, nu, nuw = ctx["radius"], ctx["poisson"], ctx["wall_poisson"]
    keyword = contact.restitution_keyword_for(float(ctx["damping_ratio"]))
    if keyword <= RESTITUTION_KEYWORD_FLOOR:
        floor = contact.hertz_restitution(contact.linear_damping_ratio(
            RESTITUTION_KEYWORD_FLOOR), tension=False)
        raise InputError("restitution", f"{ctx['restitution']!r} is below what LIGGGHTS can "
                         f"give without tension; allowed with liggghts: [{floor:.4f}, 1]")
    out: dict[str, Any] = {"lig_young_1": float(ctx["young"]),
                           "lig_young_2": float(ctx["wall_young"]),
                           "lig_restitution": keyword}
    if ctx["model"] == "hooke":
        m = 4.0 / 3.0 * math.pi * r**3 * ctx["density"]
        if ctx.get("dimension") == 2:  # a disk of thickness t: LIGGGHTS' m* comes from it
            m = math.pi * r**2 * ctx["density"] * ctx["thickness"]
        vc = ctx["char_velocity"]
        # sphere-sphere: R* = R/2, m* = m/2, Y* = E / (2 (1 - nu^2))
        y11 = hooke_y_eff(ctx["hooke_kn"], r / 2, m / 2, vc)
        e1 = 2.0 * (1.0 - nu**2) * y11
        # sphere-wall: R* = R, m* = m; 1/Y* = (1-nu^2)/E1 + (1-nuw^2)/E2
        y12 = hooke_y_eff(ctx["hooke_kn_wall"], r, m, vc)
        rest = 1.0 / y12 - (1.0 - nu**2) / e1
        if rest <= 0:
            raise InputError("hooke_kn_wall", f"{ctx['hooke_kn_wall']!r} N/m is stiffer than "
                             "LIGGGHTS hooke allows against these spheres (needs wall E > inf)")
        out["lig_young_1"], out["lig_young_2"] = e1, (1.0 - nuw**2) / rest
    th = math.radians(ctx.get("theta_deg", 0.0))
    g = ctx.get("gravity", 0.0)
    out["lig_grav_dir"] = [math.sin(th), 0.0, -math.cos(th)]
    if ctx.get("dimension") == 2:  # LIGGGHTS 2D is the x-y plane: the contract's z is y
        out["lig_grav_dir"] = [math.sin(th), -math.cos(th), 0.0]
    out["lig_gravity"] = float(g)
    # LIGGGHTS refuses E < 5e6 Pa in SI units unless told: soft beds (and hooke's equivalent
    # moduli) are deliberate here
    out["lig_soft"] = min(out["lig_young_1"], out["lig_young_2"]) < 5e6
    out.update(_materials(ctx, out["lig_young_1"], out["lig_young_2"]))
    out.update(_domain(ctx))
    return out


def _materials(ctx: dict[str, Any], e1: float, e2: float) -> dict[str, Any]:
    """Per-type lists for the property/global lines: 1 grains, 2 wall material and, in the
    slider and drag cases, 3 the plate (the grains' E and nu; `slider_friction` with the grains,
    the grains' rolling friction). Pair matrices are row-major, n x n."""
    mu, mu_r = ctx["friction"], ctx["rolling_friction"]
    young, poisson = [e1, e2], [ctx["poisson"], ctx["wall_poisson"]]
    if ctx["plate"]:
        young.append(e1)
        poisson.append(ctx["poisson"])
    n = len(young)
    friction = [[mu] * n for _ in range(n)]
    if n == 3:
        # plate-wall (2-3) is never in contact and plate-plate (3-3) is excluded: grains' mu
        friction[0][2] = friction[2][0] = ctx["slider_friction"]
    return {"lig_ntypes": n, "lig_young": young, "lig_poisson": poisson,
            "lig_friction": [v for row in friction for v in row],
            "lig_rolling": [mu_r] * (n * n)}


def _domain(ctx: dict[str, Any]) -> dict[str, Any]:
    """Simulation box, neighbour method and skin for the case's domain (its contract word)."""
    lo, hi = list(map(float, ctx["box_lo"])), list(map(float, ctx["box_hi"]))
    domain = ctx["domain"]
    if domain == "packed_bed":
        d = 2.0 * float(ctx["radius"])
        walls = ctx["lateral"] == "walls"
        dom_lo = [lo[0] - d, lo[1] - d] if walls else [0.0, 0.0]
        dom_hi = [hi[0] + d, hi[1] + d] if walls else [float(ctx["lx"]), float(ctx["ly"])]
        # a packed bed: bins, spatial sort, the scene's skin (GrainParams.skin_d)
        return {"lig_dom_lo": dom_lo + [lo[2] - d], "lig_dom_hi": dom_hi + [hi[2] + d],
                "lig_boundary": ["f", "f", "f"] if walls else ["p", "p", "f"],
                "lig_neighbor": "bin", "lig_sort": True, "lig_skin": float(ctx["skin"])}
    if domain == "layer_2d":
        # 2D (render remapped box_lo/hi to LIGGGHTS' x-y plane): walls x and y, z periodic
        # and thin (the disks sit at z = 0)
        d = 2.0 * float(ctx["radius"])
        return {"lig_dom_lo": [lo[0] - d, lo[1] - d, -d], "lig_dom_hi": [hi[0] + d, hi[1] + d, d],
                "lig_boundary": ["f", "f", "p"], "lig_neighbor": "bin", "lig_sort": True,
                "lig_skin": float(ctx["skin"])}
    if domain == "periodic_cube":
        lbox = float(ctx["lbox"])
        return {"lig_dom_lo": [0.0] * 3, "lig_dom_hi": [lbox] * 3, "lig_boundary": ["p"] * 3,
                "lig_neighbor": "bin",
                "lig_sort": False, "lig_skin": 0.2 * float(ctx["radius"])}
    # the simulation domain is wider than the check box, so the deck's bounds test fires
    # before LIGGGHTS silently drops an atom at a fixed boundary
    pad = [0.25 * (h - low) for low, h in zip(lo, hi, strict=True)]
    return {"lig_dom_lo": [low - p for low, p in zip(lo, pad, strict=True)],
            "lig_dom_hi": [h + p for h, p in zip(hi, pad, strict=True)],
            "lig_boundary": ["f"] * 3, "lig_neighbor": "nsq", "lig_sort": False,
            "lig_skin": 0.2 * float(ctx["radius"])}


def parse_version(text: str) -> str | None:
    for line in text.splitlines():
        m = _VERSION.search(line)
        if m:
            return m.group(1).strip()
    return None


class Liggghts(Engine):
    name = "liggghts"
    # LIGGGHTS prints 'ERROR: ...' (rank 0) or 'ERROR on proc N: ...' for input errors
    deck_error_patterns = ("ERROR:", "ERROR on proc")

    def version_of(self, path: str) -> str | None:
        """The `LIGGGHTS (Version ...)` line of `liggghts -h` wherever it is in the output: an
        MPI library may print banners or warnings first. None when there is none."""
        # -log none: no log.liggghts in the cwd; it exits 1 after the help text
        return parse_version(output_of_command([path, "-log", "none", "-h"]) or "")

    def render(self, case: str, context: dict[str, Any], rundir: Path,
               inputs: Mapping[str, pd.DataFrame] | None = None) -> Path:
        ctx, grains = with_grains(context, inputs or {})
        density = ctx.get("density")
        if ctx.get("dimension") == 2:
            ctx.update(planar(ctx))
            grains = to_xy(grains)
            density = ctx["density"] * ctx["thickness"]  # areal: LIGGGHTS 2D m = pi r^2 rho
        ctx.update(derived(ctx))
        if grains is not None:
            ctx.update(grain_groups(grains))
            ctx["lig_data_file"] = DATA_FILE
            write_data_file(Path(rundir) / DATA_FILE, grains, density,
                            ctx["lig_dom_lo"], ctx["lig_dom_hi"], ctx["lig_ntypes"])
        if "slider_file" in ctx:
            ctx.update(plate_atoms(plate_table(inputs or {}), ctx,
                                   int(grains["id"].max()) if grains is not None else 0))
        return super().render(case, ctx, rundir)

    def _file(self, outcome: ProcessOutcome, key: str) -> str:
        p = outcome.stdout_path.parent / self.descriptor.extra[key]
        try:
            return p.read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def output_text(self, outcome: ProcessOutcome) -> str:
        # LIGGGHTS' own text (prints, ERROR lines) is on stdout; a screen file, if a descriptor
        # asks for one, is added, and the log (a copy of rank 0's screen) only when both are empty
        out = outcome.stdout()
        own = self._file(outcome, "screen_file")
        if not (out.strip() or own.strip()):
            own = self._file(outcome, "log_file")
        return "\n".join((out, outcome.stderr(), own))

    def classify(self, outcome: ProcessOutcome) -> tuple[RunStatus, str, str]:
        text = self.output_text(outcome)
        status, message = classify(outcome, text, self.deck_error_patterns)
        if status is RunStatus.DECK_ERROR and any(p in message for p in _UNSTABLE_ERRORS):
            status = RunStatus.UNSTABLE
        return status, message, tail(text)

    def parse(self, rundir: Path) -> dict[str, pd.DataFrame]:
        """Dispatch on what the deck wrote: scene decks write series.txt (and the bed its final
        grains), the verification cases a particle dump."""
        rundir = Path(rundir)
        series = rundir / self.descriptor.extra["series_file"]
        if series.exists():
            return self._parse_scene(rundir, series)
        paths = [rundir / n for n in self.descriptor.extra["dump_files"]]
        if not paths[0].exists():
            raise OSError(f"{paths[0]} was not written")
        parts = [frames_table(read_frames(p)) for p in paths if p.exists()]
        df = pd.concat(parts, ignore_index=True).drop_duplicates(["step", "id"], keep="first")
        dt = _timestep(rundir / self.descriptor.deck_name)
        df.insert(1, "time", df["step"] * dt)
        df = df.sort_values(["step", "id"], kind="stable").reset_index(drop=True)
        tables = {"particles": df}
        log = rundir / self.descriptor.extra["log_file"]
        if log.exists():
            thermo = read_thermo(log)
            if len(thermo):
                tables["thermo"] = thermo
        return tables

    def _parse_scene(self, rundir: Path, series: Path) -> dict[str, pd.DataFrame]:
        tables = {"series": read_series(series)}
        final = rundir / self.descriptor.extra["grains_dump"]
        if final.exists():
            frames = list(read_frames(final))
            if not frames:
                raise OSError(f"{final} holds no complete frame")
            df = frame_table(frames[-1]).drop(columns="step")
            if _is_2d(rundir / self.descriptor.deck_name):  # LIGGGHTS' y is the contract's z
                df = df.assign(z=df["y"], vz=df["vy"], y=0.0, vy=0.0)
            tables["grains"] = df.sort_values("id").reset_index(drop=True)
        return tables


DATA_FILE = "grains.data"
_IDS_PER_LINE = 40  # `group NAME id ...` adds to a group: long id lists go on several lines


def with_grains(context: dict[str, Any], inputs: Mapping[str, pd.DataFrame]
                ) -> tuple[dict[str, Any], pd.DataFrame | None]:
    """A copy of the context and the case's grain table (inputs["grains"], which its
    `grains_file` names: granbench.decks), with the mean radius as `radius` unless the
    context sets it."""
    ctx = dict(context)
    grains = inputs.get("grains")
    if grains is None:
        if "grains_file" in ctx:
            raise InputError("grains", "the context names a grain table but none was given")
        return ctx, None
    ctx.setdefault("radius", float(grains["radius"].mean()))
    return ctx, grains


def plate_table(inputs: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """The slider plate's spheres (inputs["slider"]), which a slider or drag context names."""
    if "slider" not in inputs:
        raise InputError("slider", "the context names a slider table but none was given")
    return inputs["slider"]


def grain_groups(grains: pd.DataFrame) -> dict[str, Any]:
    """Atom ids of the frozen and surface grains, in lines of at most _IDS_PER_LINE."""
    out: dict[str, Any] = {}
    for flag in ("frozen", "surface"):
        ids = ([int(i) for i in grains.loc[grains[flag] != 0, "id"]] if flag in grains
               else [])
        out[f"lig_{flag}_ids"] = [ids[k:k + _IDS_PER_LINE]
                                  for k in range(0, len(ids), _IDS_PER_LINE)]
    return out


def plate_atoms(plate: pd.DataFrame, ctx: dict[str, Any], max_id: int) -> dict[str, Any]:
    """The slider plate as atoms of type 3: absolute positions (slider_x0 + x, slider_y0 + y,
    slider_z0 + z), diameters, and one density for all (the grains' density scaled so that the
    plate weighs slider_mass; equal radii give equal point masses). create_atoms single gives
    each new atom the next id, max_id + 1, + 2, ...: the deck sets diameters by those ids and
    checks the plate's mass afterwards."""
    if len(plate) == 0:
        raise InputError("slider", "the slider table has no spheres")
    vol = float((4.0 / 3.0 * math.pi * plate["radius"] ** 3).sum())
    rows = [[max_id + k + 1, float(ctx["slider_x0"] + r.x), float(ctx["slider_y0"] + r.y),
             float(ctx["slider_z0"] + r.z), 2.0 * float(r.radius)]
            for k, r in enumerate(plate.itertuples(index=False))]
    return {"lig_plate": rows, "lig_plate_density": float(ctx["slider_mass"]) / vol,
            "lig_plate_first_id": max_id + 1}


def write_data_file(path: Path, grains: pd.DataFrame, density: float, lo: list[float],
                    hi: list[float], ntypes: int = 2) -> None:
    """LIGGGHTS data file for atom_style granular (= sphere): `id type diameter density x y z`
    (all type 1; `ntypes` declares room for the wall and slider types),
    plus a Velocities section (`id vx vy vz wx wy wz`) when the table has velocities. Frozen
    grains start at rest whatever the table says: they never move, and a leftover settling
    speed would enter their contacts' damping for the whole run."""
    g = grains.sort_values("id")
    lines = ["LIGGGHTS data file written by granbench", "", f"{len(g)} atoms",
             f"{ntypes} atom types",
             f"{lo[0]!r} {hi[0]!r} xlo xhi", f"{lo[1]!r} {hi[1]!r} ylo yhi",
             f"{lo[2]!r} {hi[2]!r} zlo zhi", "", "Atoms", ""]
    for row in g.itertuples(index=False):
        lines.append(f"{int(row.id)} 1 {2.0 * row.radius!r} {float(density)!r} "
                     f"{float(row.x)!r} {float(row.y)!r} {float(row.z)!r}")
    if {"vx", "vy", "vz"} <= set(g.columns):
        lines += ["", "Velocities", ""]
        still = (g["frozen"] != 0) if "frozen" in g else pd.Series(False, index=g.index)
        for row, s in zip(g.itertuples(index=False), still, strict=True):
            v = (0.0, 0.0, 0.0) if s else (float(row.vx), float(row.vy), float(row.vz))
            lines.append(f"{int(row.id)} {v[0]!r} {v[1]!r} {v[2]!r} 0.0 0.0 0.0")
    path.write_text("\n".join(lines) + "\n")


def planar(ctx: dict[str, Any]) -> dict[str, Any]:
    """2D contexts (x-z plane) in LIGGGHTS' x-y plane: the check box, and the id groups of
    the point-load deck (loaded grains, slope-fit grains) in lines and their counts."""
    lo, hi, t = ctx["box_lo"], ctx["box_hi"], float(ctx["thickness"])
    out: dict[str, Any] = {"box_lo": [lo[0], lo[2], -t], "box_hi": [hi[0], hi[2], t]}
    for key in ("load", "fit"):
        ids = [int(i) for i in ctx.get(f"{key}_ids", [])]
        out[f"lig_{key}_ids"] = [ids[k:k + _IDS_PER_LINE]
                                 for k in range(0, len(ids), _IDS_PER_LINE)]
        out[f"lig_n_{key}"] = len(ids)
    return out


def to_xy(grains: pd.DataFrame | None) -> pd.DataFrame | None:
    """A contract 2D table (x-z plane, y = 0) as LIGGGHTS 2D positions (x, y = z, z = 0)."""
    if grains is None:
        return None
    g = grains.assign(y=grains["z"], z=0.0)
    return g.assign(vy=g["vz"], vz=0.0) if "vz" in g else g


def _is_2d(deck: Path) -> bool:
    return any(line.split()[:2] == ["dimension", "2"]
               for line in deck.read_text().splitlines())


def _timestep(deck: Path) -> float:
    """The deck's `timestep` value (the dump has steps, the contract wants seconds)."""
    for line in deck.read_text().splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0] == "timestep":
            return float(parts[1])
    raise ValueError(f"no timestep command in {deck}")


ENGINE = Liggghts()

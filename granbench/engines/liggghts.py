"""LIGGGHTS-PUBLIC adapter: render an `.in` deck, run `liggghts`, read its dump and log.

Keyword mapping (one physical meaning -> LIGGGHTS; see granbench.material):
  E      -> `youngsModulus peratomtype` (type 1 spheres, type 2 wall material)
  nu     -> `poissonsRatio peratomtype`
  e      -> `coefficientRestitution peratomtypepair`
  mu     -> `coefficientFriction peratomtypepair` (sphere-sphere and sphere-wall)
  mu_r   -> `coefficientRollingFriction peratomtypepair` with `rolling_friction epsd2`
  hooke  -> `characteristicVelocity scalar`; LIGGGHTS derives kn from E*, R*, m* and it, so for
            hooke the Young's moduli written are the ones giving exactly hooke_kn / hooke_kn_wall.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import pandas as pd

from granbench.engines.base import Engine, version_from_command
from granbench.errors import InputError
from granbench.parse.liggghts_dump import frames_table, read_frames
from granbench.parse.liggghts_log import read_thermo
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


def derived(ctx: dict[str, Any]) -> dict[str, Any]:
    """Deck values that need math Jinja does not have: moduli, gravity vector, domain, skin."""
    r, nu, nuw = ctx["radius"], ctx["poisson"], ctx["wall_poisson"]
    out: dict[str, Any] = {"lig_young_1": float(ctx["young"]),
                           "lig_young_2": float(ctx["wall_young"])}
    if ctx["model"] == "hooke":
        m = 4.0 / 3.0 * math.pi * r**3 * ctx["density"]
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
    out["lig_gravity"] = float(g)
    lo, hi = ctx["box_lo"], ctx["box_hi"]
    # the simulation domain is wider than the check box, so the deck's bounds test fires
    # before LIGGGHTS silently drops an atom at a fixed boundary
    pad = [0.25 * (h - low) for low, h in zip(lo, hi, strict=True)]
    out["lig_dom_lo"] = [float(low - p) for low, p in zip(lo, pad, strict=True)]
    out["lig_dom_hi"] = [float(h + p) for h, p in zip(hi, pad, strict=True)]
    out["lig_skin"] = 0.2 * r
    return out


class Liggghts(Engine):
    name = "liggghts"
    # LIGGGHTS prints 'ERROR: ...' (rank 0) or 'ERROR on proc N: ...' for input errors
    deck_error_patterns = ("ERROR:", "ERROR on proc")

    def version_of(self, path: str) -> str:
        # prints the version first, then exits 1; -log none: no log.liggghts in the cwd
        line = version_from_command([path, "-log", "none", "-h"])
        m = _VERSION.search(line)
        return m.group(1).strip() if m else line

    def render(self, case: str, context: dict[str, Any], rundir: Path) -> Path:
        ctx = dict(context)
        ctx.update(derived(ctx))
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
        rundir = Path(rundir)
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


def _timestep(deck: Path) -> float:
    """The deck's `timestep` value (the dump has steps, the contract wants seconds)."""
    for line in deck.read_text().splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0] == "timestep":
            return float(parts[1])
    raise ValueError(f"no timestep command in {deck}")


ENGINE = Liggghts()

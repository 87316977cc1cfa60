"""Study files (TOML): what to run, validated before anything runs.

    [study]
    name = "quick"
    scene = "slider"            # the scene swept
    engine = "auto"             # liggghts when installed, else reference; or a name
    # engines = ["liggghts", "yade", "reference"]   # or: the same grid on several engines
    repeats = 4                 # packings (seeds 0 .. repeats-1)
    nprocs = 1                  # processes per run: LIGGGHTS MPI ranks, YADE threads
    theta_a = "tilt"            # avalanche angle per packing from the tilt scene, or a number
    # sampling = "adaptive"     # instead of the full grid (slider; docs/sampling.md):
    # levels = [0.4]            #   iso-levels to decide each point against
    # confidence = 0.95         #   of the Wilson intervals
    # first_repeats = 4         #   packings per point in the first pass (repeats: the cap)
    # max_runs = 300            #   budget of scene runs per engine
    # refine = true             #   new P* points by bisection in log P* across a level
    # step = "fewest"           #   per round: the fewest packings that could decide a point
    # resolution = 0.2          #   an undecided point stops at this interval half-width
    # bracket_repeats = 5       #   packings at least of either end of a final bracket
    # edge_resolution = 0.05    #   then more next to fitted crossings wider than this
    # window_alpha = 0.05       #   ends and top of a row until phi_end < phi_max is shown
    # bed_fail_runs = 3         # close a point whose runs are mostly bed_failed (grid too)
    [fixed]                     # scene parameters shared by every run
    length_d = 12.0
    [grid]                      # lists of values; every combination is a grid point
    delta_theta_deg = [2.0, 4.0]
    p_star = [0.3, 1.0]
    [tilt]                      # settings of the tilt runs that measure theta_a (optional)
    rate_deg_s = 20.0

Every error names the file and the key, in one line.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from granbench import catalog
from granbench.engines import ENGINES, get_engine
from granbench.errors import InputError
from granbench.params import fields_of, with_overrides
from granbench.scenes import registry
from granbench.scenes.bed import BedParams
from granbench.study import checks
from granbench.study.sampling import Design

STUDY_KEYS = {"name", "scene", "engine", "engines", "repeats", "theta_a", "out", "nprocs",
              "sampling", "levels", "confidence", "first_repeats", "max_runs", "refine",
              "step", "resolution", "bracket_repeats", "edge_resolution", "bed_fail_runs",
              "window_alpha"}
ADAPTIVE_KEYS = ("levels", "confidence", "first_repeats", "max_runs", "refine", "step",
                 "resolution", "bracket_repeats", "edge_resolution", "window_alpha")
SWEEPABLE_SCENES = registry.swept()


def tilt_kind(scene: str) -> str:
    """The record kind of the runs that measure theta_a for `scene` (tilt, point-tilt)."""
    measured = registry.theta_a_scene(scene) if scene in registry.SCENES else None
    return measured.name if measured else "tilt"


def tilt_types(scene: str) -> tuple[type, type]:
    """(parameters of the scene measuring theta_a for `scene`, the prepared-state fields the
    two share)."""
    measured = registry.theta_a_scene(scene) or registry.scene("tilt")
    return measured.params_type, registry.scene(scene).base or BedParams


@dataclass(frozen=True)
class Study:
    path: str
    name: str
    scene: str
    engines: tuple[str, ...]  # every engine of the study (study.json records them all)
    repeats: int
    theta_a: str | float | None  # None: the scene has none (drag)
    out: str
    fixed: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    tilt: dict[str, Any] = field(default_factory=dict)
    selected: tuple[str, ...] = ()  # the engines this invocation runs (`--engine`): default all
    nprocs: int = 1  # processes (LIGGGHTS MPI ranks) or threads (YADE) per run
    design: Design | None = None  # sampling = "adaptive": how packings are given out
    bed_fail_runs: int = 0  # a grid point closed once its runs are mostly bed_failed (0: never)

    @property
    def run_engines(self) -> tuple[str, ...]:
        return self.selected or self.engines

    def as_json(self) -> dict[str, Any]:
        """What study.json records: the file's definition, every engine included."""
        doc = dataclasses.asdict(self)
        doc.pop("selected")
        if not doc["bed_fail_runs"] or self.design is not None:  # adaptive: in its design
            doc.pop("bed_fail_runs")  # (grid studies without it keep study.json as before)
        if doc.pop("design") is not None:  # grid studies keep their study.json as before
            doc["sampling"] = {"mode": "adaptive", **doc_design(self.design)}
        doc["engines"] = list(self.engines)
        if len(self.engines) == 1:
            doc["engine"] = self.engines[0]  # readers of single-engine studies keep working
        return doc

    def points(self) -> list[dict[str, Any]]:
        return grid_points(self.grid)


def grid_points(grid: dict[str, list[Any]]) -> list[dict[str, Any]]:
    """Every point of a grid (keys sorted, the last varying fastest)."""
    keys = sorted(grid)
    return [dict(zip(keys, values, strict=True))
            for values in itertools.product(*(grid[k] for k in keys))]


def doc_design(design: Design | None) -> dict[str, Any]:
    return {} if design is None else {**dataclasses.asdict(design),
                                      "levels": list(design.levels)}


def design_of_doc(doc: dict[str, Any]) -> Design | None:
    """The Design a study.json records under `sampling` (None: a grid study); a field added
    since the study ran takes its default, which is the rule off."""
    s = doc.get("sampling")
    if not s:
        return None
    return Design(**{f.name: tuple(s[f.name]) if f.name == "levels" else s[f.name]
                     for f in dataclasses.fields(Design) if f.name in s})


def default_engine() -> str:
    return "liggghts" if get_engine("liggghts").locate() else "reference"


def _err(path: Path, key: str, message: str) -> InputError:
    return InputError(f"{path.name}: {key}", message)


def _theta_a(path: Path, scene: str, head: dict[str, Any]) -> str | float | None:
    allowed = ("tilt", "number") if registry.scene(scene).theta_a else ()
    if not allowed:
        if "theta_a" in head:
            raise _err(path, "study.theta_a", f"scene {scene} runs on a horizontal bed: "
                       "no avalanche angle to give; remove the key")
        return None
    theta_a = head.get("theta_a", "tilt" if "tilt" in allowed else None)
    if theta_a == "tilt" and "tilt" in allowed:
        return theta_a
    what = '"tilt" or a number' if "tilt" in allowed else "a number"
    if (theta_a is None or isinstance(theta_a, bool) or not isinstance(theta_a, int | float)
            or not 1.0 <= theta_a <= 89.0):
        raise _err(path, "study.theta_a", f"expected {what} in [1, 89] deg for scene "
                   f"{scene}, got {theta_a!r}")
    return float(theta_a)


def _engines(path: Path, head: dict[str, Any], only: str | None
             ) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(every engine of the study, the engines to run now). A single `engine` is replaced by
    `--engine`; a list `engines` is restricted by it to one of its members."""
    if "engine" in head and "engines" in head:
        raise _err(path, "study.engines", "give either engine = \"...\" or engines = [...], "
                   "not both")
    if "engines" not in head:
        eng = only or head.get("engine", "auto")
        if eng == "auto":
            eng = default_engine()
        if eng not in ENGINES:
            key = "--engine" if only else "study.engine"
            raise _err(path, key, f"{eng!r} is not allowed; one of auto, " + ", ".join(ENGINES))
        return (eng,), ()
    names = head["engines"]
    if not isinstance(names, list) or not names:
        raise _err(path, "study.engines", "expected a non-empty list of engine names, one of "
                   + ", ".join(ENGINES))
    for i, name in enumerate(names):
        if name not in ENGINES:
            raise _err(path, "study.engines", f"{name!r} is not allowed; one of "
                       + ", ".join(ENGINES))
        if name in names[:i]:
            raise _err(path, "study.engines", f"{name!r} is listed twice")
    if only is not None and only not in names:
        raise _err(path, "--engine", f"{only!r} is not one of the study's engines: "
                   + ", ".join(names))
    return tuple(names), ((only,) if only else ())


def _nprocs(path: Path, head: dict[str, Any], override: int | None,
            engines: tuple[str, ...]) -> int:
    value = head.get("nprocs", 1) if override is None else override
    for name in engines:
        try:
            get_engine(name).check_nprocs(value)
        except InputError as exc:
            if override is not None:
                raise InputError("--nprocs", exc.message) from None
            raise _err(path, "study.nprocs", exc.message) from None
    return value


def _number(path: Path, key: str, value: Any, lo: float, hi: float, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not lo < value < hi:
        raise _err(path, f"study.{key}", f"expected {what} in ({lo:g}, {hi:g}), got {value!r}")
    return float(value)


def _int(path: Path, key: str, value: Any, lo: int, hi: int, why: str = "") -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise _err(path, f"study.{key}", f"expected an integer in [{lo}, {hi}]{why}, "
                   f"got {value!r}")
    return value


def _optional(path: Path, head: dict[str, Any], key: str, hi: float, what: str) -> float:
    """study.<key>: 0 (the rule off, the default) or a number in [0, hi]."""
    value = head.get(key, 0.0)
    if isinstance(value, bool) or value != 0:
        value = _number(path, key, value, 0.0, hi, what)
    return value


def _design(path: Path, head: dict[str, Any], scene: str, grid: dict[str, list[Any]],
            repeats: int, n_points: int, bed: int) -> Design | None:
    """The adaptive design of `sampling = "adaptive"`, checked against the grid: the first
    pass (every point, `first_repeats` packings) must fit in the budget `max_runs`."""
    mode = head.get("sampling", "grid")
    if mode not in ("grid", "adaptive"):
        raise _err(path, "study.sampling", f"{mode!r} is not allowed; one of grid, adaptive")
    if mode == "grid":
        for key in ADAPTIVE_KEYS:
            if key in head:
                raise _err(path, f"study.{key}", 'only with sampling = "adaptive"; remove '
                           "the key or set sampling")
        return None
    if scene != "slider":
        raise _err(path, "study.sampling", f'"adaptive" needs the slider scene\'s '
                   f"slid / stopped outcome; scene {scene} has none: use grid")
    levels = head.get("levels", [0.4])
    if not isinstance(levels, list) or not levels:
        raise _err(path, "study.levels", f"expected a non-empty list of probabilities in "
                   f"(0, 1), got {levels!r}")
    levels = [_number(path, "levels", v, 0.0, 1.0, "probabilities") for v in levels]
    confidence = _number(path, "confidence", head.get("confidence", 0.95), 0.5, 1.0,
                         "a confidence level")
    first = _int(path, "first_repeats", head.get("first_repeats", min(4, repeats)), 1,
                 repeats, " (at most study.repeats, the packings a point can get)")
    refine = head.get("refine", False)
    if not isinstance(refine, bool):
        raise _err(path, "study.refine", f"expected true or false, got {refine!r}")
    if refine and len(grid.get("p_star", [])) < 2:
        raise _err(path, "study.refine", "bisects in P*: needs grid.p_star with at least "
                   "2 values")
    first_pass = n_points * first
    full = n_points * repeats
    budget = head.get("max_runs", full)
    if isinstance(budget, int) and not isinstance(budget, bool) and budget < first_pass:
        raise _err(path, "study.max_runs", f"{budget} is too small for the first pass "
                   f"({n_points} points x {first} packings = {first_pass} runs); allowed: "
                   f">= {first_pass}")
    budget = _int(path, "max_runs", budget, first_pass, 10 ** 9)
    step = head.get("step", "first_repeats")
    if step not in ("first_repeats", "fewest"):
        raise _err(path, "study.step", f"{step!r} is not allowed; one of first_repeats, fewest")
    resolution = _optional(path, head, "resolution", 0.5, "a half-width of phi's interval")
    bracket = _int(path, "bracket_repeats", head.get("bracket_repeats", 0), 0, repeats,
                   " (at most study.repeats)")
    edge = _optional(path, head, "edge_resolution", 1.0,
                     "a half-width of the fitted crossing's interval in decades of P*")
    window = _optional(path, head, "window_alpha", 0.5, "a one-sided p of the window test")
    return Design(tuple(sorted(set(levels))), confidence, first, repeats, budget, refine,
                  step, float(resolution), bracket, float(edge), bed, float(window))


def _bed_fail_runs(path: Path, head: dict[str, Any], scene: str, repeats: int) -> int:
    if "bed_fail_runs" in head and not registry.can_fail_bed(scene):
        raise _err(path, "study.bed_fail_runs", f"scene {scene} has no bed_failed outcome; "
                   "allowed with " + ", ".join(s for s in SWEEPABLE_SCENES
                                               if registry.can_fail_bed(s)))
    return _int(path, "bed_fail_runs", head.get("bed_fail_runs", 0), 0, repeats,
                " (at most study.repeats)")


def load(path: Path, engine: str | None = None, out: str | None = None,
         nprocs: int | None = None) -> Study:
    """`engine`, `out`, `nprocs`: the command line's overrides of the file's values."""
    doc = checks.read_doc(path)
    checks.check_tables(path, doc)
    extra = set(doc) - {"study", "fixed", "grid", "tilt"}
    if extra:
        raise _err(path, sorted(extra)[0], "unknown table; allowed: study, fixed, grid, tilt")
    head = doc.get("study", {})
    for key in head:
        if key not in STUDY_KEYS:
            raise _err(path, f"study.{key}", "unknown key; allowed: "
                       + ", ".join(sorted(STUDY_KEYS)))
    checks.check_head(path, head)
    scene = head.get("scene", "slider")
    if scene not in SWEEPABLE_SCENES:
        raise _err(path, "study.scene", f"{scene!r} is not allowed; one of "
                   + ", ".join(SWEEPABLE_SCENES))
    engines, selected = _engines(path, head, engine)
    repeats = head.get("repeats", 4)
    if not isinstance(repeats, int) or isinstance(repeats, bool) or not 1 <= repeats <= 10000:
        raise _err(path, "study.repeats", f"expected an integer in [1, 10000], got {repeats!r}")
    theta_a = _theta_a(path, scene, head)
    fixed, grid, tilt = doc.get("fixed", {}), doc.get("grid", {}), doc.get("tilt", {})
    tilt_type, base_type = tilt_types(scene)
    bed_names = set(fields_of(base_type))
    for key in tilt:
        if key not in fields_of(tilt_type) or key in bed_names:
            raise _err(path, f"tilt.{key}", "not a tilt setting; allowed: " + ", ".join(
                sorted(set(fields_of(tilt_type)) - bed_names)))
    known = fields_of(catalog.entry(scene).params_type)
    for table, keys in (("fixed", fixed), ("grid", grid)):
        for key in keys:
            if key not in known or key in ("seed", "theta_a_deg"):
                raise _err(path, f"{table}.{key}", f"not a {scene} parameter to set here; "
                           "see `granbench params " + scene + "`")
    if not grid:
        raise _err(path, "grid", "empty grid: give at least one parameter with a list of values")
    if "bed_engine" in grid:  # one engine pours a study's packings: who pours is no variable
        raise _err(path, "grid.bed_engine", "set it in [fixed]: one engine pours every "
                   "packing of a study (make one study per pouring engine)")
    if theta_a == "tilt":  # one tilt per packing, on the first point's bed
        swept = sorted(set(grid) & bed_names)
        if swept:
            raise _err(path, f"grid.{swept[0]}", "a bed parameter cannot be swept with "
                       "theta_a = \"tilt\" (each packing gets one tilt run, on one bed); set "
                       "it in [fixed] and make one study per value")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise _err(path, f"grid.{key}", "expected a non-empty list of values")
    checks.check_types(path, "fixed", fixed, known)
    checks.check_types(path, "grid", grid, known, listed=True)
    checks.check_types(path, "tilt", tilt, fields_of(tilt_type))
    checks.check_grid(path, fixed, grid, repeats, len(selected or engines))
    n_points = math.prod(len(v) for v in grid.values())
    bed = _bed_fail_runs(path, head, scene, repeats)
    design = _design(path, head, scene, grid, repeats, n_points, bed)
    study = Study(str(path), head.get("name", path.stem), scene, engines, repeats, theta_a,
                  out or head.get("out", f"results/{path.stem}"), fixed, grid, tilt,
                  selected, _nprocs(path, head, nprocs, selected or engines), design, bed)
    try:
        with_overrides(tilt_type(), tilt)
    except InputError as exc:
        raise _err(path, f"tilt.{exc.field}", exc.message) from None
    # every grid point must be a valid parameter set (nothing runs otherwise)
    theta_probe = {} if theta_a in ("tilt", None) else {"theta_a_deg": theta_a}
    for point in study.points():
        try:
            catalog.params_for(scene, {**fixed, **point, **theta_probe})
        except InputError as exc:
            raise _err(path, exc.field, exc.message) from None
    return study

"""Scene `point-load` (2D): the lower stability threshold of a granular slope under a
localized vertical force (the paper's DEM: 4000 disks, r_max/r_min = 1.2, linear damped
springs with friction, 6 loaded surface grains, destabilized when the slope changed 0.05 deg).

Geometry (SI, the x-z plane; y = 0 in every table): a box x in [0, lx] with plane walls at
x = 0 and x = lx and a flat base wall z = 0, no top. Walls, not periodic x: a periodic layer
has no ends, so its fitted slope can neither be defined across the wrap nor change by a flow.
The box stays put and gravity turns: g (sin theta, 0, -cos theta), down-slope is +x.

2D units: a disk is a cylinder of thickness t = thickness_d d (out of plane), mass
rho pi r^2 t (LIGGGHTS: areal density rho t). Forces are per disk of that thickness [N];
the loaded length is L = n_loaded d, so the pressure is P = F_total / (L t) and
P* = P / (rho g d) = F_total / (n_loaded d t rho g d).

Flow (run_point_load): `point_bed` pours a loose cloud (packing.loose_cloud, dim=2) onto
the base and settles it (cached like the 3D bed: scenes.stage); granbench picks the surface
grains (the top grain, highest z + r, of each column bin of width fit_bin_d d) and the
n_loaded consecutive ones nearest mid-width; `point_load` brings gravity to theta (at
approach_rate_deg_s, or at once), relaxes (at least relax_s, then until the KE per disk <
relax_ke_ratio m g d as the bed's settling, at most max_relax_s: a fixed rest left 4000
disks creeping, KE ~ 1e-2 m g d per disk after 0.2 s and the slope moving 0.05 deg in 7 ms
with no load at all), then pushes each loaded grain along the tilted gravity with
F(t) = force_rate t, sampling (time, load, slope_deg, ke) every sample_every steps, and
stops once |slope_deg - slope_deg(t = 0)| > criterion_deg. Rows before t = 0: the slope
when gravity began to turn (time -(approach + rest)) and, after a gradual approach, the
slope on arrival at theta (time -rest). Outcome
`bed_failed`: before any load, the slope moved by criterion_deg during the rest at theta,
or by flow_deg since gravity began to turn (it flowed on the way: a layer tilted past its
angle in a walled box flows to the wall and may be at rest again by t = 0).
Slope: the least-squares line z = a + b x through the centres of the surface grains except
the loaded ones (they are pushed in by definition), slope_deg = atan(b) in degrees, box frame
(the offset theta drops out of the change).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from granbench import contract
from granbench.engines.base import Engine
from granbench.errors import InputError
from granbench.params import param
from granbench.pipeline import run_case
from granbench.scenes import packing
from granbench.scenes.crossing import first_crossing
from granbench.scenes.grains import GRAVITY, GrainParams
from granbench.scenes.stage import (
    Scene,
    SceneResult,
    Stage,
    bed_engine_param,
    poured_by,
    pouring_engine,
    prepare,
)

SERIES = ("time", "load", "slope_deg", "ke")


@dataclass(frozen=True)
class LayerParams(GrainParams):
    """The 2D layer (poured, settled, then rested under tilted gravity) and its surface-slope
    criterion: what the point-load test and the layer's own tilt (scenes.point_tilt) share."""

    model: str = param("hooke", "normal contact law (the paper: linear springs)",
                       choices=("hertz", "hooke"))
    rolling_friction: float = param(0.0, "rolling friction mu_r (the paper: none)", lo=0.0,
                                    hi=10.0)
    n_disks: int = param(4000, "number of disks poured", lo=20, hi=100000)
    width_d: float = param(100.0, "box width lx/d", lo=10.0, hi=5000.0)
    thickness_d: float = param(1.0, "disk thickness t/d (out of plane, sets mass and P*)",
                               lo=1e-3, hi=100.0)
    settle_ke_ratio: float = param(1e-6, "settled when KE per disk < this x m g d",
                                   lo=1e-12, hi=1.0)
    max_settle_s: float = param(2.0, "longest settling time", unit="s", lo=1e-3, hi=100.0)
    relax_s: float = param(0.2, "shortest rest at theta before loading (gravity turns at "
                           "once)", unit="s", lo=0.0, hi=10.0)
    relax_ke_ratio: float = param(1e-6, "the rest at theta ends (after relax_s) once KE per "
                                  "disk < this x m g d", lo=1e-12, hi=1.0)
    max_relax_s: float = param(2.0, "longest rest at theta (then load anyway)", unit="s",
                               lo=0.0, hi=100.0)
    # turned at once, 400 disks moved 0.1 deg at 10 deg (LIGGGHTS): brought to theta as the
    # paper's slopes are, the slope change before the load measures the layer, not the jolt
    approach_rate_deg_s: float = param(10.0, "gravity turns from 0 to theta at this rate "
                                       "before the rest (0: at once)", unit="deg/s", lo=0.0,
                                       hi=1000.0)
    fit_bin_d: float = param(1.0, "column bin width for the surface grains (in d)", lo=0.2,
                             hi=10.0)
    criterion_deg: float = param(0.05, "destabilized when the slope changed this much",
                                 unit="deg", lo=1e-5, hi=10.0)
    sample_every_s: float = param(1e-3, "series sampling and early-stop check", unit="s",
                                  lo=1e-6, hi=1.0)
    # a 4000-disk layer tilted at 10 deg/s (LIGGGHTS) creeps: its slope moves 0.002-0.005 deg
    # per deg of tilt, by 0.05 deg at ~9 deg, 0.5 deg at 18, 1 deg at 19.7, where its kinetic
    # energy rises tenfold per deg: it flows
    flow_deg: float = param(1.0, "the layer flows (avalanches) once its slope moved this much: "
                            "point-tilt's theta_a; a load run whose layer moved this much "
                            "before the load is bed_failed", unit="deg", lo=1e-5, hi=20.0)
    # paired layers, as the 3D beds' bed_engine (scenes.bed): one engine pours packing k
    bed_engine: str = bed_engine_param("layer")

    @property
    def lx(self) -> float:
        return self.width_d * self.diameter_m

    @property
    def thickness_m(self) -> float:
        return self.thickness_d * self.diameter_m

    def check(self) -> None:
        if self.max_relax_s < self.relax_s:
            raise InputError("max_relax_s", f"{self.max_relax_s!r} is below relax_s = "
                             f"{self.relax_s!r}; allowed: >= relax_s")
        if self.flow_deg < self.criterion_deg:
            raise InputError("flow_deg", f"{self.flow_deg!r} is below criterion_deg "
                             f"({self.criterion_deg:g}); allowed: [{self.criterion_deg:g}, 20] deg")
        if self.n_disks < 2 * self.width_d:  # fewer than two layers: no free surface
            raise InputError("n_disks", f"{self.n_disks} disks cannot cover a "
                             f"{self.width_d:g} d box twice; allowed: >= {2 * self.width_d:g}")


@dataclass(frozen=True)
class PointLoadParams(LayerParams):
    """The paper's 2D point-load test; user-facing numbers Delta-theta [deg] and P*."""

    theta_a_deg: float = param(26.0, "avalanche angle theta_a of the packing (a study with "
                               "theta_a = \"tilt\" measures it per layer)", unit="deg",
                               lo=1.0, hi=89.0)
    delta_theta_deg: float = param(5.0, "Delta-theta = theta_a - theta (0 < theta < "
                                   "theta_a)", unit="deg", lo=-89.0, hi=89.0)
    # 10 /s: the slowest rate swept. Faster ramps overshoot the threshold: on YADE (4 layers)
    # P* is +5.8 +- 1.9 % at 20, +15 % at 40, +30 % at 80 against 10 (granbench bench accuracy
    # --scene point-load --knob p_star_rate); LIGGGHTS and the reference agree in sign
    p_star_rate: float = param(10.0, "load ramp dP*/dt (force per grain F = rate t)",
                               unit="1/s", lo=-1e6, hi=1e6)
    p_star_max: float = param(50.0, "give up at this P*", lo=1e-3, hi=1e4)
    n_loaded: int = param(6, "adjacent surface grains loaded at mid-width", lo=1, hi=1000)

    @property
    def theta_deg(self) -> float:
        return self.theta_a_deg - self.delta_theta_deg

    def p_star_of(self, total_force: float | np.ndarray) -> float | np.ndarray:
        """P* = F_total / (n_loaded d t rho g d) (2D units: see the module doc)."""
        d = self.diameter_m
        return total_force / (self.n_loaded * d * self.thickness_m * self.density_kg_m3
                              * GRAVITY * d)

    @property
    def force_rate(self) -> float:
        """dF/dt per loaded grain [N/s] giving dP*/dt = p_star_rate."""
        return float(self.p_star_rate / self.p_star_of(1.0)) / self.n_loaded

    def check(self) -> None:
        if not 0.0 < self.theta_deg < self.theta_a_deg:
            raise InputError("delta_theta_deg", f"theta = theta_a - Delta-theta = "
                             f"{self.theta_deg:g} deg must lie in (0, theta_a); allowed: "
                             f"(0, {self.theta_a_deg:g}) deg")
        if self.p_star_rate <= 0.0:
            raise InputError("p_star_rate", f"{self.p_star_rate!r} must be > 0; allowed: "
                             "(0, 1e6] 1/s")
        super().check()


BED_FIELDS = ("diameter_m", "polydispersity", "density_kg_m3", "young_pa", "poisson",
              "restitution", "friction", "rolling_friction", "model", "timestep_fraction",
              "skin_d", "seed", "n_disks", "width_d", "thickness_d", "settle_ke_ratio",
              "max_settle_s")


def disk_mass(r: float | np.ndarray, p: LayerParams) -> float | np.ndarray:
    return p.density_kg_m3 * math.pi * np.asarray(r) ** 2 * p.thickness_m


def initial_disks(p: LayerParams) -> pd.DataFrame:
    return packing.loose_cloud(p.n_disks, p.lx, 0.0, p.r_min, p.r_max, p.seed, dim=2)


def _common(p: LayerParams, grains: pd.DataFrame, lz: float) -> dict[str, Any]:
    d = p.diameter_m
    return {**p.material_context(), "dimension": 2, "thickness": p.thickness_m,
            "natoms": len(grains), "lateral": "walls", "lx": p.lx, "ly": 0.0, "lz": lz,
            "box_lo": [-d, -d, -d], "box_hi": [p.lx + d, d, lz + 50 * d],
            "grains_file": "grains.txt"}


def bed_context(p: LayerParams, grains: pd.DataFrame) -> dict[str, Any]:
    """`point_bed`: like the 3D `bed` case (early stop once KE < ke_settled after min_steps),
    in the 2D box."""
    d = p.diameter_m
    lz = float((grains.z + grains.radius).max()) + 2 * d
    fall = math.sqrt(2 * lz / GRAVITY)
    m = float(disk_mass(d / 2, p))
    return {**_common(p, grains, lz), "case": "point_bed", "theta_deg": 0.0,
            **contract.words("layer_2d", ("grains", "series"), ("time", "ke")),
            "steps": math.ceil(p.max_settle_s / p.dt), "min_steps": math.ceil(fall / p.dt),
            "check_every": max(1, round(0.01 / p.dt)),
            "ke_settled": p.settle_ke_ratio * m * GRAVITY * d * len(grains),
            "ke_max": len(grains) * m * (2 * GRAVITY * fall) ** 2}


def surface_grains(bed: pd.DataFrame, lx: float, bin_w: float) -> pd.DataFrame:
    """The top grain (highest z + r) of each column bin [k bin_w, (k+1) bin_w), by x."""
    k = np.clip((bed.x // bin_w).astype(int), 0, max(0, int(lx // bin_w) - 1))
    top = (bed.z + bed.radius).groupby(k).idxmax()
    return bed.loc[top.to_numpy()].sort_values("x").reset_index(drop=True)


def choose_load(surface: pd.DataFrame, lx: float, n_loaded: int) -> list[int]:
    """Ids of the n_loaded consecutive surface grains whose mean x is nearest lx / 2."""
    if n_loaded > len(surface) - 2:
        raise InputError("n_loaded", f"{n_loaded} loaded grains leave fewer than 2 surface "
                         f"grains for the slope fit; allowed: [1, {len(surface) - 2}]")
    x = surface.x.to_numpy()
    means = np.convolve(x, np.ones(n_loaded) / n_loaded, mode="valid")
    k = int(np.argmin(np.abs(means - lx / 2)))
    return [int(i) for i in surface.id.iloc[k:k + n_loaded]]


def load_context(p: PointLoadParams, bed: pd.DataFrame, load_ids: list[int],
                 fit_ids: list[int]) -> dict[str, Any]:
    duration = p.p_star_max / p.p_star_rate
    return stage_context(p, bed, load_ids, fit_ids, p.theta_deg, duration, p.force_rate)


def stage_context(p: LayerParams, bed: pd.DataFrame, load_ids: list[int], fit_ids: list[int],
                  theta_deg: float, duration_s: float, force_rate: float,
                  tilt_rate_deg_s: float = 0.0) -> dict[str, Any]:
    """The `point_load` case: gravity turned from 0 to theta_deg at approach_rate_deg_s (at
    once if 0), the rest, then for duration_s a force force_rate t on each loaded disk (and
    gravity turning on at tilt_rate_deg_s)."""
    d = p.diameter_m
    lz = float((bed.z + bed.radius).max()) + 4 * d
    sample = max(1, round(p.sample_every_s / p.dt))
    m_all = float(disk_mass(bed.radius.to_numpy(), p).sum())
    f_max = force_rate * duration_s * len(load_ids)
    approach_s = theta_deg / p.approach_rate_deg_s if p.approach_rate_deg_s > 0 else 0.0
    # the whole layer free-falling for the run, plus the load's work, bounds the KE
    v = GRAVITY * (duration_s + p.max_relax_s + approach_s) + f_max / m_all * duration_s
    m = float(disk_mass(d / 2, p))
    return {**_common(p, bed, lz), "case": "point_load", "theta_deg": theta_deg,
            **contract.words("layer_2d", ("series",), SERIES),
            "relax_steps": math.ceil(p.max_relax_s / p.dt),
            "relax_min_steps": math.ceil(p.relax_s / p.dt), "relax_check_every": sample,
            "ke_relaxed": p.relax_ke_ratio * m * GRAVITY * d * len(bed),
            "steps": math.ceil(duration_s / p.dt),
            "sample_every": sample, "check_every": sample, "force_rate": force_rate,
            "tilt_rate_deg_s": tilt_rate_deg_s, "theta_start_deg": 0.0,
            "approach_steps": math.ceil(approach_s / p.dt),
            "load_ids": load_ids, "fit_ids": fit_ids, "criterion_deg": p.criterion_deg,
            "fit_x0": p.lx / 2, "fit_z0": float(bed.z.mean()),
            "ke_max": m_all * v**2 + 1e-300}


def fit_slope_deg(x: np.ndarray, z: np.ndarray) -> float:
    """atan of the least-squares slope dz/dx [deg]."""
    x, z = np.asarray(x, float), np.asarray(z, float)
    xc = x - x.mean()
    den = float(np.dot(xc, xc))
    if x.size < 2 or den <= 0.0:
        raise ValueError("a slope fit needs two grains at different x")
    return math.degrees(math.atan(float(np.dot(xc, z - z.mean())) / den))


def slope_change(series: pd.DataFrame) -> tuple[pd.DataFrame, np.ndarray]:
    """The samples from t = 0 on (sorted) and |slope_deg - slope_deg at t = 0| at each."""
    s = series[series.time >= 0].sort_values("time")
    if s.empty:
        return s, np.zeros(0)
    return s, np.abs(s.slope_deg.to_numpy() - float(s.slope_deg.iloc[0]))


def threshold(series: pd.DataFrame, criterion_deg: float) -> float:
    """Total load [N] when |slope_deg - slope_deg at load start| first exceeds criterion_deg,
    linearly interpolated between samples; NaN when it never does. The start is the first
    sample at time >= 0."""
    s, dev = slope_change(series)
    return first_crossing(dev, s.load.to_numpy(), criterion_deg) if len(s) else math.nan


def contract_series(series: pd.DataFrame) -> pd.DataFrame:
    """The point-load series with the contract's columns (time load slope_deg ke)."""
    if set(SERIES) <= set(series.columns):
        return series
    raise ValueError(f"point-load series columns {list(series.columns)}, expected "
                     f"{list(SERIES)}")


def _make_layer(engine: Engine, p: LayerParams, outdir: Path, timeout_s: float, nprocs: int
                ) -> SceneResult:
    """Pour and settle the 2D layer: the engine run of a layer not prepared yet."""
    grains = initial_disks(p)
    run, tables = run_case(engine, "point_bed", bed_context(p, grains), outdir / "bed",
                           timeout_s, nprocs, params=dataclasses.asdict(p),
                           inputs={"grains": grains})
    if not run.ok:
        return SceneResult("point_bed", run)
    bed = tables["grains"].assign(y=0.0, frozen=False)[["id", "x", "y", "z", "radius",
                                                        "frozen"]]
    return SceneResult("point_bed", run, {}, {"bed": bed, **tables})


# <cache>/beds/point-<key>.csv
STAGE = Stage("point_bed", "layer", BED_FIELDS, _make_layer, lambda p, bed: {},
              prefix="point-", salt=(("scene", "point_bed"),))


def prepare_layer(engine: Engine, p: LayerParams, outdir: Path, timeout_s: float,
                  nprocs: int = 1) -> SceneResult:
    """Pour and settle the 2D layer (or reuse it from the cache), poured by p.bed_engine
    (own: `engine`)."""
    return prepare(STAGE, pouring_engine(engine, p.bed_engine), p, outdir, timeout_s, nprocs)


def layer_grains(p: LayerParams, bed: pd.DataFrame, n_loaded: int
                 ) -> tuple[pd.DataFrame, list[int], list[int]]:
    """The layer's surface disks, the n_loaded ones at mid-width (loaded, or left out of the
    unloaded tilt's fit as well) and the ids the slope is fitted on (the rest)."""
    surface = surface_grains(bed, p.lx, p.fit_bin_d * p.diameter_m)
    load_ids = choose_load(surface, p.lx, n_loaded)
    return surface, load_ids, [int(i) for i in surface.id if int(i) not in set(load_ids)]


def moved_before_start(series: pd.DataFrame) -> float:
    """How far the slope moved [deg] from the series' first row (gravity at 0, before the
    approach and the rest) to t = 0 (the load or the tilt starts); 0 without a rest row."""
    rest = series[series.time < 0].sort_values("time")
    start = series[series.time >= 0].sort_values("time").iloc[0]
    return float(start.slope_deg - rest.slope_deg.iloc[0]) if len(rest) else 0.0


def moved_during_rest(series: pd.DataFrame) -> float:
    """How far the slope moved [deg] while the layer rested at theta: from the arrival row
    (the second row before t = 0, written when gravity was brought to theta gradually) to
    t = 0; with gravity turned at once (one row before t = 0), from that row. The layer's
    elastic response to the tilt itself (0.002-0.005 deg per deg of tilt on the default
    4000-disk layer, LIGGGHTS) is in the approach, not in the rest."""
    rest = series[series.time < 0].sort_values("time")
    start = series[series.time >= 0].sort_values("time").iloc[0]
    return float(start.slope_deg - rest.slope_deg.iloc[-1]) if len(rest) else 0.0


def run_point_load(engine: Engine, p: PointLoadParams, outdir: Path,
                   timeout_s: float = 3600.0, prepared: SceneResult | None = None,
                   nprocs: int = 1) -> SceneResult:
    """Prepared layer -> surface and load grains -> tilted, loaded run -> threshold, P*.
    `prepared`: a layer from prepare_layer to load instead of the one p's own layer fields
    give (the same packing under another time step or loading rate)."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    if prepared is None:
        prepared = prepare_layer(engine, p, outdir, timeout_s, nprocs)
    if not prepared.run.ok:
        return prepared
    bed = prepared.tables["bed"]
    surface, load_ids, fit_ids = layer_grains(p, bed, p.n_loaded)
    ctx = load_context(p, bed, load_ids, fit_ids)
    run, tables = run_case(engine, "point_load", ctx, outdir / "load", timeout_s, nprocs,
                           params=dataclasses.asdict(p), inputs={"grains": bed})
    if not run.ok:
        return SceneResult("point-load", run)
    series = contract_series(tables["series"])
    f_c = threshold(series, p.criterion_deg)
    rest = series[series.time < 0]
    start = series[series.time >= 0].sort_values("time").iloc[0]
    m_g_d = float(disk_mass(p.diameter_m / 2, p)) * GRAVITY * p.diameter_m
    ke_start = float(start.ke) / len(bed) / m_g_d
    moved = moved_before_start(series)
    resting = moved_during_rest(series)
    failed = abs(resting) > p.criterion_deg or abs(moved) > p.flow_deg
    approach_s = ctx["approach_steps"] * p.dt
    summary = {"threshold_force_N": f_c, "p_star": float(p.p_star_of(f_c)),
               "theta_deg": p.theta_deg, "delta_theta_deg": p.delta_theta_deg,
               "n_disks": len(bed), "n_surface": len(surface), "load_ids": load_ids,
               "destabilized": bool(np.isfinite(f_c)), "bed_reused": prepared.summary["reused"],
               **poured_by(prepared),
               # the approach and the rest at theta: their lengths, the KE per disk / m g d at
               # load start (relaxed if below relax_ke_ratio) and how far the slope moved
               # during both
               "approach_s": approach_s,
               "relax_s": float(-rest.time.min()) - approach_s if len(rest) else 0.0,
               "ke_start_ratio": ke_start, "relaxed": ke_start < p.relax_ke_ratio,
               "relax_slope_change_deg": moved, "rest_slope_change_deg": resting,
               # a slope that moved by the criterion while it rested at theta, or flowed on
               # the way there, before any load, had failed by itself: its threshold says
               # nothing about the load
               "outcome": "bed_failed" if failed else ("destabilized" if np.isfinite(f_c)
                                                       else "stable"),
               "p_star_threshold": math.nan if failed else float(p.p_star_of(f_c))}
    series = series.assign(p_star=p.p_star_of(series.load.to_numpy()))
    return SceneResult("point-load", run, summary, {"series": series, "bed": bed})


def build_layer(p: LayerParams) -> tuple[dict[str, Any], dict[str, pd.DataFrame]]:
    """What `render` writes for the 2D scenes: the pouring deck (a run settles, then loads
    or tilts)."""
    grains = initial_disks(p)
    return bed_context(p, grains), {"grains": grains}


SCENE = Scene("point-load", PointLoadParams,
              "2D: an increasing vertical force on 6 surface disks of a tilted layer",
              run_point_load, build_layer, deck="point_bed", series=SERIES,
              outcomes=("destabilized", "stable", "bed_failed"), sweep=True,
              theta_a="point-tilt", base=LayerParams, quantity=("p_star", "threshold P*"))

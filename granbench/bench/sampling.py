"""Adaptive against full-factorial sampling on synthetic sliding-probability surfaces.

No engine runs: a surface phi(Delta-theta, log10 P*) with a known iso-line is drawn as
Bernoulli outcomes, one per (point, packing). The outcome of a packing at a point is fixed per
repetition (common random numbers: packing s at a grid point gives the full grid and the
adaptive design the same outcome, as a real packing would), so both designs are compared on
the same random world. Measured over many repetitions: the error of the phi = level iso-line
position in log10 P* at each Delta-theta (linear interpolation between the points a design
sampled, each with its own packings), the number of runs, and how often the adaptive design
misses sliding that the full grid finds.

Two surface families, with random shape per repetition:
- "window": the paper's bounded sliding window, phi = A s((x - x_lo)/w) s((x_hi - x)/w) with s
  the logistic function, centred near P*_s ~ 0.6 and narrowing with Delta-theta until the
  iso-line closes (sliding "restricted to a small area at the left" of the plane);
- "island": a small isolated bump of sliding (peak 0.45 .. 0.8, a few grid points wide) at a
  random place: the case where stopping early could lose it.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy import optimize, stats

from granbench.study import edgefit, isoline, sampling

# the paper's figure 3(a) grid: 7 x 8 points x 16 packings = 896 runs
DT = (2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)
P_STAR = (0.1, 0.2, 0.4, 0.6, 1.0, 2.0, 4.0, 10.0)
REPEATS = 16


@dataclass(frozen=True)
class Surface:
    family: str
    x_s: float  # log10 P* of the window's centre (island: of the bump)
    half0: float  # window: half width at Delta-theta = 2 [decades]; island: width
    close: float  # window: Delta-theta where the half width reaches 0; island: its Delta-theta
    edge: float  # window: logistic edge width [decades]; island: Delta-theta width
    top: float  # the largest probability

    def phi(self, dt: float, x: float) -> float:
        if self.family == "island":
            return self.top * math.exp(-((dt - self.close) / self.edge) ** 2
                                       - ((x - self.x_s) / self.half0) ** 2)
        half = self.half0 * (self.close - dt) / (self.close - DT[0])
        s = 1.0 / (1.0 + math.exp(-(x - self.x_s + half) / self.edge))
        return self.top * s / (1.0 + math.exp(-(self.x_s + half - x) / self.edge))

    def crossings(self, dt: float, level: float) -> tuple[float, float]:
        """The true iso-line: (rising, falling) log10 P* at `dt`, NaN when phi < level."""
        grid = np.linspace(-2.0, 2.0, 801)
        f = np.array([self.phi(dt, x) for x in grid]) - level
        j = int(np.argmax(f))
        if f[j] <= 0 or f[0] >= 0 or f[-1] >= 0:
            return math.nan, math.nan
        g = lambda x: self.phi(dt, x) - level  # noqa: E731
        return (optimize.brentq(g, grid[0], grid[j]), optimize.brentq(g, grid[j], grid[-1]))


def random_surface(family: str, rng: np.random.Generator) -> Surface:
    if family == "island":
        return Surface("island", float(rng.uniform(-0.8, 0.6)), float(rng.uniform(0.15, 0.3)),
                       float(rng.uniform(2.5, 7.5)), float(rng.uniform(0.7, 1.2)),
                       float(rng.uniform(0.45, 0.8)))
    return Surface("window", float(rng.uniform(-0.35, -0.1)), float(rng.uniform(0.4, 0.65)),
                   float(rng.uniform(5.0, 8.0)), float(rng.uniform(0.05, 0.15)),
                   float(rng.uniform(0.85, 0.98)))


class World:
    """Fixed Bernoulli outcomes of one repetition: packing `seed` at a point slides when its
    uniform draw is below phi there. Draws are keyed by (repetition, point, seed), so that any
    design asking for the same run gets the same outcome."""

    def __init__(self, surface: Surface, rep: int, family_id: int):
        self.surface, self.rep, self.family_id = surface, rep, family_id
        self._u: dict[tuple[float, float], np.ndarray] = {}
        self.asked: set[tuple[sampling.PointKey, int]] = set()

    def _draws(self, dt: float, p: float) -> np.ndarray:
        key = (dt, p)
        if key not in self._u:
            ss = [self.family_id, self.rep, int(round(dt * 1000)), int(round(p * 1e6))]
            self._u[key] = np.random.default_rng(ss).random(64)
        return self._u[key]

    def outcome(self, point: sampling.PointKey, seed: int) -> str:
        self.asked.add((point, seed))
        d = dict(point)
        phi = self.surface.phi(d["delta_theta_deg"], math.log10(d["p_star"]))
        return "slid" if self._draws(d["delta_theta_deg"], d["p_star"])[seed] < phi \
            else "stopped"


def oracle_runs(surface: Surface, first_repeats: int, level: float = 0.4) -> float:
    """The fewest runs any design with a first pass of `first_repeats` packings at every grid
    point could spend and still know each crossing as well as the full grid (same Fisher
    information on the crossing's shift): an oracle that knows the true surface puts every
    later run where one run tells most about a crossing. A run at x tells
    phi'(x)^2 / (phi (1 - phi)) about the shift of the edge x lies on (the side of the peak);
    the grid's information is that summed over its points times REPEATS. A bound, not a
    design: it needs the crossings known in advance."""
    xs = np.log10(np.array(P_STAR))
    fine = np.linspace(-2.0, 2.0, 2001)
    extra = 0.0
    for dt in DT:
        up, _down = surface.crossings(dt, level)
        if math.isnan(up):
            continue
        f = np.array([surface.phi(dt, x) for x in fine])
        peak = fine[int(np.argmax(f))]
        slope = np.gradient(f, fine)
        info = slope ** 2 / np.clip(f * (1.0 - f), 1e-12, None)
        at_grid = np.interp(xs, fine, info)
        for side in (fine < peak, fine > peak):
            on = (xs < peak) if side[0] else (xs > peak)
            need = (REPEATS - first_repeats) * at_grid[on].sum()
            extra += need / info[side].max() if need > 0 else 0.0
    return len(grid_points()) * first_repeats + extra


def grid_points() -> list[dict[str, float]]:
    return [{"delta_theta_deg": dt, "p_star": p} for dt in DT for p in P_STAR]


# the iso-line estimators compared, each applied to every design: "interp", the isotonic fit
# of each side interpolated between neighbours (isoline.monotone_crossings, what the report's
# iso.csv uses); "fit", the logistic edge fitted to every run (edgefit.edge_crossings)
ESTIMATORS = ("interp", "fit")


def estimates(tallies: dict[sampling.PointKey, sampling.Tally], level: float
              ) -> dict[float, dict[str, Any]]:
    """Per Delta-theta: each estimator's (rising crossing, falling crossing), and "top" the
    largest phi, from the tallies."""
    rows: dict[float, list[tuple[float, int, int]]] = {}
    for p, t in tallies.items():
        d = dict(p)
        if t.n:
            rows.setdefault(d["delta_theta_deg"], []).append(
                (math.log10(d["p_star"]), t.k, t.n))
    data = {dt: tuple(list(v) for v in zip(*pts, strict=True)) for dt, pts in rows.items()}
    fit = edgefit.diagram_crossings(data, level).crossings
    out = {}
    for dt, (xs, ks, ns) in data.items():
        rise, fall = fit[dt]
        out[dt] = {"interp": isoline.monotone_crossings(xs, ks, ns, level),
                   "fit": (rise.x, fall.x),
                   "top": max(k / n for k, n in zip(ks, ns, strict=True))}
    return out


def full_grid(world: World, repeats: int) -> dict[sampling.PointKey, sampling.Tally]:
    tallies = {}
    for p in grid_points():
        key = sampling.key_of(p)
        k = sum(world.outcome(key, s) == "slid" for s in range(repeats))
        tallies[key] = sampling.Tally(repeats, repeats, k)
    return tallies


@dataclass
class Config:
    reps: int = 300
    level: float = 0.4
    confidence: float = 0.8
    first_repeats: int = 3
    max_repeats: int = REPEATS
    max_runs: int = 10 ** 6
    refine: bool = True
    seed: int = 2024
    step: str = "fewest"
    resolution: float = 0.2
    bracket_repeats: int = 5
    edge_resolution: float = 0.0


# the settings before step, resolution and bracket_repeats existed, for comparison
PREVIOUS = {"step": "first_repeats", "resolution": 0.0, "bracket_repeats": 0}


def one_rep(cfg: Config, family: str, rep: int) -> dict[str, Any]:
    rng = np.random.default_rng([cfg.seed, rep, family == "island"])
    surface = random_surface(family, rng)
    world = World(surface, rep, int(family == "island"))
    design = sampling.Design((cfg.level,), cfg.confidence, cfg.first_repeats, cfg.max_repeats,
                             cfg.max_runs, cfg.refine, cfg.step, cfg.resolution,
                             cfg.bracket_repeats, cfg.edge_resolution)
    plan = sampling.replay(design, grid_points(), world.outcome)
    grid = full_grid(world, REPEATS)
    # a full grid spending what the adaptive design spent, spread evenly
    even = max(1, round(plan.runs / len(grid_points())))
    cheap = full_grid(world, even)
    designs = {"adaptive": plan.tallies, "grid": grid, "grid_same_runs": cheap}
    est = {name: estimates(t, cfg.level) for name, t in designs.items()}
    rows = []
    for dt in DT:
        truth = surface.crossings(dt, cfg.level)
        row: dict[str, Any] = {"rep": rep, "family": family, "delta_theta_deg": dt,
                               "true_up": truth[0], "true_down": truth[1]}
        for name, e in est.items():
            got = e.get(dt, {"top": math.nan})
            for how in ESTIMATORS:
                up, down = got.get(how, (math.nan, math.nan))
                row.update({f"{name}_{how}_up": up, f"{name}_{how}_down": down})
            row[f"{name}_slides"] = bool(got["top"] >= cfg.level)
        rows.append(row)
    return {"rows": rows, "runs": plan.runs, "rounds": plan.round + 1, "reason": plan.reason,
            "oracle_runs": oracle_runs(surface, cfg.first_repeats, cfg.level),
            "refined": len(plan.refined), "even_repeats": even,
            "surface": asdict(surface)}


def _rms(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(err ** 2))) if len(err) else math.nan


def summarize(reps: list[dict[str, Any]], cfg: Config, family: str) -> dict[str, Any]:
    """Error of the iso-line per design, run ratio with its spread, misses."""
    import pandas as pd

    rows = pd.DataFrame([r for rep in reps for r in rep["rows"]])
    runs = np.array([rep["runs"] for rep in reps], float)
    ratio = len(grid_points()) * REPEATS / runs
    out: dict[str, Any] = {"family": family, "repetitions": len(reps),
                           "grid_runs": len(grid_points()) * REPEATS,
                           "adaptive_runs_mean": float(runs.mean()),
                           "adaptive_runs_p5_p95": [float(v) for v in
                                                    np.percentile(runs, [5, 95])],
                           "run_ratio_mean": float(ratio.mean()),
                           "run_ratio_median": float(np.median(ratio)),
                           "run_ratio_p5_p95": [float(v) for v in np.percentile(ratio, [5, 95])],
                           "rounds_mean": float(np.mean([r["rounds"] for r in reps])),
                           # the information bound (oracle_runs): fewest runs to match the grid
                           "oracle_runs_median": float(np.median([r["oracle_runs"]
                                                                  for r in reps])),
                           "oracle_run_ratio_median_p5_p95": [float(v) for v in np.percentile(
                               len(grid_points()) * REPEATS / np.array(
                                   [r["oracle_runs"] for r in reps]), [50, 5, 95])],
                           "refined_points_mean": float(np.mean([r["refined"] for r in reps])),
                           "stop_reasons": {k: int(v) for k, v in pd.Series(
                               [r["reason"] for r in reps]).value_counts().items()}}
    has = rows.true_up.notna()
    out["rows_with_isoline"] = int(has.sum())

    def errors(frame: pd.DataFrame, col: str) -> np.ndarray:
        return np.concatenate([(frame[f"{col}_{side}"] - frame[f"true_{side}"]).to_numpy()
                               for side in ("up", "down")])
    for name in ("adaptive", "grid", "grid_same_runs"):
        out[name] = {}
        for how in ESTIMATORS:
            errs = errors(rows[has], f"{name}_{how}")
            found = np.isfinite(errs)
            out[name][how] = {"rms_error_decades": _rms(errs[found]),
                              "median_abs_error_decades": float(np.median(np.abs(errs[found])))
                              if found.any() else math.nan,
                              "crossings_not_found": int((~found).sum()),
                              "crossings_true": int(len(errs))}
    # error ratios with a paired spread (bootstrap over repetitions): adaptive over grid with
    # the same estimator, and each design's fit over its own interpolation
    pairs = {f"adaptive_over_grid_{how}": (f"adaptive_{how}", f"grid_{how}")
             for how in ESTIMATORS}
    pairs.update({f"{name}_fit_over_interp": (f"{name}_fit", f"{name}_interp")
                  for name in ("adaptive", "grid")})
    pairs["adaptive_fit_over_grid_interp"] = ("adaptive_fit", "grid_interp")
    out["error_ratio"], out["error_ratio_95ci"] = {}, {}
    by_rep = [g[g.true_up.notna()] for _, g in rows.groupby("rep", sort=True)]
    for label, (a, b) in pairs.items():
        sq = []
        for r in by_rep:
            ea, eb = errors(r, a), errors(r, b)
            both = np.isfinite(ea) & np.isfinite(eb)
            sq.append((np.sum(ea[both] ** 2), np.sum(eb[both] ** 2), both.sum()))
        s = np.array(sq)
        if not s[:, 2].sum():
            continue
        boot = stats.bootstrap((np.arange(len(s)),), lambda i, s=s: np.sqrt(
            s[i, 0].sum() / s[i, 1].sum()), n_resamples=2000, vectorized=False,
            random_state=np.random.default_rng(cfg.seed), method="percentile")
        out["error_ratio"][label] = float(np.sqrt(s[:, 0].sum() / s[:, 1].sum()))
        out["error_ratio_95ci"][label] = [float(boot.confidence_interval.low),
                                          float(boot.confidence_interval.high)]
    # sliding the full grid finds (some point with phi_hat >= level in a row) but not adaptive
    found_grid = rows.grid_slides
    out["rows_grid_finds_sliding"] = int(found_grid.sum())
    out["rows_adaptive_misses_sliding"] = int((found_grid & ~rows.adaptive_slides).sum())
    per_rep_found = rows.groupby("rep").grid_slides.any()
    per_rep_adapt = rows.groupby("rep").adaptive_slides.any()
    out["surfaces_grid_finds_sliding"] = int(per_rep_found.sum())
    out["surfaces_adaptive_misses_all_sliding"] = int((per_rep_found & ~per_rep_adapt).sum())
    return out


def summary_line(s: dict[str, Any]) -> str:
    return (f"{s['family']}: {s['adaptive_runs_mean']:.0f} runs vs {s['grid_runs']} "
            f"(ratio {s['run_ratio_median']:.2f}, 5-95 % {s['run_ratio_p5_p95'][0]:.2f}-"
            f"{s['run_ratio_p5_p95'][1]:.2f}; information bound "
            f"{s['oracle_run_ratio_median_p5_p95'][0]:.2f}); rms iso-line error [decades] "
            + "; ".join(
                f"{how}: adaptive {s['adaptive'][how]['rms_error_decades']:.3f}, grid "
                f"{s['grid'][how]['rms_error_decades']:.3f}, same-runs grid "
                f"{s['grid_same_runs'][how]['rms_error_decades']:.3f}, ratio "
                f"{s['error_ratio'].get(f'adaptive_over_grid_{how}', math.nan):.2f}"
                for how in ESTIMATORS) + "; misses "
            f"{s['rows_adaptive_misses_sliding']}/{s['rows_grid_finds_sliding']} rows, "
            f"{s['surfaces_adaptive_misses_all_sliding']}/{s['surfaces_grid_finds_sliding']} "
            "surfaces")


def run(cfg: Config, log=print) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    t0 = time.perf_counter()
    doc: dict[str, Any] = {"config": asdict(cfg), "grid": {"delta_theta_deg": list(DT),
                                                           "p_star": list(P_STAR),
                                                           "repeats": REPEATS},
                           "families": []}
    rows: list[dict[str, Any]] = []
    for family in ("window", "island"):
        reps = [one_rep(cfg, family, i) for i in range(cfg.reps)]
        s = summarize(reps, cfg, family)
        doc["families"].append(s)
        for rep in reps:
            for r in rep["rows"]:
                rows.append({**r, "runs": rep["runs"]})
        log(summary_line(s))
    doc["wall_s"] = time.perf_counter() - t0
    return doc, rows


def write(out, doc: dict[str, Any], rows: list[dict[str, Any]]) -> list:
    """sampling.json (summaries, configuration) and sampling.csv (every Delta-theta row of
    every repetition: true and estimated crossings per design)."""
    import json
    from pathlib import Path

    import pandas as pd

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "sampling.json", out / "sampling.csv"]
    paths[0].write_text(json.dumps(doc, indent=1, default=float))
    pd.DataFrame(rows).to_csv(paths[1], index=False)
    return paths


EDGE = {"edge_resolution": 0.1}  # the current settings plus the fitted-crossing rule
EDGE_FINE = {"edge_resolution": 0.06}


def _run_quiet(cfg: Config) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    return run(cfg, log=lambda m: None)


def main(reps: int, out, log=print, budget_ratio: float = 3.0, workers: int = 1) -> int:
    """The unconstrained design (it stops when every point is decided or capped) and the same
    design held to a budget of the full grid's runs / `budget_ratio`, each with the current
    settings and with the `PREVIOUS` ones (no step, resolution or bracket_repeats rule); and
    the current settings with the fitted-crossing rule (`EDGE`, `EDGE_FINE`). The settings
    run in `workers` processes (each a pure function of its configuration)."""
    from concurrent.futures import ProcessPoolExecutor

    budget = int(len(grid_points()) * REPEATS / budget_ratio)
    configs = {"families": Config(reps=reps),
               "budget_limited": Config(reps=reps, max_runs=budget),
               "previous": Config(reps=reps, **PREVIOUS),
               "previous_budget_limited": Config(reps=reps, max_runs=budget, **PREVIOUS),
               "edge": Config(reps=reps, **EDGE),
               "edge_fine": Config(reps=reps, **EDGE_FINE)}
    labels = {"families": "current settings",
              "budget_limited": f"with a budget of {budget} runs ({budget_ratio:g}x fewer "
                                "than the grid)",
              "previous": "previous settings " + ", ".join(f"{k} = {v}"
                                                         for k, v in PREVIOUS.items()),
              "previous_budget_limited": f"previous settings with a budget of {budget} runs",
              "edge": f"current settings and edge_resolution = {EDGE['edge_resolution']}",
              "edge_fine": f"current settings and edge_resolution = "
                           f"{EDGE_FINE['edge_resolution']}"}
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        done = dict(zip(configs, pool.map(_run_quiet, configs.values()), strict=True))
    doc, rows = done["families"]
    for name, (part, _rows) in done.items():
        log(labels[name] + ":")
        for s in part["families"]:
            log(summary_line(s))
        if name != "families":
            doc[name] = part
    doc["wall_s"] = time.perf_counter() - t0
    for path in write(out, doc, rows):
        log(str(path))
    return 0

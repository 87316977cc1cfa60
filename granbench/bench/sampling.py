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

from granbench.study import sampling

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


def grid_points() -> list[dict[str, float]]:
    return [{"delta_theta_deg": dt, "p_star": p} for dt in DT for p in P_STAR]


ESTIMATOR = "monotone"


def estimates(tallies: dict[sampling.PointKey, sampling.Tally], level: float
              ) -> dict[float, tuple[float, float, float]]:
    """Per Delta-theta: (rising crossing, falling crossing, largest phi) from the tallies."""
    rows: dict[float, list[tuple[float, int, int]]] = {}
    for p, t in tallies.items():
        d = dict(p)
        if t.n:
            rows.setdefault(d["delta_theta_deg"], []).append(
                (math.log10(d["p_star"]), t.k, t.n))
    out = {}
    for dt, pts in rows.items():
        xs, ks, ns = (list(v) for v in zip(*pts, strict=True))
        if ESTIMATOR == "monotone":
            up, down = sampling.monotone_crossings(xs, ks, ns, level)
        else:
            up, down = sampling.crossings(xs, [k / n for k, n in zip(ks, ns, strict=True)],
                                          level)
        out[dt] = (up, down, max(k / n for k, n in zip(ks, ns, strict=True)))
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


# the settings before step, resolution and bracket_repeats existed, for comparison
PREVIOUS = {"step": "first_repeats", "resolution": 0.0, "bracket_repeats": 0}


def one_rep(cfg: Config, family: str, rep: int) -> dict[str, Any]:
    rng = np.random.default_rng([cfg.seed, rep, family == "island"])
    surface = random_surface(family, rng)
    world = World(surface, rep, int(family == "island"))
    design = sampling.Design((cfg.level,), cfg.confidence, cfg.first_repeats, cfg.max_repeats,
                             cfg.max_runs, cfg.refine, cfg.step, cfg.resolution,
                             cfg.bracket_repeats)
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
            up, down, top = e.get(dt, (math.nan, math.nan, math.nan))
            row.update({f"{name}_up": up, f"{name}_down": down,
                        f"{name}_slides": bool(top >= cfg.level)})
        rows.append(row)
    return {"rows": rows, "runs": plan.runs, "rounds": plan.round + 1, "reason": plan.reason,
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
                           "refined_points_mean": float(np.mean([r["refined"] for r in reps])),
                           "stop_reasons": {k: int(v) for k, v in pd.Series(
                               [r["reason"] for r in reps]).value_counts().items()}}
    has = rows.true_up.notna()
    out["rows_with_isoline"] = int(has.sum())
    for name in ("adaptive", "grid", "grid_same_runs"):
        errs = np.concatenate([(rows[f"{name}_{side}"] - rows[f"true_{side}"])[has].to_numpy()
                               for side in ("up", "down")])
        found = np.isfinite(errs)
        out[name] = {"rms_error_decades": _rms(errs[found]),
                     "median_abs_error_decades": float(np.median(np.abs(errs[found])))
                     if found.any() else math.nan,
                     "crossings_not_found": int((~found).sum()),
                     "crossings_true": int(len(errs))}
    # paired spread of the error ratio: bootstrap over repetitions
    per_rep = []
    for rep in reps:
        r = pd.DataFrame(rep["rows"])
        r = r[r.true_up.notna()]
        e = {n: np.concatenate([(r[f"{n}_{s}"] - r[f"true_{s}"]).to_numpy()
                                for s in ("up", "down")]) for n in ("adaptive", "grid")}
        both = np.isfinite(e["adaptive"]) & np.isfinite(e["grid"])
        per_rep.append((np.sum(e["adaptive"][both] ** 2), np.sum(e["grid"][both] ** 2),
                        both.sum()))
    sq = np.array(per_rep)
    if sq[:, 2].sum():
        boot = stats.bootstrap((np.arange(len(sq)),), lambda i: np.sqrt(
            sq[i, 0].sum() / sq[i, 1].sum()), n_resamples=2000, vectorized=False,
            random_state=np.random.default_rng(cfg.seed), method="percentile")
        out["error_ratio_adaptive_over_grid"] = float(np.sqrt(sq[:, 0].sum() / sq[:, 1].sum()))
        out["error_ratio_95ci"] = [float(boot.confidence_interval.low),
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
        log(f"{family}: {s['adaptive_runs_mean']:.0f} runs vs {s['grid_runs']} "
            f"(ratio {s['run_ratio_median']:.2f}, 5-95 % {s['run_ratio_p5_p95'][0]:.2f}-"
            f"{s['run_ratio_p5_p95'][1]:.2f}); rms iso-line error adaptive "
            f"{s['adaptive']['rms_error_decades']:.3f}, grid "
            f"{s['grid']['rms_error_decades']:.3f}, same-runs grid "
            f"{s['grid_same_runs']['rms_error_decades']:.3f} decades; misses "
            f"{s['rows_adaptive_misses_sliding']}/{s['rows_grid_finds_sliding']} rows, "
            f"{s['surfaces_adaptive_misses_all_sliding']}/{s['surfaces_grid_finds_sliding']} "
            "surfaces")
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


def main(reps: int, out, log=print, budget_ratio: float = 3.0) -> int:
    """The unconstrained design (it stops when every point is decided or capped) and the same
    design held to a budget of the full grid's runs / `budget_ratio`, each with the current
    settings and with the `PREVIOUS` ones (no step, resolution or bracket_repeats rule)."""
    budget = int(len(grid_points()) * REPEATS / budget_ratio)
    doc, rows = run(Config(reps=reps), log)
    log(f"with a budget of {budget} runs ({budget_ratio:g}x fewer than the grid):")
    doc["budget_limited"], _ = run(Config(reps=reps, max_runs=budget), log)
    log("previous settings " + ", ".join(f"{k} = {v}" for k, v in PREVIOUS.items()) + ":")
    doc["previous"], _ = run(Config(reps=reps, **PREVIOUS), log)
    log(f"previous settings with a budget of {budget} runs:")
    doc["previous_budget_limited"], _ = run(Config(reps=reps, max_runs=budget, **PREVIOUS), log)
    for path in write(out, doc, rows):
        log(str(path))
    return 0

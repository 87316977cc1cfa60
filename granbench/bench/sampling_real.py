"""Adaptive against full-factorial sampling on a surface shaped like a real study's.

`granbench.bench.sampling` measures the gain on synthetic families; a real study cannot be
compared with its own full factorial without running it (for data/paper-fig3a: 1152 runs,
about 17 engine-hours). This module takes the committed records of an adaptive study as the
truth instead: per Delta-theta row, the sliding probability is the row's unimodal fit (rising
to its largest estimate, falling after it: weighted isotonic regression, as the report's
iso-line) through every point the study measured, bisected ones included, linear in log10 P*
between them; the bed_failed fraction is the measured one, interpolated the same way. Then,
as in the synthetic benchmark, each repetition draws fixed outcomes per (point, packing),
first bed_failed or not, then slid or stopped, and runs the study's own adaptive design
(its [study] settings, replayed by `sampling.replay`) and the full grid at the study's
`repeats` on the same draws. Error: the phi = level iso-line crossings of each design against
the truth's, with both estimators (interpolated and edge fit).

What it cannot say: the truth is itself read from the adaptive runs (a point with 4 packings
all slid is phi = 1 there), so the surface is smoother and more decided than the real one
may be; it measures the design on a surface of the real one's shape and bed failures.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from granbench.bench.sampling import ESTIMATORS, estimates
from granbench.study import isoline, sampling, spec
from granbench.study.store import Store

DT_KEY, P_KEY = "delta_theta_deg", "p_star"


@dataclass(frozen=True)
class Row:
    """One Delta-theta row of the truth: log10 P* of the measured points, the fitted phi
    there and the bed_failed fraction there."""

    x: np.ndarray
    phi: np.ndarray
    bed: np.ndarray

    def at(self, x: float) -> tuple[float, float]:
        return float(np.interp(x, self.x, self.phi)), float(np.interp(x, self.x, self.bed))


def tallies_of(records: list[dict[str, Any]], kind: str = "slider"
               ) -> dict[tuple[float, float], sampling.Tally]:
    out: dict[tuple[float, float], sampling.Tally] = {}
    for r in records:
        if r.get("kind") != kind or r.get("status") == "skipped":
            continue
        p = r["point"]
        t = out.setdefault((float(p[DT_KEY]), float(p[P_KEY])), sampling.Tally())
        t.add(sampling.outcome_of(r))
    return out


def truth_rows(tallies: dict[tuple[float, float], sampling.Tally]) -> dict[float, Row]:
    rows: dict[float, Row] = {}
    for dt in sorted({k[0] for k in tallies}):
        pts = sorted((math.log10(p), t) for (d, p), t in tallies.items() if d == dt)
        x = np.array([v for v, _ in pts])
        n = np.array([t.n for _, t in pts], float)
        k = np.array([t.k for _, t in pts], float)
        bed = np.array([t.bed / t.runs for _, t in pts])
        good = n > 0
        phi = np.zeros_like(x)
        if good.any():  # points with no decided run take the fit interpolated from the others
            phi = np.interp(x, x[good], isoline.unimodal_fit(k[good] / n[good], n[good]))
        rows[dt] = Row(x, phi, bed)
    return rows


def true_crossings(row: Row, level: float) -> tuple[float, float]:
    return isoline.crossings(list(row.x), list(row.phi), level)


class RealWorld:
    """Fixed outcomes of one repetition on the truth: packing `seed` at a point is bed_failed
    when its first draw is below the bed_failed fraction there, else slid when its second is
    below phi."""

    def __init__(self, rows: dict[float, Row], rep: int, seed: int):
        self.rows, self.rep, self.seed = rows, rep, seed
        self._u: dict[tuple[float, float], np.ndarray] = {}

    def outcome(self, point: sampling.PointKey, packing: int) -> str:
        d = dict(point)
        dt, p = float(d[DT_KEY]), float(d[P_KEY])
        if (dt, p) not in self._u:
            ss = [self.seed, self.rep, int(round(dt * 1000)), int(round(p * 1e6))]
            self._u[(dt, p)] = np.random.default_rng(ss).random((2, 256))
        u = self._u[(dt, p)]
        phi, bed = self.rows[dt].at(math.log10(p))
        if u[0, packing] < bed:
            return "bed_failed"
        return "slid" if u[1, packing] < phi else "stopped"


def design_of(study: dict[str, Any]) -> sampling.Design:
    """The Design that study.json's `sampling` table records."""
    design = spec.design_of_doc(study)
    assert design is not None, "not an adaptive study"
    return design


def full_grid(world: RealWorld, grid: list[dict[str, float]], repeats: int
              ) -> dict[sampling.PointKey, sampling.Tally]:
    out = {}
    for p in grid:
        key, t = sampling.key_of(p), sampling.Tally()
        for s in range(repeats):
            t.add(world.outcome(key, s))
        out[key] = t
    return out


def one_rep(rows: dict[float, Row], design: sampling.Design, grid: list[dict[str, float]],
            repeats: int, rep: int, seed: int) -> dict[str, Any]:
    level = design.levels[0]
    world = RealWorld(rows, rep, seed)
    plan = sampling.replay(design, grid, world.outcome)
    est = {"adaptive": estimates(plan.tallies, level),
           "grid": estimates(full_grid(world, grid, repeats), level)}
    out = []
    for dt, row in rows.items():
        up, down = true_crossings(row, level)
        r: dict[str, Any] = {"rep": rep, "delta_theta_deg": dt, "true_up": up,
                             "true_down": down}
        for name, e in est.items():
            got = e.get(dt, {})
            for how in ESTIMATORS:
                a, b = got.get(how, (math.nan, math.nan))
                r.update({f"{name}_{how}_up": a, f"{name}_{how}_down": b})
        out.append(r)
    return {"runs": plan.runs, "reason": plan.reason, "refined": len(plan.refined),
            "rows": out}


def _errors(rows: list[dict[str, Any]], col: str) -> np.ndarray:
    return np.array([r[f"{col}_{side}"] - r[f"true_{side}"] for r in rows
                     for side in ("up", "down") if np.isfinite(r[f"true_{side}"])])


def summarize(reps: list[dict[str, Any]], grid_runs: int, study_runs: int, seed: int
              ) -> dict[str, Any]:
    runs = np.array([r["runs"] for r in reps], float)
    ratio = grid_runs / runs
    out: dict[str, Any] = {
        "repetitions": len(reps), "grid_runs": grid_runs,
        "study_runs": study_runs,  # what the real study spent, to set beside the replays
        "adaptive_runs_mean": float(runs.mean()),
        "adaptive_runs_p5_p95": [float(v) for v in np.percentile(runs, [5, 95])],
        "run_ratio_median": float(np.median(ratio)),
        "run_ratio_p5_p95": [float(v) for v in np.percentile(ratio, [5, 95])],
        "stop_reasons": {k: sum(r["reason"] == k for r in reps)
                         for k in sorted({r["reason"] for r in reps})}}
    allrows = [row for r in reps for row in r["rows"]]
    out["true_crossings_per_surface"] = int(sum(
        np.isfinite(row[f"true_{s}"]) for row in reps[0]["rows"] for s in ("up", "down")))
    for how in ESTIMATORS:
        per = {}
        for name in ("adaptive", "grid"):
            e = _errors(allrows, f"{name}_{how}")
            found = np.isfinite(e)
            per[name] = {"rms_error_decades": float(np.sqrt(np.mean(e[found] ** 2)))
                         if found.any() else math.nan,
                         "crossings_not_found": int((~found).sum()),
                         "crossings_true": int(len(e))}
        # paired by repetition, over crossings both designs found
        sq = []
        for r in reps:
            ea, eg = _errors(r["rows"], f"adaptive_{how}"), _errors(r["rows"], f"grid_{how}")
            both = np.isfinite(ea) & np.isfinite(eg)
            sq.append((np.sum(ea[both] ** 2), np.sum(eg[both] ** 2)))
        s = np.array(sq)
        per["error_ratio"] = float(np.sqrt(s[:, 0].sum() / s[:, 1].sum()))
        boot = stats.bootstrap((np.arange(len(s)),), lambda i, s=s: np.sqrt(
            s[i, 0].sum() / s[i, 1].sum()), n_resamples=2000, vectorized=False,
            random_state=np.random.default_rng(seed), method="percentile")
        per["error_ratio_95ci"] = [float(boot.confidence_interval.low),
                                   float(boot.confidence_interval.high)]
        out[how] = per
    return out


def run(study_dir: Path, reps: int, seed: int = 2024) -> dict[str, Any]:
    study = json.loads((study_dir / "study.json").read_text())
    if (study.get("sampling") or {}).get("mode") != "adaptive":
        from granbench.errors import InputError
        raise InputError("--real", f"{study_dir} is not an adaptive study (its study.json "
                         "has no adaptive sampling)")
    records = Store(study_dir).records()
    measured = tallies_of(records, study["scene"])
    rows = truth_rows(measured)
    design = design_of(study)
    grid = [{DT_KEY: float(a), P_KEY: float(b)} for a in study["grid"][DT_KEY]
            for b in study["grid"][P_KEY]]
    repeats = int(study["repeats"])
    done = [one_rep(rows, design, grid, repeats, i, seed) for i in range(reps)]
    doc = summarize(done, len(grid) * repeats, sum(t.runs for t in measured.values()), seed)
    doc.update({"study": study["name"], "seed": seed,
                "truth": {str(dt): {"log10_p_star": row.x.tolist(), "phi": row.phi.tolist(),
                                    "bed_failed": row.bed.tolist()}
                          for dt, row in rows.items()}})
    return doc


def summary_line(doc: dict[str, Any]) -> str:
    i, f = doc["interp"], doc["fit"]
    return (f"{doc['study']} as the truth: adaptive {doc['adaptive_runs_mean']:.0f} runs "
            f"(the study spent {doc['study_runs']}) vs grid {doc['grid_runs']}, ratio "
            f"{doc['run_ratio_median']:.2f} ({doc['run_ratio_p5_p95'][0]:.2f}-"
            f"{doc['run_ratio_p5_p95'][1]:.2f}); rms iso-line error [decades] interpolated "
            f"{i['adaptive']['rms_error_decades']:.3f} / {i['grid']['rms_error_decades']:.3f}"
            f" (ratio {i['error_ratio']:.2f}, {i['error_ratio_95ci'][0]:.2f}-"
            f"{i['error_ratio_95ci'][1]:.2f}), edge fit "
            f"{f['adaptive']['rms_error_decades']:.3f} / {f['grid']['rms_error_decades']:.3f}"
            f" (ratio {f['error_ratio']:.2f}, {f['error_ratio_95ci'][0]:.2f}-"
            f"{f['error_ratio_95ci'][1]:.2f}); {doc['repetitions']} repetitions")

"""Bed calibration: packing fraction and avalanche angle against the pour protocol and the bed
size, over packings (LIGGGHTS unless told).

    python3 -m granbench.bench.calibration [--sizes 30x12x8,20x8x8] [--packings 8]
        [--pour lubricated] [--pour-friction 0.2] [--engine liggghts] [--out FILE]

One row per (size, pour, packing) in bench/results/calibration.csv, appended as each tilt ends,
so a killed run resumes where it stopped (rows already there are not rerun). Packings are
interleaved across sizes so that a partial file is balanced. CPU seconds are the engine
processes' own (getrusage of the children) plus granbench's. The tilt is the tilt scene's at
its defaults (10 deg/s from 15 deg, avalanche at 0.5 d of mean surface displacement).
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

import granbench
from granbench.engines import get_engine
from granbench.scenes.run import run_scene
from granbench.scenes.tilt import TiltParams

DEFAULT_OUT = (Path(granbench.__file__).resolve().parent.parent / "bench" / "results"
               / "calibration.csv")
COLUMNS = ["engine", "length_d", "width_d", "depth_d", "pour", "pour_friction", "friction",
           "rolling_friction", "seed",
           "n_grains", "packing_fraction", "theta_a_deg", "status", "cpu_s", "wall_s"]


def parse_size(text: str) -> tuple[float, float, float]:
    parts = [float(v) for v in text.lower().split("x")]
    if len(parts) != 3:
        raise SystemExit(f"--sizes: {text!r} is not LxWxH (in d), e.g. 30x12x8")
    return parts[0], parts[1], parts[2]


def _cpu() -> float:
    own, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF,
                                                  resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def done_keys(path: Path) -> set[tuple]:
    if not path.exists():
        return set()
    t = pd.read_csv(path)
    return {(r.engine, r.length_d, r.width_d, r.depth_d, r.pour, r.pour_friction, r.friction,
             r.rolling_friction, r.seed) for r in t.itertuples()}


def calibrate(sizes: list[tuple[float, float, float]], packings: int, pour: str,
              pour_friction: float, engine_name: str, out: Path, diameter_m: float,
              friction: float = 0.5, rolling: float = 0.1, first_seed: int = 0) -> None:
    engine = get_engine(engine_name)
    done = done_keys(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for seed in range(first_seed, first_seed + packings):
        for length, width, depth in sizes:
            key = (engine_name, length, width, depth, pour, pour_friction, friction, rolling,
                   seed)
            if key in done:
                continue
            p = TiltParams(length_d=length, width_d=width, depth_d=depth, pour=pour,
                           pour_friction=pour_friction, seed=seed, diameter_m=diameter_m,
                           friction=friction, rolling_friction=rolling)
            c0, w0 = _cpu(), time.perf_counter()
            with tempfile.TemporaryDirectory(prefix="gb-calib-") as tmp:
                res = run_scene("tilt", engine, p, Path(tmp), timeout_s=7200.0)
            row = {"engine": engine_name, "length_d": length, "width_d": width,
                   "depth_d": depth, "pour": pour, "pour_friction": pour_friction,
                   "friction": friction, "rolling_friction": rolling,
                   "seed": seed, "n_grains": res.summary.get("n_grains", float("nan")),
                   "packing_fraction": res.summary.get("packing_fraction", float("nan")),
                   "theta_a_deg": res.summary.get("theta_a_deg", float("nan")),
                   "status": res.run.status.value, "cpu_s": _cpu() - c0,
                   "wall_s": time.perf_counter() - w0}
            pd.DataFrame([row], columns=COLUMNS).to_csv(
                out, mode="a", header=not out.exists(), index=False)
            print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m granbench.bench.calibration",
                                 description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="30x12x8,20x8x8")
    ap.add_argument("--packings", type=int, default=8)
    ap.add_argument("--pour", choices=("contact", "lubricated"), default="lubricated")
    ap.add_argument("--pour-friction", type=float, default=0.2)
    ap.add_argument("--friction", type=float, default=0.5, help="grain friction of the tilt")
    ap.add_argument("--rolling-friction", type=float, default=0.1,
                    help="rolling friction of the tilt")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--engine", default="liggghts")
    ap.add_argument("--diameter-m", type=float, default=2.2e-3)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--summary", action="store_true",
                    help="print the markdown summary of bench/results/calibration*.csv and "
                    "glued.csv instead of running")
    a = ap.parse_args(argv)
    if a.summary:
        res = DEFAULT_OUT.parent
        beds = pd.concat([pd.read_csv(f) for f in sorted(res.glob("calibration*.csv"))])
        glued = res / "glued.csv"
        print("\n".join(summary(beds, pd.read_csv(glued) if glued.exists() else None)))
        return 0
    calibrate([parse_size(s) for s in a.sizes.split(",")], a.packings, a.pour,
              a.pour_friction, a.engine, a.out, a.diameter_m, a.friction, a.rolling_friction,
              a.first_seed)
    return 0



GLUED_COLUMNS = ["engine", "seed", "theta_deg", "slider_friction", "outcome", "distance_d",
                 "cpu_s"]


def glued_friction(angles: list[float], seeds: list[int], out: Path, slider_friction: float,
                   engine_name: str = "liggghts") -> None:
    """The slider's macroscopic friction on the calibrated fig-3(a) bed with every grain frozen
    (the paper's glued-bead test): at each angle, gravity turned to it at once, slid or stopped.
    The angle where it starts to slide is atan(mu_glued). Appends to `out`."""
    from granbench.scenes.slider import SliderParams

    engine = get_engine(engine_name)
    out.parent.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        for theta in angles:
            p = SliderParams(length_d=30.0, width_d=12.0, depth_d=8.0, pour="lubricated",
                             pour_friction=0.2, rolling_friction=0.05, glued=True,
                             theta_a_deg=theta, delta_theta_deg=0.0, theta_start_deg=theta,
                             incline_rest_s=0.0, slider_friction=slider_friction,
                             max_time_s=1.0, seed=seed)
            c0 = _cpu()
            with tempfile.TemporaryDirectory(prefix="gb-glued-") as tmp:
                res = run_scene("slider", engine, p, Path(tmp), timeout_s=3600.0)
            row = {"engine": engine_name, "seed": seed, "theta_deg": theta,
                   "slider_friction": slider_friction,
                   "outcome": res.summary.get("outcome", res.run.status.value),
                   "distance_d": res.summary.get("distance_d", float("nan")),
                   "cpu_s": _cpu() - c0}
            pd.DataFrame([row], columns=GLUED_COLUMNS).to_csv(
                out, mode="a", header=not out.exists(), index=False)
            print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)


def summary(beds: pd.DataFrame, glued: pd.DataFrame | None = None) -> list[str]:
    """Markdown lines: per bed size, pour and tilt rolling friction the packings, packing
    fraction and theta_a (mean +- sd over packings), CPU per packing; then the glued-bed
    friction: the angle at which half the plates slide (logistic fit of slid on theta,
    statsmodels, 95 % interval) and its tangent."""
    ok = beds[beds.status == "ok"].copy()
    ok["rolling_friction"] = ok.get("rolling_friction", pd.Series(0.1, index=ok.index))
    ok["rolling_friction"] = ok.rolling_friction.fillna(0.1)
    out = ["| bed (L x W x H, d) | pour | rolling friction (tilt) | packings | packing fraction "
           "| theta_a, deg | CPU per packing, s |", "|---|---|---|---|---|---|---|"]
    keys = ["length_d", "width_d", "depth_d", "pour", "pour_friction", "rolling_friction"]
    for k, g in ok.groupby(keys, sort=True):
        out.append(f"| {k[0]:g} x {k[1]:g} x {k[2]:g} | {k[3]} at {k[4]:g} | {k[5]:g} | "
                   f"{len(g)} | {g.packing_fraction.mean():.3f} +- "
                   f"{g.packing_fraction.std(ddof=1):.3f} | {g.theta_a_deg.mean():.2f} +- "
                   f"{g.theta_a_deg.std(ddof=1):.2f} | {g.cpu_s.mean():.0f} |")
    if glued is not None and len(glued):
        import statsmodels.api as sm

        y = (glued.outcome == "slid").astype(float).to_numpy()
        x = sm.add_constant(glued.theta_deg.astype(float).to_numpy())
        import warnings

        with warnings.catch_warnings():  # 0/1 at the ends of the range: separation is expected
            warnings.simplefilter("ignore")
            fit = sm.Logit(y, x).fit(disp=0)
        a, b = fit.params
        theta50 = -a / b
        # delta method for -a/b
        cov = fit.cov_params()
        grad = [-1.0 / b, a / b**2]
        se = float(np.sqrt(np.asarray(grad) @ cov @ np.asarray(grad)))
        lo, hi = theta50 - 1.96 * se, theta50 + 1.96 * se
        out.append("")
        out.append(f"Glued bed ({len(glued)} runs on {glued.seed.nunique()} packings, "
                   f"{glued.theta_deg.min():g}-{glued.theta_deg.max():g} deg): half the "
                   f"plates slide at {theta50:.2f} deg [{lo:.2f}, {hi:.2f}], mu_glued = "
                   f"{np.tan(np.radians(theta50)):.3f} [{np.tan(np.radians(lo)):.3f}, "
                   f"{np.tan(np.radians(hi)):.3f}] (the paper: 22 deg, 0.40).")
    return out


if __name__ == "__main__":
    sys.exit(main())

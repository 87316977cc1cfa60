"""A self-contained HTML report (figures inlined as data URIs) and its tables from a study
directory, by scene: slider (sliding probability, iso-probability curves, P*_s), point-load
(threshold P* vs Delta-theta) and drag (mu(P*)); with the engine comparison when the records
come from more than one engine. Every page names the engines, their versions and the time."""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from granbench import html_page
from granbench.errors import InputError
from granbench.scenes.slider import GLUED_BED_FRICTION, SliderParams
from granbench.study import compare, figures, friction
from granbench.study.analysis import (
    ANT_MASS_REF_MG,
    ANT_P_STAR_REF,
    flat_rows,
    p_star_s,
    sliding_probability,
    threshold_curve,
)
from granbench.study.edgefit import diagram_crossings
from granbench.study.isoline import monotone_crossings
from granbench.study.sampling import Design, Tally, bed_fails
from granbench.study.spec import tilt_kind
from granbench.study.store import Store

# kept importable under its old name
diagram = figures.diagram


def _img(png: Path, alt: str) -> str:
    data = base64.b64encode(png.read_bytes()).decode()
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _table(df: pd.DataFrame) -> str:
    return df.to_html(index=False, float_format=lambda v: f"{v:.4g}", na_rep="")


def _by_engine(runs: pd.DataFrame, fn: Any) -> pd.DataFrame:
    """fn(table of one engine) for each engine, with an engine column first."""
    parts = [fn(g).assign(engine=e) for e, g in runs.groupby("engine", sort=True)]
    if not parts:
        return pd.DataFrame()
    df = pd.concat(parts, ignore_index=True)
    return df[["engine"] + [c for c in df.columns if c != "engine"]]


def engines_line(runs: pd.DataFrame, tilts: pd.DataFrame) -> str:
    """'liggghts 3.8.0 (12 runs, 40 s engine time, median 3.1 s/run); reference ...'"""
    every = pd.concat([runs, tilts], ignore_index=True) if len(tilts) else runs
    parts = []
    for engine, g in every.groupby("engine", sort=True):
        versions = ", ".join(sorted({str(v) for v in g.engine_version if v})) or "?"
        parts.append(f"{engine} {versions} ({len(g)} runs, {g.wall_s.sum():.0f} s engine "
                     f"time, median {g.wall_s.median():.2f} s per run)")
    return "; ".join(parts)


def theta_a_of(spec: dict[str, Any], tilts: pd.DataFrame) -> float | None:
    ok = tilts[tilts.status == "ok"] if len(tilts) else tilts
    if len(ok):
        return float(ok.theta_a_deg.mean())
    theta = spec.get("theta_a", "tilt")
    return None if theta in ("tilt", None) else float(theta)


def slider_section(spec: dict[str, Any], runs: pd.DataFrame, keys: list[str],
                   theta_a: float | None, out: Path, title: str, ant: bool) -> str:
    """phi.csv and p_star_s.csv (with an engine column), diagram.png (the first engine) and
    diagram-<engine>.png for the others."""
    phi = closed_points(_by_engine(runs, lambda g: sliding_probability(g, keys)),
                        spec.get("sampling") or {})
    phi.to_csv(out / "phi.csv", index=False)
    two_d = {"delta_theta_deg", "p_star"} <= set(keys)
    ps = _by_engine(runs, p_star_s) if two_d else pd.DataFrame()
    if len(ps):  # a phi that is the same at every decided P* has no maximum to mark
        flat = flat_rows(phi)
        is_flat = [(e, dt) in flat for e, dt in zip(ps.engine, ps.delta_theta_deg, strict=True)]
        ps.loc[is_flat, ["p_star_s", "p_star_s_lo", "p_star_s_hi"]] = math.nan
    if two_d:
        ps.to_csv(out / "p_star_s.csv", index=False)
        levels = (spec.get("sampling") or {}).get("levels", [0.4])
        iso = _by_engine(phi, lambda g: iso_lines(g, levels))
        iso.to_csv(out / "iso.csv", index=False)
    defaults = SliderParams()
    sigma = float(spec.get("fixed", {}).get("sigma_star", defaults.sigma_star))
    # The Amontons-Coulomb line needs the slider's macroscopic friction on glued grains: the
    # default contact friction was calibrated to the paper's 0.40 (scenes/slider.py); for any
    # other contact friction that number has not been measured, so no line is drawn.
    contact_mu = float(spec.get("fixed", {}).get("slider_friction", defaults.slider_friction))
    mu = GLUED_BED_FRICTION if contact_mu == defaults.slider_friction else None
    body = []
    for i, engine in enumerate(sorted(phi.engine.unique())):
        name = "diagram.png" if i == 0 else f"diagram-{engine}.png"
        sub = ps[ps.engine == engine] if len(ps) else None
        png = figures.diagram(phi[phi.engine == engine], keys, f"{title} [{engine}]",
                              out / name, theta_a, math.sqrt(sigma), mu, sub, ant and two_d)
        body.append(_img(png, f"stability diagram, {engine}"))
    text = ""
    if ant and two_d:
        text = (f"<p>Right-hand axis: the mass of a scale-invariant ant exerting the same P* "
                f"(P* ~ m<sup>1/3</sup>), scaled so that P* = {ANT_P_STAR_REF:g} is "
                f"{ANT_MASS_REF_MG:g} mg: the paper matches the capture maximum of ants in "
                f"antlion traps (about 2 mg) with P*<sub>s</sub> ~ 0.6. Relative scale: "
                f"m / m<sub>ref</sub> = (P* / {ANT_P_STAR_REF:g})<sup>3</sup>.</p>")
    if len(ps):
        body.append("<h2>P*<sub>s</sub>: P* of maximum sliding per Delta-theta</h2><p>Vertex "
                    "of the parabola in log10 P* through the largest phi and its two "
                    "neighbours; 95 % interval from a bootstrap over packings (seeds "
                    "resampled with replacement). at_edge: the maximum is on the grid's "
                    "first or last P*, so P*<sub>s</sub> may lie beyond it. The paper finds "
                    "P*<sub>s</sub> ~ 0.6.</p>" + _table(ps))
    if two_d and len(iso):
        body.append("<h2>Iso-probability lines</h2><p>P* where phi rises through and falls "
                    "back below each level at each Delta-theta: phi is fitted rising up to its "
                    "largest value and falling after it (isotonic regression weighted by each "
                    "point's packings), then interpolated linearly in log10 P*; empty: no "
                    "crossing on that side. *_fit: a logistic edge fitted to every run (one "
                    "edge width per side shared by the rows), posterior mean with its 95 % "
                    "interval (lo, hi; docs/sampling.md).</p>" + _table(iso))
    return (text + "".join(body) + "<h2>Sliding probability (Wilson 95 % intervals; n: "
            "packings of each point)</h2>" + _table(phi))


def closed_points(phi: pd.DataFrame, sampling: dict[str, Any]) -> pd.DataFrame:
    """phi with a `bed_fails` column when the adaptive design closes points whose runs are
    mostly bed_failed (study.bed_fail_runs): the design's own rule on the recorded runs."""
    if not sampling.get("bed_fail_runs") or not len(phi):
        return phi
    design = Design(confidence=float(sampling["confidence"]),
                    bed_fail_runs=int(sampling["bed_fail_runs"]))
    runs = phi.n + phi.undecided + phi.bed_failed + phi.failed
    return phi.assign(bed_fails=[bed_fails(Tally(int(r), int(n), int(k), int(b)), design)
                                 for r, n, k, b in zip(runs, phi.n, phi.slid, phi.bed_failed,
                                                       strict=True)])


def iso_lines(phi: pd.DataFrame, levels: list[float]) -> pd.DataFrame:
    """Per Delta-theta and level: the P* where phi rises through it and where it falls back,
    from every point with its own packings: interpolated (isoline.monotone_crossings) and
    from the edge fit with its 95 % interval (edgefit.diagram_crossings, the whole engine's
    rows at once: they share the edge width)."""
    rows = []
    groups = {float(dt): g for dt, g in phi[phi.n > 0].groupby("delta_theta_deg", sort=True)}
    data = {dt: (list(np.log10(g.p_star.to_numpy(float))), list(g.slid), list(g.n))
            for dt, g in groups.items()}
    for level in levels:
        fit = diagram_crossings(data, level).crossings if data else {}
        for dt, g in groups.items():
            up, down = monotone_crossings(*data[dt], level)
            rise, fall = fit[dt]
            rows.append({"delta_theta_deg": dt, "level": level,
                         "p_star_rise": 10 ** up, "p_star_fall": 10 ** down,
                         "p_star_rise_fit": 10 ** rise.x, "p_star_rise_lo": 10 ** rise.lo,
                         "p_star_rise_hi": 10 ** rise.hi,
                         "p_star_fall_fit": 10 ** fall.x, "p_star_fall_lo": 10 ** fall.lo,
                         "p_star_fall_hi": 10 ** fall.hi,
                         "points": len(g), "packings": int(g.n.sum())})
    rows.sort(key=lambda r: r["delta_theta_deg"])  # stable: levels in order in each row
    return pd.DataFrame(rows)


def point_load_section(runs: pd.DataFrame, out: Path, title: str) -> str:
    curve = _by_engine(runs, threshold_curve)
    curve.to_csv(out / "threshold.csv", index=False)
    png = figures.threshold_figure(curve, runs, title, out / "threshold.png")
    return (_img(png, "point-load threshold") + "<h2>Threshold P* of the point load (mean, "
            "standard deviation and 95 % t interval over packings; destabilized: runs whose "
            "slope moved by the criterion before p_star_max; bed_failed: runs whose slope had "
            "moved by it before any load, never a threshold)</h2>" + _table(curve))


def drag_section(runs: pd.DataFrame, out: Path, title: str,
                 longer: tuple[str, pd.DataFrame] | None = None) -> str:
    """longer: (label, runs) of the same drag on a longer bed, drawn as its own series
    (mu.csv keeps this study's curve only)."""
    curve = _by_engine(runs, friction.mu_curve)
    curve.to_csv(out / "mu.csv", index=False)
    minima = {}
    for e, g in curve.groupby("engine") if len(curve) else ():
        p, _ = friction.minimum_of(g.p_star.to_numpy(float), g.mu_mean.to_numpy(float))
        minima[e] = (p, friction.mu_at(g, p))
    drawn = curve
    if longer is not None:
        extra = _by_engine(longer[1], friction.mu_curve)
        extra["engine"] = extra.engine + f", {longer[0]}"
        drawn = pd.concat([curve, extra], ignore_index=True)
    png = figures.mu_figure(drawn, title, out / "mu.png", minima)
    found = "; ".join(f"{e}: mu = {m:.3g} at P* = {p:.3g}" for e, (p, m) in minima.items()
                      if math.isfinite(p))
    return (_img(png, "friction coefficient against P*") + f"<p>Minimum of mu (parabola in "
            f"log10 P* through the smallest mean and its neighbours): {found or 'none'}; the "
            f"paper finds it near P* ~ 0.6. Steady runs only (undecided: no steady state "
            f"over the measured travel).</p><h2>Friction coefficient per P* (mean, standard "
            f"deviation and 95 % t interval over packings)</h2>" + _table(curve))


# the report section of each scene a study sweeps (granbench.scenes.registry.swept()):
# (spec, runs, point keys, theta_a, report dir, title, ant_axis) -> HTML
SECTIONS: dict[str, Callable[..., str]] = {
    "slider": slider_section,
    "point-load": lambda spec, runs, keys, theta_a, out, title, ant: point_load_section(
        runs, out, title),
    "drag": lambda spec, runs, keys, theta_a, out, title, ant: drag_section(runs, out, title)}


def write_report(root: Path, ant_axis: bool = True, longer: Path | None = None) -> Path:
    """root/report/: index.html and the scene's PNG and CSV files. longer: a drag study of
    the same drag on a longer bed, drawn on the mu(P*) figure (checked by longer_bed)."""
    root = Path(root)
    store = Store(root)
    try:
        spec = json.loads((root / "study.json").read_text())
    except FileNotFoundError:
        raise InputError("DIR", f"{root} is not a study directory (no study.json)") from None
    kind = spec["scene"]
    runs = store.table(kind)
    if not len(runs):
        raise InputError("DIR", f"{root}: no {kind} runs recorded yet")
    keys = compare.point_keys(store, kind) or sorted(spec["grid"])
    out = root / "report"
    out.mkdir(exist_ok=True)
    tilts = store.table(tilt_kind(kind))
    engines = sorted(set(runs.engine) | (set(tilts.engine) if len(tilts) else set()))
    packings = (f"adaptive, {spec['sampling']['first_repeats']} to {spec['repeats']} "
                "packings per point" if spec.get("sampling") else f"{spec['repeats']} packings")
    title = f"{spec['name']}: {kind} on {', '.join(engines)}, {packings}"
    theta_a = theta_a_of(spec, tilts)
    section = SECTIONS.get(kind)
    if longer is not None:
        from granbench.study.longer_bed import from_studies

        f = from_studies(root, longer)
        label = f"{f['study']} ({f['length_d']:g} d bed, measured after {f['transient_d']:g} d)"
        body = drag_section(runs, out, title, (label, Store(longer).table("drag")))
    else:
        body = (section(spec, runs, keys, theta_a, out, title, ant_axis) if section else
                "<h2>Runs</h2>" + _table(runs.drop(columns=["id"])))
    theta = ""
    if len(tilts):
        for engine, g in tilts.groupby("engine", sort=True):
            ok = g[g.status == "ok"].theta_a_deg.astype(float)
            theta += (f"<p>Avalanche angle per packing ({tilt_kind(kind)} scene, "
                      f"{html.escape(engine)}): "
                      f"{', '.join(f'{t:.2f}' for t in ok)} deg; mean {ok.mean():.2f} deg."
                      "</p>")
    elif theta_a is not None:
        theta = f"<p>Avalanche angle fixed by the study file: {theta_a:.2f} deg.</p>"
    if len(set(runs.engine)) > 1:
        c = compare.compare_tables(store, kind)
        png = figures.compare_figure(c.points, c.keys, c.value, f"{spec['name']}: engines",
                                     out / "compare.png")
        body += compare.section(c, png)
    failed = runs[runs.status != "ok"]
    cols = ["id", "engine", "status"] + [k for k in keys if k in runs]
    body = f"""<p>{html.escape(title)}. Engines: {html.escape(engines_line(runs, tilts))}.
Runs: {len(runs)}
{html.escape(kind)} ({len(failed)} failed){f" + {len(tilts)} tilt" if len(tilts) else ""};
engine time {runs.wall_s.sum() + (tilts.wall_s.sum() if len(tilts) else 0.0):.0f} s (sum of
the runs' wall times).</p>{theta}
{body}
<h2>Failed runs</h2>{_table(failed[cols]) if len(failed) else "<p>none</p>"}
<h2>Study</h2><pre>{html.escape(json.dumps(spec, indent=1))}</pre>"""
    (out / "index.html").write_text(html_page.page(title, body, spec["name"]))
    return out / "index.html"

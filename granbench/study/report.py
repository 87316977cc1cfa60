"""Figures and a self-contained HTML page from a study directory."""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

import matplotlib.pyplot as plt  # without a display matplotlib falls back to Agg
import numpy as np
import pandas as pd
from matplotlib.ticker import FuncFormatter

from granbench.scenes.slider import SliderParams
from granbench.study import rim
from granbench.study.analysis import sliding_probability
from granbench.study.store import Store


def diagram(phi: pd.DataFrame, keys: list[str], title: str, path: Path,
            theta_a: float | None = None, l_over_d: float | None = None,
            mu_slider: float | None = None) -> Path:
    """Sliding probability in the (Delta-theta, P*) plane (P* on a log axis) with
    iso-probability curves, the rim model's arrest curve and the Amontons-Coulomb limit when
    theta_a is known; a phi(x) curve when the grid has one parameter."""
    fig, ax = plt.subplots(figsize=(6.0, 4.5), dpi=120)
    if set(keys) >= {"delta_theta_deg", "p_star"}:
        # iso-probability curves interpolated in (Delta-theta, log10 P*): the axis is drawn in
        # log10 P* with ticks labelled in P*
        grid = phi.groupby(["p_star", "delta_theta_deg"]).phi.mean().unstack()
        xs, ys = grid.columns.to_numpy(float), np.log10(grid.index.to_numpy(float))
        sc = ax.scatter(phi.delta_theta_deg, np.log10(phi.p_star), c=phi.phi, cmap="viridis",
                        vmin=0, vmax=1, s=90, edgecolors="k", zorder=3)
        if len(xs) > 1 and len(ys) > 1:
            z = np.ma.masked_invalid(grid.to_numpy(float))
            cs = ax.contour(xs, ys, z, levels=[0.2, 0.4, 0.6, 0.8], colors="k", linewidths=1.0)
            ax.clabel(cs, fmt="%.1f", fontsize=8)
        if theta_a is not None and l_over_d is not None:
            dts = np.linspace(max(0.05, xs.min()), max(xs.max(), 0.1), 100)
            arrest = [rim.arrest_p_star(theta_a - t, theta_a, l_over_d) for t in dts]
            ax.plot(dts, np.log10(arrest), "r--", lw=1.2,
                    label=f"rim arrest (paper, L/d = {l_over_d:.1f})")
            if mu_slider is not None and math.degrees(math.atan(mu_slider)) < theta_a:
                ax.axvline(theta_a - math.degrees(math.atan(mu_slider)), color="grey", ls=":",
                           label=f"Amontons-Coulomb, mu = {mu_slider:g}")
            ax.legend(fontsize=7, loc="lower right")
        ax.set_yticks(ys)  # the grid's own P* values, labelled in P*
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{10 ** v:.3g}"))
        ax.margins(0.08)
        ax.set_xlabel(r"$\Delta\theta = \theta_a - \theta$ [deg]")
        ax.set_ylabel(r"$P^* = P / \rho g d$ (log scale)")
        fig.colorbar(sc, ax=ax, label=r"sliding probability $\varphi$")
    else:
        key = keys[0]
        ax.errorbar(phi[key], phi.phi, yerr=[phi.phi - phi.phi_lo, phi.phi_hi - phi.phi],
                    fmt="o-", capsize=3)
        ax.set_xlabel(key)
        ax.set_ylabel(r"sliding probability $\varphi$")
        ax.set_ylim(-0.05, 1.05)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def write_report(root: Path) -> Path:
    store = Store(root)
    spec = json.loads((root / "study.json").read_text())
    keys = sorted(spec["grid"])
    runs = store.table(spec["scene"])
    out = root / "report"
    out.mkdir(exist_ok=True)
    phi = sliding_probability(runs, keys)
    phi.to_csv(out / "phi.csv", index=False)
    tilts = store.table("tilt")
    engine = ", ".join(sorted(set(runs.engine) | set(tilts.get("engine", []))))
    versions = ", ".join(sorted({v for v in runs.engine_version if v}))
    title = f"{spec['name']}: {spec['scene']} on {engine} ({versions}), " \
            f"{spec['repeats']} packings"
    tilts_ok = tilts[tilts.status == "ok"] if len(tilts) else tilts
    theta_a = float(tilts_ok.theta_a_deg.mean()) if len(tilts_ok) else (
        float(spec["theta_a"]) if spec["theta_a"] != "tilt" else None)
    defaults = SliderParams()
    sigma = float(spec["fixed"].get("sigma_star", defaults.sigma_star))
    mu = float(spec["fixed"].get("slider_friction", defaults.slider_friction))
    png = diagram(phi, keys, title, out / "diagram.png", theta_a, math.sqrt(sigma), mu)
    img = base64.b64encode(png.read_bytes()).decode()
    wall = float(runs.wall_s.sum() + (tilts.wall_s.sum() if len(tilts) else 0.0))
    theta = ""
    if len(tilts):
        ok = tilts[tilts.status == "ok"]
        theta = (f"<p>Avalanche angle per packing (tilt scene): "
                 f"{', '.join(f'{t:.2f}' for t in ok.theta_a_deg)} deg; mean "
                 f"{ok.theta_a_deg.mean():.2f} deg.</p>")
    failed = runs[runs.status != "ok"]
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}
</title><style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}
table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:2px 6px}}</style>
</head><body><h1>{html.escape(spec['name'])}</h1>
<p>{html.escape(title)}. Runs: {len(runs)} ({len(failed)} failed); engine time
{wall:.0f} s.</p>{theta}
<img alt="stability diagram" src="data:image/png;base64,{img}">
<h2>Sliding probability (Wilson 95 % intervals)</h2>{phi.to_html(index=False)}
<h2>Failed runs</h2>{failed[["id", "status"] + keys].to_html(index=False)
                     if len(failed) else "<p>none</p>"}
<h2>Study</h2><pre>{html.escape(json.dumps(spec, indent=1))}</pre></body></html>"""
    (out / "index.html").write_text(page)
    return out / "index.html"

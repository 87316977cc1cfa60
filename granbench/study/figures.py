"""The study figures (matplotlib Agg, one PNG each): the slider's stability diagram with P*_s,
the point-load threshold curve, the drag friction curve mu(P*) and the engine comparison."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a display

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from granbench.study import rim  # noqa: E402
from granbench.study.analysis import ANT_MASS_REF_MG, ANT_P_STAR_REF  # noqa: E402

P_LABEL = r"$P^* = P / \rho g d$"
LOG_TICKS = FuncFormatter(lambda v, _pos: f"{10 ** v:.3g}")
PLAIN = FuncFormatter(lambda v, _pos: f"{v:.3g}")


def _plain_log(axis: matplotlib.axis.Axis) -> None:
    """Log axis labelled 0.2, 0.5, 1, 2 ... instead of powers of ten."""
    axis.set_major_formatter(PLAIN)
    axis.set_minor_formatter(FuncFormatter(
        lambda v, _pos: f"{v:.3g}" if f"{v:.0e}"[0] in "25" else ""))


def _save(fig: plt.Figure, ax: plt.Axes, title: str, path: Path) -> Path:
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def ant_axis(ax: plt.Axes, p_ref: float = ANT_P_STAR_REF, m_ref_mg: float = ANT_MASS_REF_MG
             ) -> None:
    """A right-hand axis in ant mass for an axis drawn in log10 P*: m = m_ref (P*/p_ref)^3."""
    a, b = math.log10(m_ref_mg), math.log10(p_ref)
    sec = ax.secondary_yaxis("right", functions=(lambda y: a + 3 * (y - b),
                                                 lambda v: (v - a) / 3 + b))
    sec.yaxis.set_major_formatter(FuncFormatter(
        lambda v, _pos: f"{10 ** v:.0f}" if v >= 0 else f"{10 ** v:.2g}"))
    sec.set_ylabel(f"ant mass [mg] (P* ~ m^1/3, {m_ref_mg:g} mg at P* = {p_ref:g})",
                   fontsize=8)


def phi_on_union(phi: pd.DataFrame) -> pd.DataFrame:
    """phi on every P* any Delta-theta has (rows: P*, columns: Delta-theta) for the contours:
    a Delta-theta without that P* (adaptive bisection adds P* values row by row) is linearly
    interpolated in log10 P* between its own points, NaN outside them. On a full grid this is
    the points' phi itself."""
    grid = phi.groupby(["p_star", "delta_theta_deg"]).phi.mean().unstack()
    x = np.log10(grid.index.to_numpy(float))
    for dt in grid.columns:
        own = np.isin(grid.index.to_numpy(float), phi.p_star[phi.delta_theta_deg == dt])
        col = grid[dt].to_numpy(float)
        have = own & np.isfinite(col)
        if have.sum() >= 2:  # fill only the P* this Delta-theta lacks, inside its range
            fill = ~own & (x >= x[have].min()) & (x <= x[have].max())
            col = np.where(fill, np.interp(x, x[have], col[have]), col)
        grid[dt] = col
    return grid


def diagram(phi: pd.DataFrame, keys: list[str], title: str, path: Path,
            theta_a: float | None = None, l_over_d: float | None = None,
            mu_slider: float | None = None, p_s: pd.DataFrame | None = None,
            ant: bool = False) -> Path:
    """Sliding probability in the (Delta-theta, P*) plane (P* on a log axis) with
    iso-probability curves, P*_s with its interval, the rim model's arrest curve and the
    Amontons-Coulomb limit when theta_a is known, and optionally an ant-mass axis; a phi(x)
    curve when the grid has one parameter."""
    fig, ax = plt.subplots(figsize=(6.6, 5.0), dpi=120)
    if set(keys) >= {"delta_theta_deg", "p_star"}:
        # iso-probability curves interpolated in (Delta-theta, log10 P*): the axis is drawn in
        # log10 P* with ticks labelled in P*
        grid = phi_on_union(phi)
        n_note = ""
        xs, ys = grid.columns.to_numpy(float), np.log10(grid.index.to_numpy(float))
        sc = ax.scatter(phi.delta_theta_deg, np.log10(phi.p_star), c=phi.phi, cmap="viridis",
                        vmin=0, vmax=1, s=90, edgecolors="k", zorder=3)
        # each point's decided runs (n), and the runs that decide nothing: undecided (u, time
        # ran out while moving) and bed_failed (b, the bed moved by itself), ringed in red
        for r in phi.itertuples():
            y = math.log10(r.p_star)
            u, b = int(getattr(r, "undecided", 0)), int(getattr(r, "bed_failed", 0))
            note = f"{r.n}" + (f" u{u}" if u else "") + (f" b{b}" if b else "") + (
                " closed" if getattr(r, "bed_fails", False) else "")
            ax.annotate(note, (r.delta_theta_deg, y), xytext=(7, 5), textcoords="offset points",
                        fontsize=6, color="firebrick" if u or b else "black", zorder=5)
            if u or b:
                ax.scatter([r.delta_theta_deg], [y], s=170, facecolors="none",
                           edgecolors="firebrick", linewidths=1.2, zorder=4)
        n_note = ("; numbers: decided runs per point (u: undecided, b: bed failed; closed: "
                  "mostly bed failed)")
        if len(xs) > 1 and len(ys) > 1:
            z = np.ma.masked_invalid(grid.to_numpy(float))
            cs = ax.contour(xs, ys, z, levels=[0.2, 0.4, 0.6, 0.8], colors="k", linewidths=1.0)
            ax.clabel(cs, fmt="%.1f", fontsize=8)
        if p_s is not None and p_s.p_star_s.notna().any():
            s = p_s.dropna(subset=["p_star_s"])
            y = np.log10(s.p_star_s.to_numpy(float))
            lo = y - np.log10(s.p_star_s_lo.fillna(s.p_star_s).to_numpy(float))
            hi = np.log10(s.p_star_s_hi.fillna(s.p_star_s).to_numpy(float)) - y
            ax.errorbar(s.delta_theta_deg, y, yerr=[lo, hi], fmt="D", color="orange",
                        mec="k", ms=5, capsize=3, zorder=4,
                        label=r"$P^*_s$ (max. sliding, 95 % bootstrap)")
        x_lims = [xs.min(), xs.max()]
        if theta_a is not None and l_over_d is not None:
            dts = np.linspace(max(0.05, xs.min()), max(xs.max(), 0.1), 100)
            arrest = [rim.arrest_p_star(theta_a - t, theta_a, l_over_d) for t in dts]
            ax.plot(dts, np.log10(arrest), "r--", lw=1.2,
                    label=f"rim arrest (paper, L/d = {l_over_d:.1f})")
            if mu_slider is not None and math.degrees(math.atan(mu_slider)) < theta_a:
                ac = theta_a - math.degrees(math.atan(mu_slider))
                ax.axvline(ac, color="grey", ls=":", label=f"Amontons-Coulomb, mu = "
                           f"{mu_slider:g} (slides left of it)")
                x_lims.append(ac)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2,
                      frameon=False)
        if len(ys) <= 12:  # the grid's own P* values, labelled in P*
            ax.set_yticks(ys)
        ax.yaxis.set_major_formatter(LOG_TICKS)
        # explicit limits: contour's sticky edges would cut the outer markers in half
        for lim, v in ((ax.set_xlim, np.array(x_lims)), (ax.set_ylim, ys)):
            pad = 0.08 * (v.max() - v.min()) or 0.5
            lim(v.min() - pad, v.max() + pad)
        ax.set_xlabel(r"$\Delta\theta = \theta_a - \theta$ [deg]")
        ax.set_ylabel(P_LABEL + " (log scale)")
        if ant:
            ant_axis(ax)
        fig.colorbar(sc, ax=ax, label=r"sliding probability $\varphi$" + n_note,
                     pad=0.18 if ant else 0.05)
    else:
        key = keys[0]
        ax.errorbar(phi[key], phi.phi, yerr=[phi.phi - phi.phi_lo, phi.phi_hi - phi.phi],
                    fmt="o-", capsize=3)
        ax.set_xlabel(key)
        ax.set_ylabel(r"sliding probability $\varphi$")
        ax.set_ylim(-0.05, 1.05)
    return _save(fig, ax, title, path)


def threshold_figure(curve: pd.DataFrame, runs: pd.DataFrame, title: str, path: Path
                     ) -> Path:
    """Point-load threshold P* vs Delta-theta per engine: each packing (dots; not the runs
    whose layer moved before the load, bed_failed), the mean with its 95 % interval over
    packings (error bars; +- std where there is no interval), on a log P* axis."""
    fig, ax = plt.subplots(figsize=(6.0, 4.4), dpi=120)
    ok = runs[(runs.status == "ok")]
    if "outcome" in ok:
        ok = ok[ok.outcome != "bed_failed"]
    p = pd.to_numeric(ok.get("p_star", pd.Series(np.nan, index=ok.index)), errors="coerce")
    ok = ok.assign(p_star=p)[np.isfinite(p) & (p > 0)]
    for i, (engine, c) in enumerate(curve.groupby("engine", sort=True)):
        e = ok[ok.engine == engine]
        ax.plot(e.delta_theta_deg, e.p_star, ".", color=f"C{i}", alpha=0.5)
        c = c.dropna(subset=["p_star_mean"])
        up = (c.p_star_hi - c.p_star_mean).fillna(c.p_star_std) if "p_star_hi" in c else \
            c.p_star_std
        down = (c.p_star_mean - c.p_star_lo).fillna(c.p_star_std) if "p_star_lo" in c else \
            c.p_star_std
        down = np.minimum(down, c.p_star_mean * 0.999)  # a log axis stays above 0
        ax.errorbar(c.delta_theta_deg, c.p_star_mean, yerr=[down, up], fmt="o-", capsize=3,
                    color=f"C{i}", label=f"{engine}: mean, 95 % interval (dots: packings)")
    ax.set_yscale("log")
    _plain_log(ax.yaxis)
    ax.set_xlabel(r"$\Delta\theta = \theta_a - \theta$ [deg]")
    ax.set_ylabel("threshold " + P_LABEL)
    ax.legend(fontsize=7)
    return _save(fig, ax, title, path)


def mu_figure(curve: pd.DataFrame, title: str, path: Path,
              minima: dict[str, tuple[float, float]] | None = None) -> Path:
    """Drag friction coefficient mu vs P* (log axis) per engine with its spread and minimum."""
    fig, ax = plt.subplots(figsize=(6.0, 5.4), dpi=120)
    for i, (engine, c) in enumerate(curve.groupby("engine", sort=True)):
        c = c.dropna(subset=["mu_mean"])
        err = np.vstack([(c.mu_mean - c.mu_lo).fillna(0.0), (c.mu_hi - c.mu_mean).fillna(0.0)])
        ax.errorbar(c.p_star, c.mu_mean, yerr=err, fmt="o-", capsize=3, color=f"C{i}",
                    label=f"{engine}: $\\mu$ (mean, 95 % interval over packings)")
        one = c[c.n < 2]  # a single packing has no interval: drawn hollow, not as exact
        if len(one):
            ax.plot(one.p_star, one.mu_mean, "o", color="white", mec=f"C{i}", ms=7,
                    label=f"{engine}: one packing (no interval)")
        p_min = (minima or {}).get(engine, (math.nan, math.nan))[0]
        if math.isfinite(p_min):
            ax.axvline(p_min, color=f"C{i}", ls="--", lw=1,
                       label=f"{engine}: minimum at P* = {p_min:.2g}")
    ax.axvline(ANT_P_STAR_REF, color="grey", ls=":", label="paper: minimum near P* = 0.6")
    ax.set_xscale("log")
    _plain_log(ax.xaxis)
    ax.set_xlabel(P_LABEL)
    ax.set_ylabel(r"friction coefficient $\mu$")
    # below the axes: inside, it hides the heavy end, where the curve rises
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1)
    return _save(fig, ax, title, path)


def compare_figure(points: pd.DataFrame, keys: list[str], value: str, title: str,
                   path: Path) -> Path:
    """One panel per value of the first non-P* key (e.g. Delta-theta): `value` per engine
    against the last key (P* on a log axis when it is P*), error bars from the `_lo`/`_hi`
    columns; points where the engines disagree are ringed in red."""
    x_key = "p_star" if "p_star" in keys else keys[-1]
    panel_keys = [k for k in keys if k != x_key]
    groups = list(points.groupby(panel_keys, sort=True)) if panel_keys else [((), points)]
    n = len(groups)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.8 * rows + 0.4), dpi=110,
                             squeeze=False)
    for ax, (label, g) in zip(axes.flat, groups, strict=False):
        for i, (engine, e) in enumerate(g.groupby("engine", sort=True)):
            e = e.sort_values(x_key)
            y = e[value].to_numpy(float)
            err = [y - e[f"{value}_lo"].to_numpy(float), e[f"{value}_hi"].to_numpy(float) - y]
            ax.errorbar(e[x_key].to_numpy(float) * (1 + 0.04 * i), y, yerr=err, fmt="o-",
                        capsize=2, ms=4, label=engine)
        bad = g[~g.agree.astype(bool)] if "agree" in g else g.iloc[:0]
        ax.plot(bad[x_key], bad[value], "o", mfc="none", mec="red", ms=11, mew=1.5)
        if x_key == "p_star":
            ax.set_xscale("log")
        values = label if isinstance(label, tuple) else (label,)
        ax.set_title(", ".join(f"{k} = {v:g}" for k, v in zip(panel_keys, values,
                                                              strict=True)), fontsize=8)
        ax.set_xlabel(x_key, fontsize=8)
        ax.set_ylabel(value, fontsize=8)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path

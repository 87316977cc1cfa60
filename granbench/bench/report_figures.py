"""Figures of the benchmark report drawn from the JSON files: the scene-level error against
cost (scene_accuracy.json) and, when accuracy.png is missing, the contact-level one."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from granbench.bench.report_tables import same

FLOOR = 1e-4  # a zero error (the reference against itself) cannot go on a log axis


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def scene_accuracy_figure(doc: dict[str, Any], path: Path) -> Path:
    """Relative error vs wall time per run, one panel per (scene, quantity, engine), one curve
    per knob; stars: the knob's Pareto front, rings: its cheapest good value."""
    plt = _pyplot()
    from matplotlib.ticker import FuncFormatter

    target = float(doc.get("target", 0.01))
    panels: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for s in doc["summary"]:
        panels.setdefault((s["scene"], s["quantity"], s["engine"]), []).append(s)
    n = max(len(panels), 1)
    cols = min(n, 2)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 4.2 * rows), squeeze=False)
    for ax, ((scene, quantity, engine), knobs) in zip(axes.flat, panels.items(), strict=False):
        for s in knobs:
            pts = sorted((p for p in s["points"] if p.get("rel_error") is not None
                          and p.get("wall_s")), key=lambda p: p["wall_s"])
            if not pts:
                continue
            x = [p["wall_s"] for p in pts]
            y = [max(p["rel_error"], FLOOR) for p in pts]
            err = [p.get("rel_sem") or 0.0 for p in pts]
            line = ax.errorbar(x, y, yerr=err, fmt="o-", ms=4, capsize=2, label=s["knob"])
            colour = line[0].get_color()
            for p, xi, yi in zip(pts, x, y, strict=True):
                if any(same(p["value"], v) for v in s.get("pareto_values", [])):
                    ax.plot(xi, yi, "k*", ms=9, zorder=3)
                if same(p["value"], s.get("cheapest_value")):
                    ax.plot(xi, yi, "o", ms=13, color=colour, mfc="none", zorder=3)
                ax.annotate(f"{p['value']:g}" if isinstance(p["value"], (int, float))
                            else str(p["value"]), (xi, yi), fontsize=6,
                            xytext=(3, 3), textcoords="offset points")
        ax.axhline(target, color="grey", ls=":", label=f"{100 * target:g} %")
        ax.set(xscale="log", yscale="log", xlabel="wall time per run [s]",
               ylabel="|error| / reference value", title=f"{scene}: {quantity} [{engine}]")
        # plain numbers: a narrow log range otherwise labels its minor ticks as 2.2x10^1
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_axis_off()
    fig.suptitle(f"scene-level error vs cost (stars: Pareto front, rings: cheapest value; "
                 f"errors below {FLOOR:g} drawn at {FLOOR:g}; bars: 1 SE)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def accuracy_figure(doc: dict[str, Any], path: Path) -> Path:
    """The contact-level figure of `granbench bench accuracy`, redrawn from accuracy.json."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    for s in doc["summary"]:
        g = sorted((r for r in doc["rows"] if r["engine"] == s["engine"]
                    and r["item"] == s["item"] and r.get("error") is not None
                    and r["error"] == r["error"]), key=lambda r: r["wall_s"])
        if not g:
            continue
        ax.loglog([r["wall_s"] for r in g], [max(r["error"], 1e-9) for r in g], "o-", ms=4,
                  label=f"{s['engine']} {s['item']}")
        on = [r for r in g if r["fraction"] in s.get("pareto_fractions", [])]
        ax.loglog([r["wall_s"] for r in on], [max(r["error"], 1e-9) for r in on], "k*", ms=7)
    ax.axhline(float(doc.get("target", 0.01)), color="grey", ls=":", label="target")
    ax.set(xlabel="wall time per run [s]", ylabel="largest relative error",
           title="contact-level error vs cost, dt / t_c swept (stars: Pareto front)")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path

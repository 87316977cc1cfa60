"""Run time against error for the contact-level quantities: the verification impacts swept over
the time step.

Each item is a verification case with an analytic answer (granbench.verify.suite): the Hertz
pair of Chung & Ooi's test 1 (max overlap, max force, contact time) and wall impacts with
restitution e = 0.4 (Hertz and linear). For every engine and every dt / t_c in FRACTIONS the
error is the largest relative error over the item's checked quantities, against the analytic
value (exact: no converged run is needed as the reference), and the cost is the run's wall
time. Per item and engine: the cheapest fraction that reaches 1 %, and the Pareto front
(no other setting both cheaper and more accurate).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from granbench.engines.base import Engine
from granbench.pipeline import run_case
from granbench.verify import suite
from granbench.verify.cases import ImpactParams

FRACTIONS = (0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001, 0.0005)
QUICK_FRACTIONS = (0.05, 0.002)
TARGET = 0.01


def items() -> list[suite.Item]:
    """co1 (Hertz pair, elastic) and restitution e = 0.4 on a wall, Hertz and linear."""
    glass = suite.GLASS
    out = []
    p1 = ImpactParams(geometry="pair", **glass, speed_m_s=10.0)
    out.append(suite.Item("co1-hertz-pair", "impact", p1, suite._elastic(p1)))
    for model in ("hertz", "hooke"):
        p = ImpactParams(geometry="wall", model=model, **glass, speed_m_s=1.0, restitution=0.4)
        out.append(suite.Item(f"co3-{model}-e0.40", "impact", p,
                              (suite.Check("restitution", suite._const(0.4), TARGET),)))
    return out


def run_point(engine: Engine, item: suite.Item, fraction: float, work: Path
              ) -> dict[str, Any]:
    p = dataclasses.replace(item.params, timestep_fraction=fraction)
    it = dataclasses.replace(item, params=p)
    context, inputs = suite.context_for(it)
    rundir = work / engine.name / item.name / f"{fraction:g}"
    result, tables = run_case(engine, it.case, context, rundir, 300.0,
                              params=dataclasses.asdict(p), inputs=inputs)
    row: dict[str, Any] = {"engine": engine.name, "item": item.name, "fraction": fraction,
                           "status": result.status.value, "wall_s": result.wall_s,
                           "error": math.nan}
    if result.ok:
        measured = suite.measure_item(it, tables)
        errors = []
        for check in it.checks:
            expected = check.expected(measured)
            errors.append(abs(measured[check.quantity] - expected) / abs(expected))
            row[check.quantity] = measured[check.quantity]
        row["error"] = max(errors)
    return row


# Wall times closer than this (relative) are one cost: at these sizes a run's wall time is the
# engine's launch, which scatters by +-15 % between runs on this shared machine; without the
# band that noise would pick the "cheapest" step at random.
WALL_TIE = 0.2


def _cheaper(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return a["wall_s"] * (1.0 + WALL_TIE) < b["wall_s"]


def pareto(rows: list[dict[str, Any]]) -> list[float]:
    """Fractions on the Pareto front of (wall time, error): none both cheaper (beyond the
    noise band WALL_TIE) and better."""
    ok = [r for r in rows if r["error"] == r["error"]]
    front = []
    for r in ok:
        if not any(_cheaper(o, r) and o["error"] < r["error"] for o in ok):
            front.append(r["fraction"])
    return sorted(front)


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    keys = sorted({(r["engine"], r["item"]) for r in rows})
    for engine, item in keys:
        group = [r for r in rows if (r["engine"], r["item"]) == (engine, item)]
        good = [r for r in group if r["error"] == r["error"] and r["error"] <= TARGET]
        cheapest = None
        if good:  # the least wall time; within its noise band, the coarsest step
            least = min(r["wall_s"] for r in good)
            tied = [r for r in good if r["wall_s"] <= least * (1.0 + WALL_TIE)]
            cheapest = max(tied, key=lambda r: r["fraction"])
        out.append({"engine": engine, "item": item, "pareto_fractions": pareto(group),
                    "cheapest_1pct_fraction": cheapest["fraction"] if cheapest else None,
                    "cheapest_1pct_wall_s": cheapest["wall_s"] if cheapest else None,
                    "cheapest_1pct_error": cheapest["error"] if cheapest else None,
                    "coarsest_1pct_fraction": max((r["fraction"] for r in good),
                                                  default=None)})
    return out


def sweep(engines: list[Engine], size: str, work: Path, log) -> dict[str, Any]:
    fractions = QUICK_FRACTIONS if size == "quick" else FRACTIONS
    rows = []
    for engine in engines:
        for item in items():
            for f in fractions:
                rows.append(run_point(engine, item, f, work))
                r = rows[-1]
                log(f"accuracy {engine.name} {item.name} dt/t_c {f:g}: {r['status']} error "
                    f"{r['error']:.3g} in {r['wall_s']:.2f} s")
    return {"configuration": size, "target": TARGET, "rows": rows, "summary": summarise(rows)}


def write(out: Path, doc: dict[str, Any]) -> list[Path]:
    """accuracy.csv, accuracy.json and accuracy.png (error vs wall time, fronts marked)."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    out.mkdir(parents=True, exist_ok=True)
    table = pd.DataFrame(doc["rows"])
    paths = [out / "accuracy.csv", out / "accuracy.json", out / "accuracy.png"]
    table.to_csv(paths[0], index=False)
    paths[1].write_text(json.dumps(doc, indent=1, default=str))
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    for (engine, item), g in table.groupby(["engine", "item"]):
        g = g.sort_values("wall_s")
        ax.loglog(g.wall_s, g.error.clip(lower=1e-9), "o-", ms=4, label=f"{engine} {item}")
        front = next(s["pareto_fractions"] for s in doc["summary"]
                     if s["engine"] == engine and s["item"] == item)
        on = g[g.fraction.isin(front)]
        ax.loglog(on.wall_s, on.error.clip(lower=1e-9), "k*", ms=7)
    ax.axhline(TARGET, color="grey", ls=":", label="1 %")
    ax.set_xlabel("wall time per run [s]")
    ax.set_ylabel("largest relative error")
    ax.set_title("contact-level error vs cost, dt / t_c swept (stars: Pareto front)")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(paths[2])
    plt.close(fig)
    return paths

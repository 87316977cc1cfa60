"""Writing the benchmark results: CSV (one row per run), JSON (summaries) and a PNG."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd


def _clean(value: Any) -> Any:
    """JSON without NaN: NaN and inf become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def write_json(path: Path, doc: dict[str, Any]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_clean(doc), indent=1, default=str) + "\n")
    return path


def write_stability(outdir: Path, doc: dict[str, Any]) -> list[Path]:
    """stability.csv (every sweep run), stability.json (everything), stability.png."""
    outdir.mkdir(parents=True, exist_ok=True)
    rows = [pt for key in ("box", "gas") for sweep in doc.get(key, []) for pt in sweep["points"]]
    csv = outdir / "stability.csv"
    pd.DataFrame(rows).to_csv(csv, index=False)
    paths = [csv, write_json(outdir / "stability.json", doc)]
    paths.append(plot(outdir / "stability.png", doc))
    return paths


def plot(path: Path, doc: dict[str, Any]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 8.5))
    a = ax[0, 0]
    for sweep in doc.get("box", []):
        s = sweep["summary"]
        pts = pd.DataFrame(sweep["points"]).sort_values("fraction")
        ok = pts[pts.status == "ok"]
        label = f"{s['engine']} {s['model']}"
        line = a.plot(ok.fraction, ok.ke_growth.clip(lower=1e-3), "o-", ms=3, label=label)[0]
        bad = pts[pts.status != "ok"]
        a.plot(bad.fraction, [1e6] * len(bad), "x", color=line.get_color())
        if s.get("network_dt_c_s"):
            a.axvline(s["network_dt_c_s"] / s["rayleigh_s"], color=line.get_color(), ls=":",
                      lw=0.8)
    a.set(xscale="log", yscale="log", xlabel="dt / Rayleigh step",
          ylabel="KE growth (x at top: not ok)", title="packed box: class and KE growth; "
          "dotted: network dt_c")
    a.legend(fontsize=7)
    a = ax[0, 1]
    for sweep in doc.get("gas", []):
        s = sweep["summary"]
        pts = pd.DataFrame(sweep["points"]).sort_values("fraction")
        ok = pts[pts.status == "ok"]
        exp = s.get("drift_exponent")
        a.plot(ok.fraction, ok.energy_error, "o-", ms=3,
               label=f"{s['engine']} (slope {exp:.2f})" if exp else s["engine"])
    a.set(xscale="log", yscale="log", xlabel="dt / Hertz contact time",
          ylabel="max |E/E0 - 1|", title="elastic gas: energy drift")
    a.legend(fontsize=7)
    a = ax[1, 0]
    for sweep in doc.get("stiffness", []):
        rows = pd.DataFrame(sweep["rows"])
        if "max_overlap_d" in rows:
            a.plot(rows.young_pa, rows.max_overlap_d, "o", ms=4,
                   label=f"{sweep['summary']['engine']} max")
    if doc.get("stiffness"):
        rows = pd.DataFrame(doc["stiffness"][0]["rows"])
        a.plot(rows.young_pa, rows.expected_max_overlap_d, "k-", lw=0.8, label="analytic max")
        a.plot(rows.young_pa, rows.expected_mean_overlap_d, "k--", lw=0.8,
               label="analytic mean")
    a.axhline(0.01, color="r", lw=0.8)
    a.set(xscale="log", yscale="log", xlabel="E [Pa]", ylabel="overlap / d",
          title="resting column: overlap vs E (red: 1 % d)")
    a.legend(fontsize=7)
    a = ax[1, 1]
    for mem in doc.get("memory", []):
        rows = pd.DataFrame(mem["rows"])
        rows = rows[rows.status == "ok"]
        if len(rows):
            a.plot(rows.n_grains, rows.peak_rss_bytes / 2**20, "o-", ms=4,
                   label=mem["summary"]["engine"])
    a.set(xscale="log", yscale="log", xlabel="grains", ylabel="peak RSS [MiB]",
          title="memory of one bed run")
    a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

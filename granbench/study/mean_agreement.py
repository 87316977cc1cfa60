"""Do the engines agree on a measured quantity (drag mu, point-load threshold P*) over the whole
grid at once?

Per point the engines are compared by Welch's t test on a handful of packings, which detects
only large differences. Over the grid, one linear model of every decided run's value

    value = a_point + c_e + noise           (statsmodels OLS, one level per grid point)

with one offset c_e per engine but the baseline: an F test of all engine offsets (the engines
agree when p >= 0.05), and each offset with its 95 % interval, in the quantity's units. The
offset is the same at every point by construction; a P*-dependent difference shows as a poor
fit, not as an offset. Runs on one bed are not independent of each other, so the intervals are
also given with a covariance clustered by bed (engine and packing), from 10 beds on.

On paired beds (one engine poured every packing for all: records' bed_engine) packing k is
one bed for every engine, and the model gets a level per packing as well,

    value = a_point + b_packing + c_e + noise

so that the bed-to-bed spread leaves the offsets' intervals; the clusters are then the
packings.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
import statsmodels.api as sm

MIN_CLUSTERS = 10


def paired_beds(runs: pd.DataFrame) -> bool:
    """Every run of every engine started from a bed one engine poured (bed_engine)."""
    if "bed_engine" not in runs or runs.engine.nunique() < 2:
        return False
    poured = runs.bed_engine.dropna()
    return len(poured) == len(runs) and poured.nunique() == 1


def mean_grid_test(runs: pd.DataFrame, keys: list[str], value: str,
                   baseline: str | None = None, alpha: float = 0.05,
                   paired: bool = False) -> pd.DataFrame:
    """One row per engine but the baseline: offset (value units) with model and bed-robust
    95 % intervals, its p-value, and the F test of all offsets (f_stat, f_p, agree). Empty
    with one engine or too few runs. `runs`: the decided runs, with `engine`, `seed`, the
    point keys and `value`. `paired`: the engines share each packing's bed (a level per
    packing; `packing_term` says so in the rows)."""
    df = runs[np.isfinite(pd.to_numeric(runs[value], errors="coerce"))].copy()
    engines = sorted(df.engine.unique())
    if len(engines) < 2:
        return pd.DataFrame()
    base = baseline if baseline in engines else engines[0]
    others = [e for e in engines if e != base]
    point = df[keys].astype(str).agg("|".join, axis=1)
    levels = sorted(point.unique())
    seeds = sorted(df["seed"].unique())[1:] if paired else []  # the first: in a_point
    x = np.column_stack([(point == lv).to_numpy(float) for lv in levels]
                        + [(df.engine == e).to_numpy(float) for e in others]
                        + [(df["seed"] == s).to_numpy(float) for s in seeds])
    y = df[value].to_numpy(float)
    if len(y) <= x.shape[1]:
        return pd.DataFrame()
    fit = sm.OLS(y, x).fit()
    k = len(levels)
    restriction = np.zeros((len(others), x.shape[1]))
    for i in range(len(others)):
        restriction[i, k + i] = 1.0
    f = fit.f_test(restriction)
    bed_of = df["seed"].astype(str) if paired else df.engine.astype(str) + "#" + df[
        "seed"].astype(str)
    beds = pd.factorize(bed_of)[0]
    robust = None
    if beds.max() + 1 >= MIN_CLUSTERS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            robust = sm.OLS(y, x).fit(cov_type="cluster", cov_kwds={"groups": beds})
    ci = fit.conf_int(alpha)
    rows = []
    for i, e in enumerate(others):
        j = k + i
        row = {"engine": e, "baseline": base, "offset": float(fit.params[j]),
               "offset_lo": float(ci[j, 0]), "offset_hi": float(ci[j, 1]),
               "offset_p": float(fit.pvalues[j]), "robust_lo": math.nan,
               "robust_hi": math.nan, "n_runs": int(len(y)), "n_beds": int(beds.max() + 1),
               "residual_sd": float(np.sqrt(fit.scale)),
               "f_stat": float(np.squeeze(f.fvalue)), "f_df": len(others),
               "f_p": float(np.squeeze(f.pvalue)),
               "agree": bool(float(np.squeeze(f.pvalue)) >= alpha)}
        if paired:  # only then: the committed tables of unpaired studies keep their columns
            row["packing_term"] = True
        if robust is not None:
            rci = robust.conf_int(alpha)
            row.update(robust_lo=float(rci[j, 0]), robust_hi=float(rci[j, 1]))
        rows.append(row)
    return pd.DataFrame(rows)


def mean_sentence(g: pd.DataFrame, value: str) -> str:
    r = g.iloc[0]
    verdict = "agree" if r.agree else "disagree"
    offsets = "; ".join(f"{e.engine} - {e.baseline}: {e.offset:+.3g} [{e.offset_lo:+.3g}, "
                        f"{e.offset_hi:+.3g}]" for e in g.itertuples())
    terms = "point + packing + engine offset" if g.get("packing_term") is not None \
        else "point + engine offset"
    return (f"Whole grid, {int(r.n_runs)} decided runs on {int(r.n_beds)} beds, {value} = "
            f"{terms} (OLS): F test of the offsets F = {r.f_stat:.2f} "
            f"(df {int(r.f_df)}), p = {r.f_p:.3g}: the engines {verdict} at alpha 0.05. "
            f"Offsets (95 %): {offsets}; residual sd {r.residual_sd:.3g}.")

"""The tables of the benchmark report (granbench.bench.html_report), one function per results
file: JSON document in, pandas tables out. Values are copied from the files unchanged (only
fractions become percentages and sums of listed times are taken), so the page and its CSVs show
exactly what the benchmarks measured."""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

COST_TARGET = 1.5  # the shipped default may cost at most 1.5x the cheapest good setting


def _num(v: Any) -> float:
    return math.nan if v is None else float(v)


def _fmt(v: Any, spec: str = ".2f") -> str:
    """A number inside a sentence ('n/a' for null)."""
    return "n/a" if v is None or v != v else format(v, spec)


def _load(values: Any) -> str:
    """os.getloadavg() triple as '5.0 / 6.3 / 8.6' (1, 5, 15 min)."""
    if not values:
        return "not recorded (run unfinished?)"
    return " / ".join(f"{float(v):.1f}" for v in values)


def headline_row(what: str, engine: str, case: str, value: Any, unit: str, target: str = "",
                 outcome: str = "", detail: str = "", file: str = "") -> dict[str, Any]:
    return {"what": what, "engine": engine, "case": case, "value": _num(value), "unit": unit,
            "target": target, "outcome": outcome, "detail": detail, "file": file}


# --- overhead.json -------------------------------------------------------------------------

def overhead_table(doc: dict[str, Any]) -> pd.DataFrame:
    rows = []
    for e in doc["engines"]:
        row: dict[str, Any] = {"engine": e["engine"], "case": e.get("case"),
                               "steps": e.get("steps"), "repeats": e.get("repeats"),
                               "all_ok": e.get("all_ok")}
        for step, sec in e["median_s"].items():
            row[f"median_{step}_s"] = _num(sec)
        row.update({"bare_engine_s": _num(e.get("bare_engine_s")),
                    "own_steps_s": _num(e.get("own_steps_s")),
                    "fixed_cost_s": _num(e["fixed_cost_s"]),
                    "pct_of_this_run": 100 * _num(e.get("fraction_of_this_run")),
                    "pct_of_30s_run": 100 * _num(e["fraction_of_30s_run"]),
                    "own_steps_pct_of_30s_run":
                        100 * _num(e.get("own_steps_fraction_of_30s_run")),
                    "target_pct": 100 * _num(e.get("target")),
                    "meets_target": e.get("meets_target")})
        rows.append(row)
    return pd.DataFrame(rows)


def overhead_headline(doc: dict[str, Any], file: str) -> list[dict[str, Any]]:
    out = []
    for e in doc["engines"]:
        target = e.get("target")
        out.append(headline_row(
            f"wrapper overhead, share of a {_fmt(e.get('typical_run_s'), 'g')} s run",
            e["engine"], f"{e.get('case')}, {e.get('steps')} steps",
            100 * _num(e["fraction_of_30s_run"]), "%",
            f"<= {_fmt(100 * target if target is not None else None, 'g')} %",
            {True: "meets", False: "misses"}.get(e.get("meets_target"), ""),
            f"fixed cost {_fmt(1000 * _num(e['fixed_cost_s']), '.0f')} ms per run", file))
    return out


# --- stability.json ------------------------------------------------------------------------

def stability_tables(doc: dict[str, Any]) -> dict[str, pd.DataFrame]:
    """One table per part (box, gas, column, memory, long run), in the file's units."""
    box = []
    for sweep in doc.get("box", []):
        s = sweep["summary"]
        ray = _num(s["rayleigh_s"])
        ok = [p for p in sweep.get("points", []) if p.get("status") == "ok"
              and p.get("ke_growth") is not None]
        box.append({"engine": s["engine"], "model": s["model"], "grains": s.get("n_grains"),
                    "largest ok [dt_R]": _num(s["largest_ok_fraction"]),
                    "first unstable [dt_R]": _num(s.get("smallest_failed_fraction")),
                    "critical, damped [dt_R]": _num(s.get("network_dt_c_s")) / ray,
                    "critical, undamped [dt_R]": _num(s.get("network_dt_c_undamped_s")) / ray,
                    "ok / critical": _num(s.get("ratio_to_network")),
                    "ok / undamped": _num(s.get("ratio_to_network_undamped")),
                    "largest quiet [dt_R]": _num(s.get("largest_quiet_fraction")),
                    "max KE growth of ok runs": max((_num(p["ke_growth"]) for p in ok),
                                                    default=math.nan),
                    "suspect runs": len(s.get("suspect", []))})
    gas = []
    for sweep in doc.get("gas", []):
        s = sweep["summary"]
        # the README quotes the drift at t_c/50
        at50 = [p.get("energy_error") for p in sweep.get("points", [])
                if p.get("status") == "ok" and math.isclose(_num(p["fraction"]), 0.02)]
        gas.append({"engine": s["engine"], "grains": s.get("n_grains"),
                    "drift exponent": _num(s.get("drift_exponent")),
                    "fit points": s.get("fit_points"),
                    "drift at t_c/50": _num(at50[0]) if at50 else math.nan,
                    "largest ok [t_c]": _num(s.get("largest_ok_fraction")),
                    "first unstable [t_c]": _num(s.get("smallest_failed_fraction")),
                    "pair critical [t_c]": _num(s.get("pair_dt_c_fraction")),
                    "ok / pair critical": _num(s.get("ratio_to_pair")),
                    "suspect runs": len(s.get("suspect", []))})
    column = [{"engine": s["engine"], "spheres": s.get("n_spheres"),
               "E at max overlap 1 % d [Pa]": _num(s.get("young_at_1pct_max")),
               "expected [Pa]": _num(s.get("young_at_1pct_max_expected")),
               "E at mean overlap 1 % d [Pa]": _num(s.get("young_at_1pct_mean")),
               "expected (mean) [Pa]": _num(s.get("young_at_1pct_mean_expected")),
               "worst overlap rel. error": _num(s.get("worst_overlap_rel_error"))}
              for s in (x["summary"] for x in doc.get("stiffness", []))]
    memory = [{"engine": s["engine"], "grains measured": " ".join(map(str, s.get("sizes", []))),
               "bytes per grain": _num(s.get("bytes_per_grain")),
               "base [MiB]": _num(s.get("base_bytes")) / 2**20,
               "grains in 2 GiB (extrapolated)": s.get("grains_at_2gib_extrapolated")}
              for s in (x["summary"] for x in doc.get("memory", []))]
    long = [{"engine": r["engine"], "case": r.get("case"), "steps": r.get("steps"),
             "status": r.get("status"), "grains": r.get("n_grains"),
             "dt [t_c]": _num(r.get("dt_fraction_of_contact_time")),
             "max |E/E0 - 1|": _num(r.get("energy_drift_max")),
             "E/E0 - 1 at end": _num(r.get("energy_drift_end")),
             "wall [s]": _num(r.get("wall_s"))} for r in doc.get("long_run", [])]
    parts = {"packed box: timestep sweep": box, "elastic gas: energy drift": gas,
             "resting column: overlap vs E": column, "memory per grain": memory,
             "long gas run": long}
    return {k: pd.DataFrame(v) for k, v in parts.items() if v}


def stability_long(tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """All parts in one tidy CSV: part, engine, model, quantity, value."""
    parts = []
    for part, t in tables.items():
        ids = [c for c in ("engine", "model") if c in t]
        m = t.melt(id_vars=ids, var_name="quantity", value_name="value")
        parts.append(m.assign(part=part))
    df = pd.concat(parts, ignore_index=True)
    if "model" not in df:
        df["model"] = None
    return df[["part", "engine", "model", "quantity", "value"]]


def stability_headline(doc: dict[str, Any], file: str) -> list[dict[str, Any]]:
    out = []
    for sweep in doc.get("box", []):
        s = sweep["summary"]
        crit = _num(s.get("network_dt_c_s")) / _num(s["rayleigh_s"])
        out.append(headline_row(
            "largest stable dt / critical dt (damped contact network)", s["engine"],
            f"{s['model']}, {s.get('n_grains')}-grain box", s.get("ratio_to_network"), "",
            "", "",
            f"ok up to {_fmt(s['largest_ok_fraction'], '.3f')}, unstable from "
            f"{_fmt(s.get('smallest_failed_fraction'), '.3f')}, critical {crit:.3f} dt_R",
            file))
    return out


# --- accuracy.json (contact level) ---------------------------------------------------------

def accuracy_table(doc: dict[str, Any]) -> pd.DataFrame:
    rows = pd.DataFrame(doc["rows"])
    out = []
    for s in doc["summary"]:
        g = rows[(rows.engine == s["engine"]) & (rows["item"] == s["item"])]
        out.append({"engine": s["engine"], "item": s["item"],
                    "cheapest 1 % dt/t_c": _num(s.get("cheapest_1pct_fraction")),
                    "its wall [s]": _num(s.get("cheapest_1pct_wall_s")),
                    "its error": _num(s.get("cheapest_1pct_error")),
                    "coarsest 1 % dt/t_c": _num(s.get("coarsest_1pct_fraction")),
                    "Pareto dt/t_c": " ".join(f"{f:g}" for f in s.get("pareto_fractions", [])),
                    "runs ok / all": f"{int((g.status == 'ok').sum())} / {len(g)}",
                    "wall min [s]": _num(g.wall_s.min()), "wall max [s]": _num(g.wall_s.max())})
    return pd.DataFrame(out)


# --- scene_accuracy.json -------------------------------------------------------------------

KNOB_KEYS = ("scene", "quantity", "engine", "knob")


def scene_accuracy_tables(doc: dict[str, Any]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(one row per knob, one row per knob value); the second is the CSV."""
    knobs, points = [], []
    for s in doc["summary"]:
        key = {k: s[k] for k in KNOB_KEYS}
        knob = {**key, "paired": s.get("paired"), "default": s.get("default"),
                "reference": s.get("reference"), "reference_value": _num(s["reference_value"]),
                "reference_sem": _num(s.get("reference_sem")), "rule": s.get("rule"),
                "cheapest_value": s.get("cheapest_value"),
                "cheapest_wall_s": _num(s.get("cheapest_wall_s")),
                "default_wall_s": _num(s.get("default_wall_s")),
                "default_cost_ratio": _num(s.get("default_cost_ratio")),
                "meets_target": s.get("meets_target"),
                "pareto_values": " ".join(f"{v:g}" for v in s.get("pareto_values", []))}
        knobs.append(knob)
        knob["default_good"] = s.get("default_good")
        pareto = s.get("pareto_values", [])
        for p in s["points"]:
            v = p["value"]
            row = {**key, "value": v, "is_default": same(v, s.get("default")),
                   "is_reference": same(v, s.get("reference")),
                   "n_ok": p.get("n_ok"), "n_failed": p.get("n_failed"),
                   "mean": _num(p.get("mean")), "error": _num(p.get("error")),
                   "rel_error": _num(p.get("rel_error")), "rel_sem": _num(p.get("rel_sem")),
                   "resolution": _num(p.get("resolution")), "wall_s": _num(p.get("wall_s")),
                   "on_pareto": any(same(v, q) for q in pareto),
                   "cheapest": same(v, s.get("cheapest_value"))}
            # whatever else the benchmark records per point (n_nan, statuses, ...), as is
            for k, x in p.items():
                if k not in row:
                    row[k] = (", ".join(f"{a} {b}" for a, b in x.items())
                              if isinstance(x, dict) else x)
            row.update({"reference_value": knob["reference_value"], "rule": s.get("rule"),
                        "default_cost_ratio": knob["default_cost_ratio"],
                        "meets_target": s.get("meets_target")})
            points.append(row)
    return pd.DataFrame(knobs), pd.DataFrame(points)


def same(a: Any, b: Any) -> bool:
    """Knob values compare as numbers when they are numbers (0.1 from JSON vs 0.1)."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-15)
    return a == b


# --- scenes*.json (scene_bench.py) ---------------------------------------------------------

def size_label(doc: dict[str, Any]) -> str:
    base = doc.get("base") or {}
    dims = [base.get(k) for k in ("length_d", "width_d", "depth_d")]
    if all(isinstance(d, (int, float)) for d in dims):
        return f"{doc.get('sizes')} bed {dims[0]:g} x {dims[1]:g} x {dims[2]:g} d"
    return f"{doc.get('sizes')} size"


def scene_steps(entry: dict[str, Any]) -> list[tuple[str, Any, str]]:
    """(step, wall time [s], outcome) of one engine's entry, in the order they ran."""
    out: list[tuple[str, Any, str]] = []
    if b := entry.get("bed"):
        out.append(("bed: pour, settle, level, relax", b["pour_s"],
                    f"{b.get('n_grains')} grains, packing fraction "
                    f"{_fmt(b.get('packing_fraction'), '.3f')}"))
        out.append(("bed: reuse from the cache", b["reuse_s"], "the same bed"))
    if t := entry.get("tilt"):
        out.append(("tilt, stopped at the avalanche", t["early_stop_s"],
                    f"theta_a {_fmt(t.get('theta_a_deg'))} deg"))
        if "full_sweep_s" in t:
            out.append((f"tilt, full sweep to {_fmt(t.get('theta_max_deg'), 'g')} deg",
                        t["full_sweep_s"],
                        f"theta_a {_fmt(t.get('full_sweep_theta_a_deg'))} deg"))
    if s := entry.get("slider"):
        out.append(("slider, early stop", s["early_stop_s"],
                    f"{s.get('outcome')}, {_fmt(s.get('distance_d'))} d, "
                    f"{_fmt(s.get('followed_s'))} s followed"))
        if "fixed_s" in s:
            out.append(("slider, fixed duration", s["fixed_s"],
                        f"{s.get('fixed_outcome')}, {_fmt(s.get('fixed_followed_s'))} s "
                        "followed"))
    if f := entry.get("frozen_deep"):
        for key, what in (("mobile", "all grains mobile"),
                          ("frozen", f"grains below {_fmt(f.get('mobile_depth_d'), 'g')} d "
                                     "frozen")):
            m, sem = f[key]["mean_sem"]
            n = len(f[key]["tilt_s"])
            out.append((f"tilt, {what}, {n} packings (sum)", sum(f[key]["tilt_s"]),
                        f"theta_a {_fmt(m)} +- {_fmt(sem)} deg"))
    if d := entry.get("drag"):
        out.append(("drag: bed", d.get("bed_s"), f"{d.get('n_grains')} grains"))
        out.append((f"drag at P* {_fmt(d.get('p_star'), 'g')}", d.get("drag_s"),
                    f"mu {_fmt(d.get('mu'), '.3f')}"))
    if p := entry.get("point_load"):
        out.append((f"point-load: layer of {p.get('n_disks')} disks", p.get("layer_s"), ""))
        out.append(("point-load: load stage", p.get("load_s"),
                    f"P* {_fmt(p.get('p_star'), '.3g')}"))
    if "total_s" in entry:
        out.append(("total (this engine, this file)", entry["total_s"], ""))
    return out


def scene_time_rows(doc: dict[str, Any], entry: dict[str, Any], file: str
                    ) -> list[dict[str, Any]]:
    after = doc.get("load_after", doc.get("load_now"))
    return [{"file": file, "size": size_label(doc), "engine": entry["engine"],
             "version": entry.get("version"), "step": step, "wall_s": _num(wall),
             "outcome": outcome, "load_before": _load(doc.get("load_before")),
             "load_after": _load(after)} for step, wall, outcome in scene_steps(entry)]


def skip_headline(doc: dict[str, Any], entry: dict[str, Any], file: str
                  ) -> list[dict[str, Any]]:
    """The skip speedups of one engine's entry, each with whether the outcome stayed equal."""
    eng, case = entry["engine"], size_label(doc)
    out = []
    if b := entry.get("bed"):
        case = f"{case}, {b.get('n_grains')} grains"
        out.append(headline_row("skip: bed reuse instead of re-pouring", eng, case,
                                b.get("speedup"), "x", "", "equal (the same bed)",
                                f"pour {_fmt(b['pour_s'], '.1f')} s, reuse "
                                f"{_fmt(b['reuse_s'], '.3f')} s", file))
    t = entry.get("tilt") or {}
    if "full_sweep_s" in t:
        a, f = t.get("theta_a_deg"), t.get("full_sweep_theta_a_deg")
        equal = a is not None and f is not None and math.isclose(a, f, abs_tol=1e-9)
        out.append(headline_row("skip: tilt stopped at the avalanche", eng, case,
                                t.get("speedup"), "x", "",
                                "equal" if equal else "NOT equal",
                                f"theta_a {_fmt(a)} vs full sweep {_fmt(f)} deg", file))
    s = entry.get("slider") or {}
    if "fixed_s" in s:
        out.append(headline_row("skip: slider stopped at its outcome", eng, case,
                                s.get("speedup"), "x", "",
                                "equal" if s.get("outcome") == s.get("fixed_outcome")
                                else "NOT equal",
                                f"{s.get('outcome')} vs fixed duration "
                                f"{s.get('fixed_outcome')}", file))
    if fz := entry.get("frozen_deep"):
        (mm, ms), (fm, fs) = fz["mobile"]["mean_sem"], fz["frozen"]["mean_sem"]
        diff = _num(fm) - _num(mm)
        se = math.hypot(_num(ms), _num(fs))
        if fz["mobile"]["theta_a_deg"] == fz["frozen"]["theta_a_deg"]:
            verdict = "identical theta_a on every packing"
        else:
            verdict = "within 2 SE" if abs(diff) <= 2 * se else "NOT equal"
        out.append(headline_row(
            f"skip: grains below {_fmt(fz.get('mobile_depth_d'), 'g')} d frozen", eng, case,
            fz.get("speedup"), "x", "", verdict,
            f"theta_a change {diff:+.2f} +- {se:.2f} deg ({_fmt(fm)} frozen vs {_fmt(mm)} "
            f"mobile, {len(fz['mobile']['theta_a_deg'])} packings)", file))
    return out


def naive_headline(nvo: dict[str, Any], engine: str, file: str) -> list[dict[str, Any]]:
    """granbench/bench/naive_slider.py's factor (wall time; CPU time of the engine processes when
    recorded) and the factor of each optimisation on the same runs."""
    same_outcome = {True: "equal", False: "NOT equal"}.get(nvo.get("same_outcome"), "")
    where = f"{file} (from {nvo['source']})" if nvo.get("source") else file
    out = [headline_row("slider study point: naive / optimised, wall time", engine, "",
                        nvo["factor"], "x", "", same_outcome,
                        f"naive {_fmt(nvo.get('naive_s'), '.1f')} s, optimised "
                        f"{_fmt(nvo.get('optimised_s'), '.1f')} s", where)]
    for name, factor in (nvo.get("parts") or {}).items():
        out.append(headline_row(f"  of which: {name}", engine, "", factor, "x", file=where))
    if cpu := nvo.get("cpu"):
        out.append(headline_row("slider study point: naive / optimised, engine CPU time",
                                engine, "", cpu["factor"], "x", "", same_outcome,
                                f"naive {_fmt(cpu.get('naive_s'), '.1f')} s, optimised "
                                f"{_fmt(cpu.get('optimised_s'), '.1f')} s", where))
    return out


# --- skips.json (skips_bench.py) -----------------------------------------------------------

def skips_headline(doc: dict[str, Any], file: str) -> list[dict[str, Any]]:
    """Periodic sides vs walls (theta_a and time), thermo output once per check vs every 10
    steps, MPI ranks 2 vs 1 per bed size."""
    out = []
    engine = str(doc.get("engine", ""))
    if lat := doc.get("lateral"):
        change, se = lat["theta_a_change_deg"]
        out.append(headline_row(
            "skip: periodic sides instead of walls", engine,
            f"{doc.get('seeds')} packings, bed {doc.get('small_bed', {}).get('width_d')} d wide",
            lat["speedup"], "x", "", "NOT equal" if lat.get("significant") else "equal",
            f"theta_a change {change:+.2f} +- {se:.2f} deg (walls {lat['walls']['mean_sem'][0]:.2f}"
            f", periodic {lat['periodic']['mean_sem'][0]:.2f})", file))
    if th := doc.get("thermo"):
        value = th.get("slowdown_median", th.get("slowdown"))
        ratios = ", ".join(f"{r:.2f}" for r in th.get("slowdowns", []))
        out.append(headline_row("skip: thermo once per check instead of every 10 steps", engine,
                                "one tilt deck", value, "x", "", "equal (same deck)",
                                f"runs: {ratios}" if ratios else "", file))
    for row in (doc.get("skin") or {}).get("rows", []):
        thetas = row.get("theta_a_deg") or []
        out.append(headline_row(f"neighbour skin {row['skin_d']:g} d against 0.25 d (speedup)",
                                engine, "one tilt deck", row["speedup_vs_rendered"], "x", "",
                                "", "theta_a " + ", ".join(f"{t:.3f}" for t in thetas[:1]),
                                file))
    for row in (doc.get("mpi") or {}).get("rows", []):
        out.append(headline_row("MPI: 2 ranks / 1 rank, engine steps per second", engine,
                                f"bed pour, {row['n_grains']} grains", row["speedup_steps_per_s"],
                                "x", "", "", f"{row['length_d']:g} x {row['width_d']:g} d", file))
    return out

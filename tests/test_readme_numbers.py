"""The numbers the README quotes are the numbers in the files they come from: each is formatted
here from its results file or committed findings and must appear in README.md verbatim. A
study that grows, a benchmark rerun or a default change that moves a number fails here until
the README is updated (`make paper-report` rebuilds the findings files first)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parent.parent
README = " ".join((ROOT / "README.md").read_text().split())  # line breaks as spaces


def _json(rel: str) -> dict:
    return json.loads((ROOT / rel).read_text())


def _interval(x: float, lo: float, hi: float, fmt: str) -> str:
    return f"{x:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]"


def _calibration() -> list[str]:
    c = pd.read_csv(ROOT / "bench/results/calibration-rolling.csv")
    g = c[c.status == "ok"].groupby(["length_d", "width_d"]).agg(
        theta=("theta_a_deg", "mean"), sd=("theta_a_deg", "std"),
        phi_lo=("packing_fraction", "min"), phi_hi=("packing_fraction", "max"))
    means = g.theta.round(1)
    phi = c[c.status == "ok"].groupby(["length_d", "width_d"]).packing_fraction.mean()
    return [f"theta_a {means.min():.1f}-{means.max():.1f} deg",
            " / ".join(f"{s:.2f}" for s in g.sd),
            f"packing fraction {phi.min():.3f}-{phi.max():.3f}"]


def _sampling() -> list[str]:
    fam = {f["family"]: f for f in _json("bench/results/sampling.json")["families"]}
    bound = fam["window"]["oracle_run_ratio_median_p5_p95"][0]
    return [f"{fam['window']['run_ratio_mean']:.1f}x (wide window",
            f"{fam['island']['run_ratio_mean']:.1f}x (islands)",
            f"a median {bound:.2f}x on the window", _sampling_real()]


def _sampling_real() -> str:
    r = _json("bench/results/sampling_real.json")
    i = r["interp"]
    return (f"{r['run_ratio_median']:.2f}x, error ratio "
            + _interval(i["error_ratio"], *i["error_ratio_95ci"], ".2f"))


def _sinkage() -> list[str]:
    rows = _json("docs/sinkage-stiffness/findings.json")["track_difference"]
    heavy = max(rows, key=lambda r: r["p_star"])
    return [f"10x stiffer grains keep {heavy['ratio']:.2f} of it"]


def _agreement() -> list[str]:
    """The engines' agreement table verbatim (`make agreement-report`) and the slider grid's
    whole-grid test."""
    g = pd.read_csv(ROOT / "docs/compare/grid_test.csv")
    own = pd.read_csv(ROOT / "docs/compare/theta_a_pairs.csv").iloc[0]  # liggghts - reference
    layers = pd.read_csv(ROOT / "docs/point-load-engines-paired/mean_test.csv")
    assert layers.packing_term.all()
    half = float(((layers.offset_hi - layers.offset_lo) / 2).max())
    return ([line for line in (ROOT / "docs/agreement.md").read_text().splitlines()]
            + [f"likelihood-ratio p {g.lr_p.iloc[0]:.2g}",
               f"detects a {g.detectable_shift_deg.iloc[0]:.2f} deg shift at 80 %",
               f"{own.pairs} packings, each engine pouring its own beds",
               f"with a term per packing, within +-{half:.1f} P* (p {layers.f_p.iloc[0]:.2g})"])


def _drag() -> list[str]:
    f = _json("docs/drag/findings.json")
    m, e, t, c = f["minimum"], f["ends"], f["track"], f["counts"]
    return [_interval(m["p_star_min"], m["lo"], m["hi"], ".2f"),
            f"lowest mean mu {e['mu_lowest']:.3f}",
            f"+{e['excess_light']:.3f} at P* = {e['p_star_light']:g} (p {e['p_light_higher']:.1g})",
            f"+{e['excess_heavy']:.2f} at P* = {e['p_star_heavy']:g} (p {e['p_heavy_higher']:.1g})",
            _interval(t["ratio"], t["lo"], t["hi"], ".3g") + " P* d",
            f"{c['runs']} of 48 runs", f"{c['engine_hours']:.1f} engine-hours",
            f"{c['undecided']} of {c['runs']} runs"] + _speed(f["speed"]["rows"]) \
        + _longer(f["longer"])


def _longer(g: dict) -> list[str]:
    """The heavy end on the longer bed (`findings --longer data/drag-long`)."""
    rows, h = g["rows"], g["heavy"]
    steady = sum(r["n_long"] for r in rows)
    runs = steady + sum(r["undecided_long"] + r["failed_long"] for r in rows)
    return [f"{steady} of {runs} runs steady", f"{g['engine_hours']:.1f} engine-hours",
            "mu " + " / ".join(f"{r['mu_long']:.3f}" for r in rows) + " at P* "
            + " / ".join(f"{r['p_star']:g}" for r in rows),
            f"+{h['excess_heavy']:.2f} at P* {h['p_star_heavy']:g} above P* "
            f"{h['p_star_lowest']:g}, paired over {h['n_heavy']} packings (p "
            f"{h['p_heavy_higher']:.1g})"]


def _speed(rows: list[dict]) -> list[str]:
    ranges = "95 % paired intervals " + ", ".join(f"[{r['lo']:.2g}, {r['hi']:.2g}]" for r in rows)
    out = [", ".join(f"{r['difference']:+.3f} at {'P* ' if i == 0 else ''}{r['p_star']:g}"
                     for i, r in enumerate(rows[:-1]))
           + f" and {rows[-1]['difference']:+.3f} at {rows[-1]['p_star']:g}", f"({ranges})"]
    within = [r for r in rows if r["verdict"] == "within"]
    other = [r for r in rows if r["verdict"] == "inconclusive"]
    assert len(within) + len(other) == len(rows)  # a "moved" verdict needs new words
    if within:
        out.append(" and ".join(f"P* {r['p_star']:g}" for r in within) + " is within it (90 % "
                   + "; ".join(f"[{r['lo90']:.2g}, {r['hi90']:.2g}]" for r in within))
    if other:
        out.append(" and ".join(f"{r['p_star']:g}" for r in other) + " are inconclusive "
                   "(about " + " and ".join(f"{r['pairs_needed']}" for r in other)
                   + " packings would settle them)")
    shown = [r for r in rows if r["shown_below_mu_half"]]
    out.append("shown smaller than mu's own 95 % half-width ("
               + " / ".join(f"{r['mu_half']:.2g}" for r in rows) + ") at "
               + (" and ".join(f"P* {r['p_star']:g}" for r in shown) or "no P*")
               + (" only" if 0 < len(shown) < len(rows) else ""))
    return out


def _fig3a() -> list[str]:
    f = _json("docs/paper-fig3a/findings.json")
    t, c, k, a = f["track"], f["counts"], f["cost"], f["amontons"]
    m = f["mobile_line"]
    slide = pd.read_csv(ROOT / "bench/results/plate-slide.csv").groupby("p_star").mu_slide.mean()
    w = next(r for r in f["window"] if r["bounded"])  # the row where the window shows
    dt = w["delta_theta_deg"]
    ps = next(r for r in f["p_star_s"] if r["delta_theta_deg"] == dt)
    rim = next(r for r in f["rim"] if r["delta_theta_deg"] == dt)
    assert m["runs"] and 0.29 <= round(slide.min(), 2) and round(slide.max(), 2) <= 0.40  # README
    return [f"decided runs: {c['n']} of {c['n'] + c['undecided'] + c['bed_failed'] + c['failed']}",
            f"{k['engine_hours']:.1f} engine-hours",
            f"tracks {t['ratio']:.3f} [{t['lo']:.3f}, {t['hi']:.3f}] P* d",
            "; ".join(f"{r['mean']:.2f} d at P* {r['p_star']:g}" for r in t["per_p_star"]
                      if r["p_star"] in (4.0, 10.0)).replace("; ", ", "),
            f"at Delta-theta {dt:g} only: phi {w['phi_light']:.2f} at P* {w['p_star_light']:g} "
            f"(p {w['p_light_lower']:.2g}), {w['phi_max']:.2f} at P* {w['p_star_max']:g}, "
            f"{w['phi_heavy']:.2f} at P* {w['p_star_heavy']:g} (p {w['p_heavy_lower']:.2g})",
            f"P*_s {ps['p_star_s']:.2f} [{ps['lo']:.2f}, {ps['hi']:.2f}] at Delta-theta {dt:g}",
            f"arrest at P* {rim['arrest_p_star']:.1f} against the rim model's "
            f"{rim['rim_published']:.2f} (published) and {rim['rim_derived']:.2f} (derived)",
            f"Delta-theta {a['delta_theta_c_deg']:.1f} deg",
            f"{a['slid_beyond']} of {a['runs_beyond']} decided runs beyond it slid"] + _travel(f)


def _travel(fig3a: dict) -> list[str]:
    """The l* row: fig3a's own late stops, and the l* = 20 d re-run of its rows."""
    v, g = fig3a["travel"], _json("docs/fig3a-travel/findings.json")
    half = f"{g['travel']['l_star_d'] / 2:g}"
    passed = sum(r["slid"][half] for r in g["phi_by_travel"])
    went = sum(r["slid"][f"{g['travel']['l_star_d']:g}"] for r in g["phi_by_travel"])
    w = next(r for r in g["window"] if r["delta_theta_deg"] == 10.0)
    return [f"{v['late_stops']} of the {v['passed_late']} plates still moving at "
            f"{v['late_from_d']:g} d stopped before {v['l_star_d']:g} d",
            f"{passed - went} of the {passed} plates that had slid {half} d stopped by "
            f"{g['travel']['max_d']:.1f} d", f"(p {w['p_heavy_lower']:.2f})"] + _rates(fig3a)


def _fig3a_long() -> list[str]:
    """The l* = 40 d rows: the window at Delta-theta 10 and the heavy plates' arrest."""
    f = _json("docs/fig3a-long/findings.json")
    w = {r["delta_theta_deg"]: r for r in f["window"]}
    rim = {r["delta_theta_deg"]: r for r in f["rim"]}
    ps = {r["delta_theta_deg"]: r for r in f["p_star_s"]}[10.0]
    c, t = f["counts"], f["travel"]
    w10 = w[10.0]
    assert w10["bounded"] and not w[6.0]["bounded"] and not w[8.0]["bounded"]  # the README
    assert rim[6.0]["kind"] == "above_grid"  # "not reached by P* 3"
    return [f"{c['n']} decided of {c['n'] + c['undecided'] + c['bed_failed'] + c['failed']} "
            "runs, the design finished",
            f"{w10['phi_light']:.2f} at P* {w10['p_star_light']:g} (p {w10['p_light_lower']:.2g}), "
            f"{w10['phi_max']:.2f} at P* {w10['p_star_max']:g}, {w10['phi_heavy']:.2f} at P* "
            f"{w10['p_star_heavy']:g} (p {w10['p_heavy_lower']:.1g})",
            f"at l* = 40 d {ps['p_star_s']:.2f} [{ps['lo']:.2f}, {ps['hi']:.2f}]",
            f"P*_s {ps['p_star_s']:.2f} [{ps['lo']:.2f}, {ps['hi']:.2f}]: the paper's 0.6",
            f"phi at P* {w[6.0]['p_star_heavy']:g} {w[6.0]['phi_heavy']:.2f} at Delta-theta 6 "
            f"and {w[8.0]['phi_heavy']:.2f} at 8 (p {w[8.0]['p_heavy_lower']:.2g})",
            f"arrest at P* {rim[8.0]['arrest_p_star']:.2f} [{rim[8.0]['lo']:.2f}, "
            f"{rim[8.0]['hi']:.2f}] and {rim[10.0]['arrest_p_star']:.2f} [{rim[10.0]['lo']:.2f}, "
            f"{rim[10.0]['hi']:.2f}] at 8 and 10 against the rim model's "
            f"{rim[8.0]['rim_published']:.2f} / {rim[10.0]['rim_published']:.2f} (published) and "
            f"{rim[8.0]['rim_derived']:.2f} / {rim[10.0]['rim_derived']:.2f} (derived)",
            f"(the model: {rim[6.0]['rim_published']:.2f} / {rim[6.0]['rim_derived']:.2f})",
            f"{t['late_stops']} of the {t['passed_late']} plates still moving at "
            f"{t['late_from_d']:g} d stopped before {t['l_star_d']:g} d"]


def _rates(fig3a: dict) -> list[str]:
    r = {x["delta_theta_deg"]: x for x in fig3a["stopping_rate"]}
    zero = [dt for dt, x in r.items() if x["stops"] == 0]
    beyond = max(x["phi_box"] for dt, x in r.items() if dt > 8.0)
    assert beyond < 0.01
    return [f"{r[10.0]['rate']:.3f} per d of travel at Delta-theta 10 "
            f"(0 at {min(zero):g}-{max(zero):g})", f"over {r[10.0]['box_d']:.0f} d would fall "
            f"to {r[8.0]['phi_box']:.2f} at 8"]


def _point_load() -> list[str]:
    f = _json("docs/point-load/findings.json")
    la, t, c = f["layers"], f["trend"], f["counts"]
    near = [r for r in f["curve"] if r["delta_theta_deg"] in (1.0, 2.0)]
    out = [f"theta_a = {la['theta_a_deg']:.2f} [{la['lo']:.2f}, {la['hi']:.2f}] deg over the "
           f"{la['packings']} layers (sd {la['theta_a_sd']:.2f}",
           f"{c['runs']} load runs, {c['engine_hours']:.1f} engine-hours",
           f"Spearman rho {t['rho']:.2f} (p {t['p']:.1g}, {t['n']} runs)",
           f"({sum(r['bed_failed'] for r in near)} of {sum(r['ok'] for r in near)})",
           f"at {la['theta_creep_deg']:.1f} deg of tilt"]
    for r in f["curve"]:
        if r["destabilized"]:
            out.append(f"| {r['delta_theta_deg']:g} | {r['p_star_mean']:.1f} "
                       f"[{r['p_star_lo']:.1f}, {r['p_star_hi']:.1f}] | {r['destabilized']} of "
                       f"{r['ok']} |")
    return out


def _faults() -> list[str]:
    f = _json("bench/results/faults.json")["summary"]
    return [f"{f['kills_survived']} of {f['kills']} `kill -9`s survived with "
            f"{f['engines_left_running']} engines left running and {f['records_lost']} records "
            "lost",
            f"{f['interruptions_clean']} of {f['interruptions']} Ctrl-C / SIGTERM",
            f"{f['fs_cases_ok']} of {f['fs_cases']} file-system faults",
            f"{f['fuzz_tracebacks']} tracebacks in {f['fuzzed_files']} fuzzed study files"]


def _engines() -> list[str]:
    d, r = _json("bench/results/lammps-speed.json"), _json("bench/results/reference.json")
    again = _json("bench/results/reference-repeat.json")  # the same bench minutes later
    ir = _json("bench/results/instructions.json")
    return [f"fused 3D step at {r['ratio_3d']:.2f}x LIGGGHTS wall/wall, {r['ratio_3d_cpu']:.3f}x "
            "CPU/CPU", f"{r['ratio_3d_generic']:.2f}x, {r['ratio_3d_cpu_generic']:.2f}x",
            f"a repeat: {again['ratio_3d']:.2f}x", f"{ir['ratio_fused']:.2f}x in instructions",
            f"at {d['ratio_to_liggghts']['lammps']:.2f}x LIGGGHTS' particle-steps per CPU-second "
            f"on the same {d['n_grains']}-grain pour"]


def _slurm() -> list[str]:
    m = _json("bench/results/slurm.json")["median"]
    return [f"up {m['up_s']:.1f} s, the 2-run study {m['slurm_run_s']:.0f} s, down "
            f"{m['down_s']:.1f} s"]


@pytest.mark.parametrize("source", [_calibration, _sampling, _drag, _agreement, _fig3a,
                                    _fig3a_long, _sinkage, _point_load, _faults, _engines,
                                    _slurm],
                         ids=["calibration", "sampling", "drag", "agreement", "paper-fig3a",
                              "fig3a-long", "sinkage", "point-load", "faults", "engines",
                              "slurm"])
def test_the_readme_quotes_the_results_files(source):
    missing = [s for s in source() if " ".join(s.split()) not in README]
    assert not missing, f"README.md does not quote (stale?): {missing}"


def test_the_readme_stays_a_front_page():
    """At most 16 KB (16000 bytes): the details live in docs/, which the README links."""
    size = (ROOT / "README.md").stat().st_size
    assert size <= 16000, f"README.md is {size} bytes; move details to docs/"
    for link in ("docs/stability-diagram.md", "docs/friction-and-threshold.md",
                 "docs/performance.md", "docs/scenes.md"):
        assert link in README and (ROOT / link).exists(), link

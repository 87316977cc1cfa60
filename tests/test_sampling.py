"""Adaptive sampling: the design's rules on synthetic surfaces (no engine), and adaptive studies
end to end with an instant fake runner in place of the engine (resume mid-round, worker count,
budget, dry run, status, report)."""

from __future__ import annotations

import hashlib
import json
import math
import random
from pathlib import Path

import pandas as pd
import pytest
from fake_runs import finish_despite_crashes, run_with

from granbench.cli import main
from granbench.errors import InputError
from granbench.study import execute, isoline, sampling, spec, tasks
from granbench.study.store import Store

GRID = [{"delta_theta_deg": dt, "p_star": p} for dt in (2.0, 4.0, 6.0)
        for p in (0.1, 0.3, 1.0, 3.0, 10.0)]


def window(dt: float, p: float) -> float:
    """A sliding window in log10 P* around P* ~ 0.6, narrowing with Delta-theta."""
    half = 0.7 * (7.0 - dt) / 5.0
    x = math.log10(p) - math.log10(0.6)
    return 0.9 / (1 + math.exp(-(x + half) / 0.1)) / (1 + math.exp(-(half - x) / 0.1))


def draw(point: sampling.PointKey, seed: int, rep: int = 0) -> float:
    h = hashlib.sha256(repr((point, seed, rep)).encode()).digest()
    return int.from_bytes(h[:8], "big") / 2 ** 64


def world(rep: int):
    def outcome(point: sampling.PointKey, seed: int) -> str:
        d = dict(point)
        return "slid" if draw(point, seed, rep) < window(d["delta_theta_deg"], d["p_star"]) \
            else "stopped"
    return outcome


RULES = {"step": "fewest", "resolution": 0.2, "bracket_repeats": 5}


@pytest.mark.parametrize("rules", [{}, RULES], ids=["plain", "rules"])
@pytest.mark.parametrize("refine", [False, True])
def test_stopping_rule_holds_on_a_synthetic_surface(refine, rules):
    design = sampling.Design((0.4,), 0.8, 3, 16, 10 ** 6, refine, **rules)
    keys = [sampling.key_of(p) for p in GRID]
    gap = sampling.min_log_gap(keys) if refine else math.inf
    for rep in range(20):
        plan = sampling.replay(design, GRID, world(rep))
        assert plan.finished and plan.reason in ("decided", "cap")
        assert plan.runs == sum(t.runs for t in plan.tallies.values())
        points = list(plan.tallies)
        done = sampling.superseded(points, plan.tallies, design, len(GRID)) if refine else set()
        tops = sampling.row_tops(points, plan.tallies)
        ends = sampling.final_ends(points, plan.tallies, design, gap)
        for p, t in plan.tallies.items():
            assert t.runs <= 16
            lo, hi = sampling.interval(t.k, t.n, 0.8)
            # a point left with an interval around 0.4 is at its cap, or a bisection has put
            # closer points on either side of the level, or (resolution) its interval is
            # narrow and it is not the largest estimate of its row
            if lo <= 0.4 <= hi:
                narrow = rules and (hi - lo) / 2 <= 0.2 and p not in tops
                assert t.runs == 16 or p in done or narrow, (p, t)
            if rules and p in ends:  # the iso-line is interpolated between these two
                assert t.runs >= 5, (p, t)
        if not refine and not rules:  # far from the window: decided in the first pass
            far = [t for p, t in plan.tallies.items()
                   if window(dict(p)["delta_theta_deg"], dict(p)["p_star"]) < 1e-3]
            assert far and all(t.runs == 3 and t.k == 0 for t in far)
        if refine:  # new points lie between grid P* values, in a row that crosses 0.4
            for p in plan.refined:
                d = dict(p)
                assert 0.1 < d["p_star"] < 10.0 and d["p_star"] not in (0.3, 1.0, 3.0)


def test_undecided_points_get_more_packings_and_decided_ones_do_not():
    design = sampling.Design((0.4,), 0.95, 6, 18, 10 ** 6)
    # phi 0.4 at the middle point, 0 and 1 elsewhere: 0/6 and 6/6 exclude 0.4 at 95 %
    phis = {0.1: 0.0, 1.0: 0.4, 10.0: 1.0}
    grid = [{"p_star": p} for p in phis]
    plan = sampling.replay(design, grid, lambda p, s: "slid" if draw(p, s) < phis[
        dict(p)["p_star"]] else "stopped")
    runs = {dict(p)["p_star"]: t.runs for p, t in plan.tallies.items()}
    assert runs[0.1] == 6 and runs[10.0] == 6 and runs[1.0] > 6
    assert plan.round == (runs[1.0] - 6) // 6


def test_budget_is_never_exceeded_and_most_uncertain_points_go_first():
    design = sampling.Design((0.4,), 0.95, 3, 16, 60, True)
    for rep in range(10):
        plan = sampling.replay(design, GRID, world(rep))
        assert plan.runs <= 60 and plan.finished
        assert plan.runs == 60 or plan.reason != "budget"
    # a tight budget: the point nearest the level gets the extra packings
    phis = {0.1: 0.05, 1.0: 0.4, 10.0: 0.6}
    grid = [{"p_star": p} for p in phis]
    plan = sampling.replay(sampling.Design((0.4,), 0.95, 4, 16, 14), grid, lambda p, s:
                           "slid" if draw(p, s) < phis[dict(p)["p_star"]] else "stopped")
    assert plan.reason == "budget" and plan.runs == 14


@pytest.mark.parametrize("rules", [{}, RULES, {**RULES, "edge_resolution": 0.05},
                                   {**RULES, "window_alpha": 0.05}],
                         ids=["plain", "rules", "edge", "window"])
def test_replay_is_the_same_whatever_is_known_of_the_current_round(rules):
    """Part of a round recorded (a kill) changes nothing of what is run next."""
    design = sampling.Design((0.4,), 0.9, 3, 12, 10 ** 6, True, **rules)
    full = sampling.replay(design, GRID, world(3))
    known: dict = {}

    def partial(p, s):
        return known.get((p, s))

    rng = random.Random(1)
    while True:
        plan = sampling.replay(design, GRID, partial)
        if plan.finished:
            break
        todo = list(plan.todo)
        rng.shuffle(todo)
        for task in todo[: max(1, len(todo) // 3)]:  # a third of the round, any order
            known[task] = world(3)(*task)
    assert plan.runs == full.runs and plan.tallies == full.tallies
    assert plan.refined == full.refined


def sequence(slid):
    """Outcomes by packing alone: `slid(seed)` says whether the packing slid."""
    return lambda p, s: "slid" if slid(dict(p)["p_star"], s) else "stopped"


def test_fewest_step_gives_only_the_packings_that_could_decide_a_point():
    design = sampling.Design((0.4,), 0.8, 3, 16, step="fewest")
    tally = sampling.Tally
    assert sampling.fewest_more(tally(3, 3, 2), design) == 1  # 3/4: interval above 0.4
    assert sampling.fewest_more(tally(2, 2, 0), design) == 1  # 0/3: interval below 0.4
    assert sampling.fewest_more(tally(3, 3, 1), design) == 3  # 2 more decide nothing
    # packings 0 and 2 slide, 1 does not, then every one slides: 2/3, then 3/4 decides
    outcome = sequence(lambda p, s: s != 1)
    plan = sampling.replay(design, [{"p_star": 1.0}], outcome)
    assert plan.runs == 4 and plan.round == 1 and plan.reason == "decided"
    plain = sampling.replay(sampling.Design((0.4,), 0.8, 3, 16), [{"p_star": 1.0}], outcome)
    assert plain.runs == 6  # 3 more: 5/6


def test_resolution_stops_a_point_near_the_level_but_not_its_rows_largest():
    # P* 0.1: a third of the packings slide, P* 1: half of them (the row's largest), P* 10: none
    outcome = sequence(lambda p, s: {0.1: s % 3 == 0, 1.0: s % 2 == 0, 10.0: False}[p])
    grid = [{"p_star": p} for p in (0.1, 1.0, 10.0)]
    runs = {}
    for resolution in (0.0, 0.2):
        design = sampling.Design((0.4,), 0.8, 3, 16, resolution=resolution)
        plan = sampling.replay(design, grid, outcome)
        runs[resolution] = {dict(p)["p_star"]: t for p, t in plan.tallies.items()}
        assert plan.reason == "cap"
    assert {p: t.runs for p, t in runs[0.0].items()} == {0.1: 16, 1.0: 16, 10.0: 3}
    assert {p: t.runs for p, t in runs[0.2].items()} == {0.1: 9, 1.0: 16, 10.0: 3}
    t = runs[0.2][0.1]  # 3/9: the interval still contains 0.4, half-width <= 0.2
    lo, hi = sampling.interval(t.k, t.n, 0.8)
    assert lo < 0.4 < hi and (hi - lo) / 2 <= 0.2
    lo, hi = sampling.interval(2, 6, 0.8)  # 3 packings earlier it was wider
    assert (hi - lo) / 2 > 0.2


def test_bracket_repeats_go_to_both_ends_of_a_final_bracket_only():
    outcome = sequence(lambda p, s: p > 0.5)  # phi steps from 0 to 1 at P* = 0.5
    grid = [{"p_star": 0.1}, {"p_star": 10.0}]
    # without bisection the two grid points are the final bracket: 0/3 and 3/3 decide them,
    # yet each gets 6 packings
    for repeats, runs in ((0, 3), (6, 6)):
        plan = sampling.replay(sampling.Design((0.4,), 0.8, 3, 16, bracket_repeats=repeats),
                               grid, outcome)
        assert [t.runs for t in plan.tallies.values()] == [runs, runs]
    # with bisection (finest half-gap 0.5 decade): 1 and 0.3162 are added; (0.3162, 1) is
    # the final bracket, the grid points beside it need no more than their first pass
    plan = sampling.replay(sampling.Design((0.4,), 0.8, 3, 16, refine=True, step="fewest",
                                           bracket_repeats=6), grid, outcome)
    got = {dict(p)["p_star"]: t.runs for p, t in plan.tallies.items()}
    assert got == {0.1: 3, 0.3162: 6, 1.0: 6, 10.0: 3}


def test_crossings_use_every_point_with_its_own_packings():
    up, down = isoline.crossings([0.0, 1.0, 2.0, 3.0], [0.0, 0.8, 0.8, 0.0], 0.4)
    assert up == pytest.approx(0.5) and down == pytest.approx(2.5)
    assert math.isnan(isoline.crossings([0, 1], [0.1, 0.2], 0.4)[0])
    # a point with 2 packings (1 slid) that contradicts its 16-packing neighbour (6 slid) is
    # pooled with it, weighted by packings: phi 7/18 on both, so the crossing moves past them
    xs, ks, ns = [0.0, 0.5, 0.6, 1.0], [0, 1, 6, 16], [16, 2, 16, 16]
    assert isoline.crossings(xs, [k / n for k, n in zip(ks, ns, strict=True)], 0.4)[0] == \
        pytest.approx(0.4)
    up, _ = isoline.monotone_crossings(xs, ks, ns, 0.4)
    assert up == pytest.approx(0.6 + (0.4 - 7 / 18) / (1 - 7 / 18) * 0.4)


# --- studies with a fake runner -----------------------------------------------------------

STUDY = """
[study]
name = "adapt"
scene = "slider"
engine = "reference"
repeats = 8
theta_a = 28.0
sampling = "adaptive"
confidence = 0.8
first_repeats = 3
max_runs = 100
refine = true
[fixed]
depth_d = 7.0
[grid]
delta_theta_deg = [2.0, 4.0, 6.0]
p_star = [0.1, 0.3, 1.0, 3.0, 10.0]
"""


RULE_KEYS = 'step = "fewest"\nresolution = 0.2\nbracket_repeats = 5\n'
WITH_RULES = STUDY.replace("refine = true\n", "refine = true\n" + RULE_KEYS)


class Crash(Exception):
    pass


def fake_runner(crash_after: int | None = None):
    """An instant run: outcome drawn from `window` by a hash of the run id (so a run gives
    the same result wherever and whenever it runs)."""
    calls = []

    def run(task, workroot, timeout_s, nprocs=1):
        calls.append(task.id)
        if crash_after is not None and len(calls) > crash_after:
            raise Crash()
        p = task.params
        u = int(task.id, 16) / 16 ** 16
        slid = u < window(p.delta_theta_deg, p.p_star)
        return {"id": task.id, "kind": task.kind, "engine": task.engine, "point": task.point,
                "params": {"seed": task.seed, **task.point}, "host": "here", "nprocs": nprocs,
                "status": "ok", "message": "", "engine_version": task.version,
                "summary": {"outcome": "slid" if slid else "stopped"}, "log_tail": "",
                "wall_s": 0.0}
    return run, calls


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def records(root: Path) -> dict[str, dict]:
    return {r["id"]: {k: r[k] for k in ("point", "params", "summary", "status")}
            for r in Store(root).records()}


@pytest.mark.parametrize("text", [STUDY, WITH_RULES], ids=["plain", "rules"])
def test_resume_mid_round_and_worker_count_give_the_same_records(tmp_path, monkeypatch, text):
    path = write(tmp_path, text)
    run, _ = fake_runner()
    monkeypatch.setattr(tasks, "run_task", run)
    ref = tmp_path / "ref"
    execute.run_study(spec.load(path, out=str(ref)), workers=1, quiet=True, log=lambda m: None)
    expected = records(ref)
    assert 15 * 3 < len(expected) <= 100  # more than the first pass, within the budget
    # killed again and again part-way through rounds (each kill leaves a few of the round's
    # runs recorded), until a kill has hit a later round with part of it done
    out = tmp_path / "out"
    hit = []
    for _ in range(60):
        run, calls = fake_runner(crash_after=8)
        monkeypatch.setattr(tasks, "run_task", run)
        try:
            execute.run_study(spec.load(path, out=str(out)), workers=1, quiet=True,
                              log=lambda m: None)
        except Crash:
            pass
        else:
            pytest.fail("the study finished before a kill hit round 2")
        p = json.loads((out / "sampling.json").read_text())["reference"]
        done = sum(Store(out).has(i) for i in p["round_ids"])
        hit.append((p["round"], 0 < done < p["round_runs"]))
        if p["round"] >= 2 and hit[-1][1]:
            break
    assert any(r >= 1 and mid for r, mid in hit) and hit[-1][0] >= 2
    run, calls = fake_runner()
    run_with(monkeypatch, run, path, out, 2)
    assert records(out) == expected
    assert not set(calls) & set(records(ref)) - set(calls)  # nothing already stored re-ran
    assert len(calls) == len(set(calls))
    # run again: finished, nothing runs
    run, calls = fake_runner()
    run_with(monkeypatch, run, path, out, 2)
    assert calls == []


def test_status_dry_run_and_report_of_an_adaptive_study(tmp_path, monkeypatch, capsys):
    path = write(tmp_path, STUDY)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--dry-run"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("adapt: slider on reference, adaptive: first pass 15 grid points "
                            "x 3 packings = 45 runs;")
    assert "budget 100 runs (full grid: 120)" in first
    run, _ = fake_runner(50)
    monkeypatch.setattr(tasks, "run_task", run)
    with pytest.raises(Crash):
        execute.run_study(spec.load(path, out=str(out)), workers=1, quiet=True,
                          log=lambda m: None)
    assert main(["status", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    n = len(Store(out).records())
    assert 45 < n < 50  # the first pass and part of round 1
    assert lines[0].startswith(f"done {n}  failed 0  pending ")
    pending = int(lines[0].split()[-1])
    assert pending > 0
    assert lines[1].startswith("  reference: adaptive, round 1: ")
    assert f"{n} of 100 budget runs done, {100 - n} left" in lines[1]
    assert main(["status", str(out), "--forecast"]) == 0
    more = capsys.readouterr().out.splitlines()[2]
    assert more.startswith("  reference: forecast (40 replays")
    assert int(more.split("about ")[1].split()[0]) >= pending  # the round's runs at least
    run, _ = fake_runner()
    run_with(monkeypatch, run, path, out, 1)
    assert main(["status", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    total = len(Store(out).records())
    assert lines[0] == f"done {total}  failed 0  pending 0"
    assert lines[1].startswith("  reference: adaptive, finished after round ")
    assert main(["status", str(out), "--forecast"]) == 0
    assert "about 0 more runs (10-90 %: 0-0;" in capsys.readouterr().out
    assert f"{total} runs of a budget of 100" in lines[1]
    # phi.csv has each point's own packings, refined points included
    assert main(["report", str(out)]) == 0
    phi = pd.read_csv(out / "report" / "phi.csv")
    assert phi.n.sum() == total and phi.n.nunique() > 1
    assert len(phi) > 15  # bisection added P* points
    iso = pd.read_csv(out / "report" / "iso.csv")
    rise = iso[iso.delta_theta_deg == 2.0].p_star_rise.iloc[0]
    assert 0.1 < rise < 0.3  # window(2, 0.1) = 0.28, window(2, 0.3) = 0.88
    assert (out / "report" / "diagram.png").stat().st_size > 10_000
    far = [window(dt, p) < 0.01 for dt, p in zip(phi.delta_theta_deg, phi.p_star, strict=True)]
    assert sum(far) >= 4 and set(phi.n[far]) == {3}  # far from the window: the first pass


def test_too_small_budget_and_bad_keys_are_refused(tmp_path, capsys):
    path = write(tmp_path, STUDY.replace("max_runs = 100", "max_runs = 40"))
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err == ("granbench: error: s.toml: study.max_runs: 40 is too small for the first "
                   "pass (15 points x 3 packings = 45 runs); allowed: >= 45\n")
    assert not (tmp_path / "out").exists()
    for change, words in [
        (('sampling = "adaptive"', 'sampling = "clever"'),
         "s.toml: study.sampling: 'clever' is not allowed; one of grid, adaptive"),
        (('sampling = "adaptive"', 'sampling = "grid"'),
         's.toml: study.confidence: only with sampling = "adaptive"'),
        (("confidence = 0.8", "confidence = 1.5"),
         "s.toml: study.confidence: expected a confidence level in (0.5, 1), got 1.5"),
        (("confidence = 0.8", "levels = []"), "s.toml: study.levels: expected a non-empty"),
        (("confidence = 0.8", "levels = [0.4, 1.2]"),
         "s.toml: study.levels: expected probabilities in (0, 1), got 1.2"),
        (("first_repeats = 3", "first_repeats = 9"),
         "s.toml: study.first_repeats: expected an integer in [1, 8] (at most study.repeats"),
        (("refine = true", 'refine = "yes"'), "s.toml: study.refine: expected true or false"),
        (("refine = true", 'refine = true\nstep = "greedy"'),
         "s.toml: study.step: 'greedy' is not allowed; one of first_repeats, fewest"),
        (("refine = true", "refine = true\nresolution = 0.7"),
         "s.toml: study.resolution: expected a half-width of phi's interval in (0, 0.5), "
         "got 0.7"),
        (("refine = true", "refine = true\nresolution = true"),
         "s.toml: study.resolution: expected a half-width"),
        (("refine = true", "refine = true\nwindow_alpha = 0.7"),
         "s.toml: study.window_alpha: expected a one-sided p of the window test in (0, 0.5), "
         "got 0.7"),
        (("refine = true", "refine = true\nbracket_repeats = 9"),
         "s.toml: study.bracket_repeats: expected an integer in [0, 8] (at most "
         "study.repeats), got 9"),
        (('sampling = "adaptive"\nconfidence = 0.8\nfirst_repeats = 3\nmax_runs = 100\n'
          'refine = true\n', 'step = "fewest"\n'),
         's.toml: study.step: only with sampling = "adaptive"'),
        (("p_star = [0.1, 0.3, 1.0, 3.0, 10.0]", "p_star = [1.0]"),
         "s.toml: study.refine: bisects in P*: needs grid.p_star with at least 2 values"),
    ]:
        with pytest.raises(InputError) as info:
            spec.load(write(tmp_path, STUDY.replace(*change)))
        assert str(info.value).startswith(words) and "\n" not in str(info.value), change


def test_grid_studies_keep_their_study_json(tmp_path):
    grid = STUDY.split("sampling")[0] + "[fixed]" + STUDY.split("[fixed]")[1]
    doc = spec.load(write(tmp_path, grid)).as_json()
    assert "sampling" not in doc and "design" not in doc
    doc = spec.load(write(tmp_path, STUDY)).as_json()
    assert doc["sampling"]["mode"] == "adaptive" and doc["sampling"]["levels"] == [0.4]
    assert (doc["sampling"]["step"], doc["sampling"]["resolution"],
            doc["sampling"]["bracket_repeats"]) == ("first_repeats", 0.0, 0)  # off by default
    design = spec.load(write(tmp_path, WITH_RULES)).design
    assert (design.step, design.resolution, design.bracket_repeats) == ("fewest", 0.2, 5)


def test_contours_fill_only_the_p_star_a_row_lacks():
    from granbench.study.figures import phi_on_union

    phi = pd.DataFrame({"delta_theta_deg": [2.0, 2.0, 2.0, 4.0, 4.0, 4.0, 4.0],
                        "p_star": [0.1, 1.0, 10.0, 0.1, 0.3162, 1.0, 10.0],
                        "phi": [0.0, 1.0, 0.0, 0.0, math.nan, 0.5, 0.2]})
    grid = phi_on_union(phi)
    assert grid.loc[0.3162, 2.0] == pytest.approx(0.5, abs=1e-3)  # halfway in log10 P*
    assert math.isnan(grid.loc[0.3162, 4.0])  # a point of its own without phi stays empty
    assert grid.loc[10.0, 4.0] == 0.2


# --- points whose bed fails -----------------------------------------------------------------

def test_a_point_whose_runs_are_mostly_bed_failed_is_closed_not_fed():
    """At P* 1 every packing's bed fails but every fourth, which slides or stops in turn
    (3 slid, 7 stopped, 11 slid, ...): undecided on its few decided runs, it would get
    packings up to the cap; with bed_fail_runs = 3 it is closed once the Wilson lower bound
    (80 %) of its bed_failed fraction exceeds 1/2, and counts neither as undecided nor as
    decided."""
    def outcome(p, s):
        x = dict(p)["p_star"]
        if x == 1.0:
            return {3: "slid", 7: "stopped"}.get(s % 8, "bed_failed")
        return "slid" if x > 1.0 else "stopped"
    grid = [{"p_star": p} for p in (0.1, 1.0, 10.0)]
    plain = sampling.replay(sampling.Design((0.4,), 0.8, 4, 16), grid, outcome)
    ruled = sampling.replay(sampling.Design((0.4,), 0.8, 4, 16, bed_fail_runs=3), grid,
                            outcome)
    mid = sampling.key_of({"p_star": 1.0})
    assert plain.tallies[mid].runs == 16  # 2 of 4 decided runs slid: never decided
    assert plain.undecided(plain_design := sampling.Design((0.4,), 0.8, 4, 16)) == [mid]
    assert plain.bed_fails(plain_design) == []
    t = ruled.tallies[mid]
    # 3 of 4 after the first pass (lower bound 0.43) is not enough; 6 of 8 (0.56) closes it
    assert (t.runs, t.n, t.k, t.bed) == (8, 2, 1, 6)
    design = sampling.Design((0.4,), 0.8, 4, 16, bed_fail_runs=3)
    assert ruled.bed_fails(design) == [mid] and ruled.undecided(design) == []
    assert ruled.runs == 16 and ruled.reason == "decided"
    # the rule itself: at least bed_fail_runs runs, lower bound above 1/2
    tally = sampling.Tally
    assert sampling.bed_fails(tally(3, 0, 0, 3), design)
    assert not sampling.bed_fails(tally(3, 1, 1, 2), design)  # 2 of 3: lower bound 0.32
    assert not sampling.bed_fails(tally(2, 0, 0, 2), design)  # fewer than 3 runs
    assert sampling.bed_fails(tally(6, 1, 0, 5), design)  # 5 of 6: 0.58
    assert not sampling.bed_fails(tally(6, 1, 0, 5), sampling.Design(confidence=0.95,
                                                                      bed_fail_runs=3))


def bed_runner(bad: set[tuple[float, float]], crash_after: int | None = None):
    """fake_runner, except that at the points in `bad` the bed fails on three packings in
    four; packings 1, 9, 17 .. slide and 5, 13, .. stop."""
    run, calls = fake_runner(crash_after)

    def bed(task, workroot, timeout_s, nprocs=1):
        rec = run(task, workroot, timeout_s, nprocs)
        p = task.params
        if (p.delta_theta_deg, p.p_star) in bad:
            rec["summary"] = {"outcome": {1: "slid", 5: "stopped"}.get(task.seed % 8,
                                                                       "bed_failed")}
        return rec
    return bed, calls


def test_bed_fails_closes_points_in_a_study_and_a_resumed_study_agrees(tmp_path, monkeypatch,
                                                                      capsys):
    text = WITH_RULES.replace("max_runs = 100", "max_runs = 120\nbed_fail_runs = 3")
    path = write(tmp_path, text)
    bad = {(2.0, 0.3), (4.0, 1.0)}  # inside the window: undecided, they would be fed
    run, _ = bed_runner(bad)
    monkeypatch.setattr(tasks, "run_task", run)
    ref = tmp_path / "ref"
    execute.run_study(spec.load(path, out=str(ref)), workers=1, quiet=True, log=lambda m: None)
    expected = records(ref)
    # killed part-way through rounds again and again, then finished: the same runs
    out = tmp_path / "out"
    finish_despite_crashes(monkeypatch, lambda: bed_runner(bad, crash_after=15)[0], path, out,
                           Crash, 40)
    run, _ = bed_runner(bad)
    run_with(monkeypatch, run, path, out, 2)
    assert records(out) == expected
    progress = json.loads((out / "sampling.json").read_text())["reference"]
    assert progress["finished"] and progress["bed_fails"] >= 1
    assert main(["status", str(out)]) == 0
    assert f"{progress['bed_fails']} closed as bed_fails" in capsys.readouterr().out
    assert main(["report", str(out)]) == 0
    phi = pd.read_csv(out / "report" / "phi.csv")
    closed = phi[phi.bed_fails]
    assert len(closed) == progress["bed_fails"]
    assert {(r.delta_theta_deg, r.p_star) for r in closed.itertuples()} <= bad
    runs = closed.n + closed.undecided + closed.bed_failed + closed.failed
    assert (closed.bed_failed > runs / 2).all() and (runs < 8).all()  # stopped short of the cap
    # the same file without the rule feeds them up to the cap
    path = write(tmp_path, text.replace("bed_fail_runs = 3", ""), "plain.toml")
    run, _ = bed_runner(bad)
    run_with(monkeypatch, run, path, tmp_path / "plain", 1)
    plain = Store(tmp_path / "plain").table("slider")
    fed = plain[[(dt, p) in bad for dt, p in zip(plain.delta_theta_deg, plain.p_star,
                                                  strict=True)]]
    assert fed.groupby(["delta_theta_deg", "p_star"]).size().max() > runs.max()


def test_edge_resolution_feeds_the_points_beside_wide_fitted_crossings_only():
    """Once the other rules ask for nothing, the next round goes exactly to the points on
    either side of a fitted crossing whose interval is wider than +- edge_resolution; when
    the design stops, no such point is left below its cap."""
    base = sampling.Design((0.4,), 0.8, 3, 16, 10 ** 6, True, **RULES)
    edge = sampling.Design((0.4,), 0.8, 3, 16, 10 ** 6, True, **RULES, edge_resolution=0.05)
    gap = sampling.min_log_gap([sampling.key_of(p) for p in GRID])
    fed = 0
    for rep in range(4):
        a = sampling.replay(base, GRID, world(rep))
        points = list(a.tallies)
        wide = sampling.wide_edges(points, a.tallies, edge)
        tasks, added, _ = sampling.next_round(edge, points, a.tallies, a.runs, gap, len(GRID))
        assert not added and {p for p, _ in tasks} == set(wide)
        for p in wide:  # beside a crossing: a neighbour in its row on one side of it
            assert sum(q == p for q, _ in tasks) == min(3, 16 - a.tallies[p].runs)
        fed += len(wide)
        b = sampling.replay(edge, GRID, world(rep))
        assert b.finished and b.runs >= a.runs + len(tasks)
        assert sampling.wide_edges(list(b.tallies), b.tallies, edge) == []
    assert fed > 0  # the rule did something on these surfaces


def test_window_alpha_feeds_a_rows_ends_and_top_until_the_window_test_is_decided():
    """0 of 4 at either end against 3 of 4 at the top is p = 0.07: both ends are decided
    against the level, so without the rule nothing more is run; with it the ends and the top
    get packings until the one-sided test reaches alpha. Where the ends' phi is near the
    top's, more packings could not show a window, and the rule spends none."""
    from granbench.study.window import row_test

    grid = [{"p_star": p} for p in (0.1, 0.5, 3.0)]
    window = sequence(lambda p, s: p == 0.5 and s % 4 != 0)
    plain = sampling.Design((0.4,), 0.8, 4, 16)
    aimed = sampling.Design((0.4,), 0.8, 4, 16, window_alpha=0.05)

    def runs(plan):
        return [t.runs for t in plan.tallies.values()]

    assert runs(sampling.replay(plain, grid, window)) == [4, 4, 4]
    plan = sampling.replay(aimed, grid, window)
    assert plan.finished and runs(plan) == [8, 8, 8]
    ts = list(plan.tallies.values())
    top, light, heavy = row_test([t.k for t in ts], [t.n for t in ts])
    assert top == 1 and light < 0.05 and heavy < 0.05
    # a flat row (every point slides in 3 of 4 packings or 2 of 4): nothing to show
    flat = sequence(lambda p, s: s % 4 != 0 if p == 0.5 else s % 2 == 0)
    assert runs(sampling.replay(aimed, grid, flat)) == runs(sampling.replay(plain, grid, flat))
    # a window whose top is an end (phi falls from the lightest P*): only the heavy end
    falling = sequence(lambda p, s: p == 0.1 and s % 4 != 0)
    got = runs(sampling.replay(aimed, grid, falling))
    assert got[0] == 8 and got[1] == 4 and got[2] == 8


def test_the_forecast_brackets_where_the_design_ends():
    """From the first pass alone, the replays' 10-90 % range of final runs holds the design's
    true end on most synthetic windows (the draws use the first pass's estimates, not the
    truth), and a finished design forecasts nothing more."""
    from granbench.study import forecast

    design = sampling.Design((0.4,), 0.8, 3, 16, 10 ** 6, True, **RULES)
    keys = [sampling.key_of(p) for p in GRID]
    inside = 0
    for rep in range(8):
        truth = sampling.replay(design, GRID, world(rep))
        first = {(p, s): world(rep)(p, s) for p in keys for s in range(3)}
        f = forecast.forecast(design, GRID, first, replays=20)
        assert f.runs_now == 45 and f.final_p10 <= f.final_median <= f.final_p90
        inside += f.final_p10 <= truth.runs <= f.final_p90
        every = {(p, s): world(rep)(p, s) for p, t in truth.tallies.items()
                 for s in range(t.runs)}
        done = forecast.forecast(design, GRID, every, replays=3)
        assert done.more_median == 0 and done.final_p90 == truth.runs
    assert inside >= 5, inside


def test_forecast_of_a_grid_study_is_refused(capsys):
    root = Path(__file__).resolve().parents[1] / "data" / "drag"
    assert main(["status", str(root), "--forecast"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("granbench: error: --forecast: only for an adaptive study")
    assert err.count("\n") == 1

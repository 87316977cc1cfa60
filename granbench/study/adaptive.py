"""Running an adaptive study: the rounds of granbench.study.sampling on the stored records.

Before each round the design is replayed from the start on the records of this engine
(`outcomes`): a (point, packing) is settled when its record exists (or its packing has no
avalanche angle), and its outcome is the record's. The round's unsettled runs are then run
(the tilt runs of packings not measured yet first), and the loop goes on until the design
stops. Run ids are the full grid's: an adaptive and a grid study of the same file share runs.

`sampling.json` in the study directory says, per engine, where the design stands (round,
budget, the current round's run ids): `granbench status` reads it. It is a cache written here,
never an input to a decision.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from granbench import procs
from granbench.study import sampling
from granbench.study.pools import Pool
from granbench.study.spec import Study
from granbench.study.store import Store
from granbench.study.tasks import Progress, Task, point_task, run_tasks, theta_of, tilt_task

PROGRESS = "sampling.json"


class Outcomes:
    """(point, packing) -> the outcome the design sees, from the store. With `retry_failed`,
    a failed run counts as not run until it has been run again by this invocation."""

    def __init__(self, study: Study, engine: str, version: str, store: Store,
                 retry_failed: bool, log: Callable[[str], None]):
        self.study, self.engine, self.version, self.store = study, engine, version, store
        self.retry_failed, self.log = retry_failed, log
        self.rerun: set[str] = set()  # ids run by this invocation
        self.thetas: dict[int, float | None] = {}  # packing -> avalanche angle (None: none)
        self.fixed = None if study.theta_a in ("tilt", None) else float(study.theta_a)

    def _settled(self, rid: str) -> dict[str, Any] | None:
        rec = self.store.get(rid)
        if rec is None or (self.retry_failed and rec["status"] != "ok"
                           and rid not in self.rerun):
            return None
        return rec

    def tilt(self, seed: int) -> Task:
        return tilt_task(self.study, self.engine, seed, self.version)

    def theta(self, seed: int) -> tuple[bool, float | None]:
        """(known, theta_a) of a packing; known is False while its tilt run is pending."""
        if self.study.theta_a != "tilt":
            return True, self.fixed
        if seed not in self.thetas:
            task = self.tilt(seed)
            if self._settled(task.id) is None:
                return False, None
            self.thetas[seed] = theta_of(self.store, task, self.log)
        return True, self.thetas[seed]

    def task(self, point: sampling.PointKey, seed: int) -> Task | dict[str, Any] | None:
        """The run (or refused record) of a point on a packing; None while theta_a is pending
        or when the packing has none."""
        known, theta = self.theta(seed)
        if not known or (theta is None and self.study.theta_a == "tilt"):
            return None
        return point_task(self.study, self.engine, seed, theta, self.version,
                          sampling.as_point(point))

    def __call__(self, point: sampling.PointKey, seed: int) -> str | None:
        known, theta = self.theta(seed)
        if not known:
            return None
        if theta is None and self.study.theta_a == "tilt":
            return "skipped"  # no avalanche angle for this packing: logged, never run
        task = self.task(point, seed)
        assert task is not None
        rec = self._settled(task.id if isinstance(task, Task) else task["id"])
        if rec is None:
            return None
        return sampling.outcome_of(rec)


def write_progress(store: Store, engine: str, plan: sampling.Plan, design: sampling.Design,
                   ids: list[str]) -> None:
    path = store.root / PROGRESS
    try:
        doc = json.loads(path.read_text())
    except (FileNotFoundError, ValueError):
        doc = {}
    doc[engine] = {"round": plan.round, "finished": plan.finished, "reason": plan.reason,
                   "runs": plan.runs, "max_runs": design.max_runs,
                   "runs_before": plan.runs - (len(plan.tasks) - len(plan.todo)),
                   "round_runs": len(plan.tasks), "round_ids": ids,
                   "points": len(plan.tallies), "refined": len(plan.refined),
                   "undecided": len(plan.undecided(design)),
                   "bed_fails": len(plan.bed_fails(design))}
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(doc, indent=1))
    os.replace(tmp, path)


def read_progress(root: Path) -> dict[str, Any]:
    try:
        return json.loads((root / PROGRESS).read_text())
    except (FileNotFoundError, ValueError):
        return {}


REASONS = {"decided": "every point decided against the levels",
           "cap": "every point decided, or at its packing cap (study.repeats) or its "
                  "resolution (study.resolution)",
           "budget": "the run budget (max_runs) is spent"}


def run_adaptive(study: Study, engine: str, version: str, pool: Pool, store: Store,
                 retry_failed: bool, timeout_s: float, quiet: bool,
                 log: Callable[[str], None]) -> None:
    design = study.design
    assert design is not None
    outcomes = Outcomes(study, engine, version, store, retry_failed, log)
    while True:
        plan = sampling.replay(design, study.points(), outcomes)
        tasks = [outcomes.task(p, s) for p, s in plan.tasks]
        write_progress(store, engine, plan, design, [
            t.id if isinstance(t, Task) else t["id"] for t in tasks if t is not None])
        if plan.finished:
            log(f"{engine}: adaptive design finished after round {plan.round}, {plan.runs} "
                f"runs of {design.max_runs}, {len(plan.tallies)} points "
                f"({len(plan.refined)} added" + (f", {len(plan.bed_fails(design))} closed as "
                                                 "bed_fails" if design.bed_fail_runs else "")
                + f"): {REASONS[plan.reason]}")
            return
        seeds = sorted({s for _, s in plan.todo})
        tilts = [outcomes.tilt(s) for s in seeds if not outcomes.theta(s)[0]]
        todo: list[Task] = list(tilts)
        if not tilts:  # every angle known: the round's runs themselves
            for p, s in plan.todo:
                t = outcomes.task(p, s)
                if isinstance(t, dict):
                    store.put(t)  # refused without running: settled
                    outcomes.rerun.add(t["id"])
                elif t is not None:
                    todo.append(t)
        log(f"{engine}: round {plan.round}, " + (f"{len(tilts)} tilt runs" if tilts else
            f"{len(todo)} runs") + f" ({plan.runs} of {design.max_runs} budget runs done)")
        progress = Progress(len(todo), quiet)
        before = len(outcomes.rerun)
        run_tasks(pool, todo, store, timeout_s, progress, log, study.nprocs)
        progress.close()
        if procs.stopping():  # interrupted: run_study says so, and the next run resumes
            return
        outcomes.rerun |= {t.id for t in todo if store.has(t.id)}
        if todo and all(not store.has(t.id) for t in todo) and len(outcomes.rerun) == before:
            log(f"{engine}: round {plan.round} recorded nothing (runs lost with their "
                "workers?); run the study again to go on")
            return

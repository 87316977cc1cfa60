"""`granbench bench faults`: a study killed, interrupted, starved of disk and fed broken files,
counted (kills survived, engines left running, records lost, tracebacks) into faults.json.

- kills: `granbench run` of a small reference study is killed with SIGKILL at random
  moments and resumed each time: no engine may outlive it, no finished record may change or
  go missing, and the last resume finishes the study;
- signals: Ctrl-C (SIGINT to the job's process group, as a terminal sends it) and SIGTERM at
  random moments: exit 130 / 143, exactly the line `interrupted: N done, M pending; run
  again to resume`, no engine left, none launched after the signal, records kept;
- file system (granbench.bench.fsfaults): unwritable, read-only and full directories,
  damaged records and study files;
- fuzz (granbench.bench.fuzz): N study files, tracebacks counted;
- liggghts: one serial and one 2-rank (mpirun) LIGGGHTS run killed with granbench.
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import signal
import time
from pathlib import Path
from typing import Any

from granbench.bench import fsfaults, fuzz
from granbench.bench import harness as h

LINE = re.compile(r"interrupted: (\d+) done, (\d+) pending; run again to resume")
N_RUNS = 12  # 3 x 2 grid points x 2 packings


def kills(work: Path, n: int, seed: int, log, max_delay_s: float = 30.0
          ) -> dict[str, Any]:
    rng = random.Random(seed)
    cache = work / "cache"
    study = h.write_study(work / "kills.toml")
    environ = h.env(cache)
    res = {"kills": 0, "survived": 0, "engines_left": 0, "records_lost": 0,
           "records_damaged": 0, "alternate_dirs": 0, "studies_finished": 0}
    generation = 0
    out = work / f"kills-{generation}"
    while res["kills"] < n:
        before = h.snapshot(out / "records")
        p = h.start(["run", str(study), "--out", str(out), "--workers", "2"], environ)
        delay = rng.uniform(0.3, max_delay_s)
        finished = h.wait_for(lambda p=p: p.poll() is not None, delay)
        if finished:  # the study ended first: a new one takes the next kills
            p.communicate()
            res["studies_finished"] += 1
            generation += 1
            out = work / f"kills-{generation}"
            continue
        os.kill(p.pid, signal.SIGKILL)  # granbench alone, as `kill -9 PID` does
        p.communicate()
        res["kills"] += 1
        # "left running": still alive 5 s after granbench died (a loaded machine takes a
        # moment to tear a killed process down)
        h.wait_for(lambda o=out: not h.engines_under(o), 5.0)
        left = h.engines_under(out)
        h.kill_all(left)
        after = h.snapshot(out / "records")
        n_lost, n_bad = h.lost(before, after), h.damaged(out / "records")
        res["engines_left"] += len(left)
        res["records_lost"] += n_lost
        res["records_damaged"] += n_bad
        res["survived"] += not (left or n_lost or n_bad)
        log(f"kill {res['kills']}/{n} at {delay:.1f} s: {len(after)} records, "
            f"{len(left)} engines left, {n_lost} lost")
    before = h.snapshot(out / "records")
    final = h.run(["run", str(study), "--out", str(out)], environ)
    after = h.snapshot(out / "records")
    res["records_lost"] += h.lost(before, after)
    res["final_exit"] = final.code
    res["final_records"] = len(after)
    res["final_complete"] = final.code == 0 and len(after) == N_RUNS
    res["alternate_dirs"] = sum(1 for d in work.glob("kills-*/work/*.[0-9]") if d.is_dir())
    res["last_study"] = str(out)
    return res


def signals(work: Path, per_signal: int, seed: int, log) -> dict[str, Any]:
    rng = random.Random(seed)
    cache = work / "cache"
    study = h.write_study(work / "signals.toml")
    environ = h.env(cache)
    out = work / "signals"
    rows = []
    for sig in [signal.SIGINT] * per_signal + [signal.SIGTERM] * per_signal:
        if len(h.snapshot(out / "records")) >= N_RUNS - 2:
            shutil.rmtree(out)  # keep something to interrupt
        before = h.snapshot(out / "records")
        p = h.start(["run", str(study), "--out", str(out), "--workers", "2"], environ)
        h.wait_for(lambda p=p: p.poll() is not None or bool(h.engines_under(out)), 60)
        time.sleep(rng.uniform(0.2, 4.0))
        t_sig = time.time()
        if sig == signal.SIGINT:
            os.killpg(p.pid, sig)  # the whole job, as a terminal's Ctrl-C
        else:
            os.kill(p.pid, sig)
        t0 = time.perf_counter()
        stdout, stderr = p.communicate(timeout=120)
        stop_s = time.perf_counter() - t0
        h.wait_for(lambda o=out: not h.engines_under(o), 5.0)
        left = h.engines_under(out)
        h.kill_all(left)
        after = h.snapshot(out / "records")
        lines = [s for s in stderr.strip().splitlines() if s.strip()]
        m = LINE.fullmatch(lines[0]) if len(lines) == 1 else None
        row = {"signal": signal.Signals(sig).name, "exit": p.returncode,
               "exit_ok": p.returncode == 128 + sig, "one_line": m is not None,
               "done_matches": bool(m) and int(m.group(1)) == len(after),
               "traceback": "Traceback" in stderr, "engines_left": len(left),
               "launched_after_signal": h.launched_after(out / "work", t_sig + 0.2),
               "records_lost": h.lost(before, after), "stop_s": round(stop_s, 2),
               "stderr": stderr.strip()[-300:]}
        rows.append(row)
        log(f"{row['signal']}: exit {row['exit']}, {stderr.strip()!r}, "
            f"{row['engines_left']} engines left, stopped in {stop_s:.2f} s")
    good = [r for r in rows if r["exit_ok"] and r["one_line"] and r["done_matches"]
            and not r["traceback"] and not r["engines_left"] and not r["records_lost"]
            and not r["launched_after_signal"]]
    return {"n": len(rows), "clean": len(good),
            "engines_left": sum(r["engines_left"] for r in rows),
            "launched_after_signal": sum(r["launched_after_signal"] for r in rows),
            "records_lost": sum(r["records_lost"] for r in rows),
            "tracebacks": sum(r["traceback"] for r in rows),
            "max_stop_s": max(r["stop_s"] for r in rows), "rows": rows}


def liggghts_orphans(work: Path, log) -> dict[str, Any]:
    from granbench.engines import get_engine

    if get_engine("liggghts").find() is None:
        return {"run": False, "reason": "liggghts not installed"}
    rows = []
    for nprocs in (1, 2):
        out = work / f"liggghts-{nprocs}"
        study = h.write_study(work / "liggghts.toml", engine="liggghts", deltas="[3.0]")
        p = h.start(["run", str(study), "--out", str(out), "--workers", "1", "--nprocs",
                     str(nprocs)], h.env(work / "cache-liggghts"))
        seen = h.wait_for(lambda o=out, n=nprocs: len(h.engines_under(o, "liggghts")) >= n,
                          120)
        running = h.engines_under(out, "liggghts")
        os.kill(p.pid, signal.SIGKILL)
        p.communicate()
        gone = h.wait_for(lambda o=out: not h.engines_under(o), 5.0)
        left = h.engines_under(out)
        h.kill_all(left)
        rows.append({"nprocs": nprocs, "engine_seen": seen, "engines_running": len(running),
                     "engines_left": len(left), "all_gone": gone})
        log(f"liggghts nprocs {nprocs}: {len(running)} engine processes at the kill, "
            f"{len(left)} left")
    return {"run": True, "kills": len(rows), "engines_left": sum(r["engines_left"]
                                                                 for r in rows), "rows": rows}


def warm_cache(work: Path, log) -> float:
    """Prepare the two packings' beds once, so that the kills land in slider runs (seconds)
    rather than always in a bed preparation that is then started again."""
    t0 = time.perf_counter()
    study = h.write_study(work / "warm.toml", deltas="[3.0]")
    done = h.run(["run", str(study), "--out", str(work / "warm"), "--workers", "2"],
                 h.env(work / "cache"))
    log(f"beds prepared in {done.wall_s:.0f} s (exit {done.code})")
    return time.perf_counter() - t0


def run_all(work: Path, quick: bool, log, seed: int = 16) -> dict[str, Any]:
    t0 = time.perf_counter()
    doc: dict[str, Any] = {"configuration": "quick" if quick else "full"}
    doc["warm_s"] = warm_cache(work, log)
    doc["kills"] = kills(work, 6 if quick else 22, seed, log)
    doc["signals"] = signals(work, 1 if quick else 3, seed, log)
    doc["file_system"] = fsfaults.run(work, Path(doc["kills"]["last_study"]),
                                      work / "kills.toml", log)
    doc["fuzz"] = fuzz.run(120 if quick else 360, seed, work / "fuzz")
    log(f"fuzz: {doc['fuzz']['tracebacks']} tracebacks in {doc['fuzz']['n_files']} files")
    doc["liggghts"] = liggghts_orphans(work, log)
    doc["summary"] = summary(doc)
    doc["wall_s"] = time.perf_counter() - t0
    return doc


def summary(doc: dict[str, Any]) -> dict[str, Any]:
    k, s, fs, fz = doc["kills"], doc["signals"], doc["file_system"], doc["fuzz"]
    lig = doc["liggghts"]
    return {
        "kills": k["kills"], "kills_survived": k["survived"],
        "engines_left_running": k["engines_left"] + s["engines_left"]
        + lig.get("engines_left", 0),
        "records_lost": k["records_lost"] + s["records_lost"] + fs["records_lost"],
        "interruptions": s["n"], "interruptions_clean": s["clean"],
        "fs_cases": fs["n"], "fs_cases_ok": fs["ok"], "fs_tracebacks": fs["tracebacks"],
        "fuzzed_files": fz["n_files"], "fuzz_tracebacks": fz["tracebacks"],
        "fuzz_multi_line": fz["multi_line_errors"],
        "liggghts_kills": lig.get("kills", 0),
    }


def write(out: Path, doc: dict[str, Any]) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    path = out / "faults.json"
    path.write_text(json.dumps(doc, indent=1, default=str))
    return path

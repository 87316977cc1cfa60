"""File-system faults, as a user meets them: every case must end in one line naming the path
and the cause (exit 2 for a bad argument, 1 for a fault, 0 where nothing is wrong for the
command) and never a traceback, with no finished record lost.

Read-only and full disks are small tmpfs mounts made for the case (this needs root, as
permission bits do not stop root); without mount rights those cases are reported as not run.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from granbench.bench import harness as h


@contextlib.contextmanager
def tmpfs(path: Path, size: str = "4m", fill_from: Path | None = None,
          readonly: bool = False) -> Iterator[Path]:
    """A fresh tmpfs at path (copied from fill_from, then made read-only if asked)."""
    path.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                   check=True, capture_output=True)
    try:
        if fill_from is not None:
            shutil.copytree(fill_from, path, dirs_exist_ok=True)
        if readonly:
            subprocess.run(["mount", "-o", "remount,ro", str(path)], check=True,
                           capture_output=True)
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def can_mount(work: Path) -> bool:
    try:
        with tmpfs(work / "mount-probe", size="64k"):
            return True
    except (subprocess.CalledProcessError, OSError):
        return False


def _case(name: str, done: h.Done, codes: tuple[int, ...], must_say: tuple[str, ...] = (),
          lines: int = 1, **extra: Any) -> dict[str, Any]:
    text = done.stderr
    ok = (done.code in codes and len(done.lines) <= lines and not done.traceback
          and all(s in text for s in must_say))
    return {"case": name, "exit": done.code, "ok": ok, "traceback": done.traceback,
            "stderr": text.strip()[-300:], **extra}


def run(work: Path, finished: Path, study: Path, log) -> dict[str, Any]:
    """`finished`: a finished study directory to copy; `study`: its study file."""
    work = work / "fs"
    work.mkdir(parents=True, exist_ok=True)
    cache = work.parent / "cache"
    env = h.env(cache)
    rows: list[dict[str, Any]] = []
    run_args = ["run", str(study), "--workers", "2"]

    a_file = work / "a-file"
    a_file.write_text("x")
    rows.append(_case("out is a file", h.run([*run_args, "--out", str(a_file)], env), (2,),
                      (str(a_file),)))
    under = a_file / "study"
    rows.append(_case("out under a file", h.run([*run_args, "--out", str(under)], env), (2,),
                      (str(under),)))
    rows.append(_case("export csv under a file", h.run(
        ["export", str(finished), "--csv", str(a_file / "x.csv")], env), (2,), ("x.csv",)))
    rows.append(_case("timeout nan", h.run([*run_args, "--timeout", "nan"], env), (2,),
                      ("--timeout",)))

    # damaged records in a copy of a finished study: passed over, then quarantined and redone
    dmg = work / "damaged"
    shutil.copytree(finished, dmg)
    recs = sorted((dmg / "records").glob("*.json"))
    recs[0].write_bytes(b"")
    recs[1].write_bytes(recs[1].read_bytes()[:40])
    recs[2].write_text("[]")
    for cmd in (["status", str(dmg)], ["report", str(dmg)],
                ["export", str(dmg), "--csv", str(work / "d.csv")]):
        rows.append(_case(f"damaged records: {cmd[0]}", h.run(cmd, env), (0,), ("damaged",)
                          if cmd[0] != "report" else ()))
    before = h.snapshot(dmg / "records")
    redo = h.run([*run_args, "--out", str(dmg)], env)
    after = h.snapshot(dmg / "records")
    quarantined = len(list((dmg / "records" / "quarantine").glob("*")))
    kept = {n: v for n, v in before.items() if n not in {r.name for r in recs[:3]}}
    rows.append(_case("damaged records: run redoes them", redo, (0,), lines=0,
                      quarantined=quarantined, records_lost=h.lost(kept, after),
                      records=len(after)))
    rows[-1]["ok"] = rows[-1]["ok"] and quarantined == 3 and len(after) == len(before)
    (dmg / "study.json").write_bytes(b"")
    rows.append(_case("damaged study.json: status", h.run(["status", str(dmg)], env), (2,),
                      ("study.json",)))

    if can_mount(work):
        rows += _mounted(work, finished, run_args, env, log)
    else:
        rows.append({"case": "read-only and full disks", "ok": None,
                     "stderr": "not run: cannot mount a tmpfs here"})
    for r in rows:
        log(f"fs {r['case']}: exit {r.get('exit')}, ok {r['ok']}: {r['stderr'][-140:]!r}")
    ran = [r for r in rows if r["ok"] is not None]
    return {"n": len(ran), "ok": sum(bool(r["ok"]) for r in ran),
            "tracebacks": sum(bool(r.get("traceback")) for r in ran),
            "records_lost": sum(r.get("records_lost", 0) for r in ran), "rows": rows}


def _mounted(work: Path, finished: Path, run_args: list[str], env: dict[str, str], log
             ) -> list[dict[str, Any]]:
    rows = []
    with tmpfs(work / "ro", readonly=True) as ro:
        rows.append(_case("out on a read-only mount", h.run(
            [*run_args, "--out", str(ro / "study")], env), (2,), (str(ro),)))
        done = h.run([*run_args, "--out", str(work / "rocache-study")],
                     {**env, "GRANBENCH_CACHE": str(ro / "cache")})
        rows.append(_case("read-only cache", done, (2,), ("GRANBENCH_CACHE",),
                          wall_s=round(done.wall_s, 1)))
    with tmpfs(work / "ro-study", fill_from=finished, readonly=True) as ro:
        n = len(list((ro / "records").glob("*.json")))
        st = h.run(["status", str(ro)], env)
        rows.append(_case("status on a read-only study", st, (0,), lines=0,
                          counts_right=st.stdout.startswith(f"done {n}")))
        rows.append(_case("report on a read-only study", h.run(["report", str(ro)], env),
                          (1,), (str(ro),)))
        rows.append(_case("export from a read-only study", h.run(
            ["export", str(ro), "--csv", str(work / "ro.csv")], env), (0,), lines=0))
        rows.append(_case("export into a read-only study", h.run(
            ["export", str(ro), "--csv", str(ro / "x.csv")], env), (2,), ("x.csv",)))
    # a disk that fills up during the study: the records written stay whole
    with tmpfs(work / "full", size="256k") as full:
        free = os.statvfs(full)
        filler = full / "filler"
        filler.write_bytes(b"\0" * max(0, free.f_bavail * free.f_frsize - 24 * 1024))
        out = full / "study"
        done = h.run([*run_args, "--out", str(out)],
                     {**env, "GRANBENCH_WORKDIR": str(work / "full-work")})
        kept = h.snapshot(out / "records")
        row = _case("disk full during the study", done, (1, 2), ("No space left",),
                    records_written=len(kept), damaged=h.damaged(out / "records"),
                    tmp_left=len([p for p in (out / "records").glob("*tmp*")])
                    if (out / "records").is_dir() else 0)
        row["ok"] = row["ok"] and row["damaged"] == 0 and row["tmp_left"] == 0
        filler.unlink()
        resumed = h.run([*run_args, "--out", str(out)],
                        {**env, "GRANBENCH_WORKDIR": str(work / "full-work")})
        row["records_lost"] = h.lost(kept, h.snapshot(out / "records"))
        row["resumed_exit"] = resumed.code
        rows.append(row)
    return rows

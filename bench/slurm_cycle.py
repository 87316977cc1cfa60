"""What a study on Slurm costs on one machine: a single-node Slurm brought up
(tests/slurm_cluster.py), the tiny reference-DEM slider study of tests/test_slurm.py run with
`--cluster slurm` (one job of 2 cores) after the same study with the local pool, then Slurm
torn down. Wall times of each phase, `--rounds` times. Needs root and Debian's slurmctld,
slurmd and munge.

    python bench/slurm_cycle.py [--rounds 2] [--out bench/results/slurm.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import slurm_cluster  # noqa: E402
from test_slurm import JOBS, STUDY, _env, granbench  # noqa: E402


def one_round(tmp: Path) -> dict[str, float]:
    study = tmp / "tiny.toml"
    study.write_text(STUDY)
    cache = tmp / "cache"
    t = {}
    t0 = time.perf_counter()
    local = granbench(["run", str(study), "--out", str(tmp / "local"), "--workers", "2"],
                      _env(GRANBENCH_CACHE=str(cache)), tmp)
    t["local_run_s"] = time.perf_counter() - t0  # includes preparing the bed
    assert local.returncode == 0, local.stderr
    t0 = time.perf_counter()
    with slurm_cluster.running_slurm() as s:
        t["up_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        p = granbench(["run", str(study), "--out", str(tmp / "slurm"), *JOBS],
                      _env(s.env, GRANBENCH_CACHE=str(cache)), tmp)
        t["slurm_run_s"] = time.perf_counter() - t0  # the bed comes from the cache
        assert p.returncode == 0, p.stderr
        t0 = time.perf_counter()
    t["down_s"] = time.perf_counter() - t0
    assert not s.leftovers()
    t["slurm_total_s"] = t["up_s"] + t["slurm_run_s"] + t["down_s"]
    return t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "slurm.json")
    args = ap.parse_args()
    why = slurm_cluster.unavailable()
    if why:
        print(f"skipped: {why}")
        return 0
    rounds = []
    for i in range(args.rounds):
        with tempfile.TemporaryDirectory(prefix="slurm-bench-") as tmp:
            rounds.append(one_round(Path(tmp)))
        print(f"round {i + 1}: " + ", ".join(f"{k} {v:.1f}" for k, v in rounds[-1].items()))
    result = {
        "what": "single-node Slurm bring-up, tiny reference slider study (2 runs) via "
                "--cluster slurm (1 job x 2 cores), teardown; the local pool's run of the "
                "same study first (it prepares the bed the Slurm run reuses)",
        "machine": {"cpus": os.cpu_count(), "load_1min_at_end": os.getloadavg()[0],
                    "python": platform.python_version()},
        "rounds": rounds,
        "median": {k: statistics.median(r[k] for r in rounds) for k in rounds[0]},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

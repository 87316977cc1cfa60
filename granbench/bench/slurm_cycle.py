"""What a study on Slurm costs on one machine: a single-node Slurm brought up
(slurm_cluster.py), a tiny reference-DEM slider study (also tests/test_slurm.py's) run with
`--cluster slurm` (one job of 2 cores) after the same study with the local pool, then Slurm
torn down. Wall times of each phase, `--rounds` times. Needs root and Debian's slurmctld,
slurmd and munge.

    python -m granbench.bench.slurm_cycle [--rounds 2] [--out bench/results/slurm.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from granbench.bench import slurm_cluster

ROOT = Path(__file__).resolve().parents[2]

# two runs on one small bed: seconds of CPU for the reference DEM
STUDY = """
[study]
name = "tiny"
scene = "slider"
engine = "reference"
repeats = 1
theta_a = 28.0
[fixed]
length_d = 8.0
width_d = 6.0
depth_d = 2.0
diameter_m = 6.0e-3
young_pa = 5.0e6
sigma_star = 9.0
shallow_ok = true
l_star = 3.0
max_time_s = 0.15
relax_s = 0.02
[grid]
delta_theta_deg = [3.0]
p_star = [0.2, 5.0]
"""
JOBS = ["--cluster", "slurm", "--partition", "debug", "--cores", "2", "--memory", "2GB",
        "--walltime", "00:10:00", "--jobs", "1", "--interface", "lo"]


def _env(base: dict[str, str] | None = None, **extra: str) -> dict[str, str]:
    base = dict(os.environ if base is None else base)
    path = os.pathsep.join([str(ROOT), base.get("PYTHONPATH", "")])
    return {**base, "PYTHONPATH": path, **extra}


def granbench(args: list[str], env: dict[str, str], cwd: Path, timeout: float = 600
              ) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "granbench", *args], capture_output=True,
                          text=True, timeout=timeout, env=env, cwd=cwd)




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

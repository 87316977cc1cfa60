"""Speed of the reference DEM on a settled 2D bed of disks, and LIGGGHTS on the same bed.

The bed: N disks (r = 1 mm, thickness 2 mm, rho 2500) on a hexagonal lattice, 100 per row,
touching, between a floor and two side walls, under gravity; Hertz-Mindlin (E 1e7 Pa,
nu 0.25, e 0.5 with no tension: damping_ratio from granbench.contact, LIGGGHTS
`limitForce on` with the matching coefficientRestitution keyword, mu 0.5), dt 1e-5 s
(0.12 Rayleigh steps), skin 0.2 r. It settles for `--settle` steps, then `--steps` steps are
timed (best of `--reps` repeats: the machine may be shared). Reported: particle-steps/s per
N, neighbour builds, contacts, peak memory at the largest N (tracemalloc of the numpy arrays
+ the process's max RSS), a cProfile summary, and with LIGGGHTS installed the same bed in
LIGGGHTS (`dimension 2`, `fix enforce2d`, the identical positions through read_data), one
core each, the same settle and timed steps, and the speed ratio. The LIGGGHTS run must keep
all N atoms and the disks' mass (checked from its thermo output; the bench fails otherwise).
LIGGGHTS gives a 2D atom the inertia of a sphere (2/5 m r^2, the reference 1/2 m r^2 of a
disk): the rotations differ slightly, the cost per step does not.

3D (bed3d.py, bench3d.py), in the same invocation unless --no-3d: a settled bed
of polydisperse glass-like spheres (d 2 mm, r_max/r_min 1.2, E 1e7, mu 0.5, no rolling
friction, periodic x y, base wall), the reference at --sizes-3d (footprint growing with N,
same depth), peak memory at the largest, a profile, and LIGGGHTS on the identical 2500-sphere
bed (read_data of the reference's settled positions, the same dt, skin, settle and timed
steps). Keys reference_3d, memory_3d, profile_3d, liggghts_3d, ratio_3d (wall / wall),
ratio_3d_cpu (CPU / CPU: LIGGGHTS' loop CPU is its process minus a baseline process without
the timed run). The compared bed runs a second time on the generic contact path (the fused
3D kernel off, granbench.reference.fused3d): reference_3d_generic, fused_3d_speedup (CPU)
and ratio_3d_generic, before/after in one run. The 2D ratio_reference_to_liggghts is the
reference's CPU against LIGGGHTS' loop wall time, kept as it was.

    python3 -m granbench.bench.reference_bench [--sizes 1000 2000 4000 8000] [--no-liggghts]
        [--sizes-3d 625 1250 2500 5000] [--no-3d]
    python3 -m granbench.bench.reference_bench --quick      # small N, a few seconds
Writes bench/results/reference.json (--quick: bench/results/reference_quick.json).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import sys
import time
import tracemalloc
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, before numpy loads
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from granbench import contact
from granbench.bench import bench3d, liggghts_run, profiling
from granbench.reference import particles
from granbench.reference.contacts import ContactLaw, Material
from granbench.reference.simulation import Simulation
from granbench.reference.walls import PlaneWall

ROOT = Path(__file__).resolve().parents[2]

R, THICK, RHO, E, NU, REST, MU, G, DT = 1e-3, 2e-3, 2500.0, 1e7, 0.25, 0.5, 0.5, 9.81, 1e-5
BETA = contact.damping_ratio("hertz", REST)  # no-tension damping giving exactly REST
COLS = 100
SKIN = 0.2 * R


def lattice(n: int) -> tuple[np.ndarray, float]:
    """Hex lattice centres (2, n), 100 per row, touching; and the box width."""
    d = 2 * R
    i = np.arange(n)
    row, col = i // COLS, i % COLS
    x = (col + 0.5 + 0.5 * (row % 2)) * d
    y = R + row * d * math.sqrt(3) / 2
    return np.vstack([x, y]), (COLS + 0.5) * d


def bed(n: int) -> Simulation:
    x, width = lattice(n)
    p = particles.disks(x, R, RHO, THICK)
    mat = Material(E, NU)
    law = ContactLaw.between("hertz", mat, mat, BETA, MU)
    walls = [PlaneWall(np.zeros(2), np.array([0.0, 1.0]), law),
             PlaneWall(np.zeros(2), np.array([1.0, 0.0]), law),
             PlaneWall(np.array([width, 0.0]), np.array([-1.0, 0.0]), law)]
    return Simulation(p, law, DT, walls=walls, gravity=np.array([0.0, -G]), skin=SKIN)


def time_reference(n: int, settle: int, steps: int, reps: int) -> dict:
    sim = bed(n)
    sim.run(settle, 0, 1000)
    builds0 = sim.nl.builds
    best = wall_best = math.inf
    for _ in range(reps):  # CPU time: the machine may be shared; best of reps
        t0, w0 = time.process_time(), time.perf_counter()
        out = sim.run(steps, 0, 1000)
        best = min(best, time.process_time() - t0)
        wall_best = min(wall_best, time.perf_counter() - w0)
        assert out.status == "ok", out.reason
    return {"n": n, "steps": steps, "best_cpu_s": best, "best_wall_s": wall_best,
            "particle_steps_per_s": n * steps / best,
            "steps_per_s": steps / best, "neighbour_builds_per_1000_steps":
            1000 * (sim.nl.builds - builds0) / (steps * reps), "contacts": sim.n_contacts(),
            "candidate_pairs": int(sim.nl.pi.size), "kinetic_energy_J": sim.p.kinetic_energy()}


def memory(n: int, steps: int = 50) -> dict:
    tracemalloc.start()
    sim = bed(n)
    sim.run(steps, 0, 1000)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    del sim
    return {"n": n, "tracemalloc_peak_MB": peak / 2**20,
            "process_max_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def profile(n: int, settle: int, steps: int, top: int = 12) -> dict:
    sim = bed(n)
    sim.run(settle, 0, 1000)
    return profiling.profile_run(sim, steps, top)


LIGGGHTS_DECK = """\
# granbench bench: settled 2D bed of {n} disks (same positions as bench/reference_bench.py)
atom_style granular
atom_modify map array
boundary f f p
newton off
communicate single vel yes
units si
dimension 2
read_data bed.data
neighbor {skin!r} bin
neigh_modify delay 0 every 1 check yes
fix m1 all property/global youngsModulus peratomtype {young!r}
fix m2 all property/global poissonsRatio peratomtype {nu!r}
fix m3 all property/global coefficientRestitution peratomtypepair 1 {e_keyword!r}
fix m4 all property/global coefficientFriction peratomtypepair 1 {mu!r}
pair_style gran model hertz tangential history limitForce on
pair_coeff * *
timestep {dt!r}
fix gravi all gravity {g!r} vector 0.0 -1.0 0.0
fix wb all wall/gran model hertz tangential history primitive type 1 yplane 0.0 limitForce on
fix wl all wall/gran model hertz tangential history primitive type 1 xplane 0.0 limitForce on
fix wr all wall/gran model hertz tangential history primitive type 1 xplane {width!r} limitForce on
fix integr all nve/sphere
fix e2d all enforce2d
variable mtot equal mass(all)
thermo_style custom step atoms ke v_mtot
thermo_modify lost error
thermo {thermo}
run {settle}
run {steps}
"""


def liggghts_data(n: int) -> tuple[str, float, float]:
    """read_data text with the reference's lattice (the same bed, atom for atom), the wall
    position and the disks' mass. In 2D LIGGGHTS takes the data file's density as an areal
    density (mass = pi r^2 rho, measured: a create_atoms + set density bed got 375x the disk
    mass), so rho_areal = rho t gives the reference disk's pi r^2 t rho."""
    x, width = lattice(n)
    d = 2 * R
    height = float(x[1].max()) + 40 * d  # room above: nothing may leave the fixed box
    rho_areal = RHO * THICK
    lines = ["LIGGGHTS data file (granbench bench)", "", f"{n} atoms", "1 atom types", "",
             f"{-d!r} {width + d!r} xlo xhi", f"{-d!r} {height!r} ylo yhi",
             "-0.002 0.002 zlo zhi", "", "Atoms", ""]
    lines += [f"{i + 1} 1 {d!r} {rho_areal!r} {float(x[0, i])!r} {float(x[1, i])!r} 0.0"
              for i in range(n)]
    return "\n".join(lines) + "\n", width, n * math.pi * R**2 * THICK * RHO


def time_liggghts(n: int, settle: int, steps: int, reps: int) -> dict | None:
    data, width, mass = liggghts_data(n)
    deck = LIGGGHTS_DECK.format(
        n=n, width=width, skin=SKIN, young=E, nu=NU, mu=MU, dt=DT, g=G,
        e_keyword=contact.restitution_keyword_for(BETA), settle=settle, steps=steps,
        thermo=max(1, min(1000, steps)))
    out = liggghts_run.time_deck(deck, data, n, mass, settle, steps, reps)
    # the timed run's loop time (wall) of the best repeat; the whole process's CPU time
    # includes setup and the settling run, so it only bounds the load-free loop time
    if out is not None:
        out.update({"areal_density_used": RHO * THICK,
                    "coefficientRestitution_keyword": contact.restitution_keyword_for(BETA)})
    return out


def cpu() -> dict:
    """The processor's model and its widest SIMD (numpy's loops dispatch on it, LIGGGHTS'
    Debian build is compiled for the baseline x86-64), so that ratios from different
    machines are not mixed up."""
    info: dict = {"cpu_model": platform.processor() or platform.machine()}
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return info
    fields = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    flags = set(fields.get("flags", "").split())
    info["cpu_model"] = fields.get("model name", info["cpu_model"])
    info["simd"] = next((f for f in ("avx512f", "avx2", "avx", "sse4_2") if f in flags), "")
    return info


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 4000, 8000])
    ap.add_argument("--settle", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--no-liggghts", action="store_true")
    ap.add_argument("--sizes-3d", type=int, nargs="+", default=[625, 1250, 2500, 5000])
    ap.add_argument("--presettle-3d", type=float, default=0.4,
                    help="longest pouring time [s] of the 3D beds before they count as set")
    ap.add_argument("--no-3d", action="store_true")
    ap.add_argument("--quick", action="store_true",
                    help="small N and few steps (a few seconds): a smoke run of the bench")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    if args.quick:
        args.sizes, args.settle, args.steps, args.reps = [200, 400], 200, 100, 1
        # a tiny 3D bed poured for 0.01 s only: not settled, a smoke run of the 3D path
        args.sizes_3d, args.presettle_3d = [100, 200], 0.01
    if args.out is None:
        name = "reference_quick.json" if args.quick else "reference.json"
        args.out = ROOT / "bench" / "results" / name
    dt_r = contact.rayleigh_time_step(R, RHO, E, NU)
    res: dict = {"bed": {"radius_m": R, "thickness_m": THICK, "density": RHO, "young": E,
                         "poisson": NU, "restitution": REST, "damping_ratio": BETA,
                         "no_tension": True, "friction": MU, "dt": DT,
                         "dt_over_rayleigh": DT / dt_r, "per_row": COLS, "skin_m": SKIN,
                         "settle_steps": args.settle, "model": "hertz"},
                 "machine": {"python": platform.python_version(), "numpy": np.__version__,
                             "cpu_count": os.cpu_count(), **cpu(),
                             "load_avg_start": os.getloadavg()}}
    res["reference"] = []
    for n in args.sizes:
        r = time_reference(n, args.settle, args.steps, args.reps)
        print(f"reference N={n}: {r['particle_steps_per_s']:.3g} particle-steps/s "
              f"({r['contacts']} contacts, {r['neighbour_builds_per_1000_steps']:.2f} "
              "builds/1000 steps)", flush=True)
        res["reference"].append(r)
    res["memory"] = memory(max(args.sizes))
    print(f"memory N={res['memory']['n']}: tracemalloc peak "
          f"{res['memory']['tracemalloc_peak_MB']:.1f} MB, max RSS "
          f"{res['memory']['process_max_rss_MB']:.0f} MB", flush=True)
    n_cmp = 4000 if 4000 in args.sizes else max(args.sizes)
    prof = profile(n_cmp, args.settle, args.steps)
    print(prof.pop("text"))
    res["profile"] = prof
    if not args.no_liggghts:
        n_l = n_cmp
        try:
            lg = time_liggghts(n_l, args.settle, args.steps, max(1, args.reps - 1))
        except liggghts_run.LiggghtsBedError as exc:
            print(f"LIGGGHTS side failed: {exc}", file=sys.stderr)
            return 1
        res["liggghts"] = lg
        if lg and "particle_steps_per_s" in lg:
            ref = next(r for r in res["reference"] if r["n"] == n_l)
            res["ratio_reference_to_liggghts"] = (ref["particle_steps_per_s"]
                                                  / lg["particle_steps_per_s"])
            # on a shared machine the loop's wall time overstates LIGGGHTS' cost; the CPU
            # time (whole process, settle included) gives the load-free comparison
            res["ratio_reference_to_liggghts_cpu"] = (ref["particle_steps_per_s"] / lg[
                "particle_steps_per_cpu_s_incl_settle"])
            print(f"liggghts N={lg['n']}: {lg['particle_steps_per_s']:.3g} particle-steps/s "
                  f"(loop wall), {lg['particle_steps_per_cpu_s_incl_settle']:.3g} per CPU s; "
                  f"reference/liggghts = {res['ratio_reference_to_liggghts']:.2f} (wall), "
                  f"{res['ratio_reference_to_liggghts_cpu']:.2f} (CPU)")
        else:
            print(f"liggghts: {lg}")
    if not args.no_3d:
        res["machine"]["load_avg_start_3d"] = os.getloadavg()
        if bench3d.run(res, args.sizes_3d, args.settle, args.steps, args.reps,
                       not args.no_liggghts, args.presettle_3d):
            return 1
    res["machine"]["load_avg_end"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

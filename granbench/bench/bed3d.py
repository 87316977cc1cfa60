"""The 3D half of the bench: a settled bed of polydisperse spheres, reference and LIGGGHTS.

The bed: glass-like spheres (granbench.scenes.grains.GrainParams: d 2 mm, r_max/r_min 1.2
uniform in radius, rho 2500, softened E 1e7 Pa, nu 0.25, e 0.5 with no tension, mu 0.5, no
rolling friction, dt 0.1 Rayleigh steps of the smallest sphere), periodic in x and y, a base
wall z = 0, gravity -z. The footprint grows with N (side 20 d at 2500 spheres) so the depth,
hence the contacts per sphere, stays the same across N: the scaling measures the engine, not a
changing bed. A loose lattice cloud (granbench.scenes.packing.loose_cloud, the scenes' own
initial state) falls and settles in the reference, untimed. Those settled positions, at rest
and without contact history, are the start of both timed engines: the reference and
LIGGGHTS (read_data, the same box, dt, skin, law and step counts), `settle` steps then
`steps` timed steps, one core each.
"""

from __future__ import annotations

import math
import resource
import time
import tracemalloc
from dataclasses import dataclass

import numpy as np

from granbench import contact
from granbench.reference import cases, particles, timestep
from granbench.reference.scenes import translational_ke
from granbench.reference.simulation import Simulation
from granbench.scenes import packing
from granbench.scenes.grains import GRAVITY, GrainParams

GRAINS = GrainParams(diameter_m=2e-3, polydispersity=1.2, rolling_friction=0.0)
D = GRAINS.diameter_m
CTX = GRAINS.material_context()
PAIR_LAW, WALL_LAW = cases.laws(CTX)  # the reference's own mapping of the material keys
DT = float(CTX["dt"])
SKIN = 0.2 * D / 2  # the 2D bench's absolute skin; the same in both engines
SIDE_2500 = 20.0  # footprint side in d at 2500 spheres (about 5.5 d deep)
SEED = 1


@dataclass
class Bed3D:
    """Settled positions (3, N), radii, the periodic footprint and the box height."""

    x: np.ndarray
    radius: np.ndarray
    lx: float
    ly: float
    lz: float
    settle_steps: int
    settled: bool
    ke_per_grain_J: float
    settle_wall_s: float

    @property
    def n(self) -> int:
        return int(self.radius.size)

    @property
    def mass(self) -> float:
        return float((4.0 / 3.0 * math.pi * self.radius**3 * GRAINS.density_kg_m3).sum())


def simulation(x: np.ndarray, radius: np.ndarray, lx: float, ly: float, lz: float,
               skin: float = SKIN) -> Simulation:
    """The reference on this bed: spheres at rest, no history, periodic x y, base wall."""
    p = particles.spheres(x, radius, GRAINS.density_kg_m3)
    walls = [cases.base_wall(WALL_LAW)]
    # refuse a dt above the critical step, as the reference's scenes do
    pair = timestep.standard_pairings(PAIR_LAW, [WALL_LAW], float(radius.min()),
                                      float(p.mass.min()), p.n)
    timestep.check_time_step(DT, timestep.critical_time_step(
        "hertz", float(radius.min()), GRAINS.density_kg_m3, GRAINS.young_pa, GRAINS.poisson,
        pair))
    return Simulation(p, PAIR_LAW, DT, walls=walls, gravity=np.array([0.0, 0.0, -GRAVITY]),
                      box_lo=[0.0, 0.0, -D], box_hi=[lx, ly, lz], periodic=[True, True, False],
                      skin=skin)


def settle(n: int, max_time_s: float = 0.4, ke_ratio: float = 1e-5) -> Bed3D:
    """Pour a loose cloud and let it settle in the reference: stop after the free fall once
    the kinetic energy per grain is below ke_ratio m g d (the bed scene's criterion), or at
    max_time_s (then settled = False)."""
    side = SIDE_2500 * D * math.sqrt(n / 2500.0)
    cloud = packing.loose_cloud(n, side, side, GRAINS.r_min, GRAINS.r_max, SEED, z0=0.0)
    x = cloud[["x", "y", "z"]].to_numpy().T.copy()
    r = cloud.radius.to_numpy()
    lz = float((cloud.z + cloud.radius).max()) + 4 * D  # grains never reach the lid
    # a wider skin while pouring: falling grains would otherwise force a rebuild every step
    sim = simulation(x, r, side, side, lz, skin=0.4 * GRAINS.r_min)
    m = contact.sphere_mass(D / 2, GRAINS.density_kg_m3)
    ke_settled = ke_ratio * m * GRAVITY * D * n
    fall_steps = math.ceil(math.sqrt(2 * lz / GRAVITY) / DT)
    max_steps = max(1, math.ceil(max_time_s / DT))
    chunk, done, settled = 500, 0, False
    w0 = time.perf_counter()
    while done < max_steps:
        out = sim.run(min(chunk, max_steps - done), 0, 500)
        if out.status != "ok":
            raise RuntimeError(f"3D bed N={n} unstable while settling: {out.reason}")
        done += out.steps
        if done >= fall_steps and translational_ke(sim) < ke_settled:
            settled = True
            break
    xs = sim.p.x.copy()
    for k, length in ((0, side), (1, side)):  # into [0, L): read_data needs the cell
        xs[k] = np.mod(xs[k], length)
        xs[k][xs[k] >= length] = 0.0
    top = float((xs[2] + r).max())
    return Bed3D(xs, r, side, side, top + 6 * D, done, settled, translational_ke(sim) / n,
                 time.perf_counter() - w0)


def tile_x(bed: Bed3D) -> Bed3D:
    """Two copies of a settled periodic bed side by side in x: a settled bed of twice N at
    the same depth, without settling again (a periodic cell tiles exactly). The footprint
    becomes 2:1 instead of square; the cost per sphere does not depend on that."""
    x = np.hstack([bed.x, bed.x + np.array([[bed.lx], [0.0], [0.0]])])
    return Bed3D(x, np.concatenate([bed.radius, bed.radius]), 2 * bed.lx, bed.ly, bed.lz,
                 bed.settle_steps, bed.settled, bed.ke_per_grain_J, 0.0)


def timed_simulation(bed: Bed3D, generic: bool = False) -> Simulation:
    """generic: the contact path without the fused 3D kernel (granbench.reference.fused3d),
    for the before/after comparison; the same law up to rounding."""
    sim = simulation(bed.x, bed.radius, bed.lx, bed.ly, bed.lz)
    if generic:  # before any history exists: the generic path from here on
        sim.fused = None
    return sim


def time_reference(bed: Bed3D, settle_steps: int, steps: int, reps: int,
                   generic: bool = False) -> dict:
    sim = timed_simulation(bed, generic)
    out = sim.run(settle_steps, 0, 1000)
    assert out.status == "ok", out.reason
    builds0 = sim.nl.builds
    cpu = wall = math.inf
    for _ in range(reps):  # best of reps: the machine may be shared
        t0, w0 = time.process_time(), time.perf_counter()
        out = sim.run(steps, 0, 1000)
        cpu = min(cpu, time.process_time() - t0)
        wall = min(wall, time.perf_counter() - w0)
        assert out.status == "ok", out.reason
    n = bed.n
    return {"n": n, "steps": steps, "settle_steps": settle_steps, "best_cpu_s": cpu,
            "best_wall_s": wall, "particle_steps_per_s": n * steps / cpu,
            "particle_steps_per_wall_s": n * steps / wall, "steps_per_s": steps / cpu,
            "neighbour_builds_per_1000_steps": 1000 * (sim.nl.builds - builds0)
            / (steps * reps), "contacts": sim.n_contacts(),
            "contacts_per_sphere": 2 * sim.n_contacts() / n,
            "candidate_pairs": int(sim.nl.pi.size), "footprint_d": [bed.lx / D, bed.ly / D],
            "contact_path": "generic" if sim.fused is None else type(sim.fused).__name__,
            "kinetic_energy_end_J": translational_ke(sim),
            "presettle": {"steps": bed.settle_steps, "settled": bed.settled,
                          "ke_per_grain_J": bed.ke_per_grain_J,
                          "wall_s": bed.settle_wall_s}}


def memory(bed: Bed3D, steps: int = 50) -> dict:
    """Peak numpy/Python allocations of building the timed simulation and 50 steps."""
    tracemalloc.start()
    sim = timed_simulation(bed)
    sim.run(steps, 0, 1000)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    del sim
    return {"n": bed.n, "tracemalloc_peak_MB": peak / 2**20,
            "process_max_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


LIGGGHTS_DECK = """\
# granbench bench: settled 3D bed of {n} spheres (the reference's positions, bench/bed3d.py)
atom_style granular
atom_modify map array
boundary p p f
newton off
communicate single vel yes
units si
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
fix gravi all gravity {g!r} vector 0.0 0.0 -1.0
fix wb all wall/gran model hertz tangential history primitive type 1 zplane 0.0 limitForce on
fix integr all nve/sphere
variable mtot equal mass(all)
thermo_style custom step atoms ke v_mtot
thermo_modify lost error
thermo {thermo}
run {settle}
"""


def liggghts_decks(bed: Bed3D, settle_steps: int, steps: int) -> tuple[str, str, str]:
    """(full deck, baseline deck without the timed run, read_data text)."""
    e_kw = contact.restitution_keyword_for(float(CTX["damping_ratio"]))
    base = LIGGGHTS_DECK.format(n=bed.n, skin=SKIN, young=GRAINS.young_pa, nu=GRAINS.poisson,
                                e_keyword=e_kw, mu=GRAINS.friction, dt=DT, g=GRAVITY,
                                thermo=max(1, min(1000, steps)), settle=settle_steps)
    lines = ["LIGGGHTS data file (granbench bench, 3D)", "", f"{bed.n} atoms",
             "1 atom types", "", f"0.0 {bed.lx!r} xlo xhi", f"0.0 {bed.ly!r} ylo yhi",
             f"{-D!r} {bed.lz!r} zlo zhi", "", "Atoms", ""]
    lines += [f"{i + 1} 1 {2 * float(bed.radius[i])!r} {GRAINS.density_kg_m3!r} "
              f"{float(bed.x[0, i])!r} {float(bed.x[1, i])!r} {float(bed.x[2, i])!r}"
              for i in range(bed.n)]
    return base + f"run {steps}\n", base, "\n".join(lines) + "\n"


def bed_description(sizes: list[int]) -> dict:
    return {"diameter_m": D, "r_min_m": GRAINS.r_min, "r_max_m": GRAINS.r_max,
            "polydispersity": GRAINS.polydispersity, "density": GRAINS.density_kg_m3,
            "young": GRAINS.young_pa, "poisson": GRAINS.poisson,
            "restitution": GRAINS.restitution, "damping_ratio": CTX["damping_ratio"],
            "coefficientRestitution_keyword": contact.restitution_keyword_for(
                float(CTX["damping_ratio"])), "friction": GRAINS.friction,
            "rolling_friction": 0.0, "model": "hertz", "dt": DT,
            "dt_over_rayleigh": GRAINS.timestep_fraction, "skin_m": SKIN,
            "lateral": "periodic x y", "base": "flat wall z=0",
            "footprint_side_d_at_2500": SIDE_2500, "cloud_seed": SEED, "sizes": sizes}

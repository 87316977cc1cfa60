"""Driver of the 3D half of reference_bench.py: N-scaling of the reference, its memory and
profile, and LIGGGHTS on the identical bed (see bed3d.py for the bed)."""

from __future__ import annotations

import sys

from granbench.bench import bed3d, liggghts_run, profiling


def beds(sizes: list[int], n_cmp: int, presettle_s: float) -> dict[int, bed3d.Bed3D]:
    """Settled beds per N. Above the comparison size, a bed twice one already settled is
    that bed tiled (settling 5000 spheres would take minutes of the bench's time); the
    compared bed itself is always poured and settled."""
    out: dict[int, bed3d.Bed3D] = {}
    for n in sorted(sizes):
        if n > n_cmp and n % 2 == 0 and n // 2 in out:
            out[n] = bed3d.tile_x(out[n // 2])
        else:
            out[n] = bed3d.settle(n, presettle_s)
        b = out[n]
        print(f"3D bed N={n}: {b.lx / bed3d.D:.1f} x {b.ly / bed3d.D:.1f} d, pre-settled "
              f"{b.settle_steps} steps ({'settled' if b.settled else 'NOT settled'}, "
              f"{b.settle_wall_s:.0f} s)", flush=True)
    return out


def run(res: dict, sizes: list[int], settle: int, steps: int, reps: int, liggghts: bool,
        presettle_s: float) -> int:
    """Fill res with the 3D keys; 1 when the LIGGGHTS bed check failed, else 0."""
    n_cmp = 2500 if 2500 in sizes else max(sizes)
    settled = beds(sizes, n_cmp, presettle_s)
    res["bed_3d"] = bed3d.bed_description(sorted(sizes)) | {"settle_steps": settle,
                                                             "presettle_max_s": presettle_s}
    res["reference_3d"] = []
    for n in sorted(sizes):
        r = bed3d.time_reference(settled[n], settle, steps, reps)
        res["reference_3d"].append(r)
        print(f"reference 3D N={n}: {r['particle_steps_per_s']:.3g} particle-steps/s (CPU), "
              f"{r['particle_steps_per_wall_s']:.3g} (wall); {r['contacts_per_sphere']:.2f} "
              f"contacts/sphere, {r['neighbour_builds_per_1000_steps']:.2f} builds/1000 "
              "steps", flush=True)
    # before/after in the same run: the compared bed on the generic contact path
    gen = res["reference_3d_generic"] = bed3d.time_reference(settled[n_cmp], settle, steps,
                                                             reps, generic=True)
    fused = next(r for r in res["reference_3d"] if r["n"] == n_cmp)
    res["fused_3d_speedup"] = gen["best_cpu_s"] / fused["best_cpu_s"]
    res["fused_3d_speedup_wall"] = gen["best_wall_s"] / fused["best_wall_s"]
    print(f"reference 3D N={n_cmp} generic path: {gen['particle_steps_per_s']:.3g} "
          f"particle-steps/s (CPU); fused/generic = {res['fused_3d_speedup']:.2f} (CPU), "
          f"{res['fused_3d_speedup_wall']:.2f} (wall)", flush=True)
    mem = res["memory_3d"] = bed3d.memory(settled[max(sizes)])
    print(f"memory 3D N={mem['n']}: tracemalloc peak {mem['tracemalloc_peak_MB']:.1f} MB, "
          f"max RSS {mem['process_max_rss_MB']:.0f} MB (process so far)", flush=True)
    sim = bed3d.timed_simulation(settled[n_cmp])
    sim.run(settle, 0, 1000)
    prof = profiling.profile_run(sim, steps)
    print(prof.pop("text"))
    res["profile_3d"] = prof
    if not liggghts:
        return 0
    bed = settled[n_cmp]
    deck, baseline, data = bed3d.liggghts_decks(bed, settle, steps)
    try:
        lg = liggghts_run.time_deck(deck, data, bed.n, bed.mass, settle, steps,
                                    max(1, reps - 1), baseline_deck=baseline)
    except liggghts_run.LiggghtsBedError as exc:
        print(f"LIGGGHTS 3D side failed: {exc}", file=sys.stderr)
        return 1
    res["liggghts_3d"] = lg
    if lg is None:
        print("liggghts 3D: not installed")
        return 0
    ref = next(r for r in res["reference_3d"] if r["n"] == n_cmp)
    # wall against wall (what a user waits), and CPU against CPU: on a shared machine the
    # CPU times are the load-free comparison; LIGGGHTS' loop CPU is the full process minus
    # a baseline process doing everything but the timed run
    res["ratio_3d"] = ref["particle_steps_per_wall_s"] / lg["particle_steps_per_s"]
    lg_cpu = lg.get("particle_steps_per_cpu_s") or lg["particle_steps_per_cpu_s_incl_settle"]
    res["ratio_3d_cpu"] = ref["particle_steps_per_s"] / lg_cpu
    res["ratio_3d_cpu_incl_settle"] = (ref["particle_steps_per_s"]
                                       / lg["particle_steps_per_cpu_s_incl_settle"])
    res["ratio_3d_generic"] = gen["particle_steps_per_wall_s"] / lg["particle_steps_per_s"]
    res["ratio_3d_cpu_generic"] = gen["particle_steps_per_s"] / lg_cpu
    print(f"liggghts 3D N={lg['n']}: {lg['particle_steps_per_s']:.3g} particle-steps/s "
          f"(loop wall), {lg_cpu:.3g} per CPU s; reference/liggghts = "
          f"{res['ratio_3d']:.2f} (wall), {res['ratio_3d_cpu']:.2f} (CPU), generic path "
          f"{res['ratio_3d_generic']:.2f} (wall), {res['ratio_3d_cpu_generic']:.2f} (CPU); "
          "KE at the end "
          f"{ref['kinetic_energy_end_J']:.3g} J (reference), "
          f"{lg['kinetic_energy_end_J']:.3g} J (LIGGGHTS)", flush=True)
    return 0

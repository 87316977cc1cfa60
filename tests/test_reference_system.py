"""Reference DEM: many-particle checks (energy conservation, static column, neighbour search,
history across rebuilds), the time-step refusal and the unstable verdict."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from granbench import contact
from granbench.errors import InputError
from granbench.reference import cases, particles, timestep
from granbench.reference.contacts import ContactLaw, Material
from granbench.reference.neighbours import NeighbourList
from granbench.reference.simulation import Simulation
from granbench.reference.walls import PlaneWall

R, RHO, E, NU, G = 1e-3, 2500.0, 5e7, 0.25, 9.81
MAT = Material(E, NU)


def test_elastic_gas_conserves_energy():
    """64 spheres, e = 1, mu = 0, periodic box (solid fraction 10 %, ~500 collisions):
    kinetic + Hertz elastic energy to 1e-4 over 10^4 steps at dt = t_contact / 50.
    (Velocity Verlet's error is ~1e-4 of the pair energy per collision at this dt, random
    in sign, so a dense gas with 10x more collisions drifts ~5e-4.)"""
    rng = np.random.default_rng(10007)
    n_side, box = 4, 14e-3
    g = (np.arange(n_side) + 0.5) * box / n_side
    x = np.array(list(itertools.product(g, g, g))).T + rng.uniform(-5e-4, 5e-4, (3, 64))
    v = rng.normal(0.0, 1.0, (3, 64))
    v -= v.mean(axis=1, keepdims=True)
    radius = rng.uniform(0.9, 1.1, 64) * R
    p = particles.spheres(x, radius, RHO, v=v)
    law = ContactLaw.between("hertz", MAT, MAT, 0.0, 0.0)
    m_eff = float(p.mass.min()) / 2
    t_c = contact.hertz_impact(R / 2, m_eff, law.e_star, 2.0 * 1.7)["contact_time"]
    sim = Simulation(p, law, t_c / 50, box_lo=[0, 0, 0], box_hi=[box] * 3,
                     periodic=[True] * 3)
    e0 = sim.total_energy()
    p0 = (sim.p.v * sim.p.mass).sum(axis=1)
    energies = [e0]
    collisions = 0
    for _ in range(100):
        assert sim.run(100, 0).status == "ok"
        energies.append(sim.total_energy())
        collisions += sim.n_contacts()  # sampled every 100 steps
    drift = max(abs(e - e0) for e in energies) / e0
    print(f"elastic gas: max |dE|/E0 = {drift:.2e} over 10^4 steps, {sim.nl.builds} builds")
    hits = collisions * 100 / 50  # mean contacts x steps / steps per contact
    assert hits > 200 and sim.nl.builds > 5
    assert drift < 1e-4
    # momentum is conserved exactly by the pair forces
    p1 = (sim.p.v * sim.p.mass).sum(axis=1)
    assert np.abs(p1 - p0).max() < 1e-12 * np.abs(sim.p.v * sim.p.mass).sum()


@pytest.mark.parametrize("model", ["hertz", "hooke"])
def test_static_column_overlaps(model):
    """5 spheres stacked on a plane settle to the analytic overlaps of the weight above each
    contact: Hertz delta = (3 F / (4 E* sqrt(R*)))^(2/3), Hooke delta = F / kn."""
    n = 5
    z = R + 2 * R * np.arange(n)
    p = particles.spheres(np.vstack([np.zeros(n), np.zeros(n), z]), R, RHO)
    kn = 50.0
    beta = contact.damping_ratio(model, 0.3)
    law = ContactLaw.between(model, MAT, MAT, beta, 0.5, kn=kn)
    wall_law = ContactLaw.between(model, MAT, MAT, beta, 0.5, kn=2 * kn)
    wall = PlaneWall(np.zeros(3), np.array([0, 0, 1.0]), wall_law)
    m = float(p.mass[0])
    if model == "hertz":
        dt = 0.2 * contact.rayleigh_time_step(R, RHO, E, NU)
    else:
        dt = contact.linear_contact_time(kn, m / 2, 0.3) / 40
    sim = Simulation(p, law, dt, walls=[wall], gravity=np.array([0, 0, -G]))
    # the soft hooke column's slowest mode is ~10 ms and weakly damped: settle longer
    assert sim.run(int((0.06 if model == "hertz" else 0.3) / dt), 0).status == "ok"
    z = sim.p.x[2]
    got = np.concatenate(([R - z[0]], 2 * R - np.diff(z)))
    weights = m * G * np.arange(n, 0, -1)  # wall contact carries all n spheres
    if model == "hertz":
        r_eff = np.array([R] + [R / 2] * (n - 1))
        e_eff = np.array([wall_law.e_star] + [law.e_star] * (n - 1))
        want = (3 * weights / (4 * e_eff * np.sqrt(r_eff))) ** (2 / 3)
    else:
        want = weights / np.array([2 * kn] + [kn] * (n - 1))
    print(f"static column {model}: overlaps {got} expected {want}")
    assert np.allclose(got, want, rtol=0.01)
    assert np.abs(sim.p.v).max() < 1e-4


def brute_pairs(x, radius, skin, lo, hi, periodic):
    n = radius.size
    d = x[:, :, None] - x[:, None, :]
    length = np.asarray(hi) - np.asarray(lo)
    for k in range(x.shape[0]):
        if periodic[k]:
            d[k] -= length[k] * np.round(d[k] / length[k])
    dist = np.sqrt((d**2).sum(axis=0))
    reach = radius[:, None] + radius[None, :] + skin
    i, j = np.nonzero((dist < reach) & (np.arange(n)[:, None] < np.arange(n)[None, :]))
    return set(zip(i.tolist(), j.tolist(), strict=True))


@pytest.mark.parametrize("dim,periodic", [(2, (False, False)), (2, (True, False)),
                                          (3, (True, True, True)), (3, (False, True, False))])
def test_neighbour_list_matches_brute_force(dim, periodic):
    rng = np.random.default_rng(10009)
    n, box = 600, 0.05
    radius = rng.uniform(0.5e-3, 1.5e-3, n)
    x = rng.uniform(0, box, (dim, n))
    nl = NeighbourList(dim, [0] * dim, [box] * dim, np.array(periodic), skin=4e-4)
    nl.build(x, radius)
    got = set(zip(nl.pi.tolist(), nl.pj.tolist(), strict=True))
    assert got == brute_pairs(x, radius, 4e-4, [0] * dim, [box] * dim, periodic)
    assert np.all(np.diff(nl.keys) > 0)


def sheared_pair(rebuild_every_step: bool):
    """A sphere pushed along another (external force, one frozen): the tangential spring
    history decides the motion."""
    x = np.array([[0.0, 0.0], [0.0, 0.0], [R, 3 * R - 2.6e-7]])  # ~ the resting overlap
    p = particles.spheres(x, R, RHO)
    p.frozen[0] = True
    p.ext_force[0, 1] = 0.2 * float(p.mass[1]) * G
    law = ContactLaw.between("hertz", MAT, MAT, contact.damping_ratio("hertz", 0.5), 0.3,
                              rolling_friction=0.05)
    dt = 0.2 * contact.rayleigh_time_step(R, RHO, E, NU)
    sim = Simulation(p, law, dt, gravity=np.array([0, 0, -G]), skin=1e-4)
    for _ in range(400):
        sim.step()
        if rebuild_every_step:
            sim.rebuild()
    return sim


def test_history_survives_rebuilds_and_frozen_stays():
    a = sheared_pair(False)
    b = sheared_pair(True)
    assert b.nl.builds > 300 and a.nl.builds < 5
    assert np.abs(a.shear).max() > 0  # the spring is loaded
    np.testing.assert_allclose(a.p.x, b.p.x, rtol=0, atol=1e-15)
    np.testing.assert_allclose(a.p.w, b.p.w, rtol=1e-12, atol=1e-12)
    assert np.array_equal(a.p.x[:, 0], [0.0, 0.0, R])  # frozen


def incline_ctx(**over):
    ctx = {"case": "incline", "body": "sphere", "model": "hertz", "natoms": 1, "radius": R,
           "density": RHO, "young": E, "poisson": NU, "restitution": 0.5,
           "damping_ratio": contact.damping_ratio("hertz", 0.5), "friction": 0.5,
           "rolling_friction": 0.0, "wall_young": E, "wall_poisson": NU, "hooke_kn": 200.0,
           "hooke_kn_wall": 400.0, "char_velocity": 1.0, "gravity": G, "theta_deg": 10.0,
           "dt": 1e-6, "steps": 2000, "dump_every": 100, "check_every": 10, "ke_max": 1e-3,
           "box_lo": [-1.0, -1.0, -R], "box_hi": [1.0, 1.0, 1.0], "seed": 10007}
    ctx.update(over)
    return ctx


def test_too_large_dt_refused_before_the_run():
    dt_r = contact.rayleigh_time_step(R, RHO, E, NU)
    with pytest.raises(InputError) as info:
        cases.build(incline_ctx(dt=1.5 * dt_r))
    assert info.value.field == "dt"
    assert "allowed: a number in (0, " in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(InputError):
        timestep.from_fraction(1.5, dt_r)
    # exactly the critical step is allowed
    assert cases.build(incline_ctx(dt=dt_r)).sim.dt == dt_r
    # hooke: the linear contact time pi / (omega0 sqrt(1 - beta^2)) bounds it
    beta = contact.damping_ratio("hooke", 0.5)
    ctx = incline_ctx(model="hooke", damping_ratio=beta)
    omega0 = math.sqrt(400.0 / contact.sphere_mass(R, RHO))
    t_c = math.pi / (omega0 * math.sqrt(1 - beta**2))
    with pytest.raises(InputError):
        cases.build({**ctx, "dt": t_c / 4})
    cases.build({**ctx, "dt": t_c / 6})


def test_blow_up_is_classified_unstable():
    dt_r = contact.rayleigh_time_step(R, RHO, E, NU)
    setup = cases.build(incline_ctx(dt=20 * dt_r, unsafe_skip_dt_check=True, steps=20000))
    out = setup.sim.run(setup.steps, 0, setup.check_every)
    assert out.status == "unstable"
    assert out.steps < setup.steps
    assert any(w in out.reason for w in ("kinetic energy", "overlap", "left the box",
                                         "non-finite"))


@pytest.mark.parametrize("history", ["total", "incremental"])
@pytest.mark.parametrize("model", ["hertz", "hooke"])
def test_scalar_contact_law_matches_vectorised(model, history):
    """granbench.reference.tiny writes the law again on floats (for 1-2 particle systems):
    random contacts, sticking and sliding, with rolling friction, must agree to 1e-12, on
    either tangential history (a displacement, or the elastic force)."""
    from granbench.reference.contacts import contact_forces
    from granbench.reference.tiny import contact_one

    rng = np.random.default_rng(10037)
    law = ContactLaw.between(model, MAT, Material(2 * E, 0.3), 0.4, 0.3, rolling_friction=0.1,
                             kn=300.0, tangential=history)
    m = 64
    dn = rng.uniform(1e-8, 1e-5, m)
    en = rng.normal(size=(3, m))
    en /= np.linalg.norm(en, axis=0)
    vr = rng.normal(0, 0.05, (3, m))
    arm_spin = rng.normal(0, 0.05, (3, m))
    spin = rng.normal(0, 50.0, (3, m))
    reff, meff = rng.uniform(2e-4, 1e-3, m), rng.uniform(1e-6, 1e-5, m)
    # a history of either kind about as often beyond the Coulomb cap as within it
    shear = rng.normal(0, 1e-6 if history == "total" else 3e-4, (3, m))
    roll = rng.normal(0, 1e-9, (3, m))
    vs, vroll = shear.copy(), roll.copy()
    res = contact_forces(law, 1e-6, dn, en, vr, arm_spin, reff, meff, vs, spin, vroll)
    slipped = 0
    for k in range(m):
        sh, rl = shear[:, k].tolist(), roll[:, k].tolist()
        force, arm, mr = contact_one(law, 1e-6, float(dn[k]), tuple(en[:, k]), tuple(vr[:, k]),
                                     tuple(arm_spin[:, k]), float(reff[k]), float(meff[k]), sh,
                                     tuple(spin[:, k]), rl)
        np.testing.assert_allclose(force, res.force[:, k], rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(arm, res.arm_torque[:, k], rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(mr, res.roll_torque[:, k], rtol=1e-12, atol=1e-24)
        np.testing.assert_allclose(sh, vs[:, k], rtol=1e-12, atol=1e-24)
        np.testing.assert_allclose(rl, vroll[:, k], rtol=1e-12, atol=1e-24)
        slipped += abs(np.linalg.norm(res.force[:, k] - res.fn[k] * en[:, k])
                       - 0.3 * res.fn[k]) < 1e-9 * res.fn[k]
    assert 0 < slipped < m  # both branches exercised
    assert (res.fn >= 0).all() and (res.fn == 0).any()  # some contacts would pull: clamped


def test_a_grain_flung_far_between_checks_is_a_blow_up_not_a_huge_grid():
    """A blown-up step can throw one grain kilometres away before the next stability check:
    the cell grid would then need gigabytes. The build refuses (the run is then reported
    unstable by `python -m granbench.reference`), and so do non-finite positions."""
    from granbench.reference.neighbours import BlownUp

    nl = NeighbourList(3, [0] * 3, [0.01] * 3, np.array([False] * 3), skin=1e-4)
    x = np.random.default_rng(1).uniform(0, 0.01, (3, 50))
    r = np.full(50, 5e-4)
    nl.build(x, r)  # a packed box: fine
    x[:, 7] = 5e3
    with pytest.raises(BlownUp, match="neighbour cells"):
        nl.build(x, r)
    x[:, 7] = np.nan
    with pytest.raises(BlownUp, match="non-finite"):
        nl.build(x, r)

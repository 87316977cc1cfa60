"""The fused 3D contact path (granbench.reference.fused3d) against the generic one
(contacts.contact_forces + walls.forces): the same forces, torques and histories up to the
rounding of the last bits, with walls of another material, a frozen grain, periodic axes,
both models, rolling friction, per-kind friction, sliding and sticking contacts, neighbour
rebuilds and near-list reselections."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granbench import contact
from granbench.reference import fused3d, particles
from granbench.reference.contacts import ContactLaw, Material
from granbench.reference.simulation import Simulation
from granbench.reference.walls import PlaneWall

R, RHO, G = 1e-3, 2500.0, 9.81
GRAIN, WALL = Material(1e7, 0.25), Material(5e7, 0.3)
SIDE = 6  # spheres per lattice row


def pile(model: str = "hertz", periodic: bool = False, fused: bool = True, n: int = 216,
         rolling: float = 0.0, kinds: bool = False, seed: int = 3) -> Simulation:
    """A polydisperse pile, slightly overlapping on a lattice, falling on a floor between
    side walls (or in a periodic box), one frozen grain, grains moving and spinning."""
    rng = np.random.default_rng(seed)
    i = np.arange(n)
    step = 1.97 * R
    x = np.vstack([(i % SIDE + 0.5) * step, (i // SIDE % SIDE + 0.5) * step,
                   R + i // SIDE**2 * step]) + rng.uniform(-0.02, 0.02, (3, n)) * R
    radius = rng.uniform(0.97, 1.01, n) * R
    p = particles.spheres(x, radius, RHO, v=rng.normal(0, 0.02, (3, n)),
                          w=rng.normal(0, 20.0, (3, n)))
    p.frozen[5] = True
    beta = contact.damping_ratio(model, 0.5)
    law = ContactLaw.between(model, GRAIN, GRAIN, beta, 0.4, rolling, kn=200.0)
    wlaw = ContactLaw.between(model, GRAIN, WALL, beta, 0.6, 0.5 * rolling, kn=400.0)
    width = SIDE * step
    walls = [PlaneWall(np.zeros(3), np.array([0.0, 0.0, 1.0]), wlaw)]
    kw: dict = {}
    if periodic:
        kw = {"box_lo": [0.0, 0.0, -1.0], "box_hi": [width, width, 1.0],
              "periodic": [True, True, False]}
    else:
        for axis in (0, 1):
            e = np.eye(3)[axis]
            walls += [PlaneWall(np.zeros(3), e, wlaw), PlaneWall(width * e, -e, wlaw)]
    if kinds:  # a third of the grains of a second kind, with its own friction
        kw |= {"kind": (i % 3 == 0).astype(np.int64),
               "friction_by_kind": np.array([[0.4, 0.2], [0.2, 0.7]])}
    dt = 0.1 * contact.rayleigh_time_step(0.95 * R, RHO, 1e7, 0.25)
    sim = Simulation(p, law, dt, walls=walls, gravity=np.array([0.0, 0.0, -G]),
                     skin=0.2 * R, **kw)
    assert isinstance(sim.fused, fused3d.Fused3D) and sim.fused.live
    if not fused:  # before any history exists: the generic path from here on
        sim.fused = None
    return sim


def snapshot(sim: Simulation) -> dict[str, np.ndarray]:
    return {"x": sim.p.x.copy(), "v": sim.p.v.copy(), "w": sim.p.w.copy(), "f": sim.f.copy(),
            "t": sim.t.copy()}


def close(a: np.ndarray, b: np.ndarray, rtol: float) -> None:
    scale = max(float(np.abs(b).max()), 1e-300)
    np.testing.assert_allclose(a, b, rtol=0, atol=rtol * scale)


def full_dn(sim: Simulation) -> np.ndarray:
    """Overlap of every candidate pair (the fused path reports its near pairs only)."""
    i, j, dn = sim._touch
    out = np.zeros(sim.nl.pi.size)
    out[np.searchsorted(sim.nl.keys, i * sim.p.n + j)] = dn
    return out


CASES = [dict(model="hertz"), dict(model="hertz", periodic=True), dict(model="hooke"),
         dict(model="hertz", rolling=0.05), dict(model="hertz", periodic=True, kinds=True)]


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(f"{k}={v}" for k, v in c.items()))
def test_one_evaluation_matches_generic(case):
    """From one loaded state (histories built up by the fused path), both paths give the
    same forces, torques, overlaps and updated histories."""
    sim = pile(**case)
    sim.run(150, 0, 100)
    assert sim.n_contacts() > 200 and sim._wall_overlap > 0
    assert sim.fused.k < sim.fused.mt  # the near list left candidates out
    hist = [(sim.shear.copy(), sim.roll.copy())] + [
        (g.shear.copy(), g.roll.copy()) for g in sim.wall_groups]
    sim.compute_forces()
    fa, ta, dna = sim.f.copy(), sim.t.copy(), full_dn(sim)
    ha = [(sim.shear.copy(), sim.roll.copy())] + [
        (g.shear.copy(), g.roll.copy()) for g in sim.wall_groups]
    sim.fused = None
    sim.shear, sim.roll = hist[0]
    for g, (sh, ro) in zip(sim.wall_groups, hist[1:], strict=True):
        g.shear, g.roll = sh, ro
    sim.compute_forces()
    close(fa, sim.f, 1e-13)
    close(ta, sim.t, 1e-13)
    close(dna, sim._touch[2], 1e-13)
    hb = [(sim.shear, sim.roll)] + [(g.shear, g.roll) for g in sim.wall_groups]
    for (sa, ra), (sb, rb) in zip(ha, hb, strict=True):
        close(sa, sb, 1e-13)
        close(ra, rb, 1e-13)
    assert np.abs(ha[0][0]).max() > 0 and np.abs(ha[1][0]).max() > 0
    if case.get("rolling"):
        assert np.abs(ha[0][1]).max() > 0 and np.abs(ha[1][1]).max() > 0


@pytest.mark.parametrize("periodic", [False, True])
def test_short_run_matches_generic(periodic):
    """A few hundred steps, with rebuilds and reselections, stay together (rounding grows
    only slowly)."""
    a, b = pile(periodic=periodic), pile(periodic=periodic, fused=False)
    a.run(400, 0, 100)
    b.run(400, 0, 100)
    assert a.nl.builds > 1 and a.nl.builds == b.nl.builds
    assert a.fused.selections > a.nl.builds  # reselected between rebuilds too
    sa, sb = snapshot(a), snapshot(b)
    for k in sa:
        close(sa[k], sb[k], 1e-9)
    assert math.isclose(a.total_energy(), b.total_energy(), rel_tol=1e-9)
    assert a.n_contacts() == b.n_contacts()


def test_near_list_margin_changes_nothing(monkeypatch):
    """The near list is only a shortcut: a margin as wide as the skin (every candidate
    evaluated) gives the same trajectory."""
    runs = []
    for margin in (fused3d.MARGIN, 1.0):
        monkeypatch.setattr(fused3d, "MARGIN", margin)
        sim = pile(rolling=0.05)
        sim.run(300, 0, 100)
        runs.append((snapshot(sim), sim.fused))
    assert runs[0][1].k < runs[1][1].k == runs[1][1].mt
    for k in runs[0][0]:
        close(runs[0][0][k], runs[1][0][k], 1e-12)


def test_history_survives_rebuilds_3d():
    """Rebuilding every step (the histories carried through the pair keys and the wall
    keys, the near list selected anew) changes nothing."""
    a, b = pile(n=108, rolling=0.05), pile(n=108, rolling=0.05)
    for _ in range(300):
        a.step()
        b.step()
        b.rebuild()
    assert b.nl.builds > 290
    assert np.abs(a.shear).max() > 0 and np.abs(a.wall_groups[0].shear).max() > 0
    sa, sb = snapshot(a), snapshot(b)
    for k in ("x", "v", "w"):
        close(sa[k], sb[k], 1e-12)


def test_few_pairs_take_the_scalar_path():
    """Up to tiny.MAX_CONTACTS candidate pairs the fused kernel steps aside."""
    x = np.array([[0.0, 2.1e-3, 5e-3], [0.0, 0.0, 0.0], [R, R, R]])
    p = particles.spheres(x, R, RHO)
    law = ContactLaw.between("hertz", GRAIN, GRAIN, 0.3, 0.5)
    sim = Simulation(p, law, 1e-6, walls=[PlaneWall(np.zeros(3), np.array([0, 0, 1.0]), law)],
                     gravity=np.array([0.0, 0.0, -G]))
    assert sim.fused is None  # three particles: every pair a permanent candidate
    x4 = np.hstack([x, [[8e-3], [0.0], [R]]])
    sim4 = Simulation(particles.spheres(x4, R, RHO), law, 1e-6, gravity=np.zeros(3))
    assert isinstance(sim4.fused, fused3d.Fused3D) and not sim4.fused.live
    sim4.run(10, 0, 5)
    assert sim4.n_contacts() == 0


@pytest.mark.parametrize("periodic", [False, True])
def test_scatter_adds_equal_bincount_to_the_bit(periodic):
    """The scatter (np.add.at into zeroed bins, walls' j side into the dump bin) gives the
    forces and torques np.bincount of the same weights gives, bit for bit: the same sums in
    the same order. A wrong bin, a missed wall row or bins not zeroed between steps differ."""
    sim = pile(periodic=periodic)
    sim.run(40, 0, 1000)
    fz = sim.fused
    n, n1 = fz.n, fz.n + 1
    for _ in range(2):  # twice: the bins of the first call must not leak into the second
        f, t = np.zeros((3, n)), np.zeros((3, n))
        fz.forces(sim.state, f, t)
        assert fz.k > fz.kp > 0  # pairs and wall rows were scattered
        plus = np.bincount(fz.idx_plus, fz.si.reshape(-1), 9 * n1).reshape(9, -1)
        minus = np.bincount(fz.idx_minus, fz.si[:3].reshape(-1), 3 * n1).reshape(3, -1)
        f_ref, t_ref = np.zeros((3, n)), np.zeros((3, n))
        f_ref += plus[0:3, :n]
        f_ref -= minus[:, :n]
        t_ref += plus[3:6, :n]
        t_ref += plus[6:9, :n]
        assert np.array_equal(f, f_ref) and np.array_equal(t, t_ref)

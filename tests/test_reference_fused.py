"""The fused 2D contact path (granbench.reference.fused2d) against the generic one
(contacts.contact_forces + walls.forces): the same forces, torques and histories up to the
rounding of the last bits, with walls of another material, frozen grains, periodic axes,
both models, sliding and sticking contacts, and neighbour rebuilds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granbench import contact
from granbench.reference import fused2d, particles
from granbench.reference.contacts import ContactLaw, Material
from granbench.reference.simulation import Simulation
from granbench.reference.walls import PlaneWall

R, RHO, T, G = 1e-3, 2500.0, 2e-3, 9.81
GRAIN, WALL = Material(1e7, 0.25), Material(5e7, 0.3)


def bed(model: str, periodic: bool, fused: bool, n: int = 300, seed: int = 7) -> Simulation:
    """A loose polydisperse 2D pile dropped on a floor between two side walls (or in a
    periodic strip), one frozen grain, grains with some spin."""
    rng = np.random.default_rng(seed)
    cols = 20
    i = np.arange(n)
    x = np.vstack([(i % cols + 0.5) * 2.0 * R + rng.uniform(-0.02, 0.02, n) * R,
                   R + (i // cols) * 1.9 * R])
    radius = rng.uniform(0.95, 1.05, n) * R
    v = rng.normal(0, 0.02, (2, n))
    w = rng.normal(0, 20.0, (1, n))
    p = particles.disks(x, radius, RHO, T, v=v, w=w)
    p.frozen[3] = True
    beta = contact.damping_ratio(model, 0.5)
    law = ContactLaw.between(model, GRAIN, GRAIN, beta, 0.4, kn=200.0)
    wlaw = ContactLaw.between(model, GRAIN, WALL, beta, 0.6, kn=400.0)
    width = cols * 2.0 * R
    walls = [PlaneWall(np.zeros(2), np.array([0.0, 1.0]), wlaw)]
    if not periodic:
        walls += [PlaneWall(np.zeros(2), np.array([1.0, 0.0]), wlaw),
                  PlaneWall(np.array([width, 0.0]), np.array([-1.0, 0.0]), wlaw)]
    kw = {"box_lo": [0.0, -1.0], "box_hi": [width, 1.0], "periodic": [True, False]} \
        if periodic else {}
    dt = 0.1 * contact.rayleigh_time_step(0.8 * R, RHO, 1e7, 0.25)
    sim = Simulation(p, law, dt, walls=walls, gravity=np.array([0.0, -G]), skin=0.2 * R, **kw)
    assert sim.fused is not None
    if not fused:  # before any history exists: the generic path from here on
        sim.fused = None
    return sim


def snapshot(sim: Simulation) -> dict[str, np.ndarray]:
    return {"x": sim.p.x.copy(), "v": sim.p.v.copy(), "w": sim.p.w.copy(), "f": sim.f.copy(),
            "t": sim.t.copy()}


def close(a: np.ndarray, b: np.ndarray, rtol: float) -> None:
    scale = max(float(np.abs(b).max()), 1e-300)
    np.testing.assert_allclose(a, b, rtol=0, atol=rtol * scale)


@pytest.mark.parametrize("model,periodic", [("hertz", False), ("hertz", True),
                                            ("hooke", False)])
def test_one_evaluation_matches_generic(model, periodic):
    """From one loaded state (histories built up by the fused path), both paths give the
    same forces, torques and updated histories."""
    sim = bed(model, periodic, fused=True)
    sim.run(150, 0, 100)
    assert sim.n_contacts() > 100 and sim._wall_overlap > 0
    shear, wall_shear = sim.shear.copy(), [g.shear.copy() for g in sim.wall_groups]
    sim.compute_forces()
    fa, ta, sha = sim.f.copy(), sim.t.copy(), sim.shear.copy()
    wa, touch_a = [g.shear.copy() for g in sim.wall_groups], sim._touch[2].copy()
    sim.fused = None
    sim.shear = shear
    for g, s in zip(sim.wall_groups, wall_shear, strict=True):
        g.shear = s
    sim.compute_forces()
    close(fa, sim.f, 1e-13)
    close(ta, sim.t, 1e-13)
    close(sha, sim.shear, 1e-13)
    for a, g in zip(wa, sim.wall_groups, strict=True):
        close(a, g.shear, 1e-13)
    close(touch_a, sim._touch[2], 1e-13)
    assert np.abs(sha).max() > 0


def test_short_run_matches_generic():
    """A few hundred steps, with rebuilds, stay together (rounding grows only slowly)."""
    a, b = bed("hertz", False, fused=True), bed("hertz", False, fused=False)
    a.run(300, 0, 100)
    b.run(300, 0, 100)
    assert a.nl.builds > 1 and a.nl.builds == b.nl.builds
    sa, sb = snapshot(a), snapshot(b)
    for k in sa:
        close(sa[k], sb[k], 1e-9)
    assert math.isclose(a.total_energy(), b.total_energy(), rel_tol=1e-9)
    assert a.n_contacts() == b.n_contacts()


def test_dense_and_sparse_sliding_agree(monkeypatch):
    """The two Coulomb branches (fancy indexing vs dense ratio) give the same state."""
    runs = []
    for threshold in (1, 10**9):  # never dense / always dense
        monkeypatch.setattr(fused2d, "SPARSE_SLIP", threshold)
        sim = bed("hertz", False, fused=True)
        sim.run(300, 0, 100)
        runs.append(snapshot(sim))
    for k in runs[0]:
        close(runs[0][k], runs[1][k], 1e-12)


def test_history_survives_rebuilds_2d():
    """Rebuilding every step (the histories carried through the pair keys and the wall
    keys) changes nothing."""
    a, b = bed("hertz", False, fused=True, n=120), bed("hertz", False, fused=True, n=120)
    for _ in range(300):
        a.step()
        b.step()
        b.rebuild()
    assert b.nl.builds > 290
    assert np.abs(a.shear).max() > 0
    assert np.abs(a.wall_groups[0].shear).max() > 0
    sa, sb = snapshot(a), snapshot(b)
    for k in ("x", "v", "w"):
        close(sa[k], sb[k], 1e-12)


@pytest.mark.parametrize("periodic", [False, True])
def test_scatter_adds_equal_bincount_to_the_bit(periodic):
    """As in 3D (tests/test_reference_fused3d.py): np.add.at into zeroed bins gives what
    np.bincount of the same weights gives, bit for bit, twice in a row."""
    sim = bed("hertz", periodic, fused=True)
    sim.run(40, 0, 1000)
    fz = sim.fused
    n, n1 = fz.n, fz.n + 1
    image = sim.nl.minimum_image if periodic else None
    for _ in range(2):
        f, t = np.zeros((2, n)), np.zeros((1, n))
        fz.forces(sim.state, sim.dt, f, t, image)
        assert fz.mt > fz.m > 0  # pairs and wall rows
        plus = np.bincount(fz.idx_plus, fz.w.reshape(-1), 3 * n1).reshape(3, n1)
        minus = np.bincount(fz.idx_minus, fz.w[:2].reshape(-1), 2 * n1).reshape(2, n1)
        f_ref, t_ref = np.zeros((2, n)), np.zeros((1, n))
        f_ref += plus[:2, :n]
        f_ref -= minus[:, :n]
        t_ref += plus[2:, :n]
        assert np.array_equal(f, f_ref) and np.array_equal(t, t_ref)

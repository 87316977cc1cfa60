"""The reference's slider building blocks, in-process and fast: friction by particle kind,
the plate as one rigid body of point masses, the bed's contact history carried across the
plate's creation. (The scene end to end: tests/test_reference_scenes.py.)"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granbench.reference import particles, slider
from granbench.reference.contacts import ContactLaw, Material
from granbench.reference.simulation import Simulation

MAT = Material(5e6, 0.25)
LAW = ContactLaw.between("hertz", MAT, MAT, 0.2, 0.5, 0.1)


def ft_over_fn(sim: Simulation) -> float:
    """|tangential| / normal force on the sliding sphere."""
    en = sim.p.x[:, 1] - sim.p.x[:, 0]
    en /= np.linalg.norm(en)
    f = sim.f[:, 1]
    fn = f @ en
    return float(np.linalg.norm(f - fn * en) / fn)


def sliding_pair(kinds: list[int], table: np.ndarray | None) -> Simulation:
    """A sphere (id 2) spinning on a frozen one (id 1), 0.1 mm overlap, no gravity: its
    surface slides at 0.1 m/s over the other while the centres keep their distance. Heavy,
    so that neither the friction nor the dashpots move or stop it while the spring
    saturates."""
    r = 1e-3
    p = particles.spheres(np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 2 * r - 1e-4]]), r, 2500.0,
                          w=np.array([[0.0, 0.0], [0.0, 100.0], [0.0, 0.0]]))
    p.frozen[0] = True
    p.mass[1] *= 1e4
    p.inertia[1] *= 1e4
    return Simulation(p, LAW, 1e-6, kind=np.array(kinds), friction_by_kind=table)


@pytest.mark.parametrize("kinds, mu", [([0, 1], 0.2), ([1, 0], 0.2), ([0, 0], 0.5)])
def test_pair_friction_by_kind(kinds: list[int], mu: float) -> None:
    # (a 2-particle system would take the scalar path, which knows one mu: it must not)
    sim = sliding_pair(kinds, np.array([[0.5, 0.2], [0.2, 0.5]]))
    for _ in range(1000):  # the tangential spring saturates at 0.5 Fn after ~400 steps
        sim.step()
    assert ft_over_fn(sim) == pytest.approx(mu, rel=1e-9)
    assert sim.f[0, 1] > 0.0  # against the sliding (its bottom moves to -x)


def test_without_kinds_the_law_friction_holds() -> None:
    sim = sliding_pair([0, 1], None)
    for _ in range(1000):
        sim.step()
    assert ft_over_fn(sim) == pytest.approx(LAW.friction, rel=1e-9)


def plate_table(k: int = 3, r: float = 0.5e-3) -> dict[str, np.ndarray]:
    g = (np.arange(k) - (k - 1) / 2) * 2 * r
    x, y = (c.ravel() for c in np.meshgrid(g, g, indexing="ij"))
    return {"x": x, "y": y, "z": np.zeros(x.size), "radius": np.full(x.size, r)}


def test_plate_is_one_rigid_body_of_point_masses_with_its_own_friction() -> None:
    # a bed of two touching free grains on a frozen one, with tangential history
    x = np.array([[0.0, 2e-3, 1e-3], [0.0, 0.0, 0.0], [1e-3, 1e-3, 2.7e-3]])
    bed_p = particles.spheres(x, 1e-3, 2500.0, v=np.array([[0.0, 0.01, 0.0], [0.0] * 3,
                                                           [0.0] * 3]))
    bed_p.frozen[0] = True
    bed = Simulation(bed_p, LAW, 1e-6, gravity=np.array([3.0, 0.0, -9.0]), skin=5e-4)
    for _ in range(20):
        bed.step()
    keys, shear = bed.nl.keys.copy(), bed.shear.copy()
    assert np.abs(shear).max() > 0.0

    plate = plate_table()
    mass = 2e-3
    at = np.array([1e-3, 0.0, 5e-3])
    sim = slider.with_plate(bed, plate, at, mass, 0.1)
    n, k = bed.p.n, plate["radius"].size
    (body,) = sim.bodies
    assert list(body.members) == list(range(n, n + k))
    assert body.mass == pytest.approx(mass) and body.com == pytest.approx(at)
    assert body.vel.tolist() == [0.0, 0.0, 0.0] and sim.p.v[:, n:].max() == 0.0
    # equal point masses at the sphere centres: no own inertia in the tensor
    d = np.vstack([plate["x"], plate["y"], plate["z"]])
    m = mass / k
    expected = m * ((d * d).sum() * np.eye(3) - d @ d.T)
    assert body.inertia == pytest.approx(expected, rel=1e-12)
    # the plate's spheres never pair up; plate-grain pairs get the plate's friction
    pi, pj = sim.nl.pi, sim.nl.pj
    members = sim.p.body >= 0
    assert not (members[pi] & members[pj]).any()
    assert sim.mu.tolist() == [0.1 if members[a] != members[b] else LAW.friction
                               for a, b in zip(pi, pj, strict=True)]
    # the bed's history carried over: same pairs (re-keyed), same springs
    a, b = keys // bed.p.n, keys % bed.p.n
    new = np.searchsorted(sim.nl.keys, a * sim.p.n + b)
    assert sim.nl.keys[new].tolist() == (a * sim.p.n + b).tolist()
    assert sim.shear[:, new] == pytest.approx(shear, rel=1e-12, abs=0.0)
    # contact masses of the plate's spheres: the whole body (damping as LIGGGHTS' fix rigid)
    assert sim.wall_meff[n:] == pytest.approx(mass)


def test_plate_crossing_the_periodic_boundary_is_wrapped_whole() -> None:
    """The body is wrapped by its centre: members wrapped one by one would be put back every
    step and rebuild the neighbour list every step."""
    r = 0.5e-3
    plate = plate_table(2, r)
    p = particles.spheres(np.array([[0.5e-2], [0.5e-2], [0.5e-2]]), 1e-3, 2500.0)
    p.frozen[0] = True
    box = dict(box_lo=[0.0, 0.0, -1.0], box_hi=[1e-2, 1e-2, 1.0],
               periodic=[True, True, False])
    bed = Simulation(p, LAW, 1e-5, skin=2e-4, **box)
    sim = slider.with_plate(bed, plate, np.array([0.95e-2, 0.2e-2, 0.5e-2]), 1e-4, 0.1)
    body = sim.bodies[0]
    body.vel = np.array([1.0, 0.0, 0.0])  # crosses x = lx after ~5 steps
    builds = sim.nl.builds
    for _ in range(100):
        sim.step()
    x_unwrapped = body.com[0] + sim.unwrap[0, body.members[0]]
    assert x_unwrapped == pytest.approx(0.95e-2 + 100 * 1e-5 * 1.0, rel=1e-12)
    assert 0.0 <= body.com[0] < 1e-2  # wrapped into the cell
    assert sim.nl.builds - builds <= 12  # one per skin/2 = 0.1 mm travelled, not per step


def test_incline_follows_the_contract_step_by_step() -> None:
    """theta_start until incline_rest_steps, then theta_start + (theta - theta_start)
    (s - rest) / incline_steps, then theta (docs/engine-contract.md, case slider)."""
    at = slider.incline_theta(15.0, 35.0, rest=100, incline=400)
    assert [at(s) for s in (0, 50, 100)] == [15.0, 15.0, 15.0]
    for s in (101, 250, 499):
        assert at(s) == pytest.approx(15.0 + 20.0 * (s - 100) / 400, rel=1e-15)
    assert [at(s) for s in (500, 10_000)] == [35.0, 35.0]
    # no incline steps: theta at once from the end of the rest
    at_once = slider.incline_theta(10.0, 10.0, rest=100, incline=0)
    assert {at_once(s) for s in (0, 100, 200)} == {10.0}
    jump = slider.incline_theta(15.0, 25.0, rest=100, incline=0)
    assert (jump(99), jump(100)) == (15.0, 25.0)


def test_gravity_follows_theta_through_the_step_number() -> None:
    dt = 6.6e-5
    g = slider.step_gravity(9.81, slider.incline_theta(15.0, 35.0, rest=10, incline=20), dt)
    t = 0.0
    for _ in range(20):  # the simulation's time, accumulated step by step as it does
        t += dt
    th = math.radians(25.0)
    assert g(t) == pytest.approx([9.81 * math.sin(th), 0.0, -9.81 * math.cos(th)], rel=1e-12)
    assert float(np.linalg.norm(g(0.0))) == pytest.approx(9.81, rel=1e-15)
    assert g(0.0)[0] == pytest.approx(9.81 * math.sin(math.radians(15.0)), rel=1e-15)

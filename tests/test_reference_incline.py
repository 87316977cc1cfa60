"""Reference DEM: a sphere / disk / rigid sphere pair on a tilted plane (gravity rotated by
theta), against rigid-body answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granbench import contact
from granbench.reference import cases, particles
from granbench.reference.contacts import ContactLaw, Material
from granbench.reference.simulation import Simulation
from granbench.reference.walls import PlaneWall

G = 9.81
R, RHO, E, NU = 1e-3, 2500.0, 5e7, 0.25


def incline_ctx(body="sphere", theta_deg=10.0, friction=0.5, rolling_friction=0.0,
                duration=0.03, fraction=0.3, model="hertz"):
    dt = fraction * contact.rayleigh_time_step(R, RHO, E, NU)
    steps = int(duration / dt)
    m = contact.sphere_mass(R, RHO)
    return {
        "case": "incline", "body": body, "model": model, "natoms": 2 if body == "pair" else 1,
        "radius": R, "density": RHO, "young": E, "poisson": NU, "restitution": 0.5,
        "damping_ratio": contact.damping_ratio(model, 0.5),
        "friction": friction, "rolling_friction": rolling_friction, "wall_young": E,
        "wall_poisson": NU, "hooke_kn": 200.0, "hooke_kn_wall": 400.0, "char_velocity": 1.0,
        "gravity": G, "theta_deg": theta_deg, "dt": dt, "steps": steps,
        "dump_every": max(1, steps // 200), "check_every": 100,
        "ke_max": 4 * m * (G * duration) ** 2 + 1e-30,
        "box_lo": [-1.0, -1.0, -R], "box_hi": [1.0, 1.0, 1.0], "seed": 10007,
    }


def run(ctx):
    setup = cases.build(ctx)
    out = setup.sim.run(setup.steps, setup.dump_every, setup.check_every)
    assert out.status == "ok", out.reason
    return setup.sim


def acceleration(sim, first=0.3) -> float:
    """Down-slope acceleration from a straight-line fit of vx(t) over the later frames (the
    release transient, a few contact times, is skipped)."""
    t = np.array([f["time"] for f in sim.frames])
    vx = np.array([f["v"][0].mean() for f in sim.frames])
    keep = t >= first * t[-1]
    return float(np.polyfit(t[keep], vx[keep], 1)[0])


@pytest.mark.parametrize("model", ["hertz", "hooke"])
def test_sphere_rolls_without_slip(model):
    th = 10.0
    sim = run(incline_ctx(theta_deg=th, friction=0.5, model=model))
    want = 5.0 / 7.0 * G * math.sin(math.radians(th))
    assert acceleration(sim) == pytest.approx(want, rel=0.01)
    v, w = sim.p.v[0, 0], sim.p.w[1, 0]
    assert w * R == pytest.approx(v, rel=0.01)  # rolling: contact point at rest


def test_sphere_slips():
    th, mu = 30.0, 0.1
    assert math.tan(math.radians(th)) > 3.5 * mu
    sim = run(incline_ctx(theta_deg=th, friction=mu))
    s, c = math.sin(math.radians(th)), math.cos(math.radians(th))
    assert acceleration(sim) == pytest.approx(G * (s - mu * c), rel=0.01)
    # the spin grows at 5/2 mu g cos / R
    t = sim.frames[-1]["time"]
    assert sim.p.w[1, 0] == pytest.approx(2.5 * mu * G * c / R * t, rel=0.03)


@pytest.mark.parametrize("ratio", [0.7, 1.5])
def test_rolling_friction_threshold(ratio):
    mu_r = 0.1
    th = math.degrees(math.atan(ratio * mu_r))
    sim = run(incline_ctx(theta_deg=th, friction=0.5, rolling_friction=mu_r, duration=0.04))
    s, c = math.sin(math.radians(th)), math.cos(math.radians(th))
    a = acceleration(sim)
    if ratio < 1:
        # below tan = mu_r the epsd2 torque holds the sphere (spring creep only)
        assert abs(sim.p.v[0, 0]) < 1e-3 * G * s * 0.04
        assert abs(a) < 1e-3 * G * s
    else:
        assert a == pytest.approx(5.0 / 7.0 * G * (s - mu_r * c), rel=0.02)


@pytest.mark.parametrize("ratio", [0.8, 1.3])
def test_rigid_pair_sticks_then_slides(ratio):
    mu = 0.3
    th = math.degrees(math.atan(ratio * mu))
    sim = run(incline_ctx(body="pair", theta_deg=th, friction=mu))
    s, c = math.sin(math.radians(th)), math.cos(math.radians(th))
    assert sim.p.x[0, 1] - sim.p.x[0, 0] == pytest.approx(2 * R, rel=1e-9)  # one body
    assert np.allclose(sim.p.w, 0.0, atol=1e-6)  # it cannot roll
    if ratio < 1:
        assert abs(sim.p.v[0].mean()) < 1e-4 * G * s * 0.03
    else:
        assert acceleration(sim) == pytest.approx(G * (s - mu * c), rel=0.01)


def test_disk_2d_mass_inertia_and_rolling():
    """2D disk: m = rho pi r^2 t, I = m r^2 / 2, so it rolls down at a = 2/3 g sin."""
    t_len, th = 2e-3, 10.0
    p = particles.disks(np.array([[0.0], [R]]), R, RHO, t_len)
    m = RHO * math.pi * R**2 * t_len
    assert p.mass[0] == pytest.approx(m)
    assert p.inertia[0] == pytest.approx(0.5 * m * R**2)
    assert p.w.shape == (1, 1)
    mat = Material(E, NU)
    law = ContactLaw.between("hertz", mat, mat, contact.damping_ratio("hertz", 0.5), 0.5)
    wall = PlaneWall(np.zeros(2), np.array([0.0, 1.0]), law)
    s, c = math.sin(math.radians(th)), math.cos(math.radians(th))
    dt = 0.3 * contact.rayleigh_time_step(R, RHO, E, NU)
    sim = Simulation(p, law, dt, walls=[wall], gravity=np.array([G * s, -G * c]))
    steps = int(0.03 / dt)
    assert sim.run(steps, max(1, steps // 200)).status == "ok"
    assert acceleration(sim) == pytest.approx(2.0 / 3.0 * G * s, rel=0.01)
    assert -sim.p.w[0, 0] * R == pytest.approx(sim.p.v[0, 0], rel=0.01)


def test_time_varying_gravity_tilts():
    """Gravity as a function of time: the plane tilts from 0 to 10 deg over the run; the
    rolling sphere's speed is the integral of 5/7 g sin(theta(t))."""
    ctx = incline_ctx(theta_deg=0.0, duration=0.03)
    setup = cases.build(ctx)
    sim = setup.sim
    t_end = setup.steps * sim.dt

    def g_of(t: float) -> np.ndarray:
        th = math.radians(10.0) * t / t_end
        return G * np.array([math.sin(th), 0.0, -math.cos(th)])

    sim.gravity = g_of
    assert sim.run(setup.steps, 0).status == "ok"
    tt = np.linspace(0, t_end, 2001)
    want = np.trapezoid(5 / 7 * G * np.sin(math.radians(10.0) * tt / t_end), tt)
    assert sim.p.v[0, 0] == pytest.approx(want, rel=0.02)

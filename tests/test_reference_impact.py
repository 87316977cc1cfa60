"""Reference DEM: binary impacts against analytic Hertz / linear spring-dashpot answers
(Chung & Ooi 2011 tests 1-4). Restitution is granbench's: the measured rebound ratio of a
contact whose normal force never pulls, reached with the context's damping_ratio."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granbench import contact
from granbench.reference import cases
from granbench.reference.contacts import SQRT_5_6


def impact_ctx(geometry="pair", model="hertz", radius=0.01, young=4.8e10, poisson=0.2,
               density=2800.0, speed=10.0, tangential_speed=0.0, restitution=1.0, friction=0.0,
               wall_young=None, steps_per_contact=400, hooke_kn=0.0):
    m = contact.sphere_mass(radius, density)
    wall_young = young * 1e6 if wall_young is None else wall_young
    if geometry == "pair":
        r_eff, m_eff, v_rel = radius / 2, m / 2, 2 * speed
        e_eff = contact.effective_modulus(young, poisson)
    else:
        r_eff, m_eff, v_rel = radius, m, speed
        e_eff = contact.effective_modulus(young, poisson, wall_young, poisson)
    if model == "hertz":
        t_c = contact.hertz_impact(r_eff, m_eff, e_eff, v_rel)["contact_time"]
    else:
        t_c = contact.linear_no_tension(restitution)["contact_time_w0"] / math.sqrt(
            hooke_kn / m_eff)
    dt = t_c / steps_per_contact
    gap = 0.02 * v_rel * t_c
    steps = int((gap / v_rel + 1.6 * t_c) / dt)
    span = 1.0
    return {
        "case": "impact", "geometry": geometry, "model": model, "natoms": 2 if geometry ==
        "pair" else 1, "radius": radius, "density": density, "young": young,
        "poisson": poisson, "restitution": restitution, "friction": friction,
        "damping_ratio": contact.damping_ratio(model, restitution),
        "rolling_friction": 0.0, "wall_young": wall_young, "wall_poisson": poisson,
        "hooke_kn": hooke_kn, "hooke_kn_wall": hooke_kn, "char_velocity": v_rel,
        "gravity": 0.0, "theta_deg": 0.0, "speed": speed,
        "tangential_speed": tangential_speed, "gap": gap, "dt": dt, "steps": steps,
        "dump_every": 1, "check_every": 50, "ke_max": 1.1 * m * (speed**2 +
                                                                  tangential_speed**2) + 1e-30,
        "box_lo": [-span] * 3, "box_hi": [span] * 3, "seed": 10007,
    }, {"r_eff": r_eff, "m_eff": m_eff, "e_eff": e_eff, "v_rel": v_rel, "t_c": t_c}


def crossing_times(t: np.ndarray, dn: np.ndarray) -> float:
    """Duration of dn > 0, both ends interpolated linearly."""
    on = np.flatnonzero(dn > 0)
    a, b = on[0], on[-1]
    t0 = t[a - 1] + (t[a] - t[a - 1]) * (-dn[a - 1]) / (dn[a] - dn[a - 1])
    t1 = t[b] + (t[b + 1] - t[b]) * dn[b] / (dn[b] - dn[b + 1])
    return t1 - t0


def run_impact(ctx):
    setup = cases.build(ctx)
    out = setup.sim.run(setup.steps, setup.dump_every, setup.check_every)
    assert out.status == "ok", out.reason
    fr = setup.sim.frames
    t = np.array([f["time"] for f in fr])
    r = ctx["radius"]
    if ctx["geometry"] == "pair":
        dn = np.array([2 * r - (f["x"][0, 1] - f["x"][0, 0]) for f in fr])
        force = np.array([abs(f["f"][0, 0]) for f in fr])
        v_out = fr[-1]["v"][0, 1] - fr[-1]["v"][0, 0]
    else:
        dn = np.array([r - f["x"][2, 0] for f in fr])
        force = np.array([abs(f["f"][2, 0]) for f in fr])
        v_out = fr[-1]["v"][2, 0]
    assert dn[-1] < 0, "contact not over at the end of the run"
    return {"delta_max": dn.max(), "force_max": force.max(), "contact_time":
            crossing_times(t, dn), "e": v_out / ctx["speed"] / (2 if ctx["geometry"] ==
                                                                 "pair" else 1),
            "frames": fr}


def test_chung_ooi_1_pair():
    ctx, eff = impact_ctx("pair")
    got = run_impact(ctx)
    want = contact.hertz_impact(eff["r_eff"], eff["m_eff"], eff["e_eff"], eff["v_rel"])
    for k in ("delta_max", "force_max", "contact_time"):
        assert got[k] == pytest.approx(want[k], rel=0.01), k
    # the paper's anchors
    assert got["delta_max"] == pytest.approx(274e-6, rel=0.01)
    assert got["force_max"] == pytest.approx(10.7e3, rel=0.01)
    assert got["contact_time"] == pytest.approx(40.3e-6, rel=0.01)
    assert got["e"] == pytest.approx(1.0, abs=1e-3)


def test_chung_ooi_2_wall():
    ctx, eff = impact_ctx("wall", radius=0.1, young=7.0e10, poisson=0.3, density=2699.0,
                          speed=0.2)
    got = run_impact(ctx)
    want = contact.hertz_impact(eff["r_eff"], eff["m_eff"], eff["e_eff"], eff["v_rel"])
    for k in ("delta_max", "force_max", "contact_time"):
        assert got[k] == pytest.approx(want[k], rel=0.01), k
    assert got["delta_max"] == pytest.approx(49.7e-6, rel=0.01)
    assert got["force_max"] == pytest.approx(11.4e3, rel=0.01)
    assert got["contact_time"] == pytest.approx(0.73e-3, rel=0.01)


@pytest.mark.parametrize("e_in", [0.2, 0.4, 0.6, 0.8, 1.0])
def test_hooke_restitution_and_contact_time(e_in):
    """No tension: the rebound ratio is e_in and the overlap lasts
    linear_no_tension(e)['contact_time_w0'] / omega0 (shorter than pi / omega_d)."""
    m = contact.sphere_mass(0.01, 2800.0)
    ctx, eff = impact_ctx("pair", model="hooke", restitution=e_in, hooke_kn=1e7,
                          steps_per_contact=1000)
    got = run_impact(ctx)
    assert got["e"] == pytest.approx(e_in, rel=0.01)
    omega0 = math.sqrt(1e7 / (m / 2))
    t_c = contact.linear_no_tension(e_in)["contact_time_w0"] / omega0
    assert got["contact_time"] == pytest.approx(t_c, rel=0.01)
    # the normal force never pulls
    assert min(f["f"][0, 1] for f in got["frames"]) >= 0.0


def hertz_ode_restitution(beta: float, r_eff: float, m_eff: float, e_star: float,
                          v0: float, n: int = 20000) -> float:
    """Independent RK4 integration of m* x'' = -max(4/3 E* sqrt(R* x) x + g_n(x) x', 0) with
    the LIGGGHTS damping g_n = 2 sqrt(5/6) beta sqrt(2 E* sqrt(R* x) m*), x = overlap."""

    def acc(x: float, u: float) -> float:
        if x <= 0.0:
            return 0.0
        s = math.sqrt(r_eff * x)
        gn = 2.0 * SQRT_5_6 * beta * math.sqrt(2.0 * e_star * s * m_eff)
        return -max(4.0 / 3.0 * e_star * s * x + gn * u, 0.0) / m_eff

    t_c = contact.hertz_impact(r_eff, m_eff, e_star, v0)["contact_time"]
    h = 2.0 * t_c / n
    x, u = 0.0, v0
    for _ in range(n):
        k1x, k1u = u, acc(x, u)
        k2x, k2u = u + 0.5 * h * k1u, acc(x + 0.5 * h * k1x, u + 0.5 * h * k1u)
        k3x, k3u = u + 0.5 * h * k2u, acc(x + 0.5 * h * k2x, u + 0.5 * h * k2u)
        k4x, k4u = u + h * k3u, acc(x + h * k3x, u + h * k3u)
        x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        u += h / 6 * (k1u + 2 * k2u + 2 * k3u + k4u)
        if x < 0.0:
            return -u / v0
    raise AssertionError("ODE contact did not end")


@pytest.mark.parametrize("e_in", [0.2, 0.5, 0.8, 1.0])
def test_hertz_restitution(e_in):
    """With the context's damping_ratio the measured rebound ratio is e_in (1 %), and it
    agrees with an independent integration of the same no-tension force law."""
    ctx, eff = impact_ctx("pair", restitution=e_in, steps_per_contact=1500)
    got = run_impact(ctx)["e"]
    ode = hertz_ode_restitution(ctx["damping_ratio"], eff["r_eff"], eff["m_eff"],
                                eff["e_eff"], eff["v_rel"])
    print(f"hertz e_in {e_in}: reference e_out {got:.5f}, ODE {ode:.5f}")
    assert got == pytest.approx(e_in, rel=0.01)
    assert got == pytest.approx(ode, rel=0.005)


@pytest.mark.parametrize("e_in", [1.0, 0.8])
def test_oblique_sliding_branch(e_in):
    mu, tan_in = 0.1, 1.0
    speed = 1.0
    ctx, _ = impact_ctx("wall", speed=speed, tangential_speed=tan_in * speed, friction=mu,
                        restitution=e_in, steps_per_contact=300)
    want = contact.oblique_impact_walton(tan_in, mu, e_in)
    assert want["sliding"]
    setup = cases.build(ctx)
    assert setup.sim.run(setup.steps, 0, 50).status == "ok"
    p = setup.sim.p
    e_out = p.v[2, 0] / speed
    vt = p.v[0, 0] / speed
    wr = p.w[1, 0] * ctx["radius"] / speed
    print(f"oblique e_in {e_in}: e_out {e_out:.4f} vt/vn {vt:.4f} (rigid {want['vt_out']:.4f})"
          f" wR/vn {wr:.4f} (rigid {want['omega_r']:.4f})")
    # the tangential impulse J spins the sphere: w R = 5/2 J/m (lever r - dn/2 ~ r)
    assert wr == pytest.approx(2.5 * (tan_in - vt), rel=0.002)
    # J = mu * integral Fn dt = mu m (1 + e) vn for a contact that never pulls; with e < 1
    # the tangential dashpot adds to the spring while it sticks (as in LIGGGHTS' history
    # model, where the dashpot is added after the Coulomb test), ~0.5 % more impulse
    tol = 0.005 if e_in == 1.0 else 0.01
    assert e_out == pytest.approx(e_in, rel=0.01)
    assert vt == pytest.approx(tan_in - mu * (1 + e_out), rel=tol)
    assert wr == pytest.approx(2.5 * mu * (1 + e_out), rel=tol)
    assert vt == pytest.approx(want["vt_out"], rel=tol)
    assert wr == pytest.approx(want["omega_r"], rel=tol)


def _co4(tmp_path, name, **changes):
    import dataclasses

    from granbench.engines import get_engine
    from granbench.verify import suite

    item = suite.item("co4-tan0.2")
    item = dataclasses.replace(item, params=dataclasses.replace(item.params, **changes))
    measured, note = suite._measure_run(get_engine("reference"), item, tmp_path / name, 300.0)
    assert measured, note
    return measured


def test_the_two_tangential_histories_differ_only_where_kt_changes(tmp_path):
    """The total history (LIGGGHTS) and the incremental one (YADE) are the same spring while
    kt is constant (Hooke) and differ when it follows the overlap (Hertz-Mindlin): on the
    sticking oblique impact the incremental spring gives the 3 % lower spin YADE measures."""
    hooke = {h: _co4(tmp_path, f"hooke-{h}", model="hooke", tangential_history=h)
             for h in ("total", "incremental")}
    for q in ("omega_r", "vt_out"):
        assert hooke["incremental"][q] == pytest.approx(hooke["total"][q], rel=1e-9)
    hertz = {h: _co4(tmp_path, f"hertz-{h}", tangential_history=h)
             for h in ("native", "total", "incremental")}
    assert hertz["native"] == hertz["total"]  # the reference's own is LIGGGHTS' form
    ratio = hertz["incremental"]["omega_r"] / hertz["total"]["omega_r"]
    assert 0.96 < ratio < 0.98
    # the restitution is the normal law's alone
    assert hertz["incremental"]["restitution"] == pytest.approx(hertz["total"]["restitution"],
                                                                rel=1e-9)

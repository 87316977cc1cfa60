"""Analytic contact formulas against published anchors and independent integrations."""

import math

import pytest

from granbench import contact


def test_chung_ooi_test1_anchor():
    r, rho, e_mod, nu = 0.01, 2800.0, 4.8e10, 0.2
    m = contact.sphere_mass(r, rho)
    q = contact.hertz_impact(r / 2, m / 2, contact.effective_modulus(e_mod, nu), 20.0)
    assert q["delta_max"] == pytest.approx(274e-6, rel=2e-3)
    assert q["force_max"] == pytest.approx(10.7e3, rel=5e-3)
    assert q["contact_time"] == pytest.approx(40.3e-6, rel=2e-3)


def test_chung_ooi_test2_anchor_rigid_plane():
    r, rho, e_mod, nu = 0.1, 2699.0, 7.0e10, 0.3
    e_eff = contact.effective_modulus(e_mod, nu, math.inf, 0.3)
    assert e_eff == pytest.approx(e_mod / (1 - nu**2))
    q = contact.hertz_impact(r, contact.sphere_mass(r, rho), e_eff, 0.2)
    assert q["delta_max"] == pytest.approx(49.7e-6, rel=2e-3)
    assert q["force_max"] == pytest.approx(11.4e3, rel=5e-3)
    assert q["contact_time"] == pytest.approx(0.73e-3, rel=5e-3)


def clamped_linear_bounce(zeta: float, h: float = 2e-5) -> tuple[float, float]:
    """Brute-force semi-implicit integration of x'' = -max(0, x + 2 zeta x'), x(0)=0, x'(0)=1."""
    x, v, t = 0.0, 1.0, 0.0
    while True:
        f = max(0.0, x + 2 * zeta * v)
        v -= h * f
        x += h * v
        t += h
        if x <= 0:
            return -v, t


@pytest.mark.parametrize("e", [0.2, 0.5, 0.9])
def test_linear_no_tension_against_brute_force(e):
    r = contact.linear_no_tension(e)
    e_num, t_num = clamped_linear_bounce(r["zeta"])
    assert e_num == pytest.approx(e, abs=2e-4)
    assert t_num == pytest.approx(r["contact_time_w0"], rel=1e-3)


def test_linear_no_tension_limits():
    assert contact.linear_no_tension(1.0)["zeta"] == 0.0
    with pytest.raises(ValueError, match="below what a no-tension"):
        contact.linear_no_tension(0.1)


@pytest.mark.parametrize("e", [0.3, 0.7])
def test_hertz_damping_round_trip(e):
    beta = contact.hertz_beta_for(e, False)
    assert contact.hertz_restitution(beta, False) == pytest.approx(e, abs=1e-6)
    # LIGGGHTS' own beta(e) reproduces e when the force may pull (its documented design)
    assert contact.hertz_restitution(contact.linear_damping_ratio(e), True) == pytest.approx(
        e, abs=2e-3)
    # clamping the force removes the pull, so the same beta rebounds faster
    assert contact.hertz_restitution(contact.linear_damping_ratio(e), False) > e


def test_restitution_keyword_inverts_liggghts_beta():
    beta = contact.damping_ratio("hooke", 0.4)
    kw = contact.restitution_keyword_for(beta)
    assert contact.linear_damping_ratio(kw) == pytest.approx(beta, rel=1e-12)


def test_rayleigh_time_step():
    dt = contact.rayleigh_time_step(1e-3, 2500.0, 5e7, 0.25)
    g = 5e7 / 2.5
    assert dt == pytest.approx(math.pi * 1e-3 * math.sqrt(2500 / g) / (0.1631 * 0.25 + 0.8766))


def test_rocking_period_of_the_undamped_two_mode_system():
    """Without damping the slow mode of (x, u = R phi) with M = m diag(1, 2/5) and
    K = kt [[1, -1], [-1, 2]] (tangential spring plus epsd2's kr = kt R^2) has
    omega^2 = lambda kt / m, 0.4 lambda^2 - 2.4 lambda + 1 = 0:
    lambda = (2.4 - sqrt(4.16)) / 0.8."""
    r, rho, e, nu, th = 1e-3, 2500.0, 5e7, 0.25, 4.0
    m = contact.sphere_mass(r, rho)
    w = m * 9.81 * math.cos(math.radians(th))
    delta = (3 * w / (4 * contact.effective_modulus(e, nu) * math.sqrt(r))) ** (2 / 3)
    kt = 8 * contact.effective_shear_modulus(e, nu) * math.sqrt(r * delta)
    lam = (2.4 - math.sqrt(4.16)) / 0.8
    expected = 2 * math.pi / math.sqrt(lam * kt / m)
    assert contact.rocking_period(r, rho, e, nu, 0.0, th) == pytest.approx(expected, rel=1e-9)
    # the tangential dashpot pins the contact point: with it the period moves towards rolling
    # without slip on the rolling spring alone, omega^2 = kr / (I + m R^2) = kt / (1.4 m)
    locked = 2 * math.pi * math.sqrt(1.4 * m / kt)
    damped = contact.rocking_period(r, rho, e, nu, 0.2, th)
    assert locked < damped < expected
    assert contact.rocking_period(r, rho, e, nu, 1e3, th) == pytest.approx(locked, rel=1e-3)
    # a stiffer contact: kt ~ E^(2/3) (E* and G* ~ E, delta ~ E^(-2/3)), the period ~ E^(-1/3)
    assert contact.rocking_period(r, rho, 8 * e, nu, 0.0, th) == pytest.approx(
        expected / 2, rel=1e-9)

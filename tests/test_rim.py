"""The rim model's published limiting cases."""

import math

import pytest

from granbench.study.rim import arrest_p_star, wedge_factor


@pytest.mark.parametrize("mu", [0.3, 0.5, 0.55])
def test_horizontal_limit(mu):
    assert wedge_factor(mu, 0.0) == pytest.approx(
        1 / (math.sqrt(mu**2 + 1) - math.sqrt(2) * mu) ** 2, rel=1e-12)


@pytest.mark.parametrize("mu", [0.3, 0.5, 0.55])
def test_avalanche_limit(mu):
    assert wedge_factor(mu, mu) == pytest.approx((1 + mu**2) / (1 - mu**2), rel=1e-12)


def test_arrest_curve_vanishes_on_flat_ground_and_grows_with_slope():
    assert arrest_p_star(0.0, 28.0, 6.0) == 0.0
    values = [arrest_p_star(t, 28.0, 6.0) for t in (10.0, 18.0, 26.0)]
    assert values == sorted(values) and values[0] > 0


def test_slope_beyond_avalanche_is_refused():
    with pytest.raises(ValueError, match="must lie in"):
        wedge_factor(0.5, 0.6)


def test_arrest_at_the_avalanche_angle_uses_the_published_closed_form():
    theta_a, l_over_d = 29.0, 6.0
    mu = math.tan(math.radians(theta_a))
    th = math.radians(theta_a)
    expected = 2 * l_over_d * math.cos(th) * math.sin(th) * (1 - mu**2) / (0.8**2 * (1 + mu**2))
    assert arrest_p_star(theta_a, theta_a, l_over_d) == pytest.approx(expected, rel=1e-12)
    # linear in L/d, as the formula says
    assert arrest_p_star(25.0, theta_a, 12.0) == pytest.approx(
        2 * arrest_p_star(25.0, theta_a, 6.0), rel=1e-12)

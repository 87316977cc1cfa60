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

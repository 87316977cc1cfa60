"""Parameter validation: one-line errors naming the field and the allowed range."""

import pytest

from granbench.errors import InputError
from granbench.params import parse_set_options, validate, with_overrides
from granbench.verify.cases import ImpactParams, InclineParams, impact_context


def over(**kw):
    return with_overrides(validate(ImpactParams()), kw)


@pytest.mark.parametrize(
    "key, value, words",
    [
        ("radius_m", "-0.01", ["radius_m", "out of range", "[1e-06, 10] m"]),
        ("restitution", "0", ["restitution", "(0, 1]"]),
        ("restitution", "1.5", ["restitution", "(0, 1]"]),
        ("friction", "-0.1", ["friction", "[0, 10]"]),
        ("timestep_fraction", "0.5", ["timestep_fraction", "[1e-05, 0.1]"]),
        ("speed_m_s", "fast", ["speed_m_s", "expected a number", "'fast'"]),
        ("speed_m_s", "nan", ["speed_m_s", "not finite"]),
        ("model", "hertz; run 1", ["model", "one of hertz, hooke"]),
        ("nope", "1", ["nope", "unknown parameter", "radius_m"]),
    ],
)
def test_bad_values_name_field_and_range(key, value, words):
    with pytest.raises(InputError) as info:
        over(**{key: value})
    msg = str(info.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg


def test_overrides_are_typed():
    p = over(radius_m="0.002", model="hooke", geometry="wall")
    assert p.radius_m == 0.002 and isinstance(p.radius_m, float)
    assert p.model == "hooke"


def test_cross_field_rule():
    with pytest.raises(InputError, match="tangential_speed_m_s: allowed only with geometry=wall"):
        over(tangential_speed_m_s="1")


def test_set_option_syntax():
    assert parse_set_options(["a=1", " b = x "]) == {"a": "1", "b": "x"}
    with pytest.raises(InputError, match="--set: expected key=value"):
        parse_set_options(["radius"])


def test_incline_theta_range():
    with pytest.raises(InputError, match=r"theta_deg: .* \[0, 80\] deg"):
        with_overrides(InclineParams(), {"theta_deg": "95"})


def test_context_is_resolved_to_numbers():
    ctx = impact_context(validate(ImpactParams()))
    assert ctx["steps"] > 100 and ctx["dt"] > 0
    # the contact is resolved by 1/timestep_fraction steps
    assert ctx["dt"] == pytest.approx(0.005 * 4.0339e-5, rel=1e-3)

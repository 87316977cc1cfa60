"""Rendering refuses anything that is not a number or a plain word."""

import pytest

from granbench.errors import InputError
from granbench.render import _finalize, render_template


@pytest.mark.parametrize("value", ['pair"; import os', "1\nrun 1", "$(rm -rf /)", "a b",
                                   float("inf"), None, object()])
def test_hostile_values_are_refused(value):
    with pytest.raises(InputError, match="template"):
        _finalize(value)


def test_floats_keep_full_precision():
    assert _finalize(0.1 + 0.2) == repr(0.1 + 0.2)
    assert _finalize(3) == 3
    assert _finalize("hertz") == "hertz"


def test_missing_template_is_an_input_error():
    with pytest.raises(InputError, match="no template"):
        render_template("nope/none.j2", {})

"""The typed decks: every context granbench builds fits its family exactly (the keys a
template reads, nothing more), and a context that does not is refused before any engine
sees it, in one line naming the key."""

from __future__ import annotations

import pytest

from granbench import catalog, decks
from granbench.engines.reference import ENGINE
from granbench.errors import InputError
from granbench.pipeline import run_case
from granbench.scenes import point_load


@pytest.mark.parametrize("name", list(catalog.CATALOG))
def test_every_case_and_scene_builds_a_context_of_its_family(name):
    entry = catalog.entry(name)
    ctx, _ = entry.build(catalog.params_for(name, {}))
    deck = decks.deck(entry.template, ctx)
    assert isinstance(deck, decks.FAMILIES[entry.template])
    assert deck.as_context() == ctx  # nothing added, nothing lost


def test_the_load_stage_of_the_2d_layer_fits_its_family():
    p = point_load.PointLoadParams(n_disks=200)
    ctx = point_load.load_context(p, point_load.initial_disks(p), [1, 2], [3, 4])
    assert decks.deck("point_load", ctx).as_context() == ctx


def _impact():
    return catalog.entry("impact").build(catalog.params_for("impact", {}))[0]


@pytest.mark.parametrize("change, words", [
    (lambda c: c.update(speeed=1.0), "context.speeed: not a key of a impact deck"),
    (lambda c: c.pop("dt"), "context.dt: missing from the impact deck's context"),
    (lambda c: c.update(steps=2.5), "context.steps: 2.5 is not a int"),
    (lambda c: c.update(friction="0.3"), "context.friction: '0.3' is not a float"),
    (lambda c: c.update(box_lo=[0.0, "a", 0.0]), "context.box_lo: [0.0, 'a', 0.0] is not a"),
    (lambda c: c.update(plate=1), "context.plate: 1 is not a bool"),
])
def test_a_context_that_does_not_fit_is_refused_before_the_engine(tmp_path, change, words):
    ctx = _impact()
    change(ctx)
    with pytest.raises(InputError) as info:
        run_case(ENGINE, "impact", ctx, tmp_path / "run")
    assert str(info.value).startswith(words) and "\n" not in str(info.value)
    assert not (tmp_path / "run" / ENGINE.descriptor.deck_name).exists()


def test_an_unknown_case_is_refused():
    with pytest.raises(InputError, match="'sled' is no deck; allowed: impact, incline"):
        decks.deck("sled", {})

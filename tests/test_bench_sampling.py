"""The sampling benchmark's synthetic surfaces: a known iso-line, shared outcomes."""

import math

import numpy as np
import pytest

from granbench.bench import sampling as bs
from granbench.study import sampling


@pytest.mark.parametrize("family", ["window", "island"])
def test_true_crossings_are_where_phi_is_the_level(family):
    rng = np.random.default_rng(3)
    found = 0
    for _ in range(20):
        s = bs.random_surface(family, rng)
        for dt in bs.DT:
            up, down = s.crossings(dt, 0.4)
            if math.isnan(up):
                assert max(s.phi(dt, x) for x in np.linspace(-2, 2, 401)) < 0.4 + 1e-3
                continue
            found += 1
            assert up < down
            assert s.phi(dt, up) == pytest.approx(0.4, abs=1e-6)
            assert s.phi(dt, down) == pytest.approx(0.4, abs=1e-6)
            assert s.phi(dt, (up + down) / 2) > 0.4
    assert found > 5


def test_the_window_narrows_with_delta_theta_and_designs_share_outcomes():
    s = bs.Surface("window", -0.2, 0.5, 6.0, 0.08, 0.9)
    widths = [np.subtract(*s.crossings(dt, 0.4)[::-1]) for dt in (2.0, 3.0, 4.0, 5.0)]
    assert all(a > b for a, b in zip(widths, widths[1:], strict=False))
    assert math.isnan(s.crossings(7.0, 0.4)[0])
    w = bs.World(s, rep=0, family_id=0)
    p = sampling.key_of({"delta_theta_deg": 2.0, "p_star": 0.6})
    first = [w.outcome(p, k) for k in range(16)]
    assert first == [bs.World(s, 0, 0).outcome(p, k) for k in range(16)]
    assert 10 <= first.count("slid") <= 16  # phi there is about 0.9


def test_the_benchmark_runs_the_rules_and_previous_turns_them_off():
    new, old = bs.Config(reps=1), bs.Config(reps=1, **bs.PREVIOUS)
    assert (new.step, new.resolution, new.bracket_repeats) == ("fewest", 0.2, 5)
    rng = np.random.default_rng([old.seed, 0, False])
    world = bs.World(bs.random_surface("window", rng), 0, 0)
    plain = sampling.replay(sampling.Design((0.4,), 0.8, 3, 16, 10 ** 6, True),
                            bs.grid_points(), world.outcome)
    assert bs.one_rep(old, "window", 0)["runs"] == plain.runs
    assert bs.one_rep(new, "window", 0)["runs"] != plain.runs


def test_both_estimators_find_the_crossings_and_the_information_bound_is_bracketed():
    s = bs.Surface("window", -0.2, 0.5, 6.0, 0.1, 0.9)
    world = bs.World(s, rep=0, family_id=0)
    est = bs.estimates(bs.full_grid(world, bs.REPEATS), 0.4)
    for dt in (2.0, 3.0, 4.0):
        truth = s.crossings(dt, 0.4)
        for how in bs.ESTIMATORS:
            got = est[dt][how]
            assert all(abs(g - t) < 0.15 for g, t in zip(got, truth, strict=True)), (dt, how)
    assert math.isnan(est[7.0]["fit"][0]) and est[7.0]["top"] < 0.4  # closed at 6 deg
    # an oracle needs more than the first pass where there is a crossing, less than the grid
    first = len(bs.grid_points()) * 3
    assert first < bs.oracle_runs(s, 3) < len(bs.grid_points()) * bs.REPEATS
    assert bs.oracle_runs(s, 2) < bs.oracle_runs(s, 3)
    flat = bs.Surface("island", 0.0, 0.2, 5.0, 1.0, 0.3)  # never reaches 0.4
    assert bs.oracle_runs(flat, 3) == first

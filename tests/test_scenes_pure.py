"""Scene parameters and grain-table geometry, without engines."""

import math

import numpy as np
import pandas as pd
import pytest

from granbench.errors import InputError
from granbench.params import validate, with_overrides
from granbench.scenes import packing
from granbench.scenes.bed import BedParams, finish_bed, initial_grains
from granbench.scenes.grains import engine_seed
from granbench.scenes.tilt import TiltParams, avalanche_angle


def test_engine_seeds_are_distinct_primes_above_10000():
    seeds = [engine_seed(i) for i in range(20)]
    assert len(set(seeds)) == 20 and min(seeds) > 10000
    for s in seeds:
        assert all(s % k for k in range(2, int(math.isqrt(s)) + 1))


def test_loose_cloud_has_no_overlap_and_is_reproducible():
    p = validate(BedParams(length_d=8, width_d=6, depth_d=4))
    a, b = initial_grains(p), initial_grains(p)
    pd.testing.assert_frame_equal(a, b)
    xyz = a[["x", "y", "z"]].to_numpy()
    dist = np.linalg.norm(xyz[:, None] - xyz[None], axis=-1)
    np.fill_diagonal(dist, np.inf)
    assert (dist >= a.radius.to_numpy()[:, None] + a.radius.to_numpy()[None]).all()
    r = a.radius
    assert r.min() >= p.r_min and r.max() <= p.r_max
    assert p.r_max / p.r_min == pytest.approx(1.2)
    assert (p.r_min + p.r_max) == pytest.approx(p.diameter_m)


def test_slab_volume_is_exact():
    z, r = np.array([0.0, 0.3]), np.array([1.0, 0.5])
    full = packing.slab_volume(z, r, -10, 10)
    assert full == pytest.approx(4 / 3 * math.pi * r**3)
    half = packing.slab_volume(z, r, -10, z)
    assert half == pytest.approx(2 / 3 * math.pi * r**3)


def test_packing_fraction_of_simple_cubic_lattice():
    a = 1.0
    g = np.arange(10) * a + a / 2
    x, y, z = (v.ravel() for v in np.meshgrid(g, g, g, indexing="ij"))
    t = pd.DataFrame({"x": x, "y": y, "z": z, "radius": a / 2})
    assert packing.packing_fraction(t, 10, 10, 2.0, 8.0) == pytest.approx(math.pi / 6, rel=1e-9)


def test_finish_bed_levels_and_freezes():
    p = validate(BedParams(length_d=8, width_d=6, depth_d=3))
    bed, info = finish_bed(p, initial_grains(p))
    assert bed.z.max() <= 3 * p.diameter_m
    assert bed.frozen.any() and (bed[bed.frozen].z < p.diameter_m).all()
    assert list(bed.id) == list(range(1, len(bed) + 1))
    assert 0 < info["packing_fraction"] < 0.74


def test_avalanche_angle_interpolates():
    s = pd.DataFrame({"time": [0, 1, 2, 3], "theta_deg": [20, 21, 22, 23],
                      "surface_disp": [0.0, 0.1, 0.3, 1.0]})
    assert avalanche_angle(s, 0.2) == pytest.approx(21.5)
    assert math.isnan(avalanche_angle(s, 5.0))


def test_bad_scene_input():
    with pytest.raises(InputError, match="theta_max_deg: must exceed theta_start_deg"):
        with_overrides(TiltParams(), {"theta_start_deg": "30", "theta_max_deg": "20"})
    with pytest.raises(InputError, match="lateral: 'open' is not allowed; one of periodic, walls"):
        with_overrides(BedParams(), {"lateral": "open"})


def test_slider_mass_from_p_star_and_area():
    from granbench.scenes.slider import SliderParams, slider_spheres

    p = validate(SliderParams(p_star=0.6, sigma_star=30.0, diameter_m=2.2e-3))
    sigma = 30.0 * 2.2e-3**2
    # P* = M g / (Sigma rho g d)
    assert p.mass_kg * 9.81 / (sigma * 2500.0 * 9.81 * 2.2e-3) == pytest.approx(0.6)
    plate = slider_spheres(p)
    span = plate.x.max() - plate.x.min() + 2 * plate.radius.iloc[0]
    assert span == pytest.approx(p.side_m)  # the sole's outer edges are the plate's side


def test_sole_is_flat_at_the_default_pitch():
    from granbench.scenes.slider import SliderParams, slider_spheres

    p = validate(SliderParams(sigma_star=30.0))
    plate = slider_spheres(p)
    xs = sorted(set(plate.x.round(12)))
    pitch, r = xs[1] - xs[0], float(plate.radius.iloc[0])
    assert pitch == pytest.approx(0.25 * p.diameter_m, rel=0.05)
    # the sole's bumps: the dip of the lower envelope midway between two spheres
    assert r - (r * r - pitch * pitch / 4) ** 0.5 < 0.02 * p.diameter_m
    assert len(plate) == len(xs) ** 2 and (plate.z == 0.0).all()


def test_too_fine_a_sole_is_refused():
    from granbench.scenes.slider import SliderParams

    with pytest.raises(InputError, match="sole_pitch_d: the sole would have"):
        validate(SliderParams(sigma_star=900.0, length_d=100.0, width_d=100.0,
                              sole_pitch_d=0.1))


def test_mobile_depth_freezes_only_the_deep_grains():
    from granbench.scenes import packing
    from granbench.scenes.bed import BedParams, level_bed

    p = validate(BedParams(mobile_depth_d=2.0))
    rng = np.random.default_rng(0)
    n, d = 4000, p.diameter_m
    cloud = pd.DataFrame({"id": np.arange(1, n + 1), "x": rng.uniform(0, p.lx, n),
                          "y": rng.uniform(0, p.ly, n), "z": rng.uniform(0, 8 * d, n),
                          "radius": d / 2, "frozen": False})
    bed = level_bed(p, cloud)
    top = packing.surface_height(bed, p.lx, p.ly, d)
    assert (bed.frozen == ((bed.z < d) | (bed.z < top - 2.0 * d))).all()
    plain = level_bed(validate(BedParams()), cloud)
    assert (plain.frozen == (plain.z < d)).all()  # the rough base only


@pytest.mark.parametrize("over, words", [
    ({"sigma_star": "60"}, "sigma_star: a slider of Sigma* = 60 does not fit"),
    ({"delta_theta_deg": "30"}, "delta_theta_deg: theta = theta_a - Delta-theta must stay"),
    ({"delta_theta_deg": "-1"}, "delta_theta_deg: -1.0 is out of range"),
    ({"p_star": "-2"}, "p_star: -2.0 is out of range"),
    ({"theta_a_deg": "90"}, "theta_a_deg: 90.0 is out of range"),
    ({"sigma_star": "2"}, "sigma_star: 2.0 is out of range"),
])
def test_slider_bad_input(over, words):
    from granbench.scenes.slider import SliderParams

    with pytest.raises(InputError) as info:
        with_overrides(SliderParams(), over)
    assert str(info.value).startswith(words)


def test_far_surface_is_off_the_plates_path_and_short_beds_are_refused():
    import numpy as np
    import pandas as pd

    from granbench.scenes.slider import SliderParams, mark_far_surface

    p = SliderParams(length_d=30.0, width_d=12.0, depth_d=8.0, sigma_star=30.0, l_star=10.0,
                     diameter_m=1.0)
    x = np.arange(0.25, 30.0, 0.5)
    bed = pd.DataFrame({"x": x, "y": 6.0, "z": 8.0, "frozen": False})
    far = mark_far_surface(p, bed, 8.0).surface.to_numpy()
    back, front = 7.5 - np.sqrt(30.0) / 2 - 2.0, 7.5 + np.sqrt(30.0) / 2 + 12.0
    assert far.any() and not far[(x > back) & (x < front)].any()
    assert far[(x < back) | (x > front)].all()
    deep = bed.assign(z=2.0)  # below the surface layer: never watched
    assert not mark_far_surface(p, deep, 8.0).surface.any()
    with pytest.raises(InputError, match="length_d"):
        validate(SliderParams(length_d=20.0, width_d=12.0, depth_d=8.0, sigma_star=30.0,
                              l_star=10.0))


def test_slide_friction_recovers_a_coulomb_plate():
    """x(t) of a plate with Coulomb friction 0.3 on a 25 deg slope (uniform acceleration
    g (sin - 0.3 cos)) after a landing at rest: slide_friction gives 0.3 back; a plate that
    never moved 0.5 d has none."""
    from granbench.scenes.grains import GRAVITY
    from granbench.scenes.slider import slide_friction

    th, d = math.radians(25.0), 2.2e-3
    t = np.linspace(0.0, 0.3, 61)
    a = GRAVITY * (math.sin(th) - 0.3 * math.cos(th))
    series = pd.DataFrame({"time": t, "x": 0.01 + 0.5 * a * t**2})
    assert slide_friction(series, 25.0, d) == pytest.approx(0.3, abs=1e-9)
    assert math.isnan(slide_friction(series.assign(x=0.01 + 1e-4 * t), 25.0, d))

"""The tilt scene on all three engines: the avalanche angle over packings must agree.

Each engine pours, settles and levels its own bed from the same poured cloud, so the packings
differ grain by grain and theta_a differs packing by packing: on these 8 x 6 x 4 d beds (~170
grains) the spread over packings is 2-4 deg (measured, packings 0-3: LIGGGHTS 31.3, 32.6, 32.6,
25.5; reference 24.0, 26.9, 30.4, 33.3; YADE 29.5, 26.8, 27.7, 25.4 deg). What the physics
fixes is the distribution, so the test compares means over the same four packing numbers: two
engines agree when their means differ by less than 3 standard errors of the difference (a
0.3 % false alarm rate for equal distributions), the standard deviation pooled over the three
engines (four packings give a poor spread for one engine alone: LIGGGHTS' first three agree
to 1.3 deg, its fourth is 6 deg lower). Each angle must also lie in the physical range
15-40 deg.

The bed scene is compared on the same runs: each engine's mean packing fraction of its four
beds. They are not equal: YADE packs denser (measured 0.566-0.575 against LIGGGHTS'
0.555-0.568 and the reference's 0.549-0.573), an offset of ~0.01 that is larger than the
spread over packings (~0.005) and not explained yet; the test holds the three within 0.025 of
each other, the difference a pour can make (a random loose packing at 0.55 against a random
close one at 0.64), so that a change in how any engine pours or settles shows.

About 6 min on 2 cores (the reference's and YADE's beds are most of it).
"""

from __future__ import annotations

import math
import statistics

import pytest

from granbench.engines import liggghts, reference, yade
from granbench.scenes.run import run_scene
from granbench.scenes.tilt import TiltParams

ENGINES = {"liggghts": liggghts.ENGINE, "reference": reference.ENGINE, "yade": yade.ENGINE}
BED = dict(length_d=8.0, width_d=6.0, depth_d=4.0, diameter_m=6e-3, young_pa=5e6,
           rate_deg_s=20.0)
SEEDS = (0, 1, 2, 3)

pytestmark = [
    pytest.mark.liggghts,
    pytest.mark.yade,
    pytest.mark.skipif(liggghts.ENGINE.locate() is None, reason="liggghts not installed"),
    pytest.mark.skipif(yade.ENGINE.locate() is None, reason="yade (python3 + yade-double) "
                       "missing"),
]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[dict[str, float]]]:
    root = tmp_path_factory.mktemp("tilt-cross")
    out: dict[str, list[dict[str, float]]] = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRANBENCH_CACHE", str(root / "cache"))
        for name, engine in ENGINES.items():
            out[name] = []
            for seed in SEEDS:
                r = run_scene("tilt", engine, TiltParams(**BED, seed=seed),
                              root / name / str(seed), timeout_s=600)
                assert r.run.ok, f"{name} seed {seed}: {r.run.message}\n{r.run.log_tail}"
                out[name].append(r.summary)
    print("\ntheta_a, packing fraction per packing:",
          {k: [(round(s["theta_a_deg"], 2), round(s["packing_fraction"], 4)) for s in v]
           for k, v in out.items()})
    return out


@pytest.fixture(scope="module")
def angles(runs: dict[str, list[dict[str, float]]]) -> dict[str, list[float]]:
    return {k: [s["theta_a_deg"] for s in v] for k, v in runs.items()}


def test_packing_fractions_are_close(runs: dict[str, list[dict[str, float]]]) -> None:
    means = {k: statistics.mean(s["packing_fraction"] for s in v) for k, v in runs.items()}
    assert all(0.5 < m < 0.65 for m in means.values()), means
    assert max(means.values()) - min(means.values()) < 0.025, means


def _pooled_sd(angles: dict[str, list[float]]) -> float:
    ss = sum(sum((t - statistics.mean(v)) ** 2 for t in v) for v in angles.values())
    dof = sum(len(v) - 1 for v in angles.values())
    return math.sqrt(ss / dof)


def test_every_angle_is_physical(angles: dict[str, list[float]]) -> None:
    for name, thetas in angles.items():
        assert all(15.0 < t < 40.0 for t in thetas), (name, thetas)


@pytest.mark.parametrize("a, b", [("liggghts", "reference"), ("liggghts", "yade"),
                                  ("reference", "yade")])
def test_mean_avalanche_angles_agree(angles: dict[str, list[float]], a: str, b: str) -> None:
    ma, mb = statistics.mean(angles[a]), statistics.mean(angles[b])
    sd = _pooled_sd(angles)
    tol = 3.0 * sd * math.sqrt(1 / len(angles[a]) + 1 / len(angles[b]))
    assert abs(ma - mb) < tol, (f"{a} {ma:.2f} vs {b} {mb:.2f} deg (tolerance {tol:.2f})",
                                angles)

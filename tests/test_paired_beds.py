"""Paired beds (bed_engine): one engine pours packing k, every engine starts from that bed.

What could fail here: a run id that moves for the runs made before the field existed (every
committed study would recompute), a bed poured twice (by each engine, or by two workers at
once) so that the engines of one packing no longer share it, an unknown engine let through.
The committed studies' ids themselves are checked in tests/test_resume_ids.py."""

from __future__ import annotations

import dataclasses

import pandas as pd
import pytest

from granbench import catalog
from granbench.engines import liggghts, reference, yade
from granbench.errors import InputError
from granbench.params import id_fields
from granbench.runner import RunResult, RunStatus
from granbench.scenes import stage
from granbench.scenes.run import run_scene
from granbench.scenes.stage import SceneResult, Stage
from granbench.scenes.tilt import TiltParams


def test_own_bed_keeps_the_ids_of_runs_made_before_the_field():
    p = catalog.params_for("slider", {"p_star": 0.5})
    assert p.bed_engine == "own"
    full = dataclasses.asdict(p)
    assert id_fields(p) == {k: v for k, v in full.items() if k != "bed_engine"}
    q = catalog.params_for("slider", {"p_star": 0.5, "bed_engine": "liggghts"})
    assert id_fields(q)["bed_engine"] == "liggghts"  # a paired run is another run


def test_an_unknown_bed_engine_is_refused_in_one_line():
    with pytest.raises(InputError) as info:
        catalog.params_for("tilt", {"bed_engine": "abaqus"})
    text = str(info.value)
    assert text.startswith("bed_engine: 'abaqus' is not allowed; one of own, ")
    assert "liggghts" in text and "\n" not in text


def test_the_first_bed_published_is_kept(tmp_path):
    path = tmp_path / "beds" / "k.csv"
    assert stage.publish_csv(pd.DataFrame({"x": [1.0]}), path)
    assert not stage.publish_csv(pd.DataFrame({"x": [2.0]}), path)
    assert pd.read_csv(path).x.tolist() == [1.0]
    assert sorted(p.name for p in path.parent.iterdir()) == ["k.csv"]  # no temporaries left


def test_a_maker_that_lost_the_race_takes_the_published_bed(tmp_path, monkeypatch):
    """Two workers pour the same packing at once: the one that publishes second must start
    from the first one's bed, not its own."""
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    engine = reference.ENGINE
    p = TiltParams(seed=3)
    holder: dict[str, Stage] = {}

    def make(eng, params, outdir, timeout_s, nprocs):
        # meanwhile another worker published its bed of this packing
        other = stage.cache_dir() / "beds" / f"{holder['s'].key(params, eng.name, version)}.csv"
        stage.publish_csv(pd.DataFrame({"z": [0.5, 0.7]}), other)
        run = RunResult(eng.name, version, "bed", RunStatus.OK, "made", str(outdir))
        return SceneResult("bed", run, {"n": 3}, {"bed": pd.DataFrame({"z": [9.0, 9.0, 9.0]})})

    version = engine.find().version
    holder["s"] = Stage("bed", "bed", ("seed",), make, lambda _p, bed: {"n": len(bed)})
    got = stage.prepare(holder["s"], engine, p, tmp_path / "run", 10.0)
    assert got.run.ok and got.tables["bed"].z.tolist() == [0.5, 0.7]
    assert got.summary == {"n": 2, "reused": False}


def _fake_make(asked: list[str], case: str):
    """A stage's make that records which engine was asked to pour and returns a tiny state."""
    def make(eng, params, outdir, timeout_s, nprocs):
        asked.append(eng.name)
        run = RunResult(eng.name, "v", case, RunStatus.OK, "made", str(outdir))
        return SceneResult(case, run, {}, {"bed": pd.DataFrame({"z": [1.0]})})
    return make


def test_the_bed_engine_pours_and_keys_the_bed(tmp_path, monkeypatch):
    """prepare_bed on YADE with bed_engine = reference: the reference pours (its engine makes
    the bed, the cache key is the reference's), and a second engine's run reuses that file."""
    from granbench.scenes import bed as bed_mod

    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    asked: list[str] = []
    monkeypatch.setattr(bed_mod, "STAGE", dataclasses.replace(
        bed_mod.STAGE, make=_fake_make(asked, "bed"), measure=lambda _p, b: {"n": len(b)}))
    p = TiltParams(seed=2, bed_engine="reference")
    first = bed_mod.prepare_bed(yade.ENGINE, p, tmp_path / "a", 10.0)
    again = bed_mod.prepare_bed(liggghts.ENGINE, p, tmp_path / "b", 10.0)
    assert asked == ["reference"]  # poured once, by the reference
    assert first.run.engine == "reference" and not first.summary["reused"]
    assert again.run.engine == "reference" and again.summary["reused"]
    key = bed_mod.STAGE.key(bed_mod.bed_only(p), "reference", reference.ENGINE.find().version)
    assert (tmp_path / "cache" / "beds" / f"{key}.csv").exists()
    own = bed_mod.prepare_bed(reference.ENGINE, TiltParams(seed=2), tmp_path / "c", 10.0)
    assert own.summary["reused"]  # own on the reference: the very same bed and key


def test_the_bed_engine_pours_the_2d_layer(tmp_path, monkeypatch):
    """The same for the point-load scenes' 2D layer (point-tilt and point-load share it)."""
    from granbench.scenes import point_load

    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    asked: list[str] = []
    monkeypatch.setattr(point_load, "STAGE", dataclasses.replace(
        point_load.STAGE, make=_fake_make(asked, "point_bed")))
    p = catalog.params_for("point-load", {"seed": 1, "bed_engine": "reference"})
    first = point_load.prepare_layer(yade.ENGINE, p, tmp_path / "a", 10.0)
    tilt = catalog.params_for("point-tilt", {"seed": 1, "bed_engine": "reference"})
    again = point_load.prepare_layer(liggghts.ENGINE, tilt, tmp_path / "b", 10.0)
    assert asked == ["reference"] and first.run.engine == again.run.engine == "reference"
    assert again.summary["reused"]
    assert "bed_engine" not in id_fields(catalog.params_for("point-load", {"seed": 1}))


ENGINES = {"liggghts": liggghts.ENGINE, "reference": reference.ENGINE, "yade": yade.ENGINE}


@pytest.mark.liggghts
@pytest.mark.yade
@pytest.mark.skipif(liggghts.ENGINE.locate() is None, reason="liggghts not installed")
@pytest.mark.skipif(yade.ENGINE.locate() is None, reason="yade missing")
def test_three_engines_tilt_one_bed_poured_by_liggghts(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANBENCH_CACHE", str(tmp_path / "cache"))
    bed = dict(length_d=8.0, width_d=6.0, depth_d=4.0, diameter_m=6e-3, young_pa=5e6,
               rate_deg_s=20.0, seed=1, bed_engine="liggghts")
    out = {}
    for name, engine in ENGINES.items():
        r = run_scene("tilt", engine, TiltParams(**bed), tmp_path / name, timeout_s=600)
        assert r.run.ok, f"{name}: {r.run.message}\n{r.run.log_tail}"
        out[name] = r.summary
    print("\npaired tilt:", {k: round(s["theta_a_deg"], 2) for k, s in out.items()})
    # one pour, by LIGGGHTS, reused by the two others
    assert len(list((tmp_path / "cache" / "beds").glob("*.csv"))) == 1
    assert {s["bed_engine"] for s in out.values()} == {"liggghts"}
    assert [s["bed_reused"] for s in out.values()] == [False, True, True]
    # the same bed: the same grains, hence the same measured packing fraction to the bit
    assert len({s["packing_fraction"] for s in out.values()}) == 1
    assert len({s["n_grains"] for s in out.values()}) == 1
    assert all(15.0 < s["theta_a_deg"] < 40.0 for s in out.values())

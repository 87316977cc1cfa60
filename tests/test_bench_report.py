"""`granbench bench report` (granbench.bench.html_report.build) on copies of the committed
bench/results/ files plus a hand-made scene_accuracy.json: the files it writes, CSVs holding the
files' numbers, escaping, missing and malformed files, and the page in headless Chromium."""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path
from typing import Any

import pytest
from test_report_html import probe_page

from granbench.bench.html_report import COMMANDS, CSVS, SCENE_FIGURE, build
from granbench.errors import InputError

RESULTS = Path(__file__).resolve().parents[1] / "bench" / "results"
HOSTILE = "<script>alert(1)</script>"


def scene_accuracy_doc() -> dict[str, Any]:
    """Two knobs of theta_a (one meets the 1.5x target, one does not) and one of P* with no
    good value at all, following the schema of granbench.bench.scene_accuracy."""
    def points(values: list[float], walls: list[float], errors: list[float | None]
               ) -> list[dict[str, Any]]:
        return [{"value": v, "n_ok": 6 if e is not None else 0,
                 "n_failed": 0 if e is not None else 6,
                 "mean": None if e is None else 24 * (1 + e),
                 "error": None if e is None else 24 * e,
                 "rel_error": None if e is None else abs(e), "rel_sem": 0.004,
                 "resolution": 0.008, "wall_s": w} for v, w, e in zip(values, walls, errors,
                                                                       strict=True)]

    def knob(scene: str, quantity: str, name: str, default: float, ref: float,
             pts: list[dict[str, Any]], cheapest: float | None, ratio: float | None,
             **extra: Any) -> dict[str, Any]:
        return {"scene": scene, "quantity": quantity, "engine": "liggghts", "knob": name,
                "paired": True, "default": default, "reference": ref, "reference_value": 24.0,
                "reference_sem": 0.5, "points": pts,
                "pareto_values": [p["value"] for p in pts if p["rel_error"] is not None],
                "rule": "1pct", "cheapest_value": cheapest, "cheapest_wall_s": 17.0,
                "default_wall_s": 17.0, "default_cost_ratio": ratio,
                "meets_target": ratio is not None and ratio <= 1.5, **extra}

    return {"configuration": "quick", "target": 0.01, "seeds": 6, "base": {"depth_d": 4.0},
            "engines": {"liggghts": HOSTILE}, "load_before": [1.0, 1.1, 1.2],
            "load_after": [1.3, 1.2, 1.1], "wall_s": 420.0, "summary": [
                knob("tilt", "theta_a_deg", "timestep_fraction", 0.1, 0.05,
                     points([0.4, 0.2, 0.1, 0.05], [5, 9, 17, 33], [0.05, 0.02, 0.004, 0.0]),
                     0.1, 1.0),
                knob("tilt", "theta_a_deg", "rate_deg_s", 10, 5,
                     points([40, 20, 10, 5], [4, 8, 16, 32], [0.03, 0.008, 0.002, 0.0]),
                     20, 2.0, rule="best_reachable"),
                knob("point-load", "p_star", "n_disks", 300, 1200,
                     points([150, 300, 1200], [3, 6, 25], [None, 0.05, 0.0]), None, None,
                     paired=False)]}


def copy_results(dest: Path) -> Path:
    dest.mkdir(parents=True)
    for name in [*COMMANDS, "stability.png", "accuracy.png"]:
        if (RESULTS / name).exists():
            shutil.copy2(RESULTS / name, dest / name)
    assert (dest / "overhead.json").exists() and (dest / "scenes.json").exists()
    (dest / "scene_accuracy.json").write_text(json.dumps(scene_accuracy_doc()))
    # a hostile engine version in a copied file, and the study-point factor with parts
    doc = json.loads((dest / "scenes_default_yade.json").read_text())
    doc["engines"]["yade"]["version"] = HOSTILE
    (dest / "scenes_default_yade.json").write_text(json.dumps(doc))
    doc = json.loads((dest / "scenes.json").read_text())
    doc["naive_vs_optimised"] = {"naive_s": 900.0, "optimised_s": 90.0, "factor": 10.0,
                                 "parts": {"bed reuse": 3.0, "early stop <stop>": 2.5},
                                 "cpu": {"naive_s": 800.0, "optimised_s": 100.0, "factor": 8.0,
                                         "parts": {}}, "same_outcome": True}
    (dest / "scenes.json").write_text(json.dumps(doc))
    return dest


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[Path]]:
    base = tmp_path_factory.mktemp("bench-report")
    results = copy_results(base / "results")
    out = base / "report"
    return results, out, build(results, out)


def rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_every_file_is_written_and_returned(report) -> None:
    _, out, written = report
    expected = {"index.html", *CSVS, "stability.png", "accuracy.png", SCENE_FIGURE}
    assert {p.name for p in written} == expected
    assert all(p.exists() and p.stat().st_size > 100 for p in written)
    page = (out / "index.html").read_text()
    for name in ("stability.png", "accuracy.png", SCENE_FIGURE, *CSVS):
        assert f'"{name}"' in page  # linked relatively: the directory is the report
    # a committed page names no checkout: the results directory (here outside the working
    # directory) is shown by its name, not its absolute path
    results = report[0]
    assert str(results.resolve()) not in page and f"From {results.name} on" in page


def test_overhead_csv_has_one_row_per_engine_with_the_files_numbers(report) -> None:
    results, out, _ = report
    doc = json.loads((results / "overhead.json").read_text())
    got = {r["engine"]: r for r in rows(out / "overhead.csv")}
    assert list(got) == [e["engine"] for e in doc["engines"]]
    for e in doc["engines"]:
        r = got[e["engine"]]
        for step in ("render", "launch", "parse", "store"):
            assert float(r[f"median_{step}_s"]) == e["median_s"][step]
        assert math.isclose(float(r["pct_of_30s_run"]), 100 * e["fraction_of_30s_run"])


def test_headline_holds_overhead_stability_skips_and_the_study_point(report) -> None:
    results, out, _ = report
    head = rows(out / "headline.csv")
    by_what: dict[str, list[dict[str, str]]] = {}
    for r in head:
        by_what.setdefault(r["what"].split(",")[0].split(":")[0].strip(), []).append(r)
    overhead = json.loads((results / "overhead.json").read_text())["engines"]
    assert len(by_what["wrapper overhead"]) == len(overhead)
    stability = json.loads((results / "stability.json").read_text())
    ratios = sorted(float(r["value"]) for r in by_what["largest stable dt / critical dt "
                                                       "(damped contact network)"])
    assert ratios == sorted(s["summary"]["ratio_to_network"] for s in stability["box"])
    lig = json.loads((results / "scenes.json").read_text())["engines"]["liggghts"]
    skips = {(r["what"], r["file"]): r for r in by_what["skip"] if r["engine"] == "liggghts"}
    bed = skips[("skip: bed reuse instead of re-pouring", "scenes.json")]
    assert float(bed["value"]) == lig["bed"]["speedup"]
    tilt = skips[("skip: tilt stopped at the avalanche", "scenes.json")]
    assert float(tilt["value"]) == lig["tilt"]["speedup"] and tilt["outcome"] == "equal"
    frozen = skips[("skip: grains below 3 d frozen", "scenes.json")]
    change = lig["frozen_deep"]["frozen"]["mean_sem"][0] - lig["frozen_deep"]["mobile"][
        "mean_sem"][0]
    assert f"{change:+.2f}" in frozen["detail"]
    # timing-only files have no skip comparison but still the bed reuse
    ref = [r for r in by_what["skip"] if r["file"] == "scenes_default_reference.json"]
    assert [r["what"] for r in ref] == ["skip: bed reuse instead of re-pouring"]
    factor = by_what["slider study point"]
    assert [float(r["value"]) for r in factor] == [10.0, 8.0]
    assert {r["outcome"] for r in factor} == {"equal"} and factor[0]["engine"] == "liggghts"
    parts = [r for r in head if r["what"].strip().startswith("of which")]
    assert [float(r["value"]) for r in parts] == [3.0, 2.5]


def test_scene_accuracy_rows_and_flags(report) -> None:
    _, out, _ = report
    got = rows(out / "scene_accuracy_summary.csv")
    assert len(got) == 4 + 4 + 3
    ts = [r for r in got if r["knob"] == "timestep_fraction"]
    assert [r["cheapest"] for r in ts] == ["False", "False", "True", "False"]
    assert [r["is_default"] for r in ts] == ["False", "False", "True", "False"]
    assert {r["meets_target"] for r in got if r["knob"] == "rate_deg_s"} == {"False"}
    failed = [r for r in got if r["knob"] == "n_disks" and float(r["value"]) == 150][0]
    assert failed["n_failed"] == "6" and failed["rel_error"] == ""
    page = (out / "index.html").read_text()
    assert "best_reachable" in page and "Per knob value" in page


def test_scene_times_name_the_load_and_skip_duplicates(report) -> None:
    results, out, _ = report
    got = rows(out / "scene_times.csv")
    lig = json.loads((results / "scenes.json").read_text())
    pour = [r for r in got if r["file"] == "scenes.json" and r["step"].startswith("bed: pour")]
    assert float(pour[0]["wall_s"]) == lig["engines"]["liggghts"]["bed"]["pour_s"]
    assert pour[0]["load_before"] == " / ".join(f"{v:.1f}" for v in lig["load_before"])
    files = {r["file"] for r in got}
    assert {"scenes.json", "scenes_default_reference.json", "scenes_default_yade.json",
            "scenes_small_liggghts.json", "scenes_small_ry.json"} <= files


def test_hostile_strings_are_escaped(report) -> None:
    _, out, _ = report
    page = (out / "index.html").read_text()
    assert "<script" not in page and "<stop>" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "early stop &lt;stop&gt;" in page


def test_missing_files_say_not_run_yet(tmp_path: Path) -> None:
    results = tmp_path / "results"
    results.mkdir()
    shutil.copy2(RESULTS / "overhead.json", results / "overhead.json")
    written = build(results, tmp_path / "out")
    assert {p.name for p in written} == {"index.html", "overhead.csv", "headline.csv"}
    page = (tmp_path / "out" / "index.html").read_text()
    for name, command in COMMANDS.items():
        if name != "overhead.json":
            assert f"<code>{name}</code>: not run yet; <code>{command}</code> writes it" in page
    # a second build without the file no longer shows the old table
    (results / "overhead.json").unlink()
    assert [p.name for p in build(results, tmp_path / "out")] == ["index.html"]
    assert not (tmp_path / "out" / "overhead.csv").exists()


@pytest.mark.parametrize("name, text, says", [
    ("accuracy.json", '{"rows": [', "not readable as JSON"),
    ("overhead.json", "[1, 2]", "expected a JSON object"),
    ("overhead.json", '{"engines": [{"engine": "x"}]}', "unexpected content"),
    ("scenes.json", '{"engines": {"liggghts": {"engine": "liggghts", "bed": {"n_grains": 9}}}}',
     "unexpected content"),
])
def test_malformed_file_is_one_line_naming_it(tmp_path: Path, name: str, text: str,
                                              says: str) -> None:
    (tmp_path / name).write_text(text)
    with pytest.raises(InputError) as exc:
        build(tmp_path, tmp_path / "out")
    message = str(exc.value)
    assert str(tmp_path / name) in message and says in message and "\n" not in message


def test_out_dir_may_be_the_results_dir(tmp_path: Path) -> None:
    results = copy_results(tmp_path / "results")
    before = (results / "stability.png").read_bytes()
    build(results, results)
    assert (results / "stability.png").read_bytes() == before
    assert (results / "index.html").exists()


def test_a_missing_figure_is_drawn_from_the_json(tmp_path: Path) -> None:
    # accuracy.png only: stability.png would be redrawn by the bench's own (slow) plot
    results = copy_results(tmp_path / "results")
    (results / "accuracy.png").unlink()
    written = {p.name: p for p in build(results, tmp_path / "out")}
    assert written["accuracy.png"].read_bytes()[:4] == b"\x89PNG"


def test_results_dir_must_exist(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="is not a directory"):
        build(tmp_path / "nosuch", tmp_path / "out")


def test_page_opens_cleanly_in_chromium(report, tmp_path: Path) -> None:
    _, out, _ = report
    page = (out / "index.html").read_text()
    # the probe lies next to the page: its images are relative links
    result, _ = probe_page(out / "index.html", out / "probe.html", tmp_path)
    assert result["images"] == page.count("<img ") == 3
    assert all(w > 0 for w in result["widths"]), f"images that did not load: {result}"


def test_partial_sweeps_and_skips_are_shown(tmp_path: Path) -> None:
    results = copy_results(tmp_path / "results")
    (results / "scene_accuracy_yade").mkdir()
    (results / "scene_accuracy_yade" / "scene_accuracy.json").write_text(
        json.dumps(scene_accuracy_doc()))
    (results / "skips.json").write_text(json.dumps({
        "engine": "liggghts", "seeds": 4, "small_bed": {"width_d": 8.0},
        "lateral": {"walls": {"mean_sem": [38.9, 2.0]}, "periodic": {"mean_sem": [30.4, 1.2]},
                    "theta_a_change_deg": [-8.5, 2.3], "significant": True, "speedup": 1.17},
        "mpi": {"rows": [{"length_d": 30.0, "width_d": 12.0, "n_grains": 3069,
                          "speedup_steps_per_s": 1.93}]}}))
    out = tmp_path / "report"
    build(results, out)
    page = (out / "index.html").read_text()
    assert "scene_accuracy_yade/scene_accuracy.json" in page
    head = rows(out / "headline.csv")
    lateral = [r for r in head if r["what"] == "skip: periodic sides instead of walls"]
    assert len(lateral) == 1 and lateral[0]["outcome"] == "NOT equal"
    assert float(lateral[0]["value"]) == 1.17
    mpi = [r for r in head if r["what"].startswith("MPI")]
    assert [float(r["value"]) for r in mpi] == [1.93]

"""The accuracy benchmark's quick configuration on every installed engine: finer steps must
be more accurate, the fine step must reach 1 % on every contact-level quantity, and the files
must be written (about 30 s)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from granbench.bench.__main__ import main
from granbench.bench.accuracy import QUICK_FRACTIONS, TARGET, pareto


def test_quick_accuracy_sweep(tmp_path: Path) -> None:
    assert main(["accuracy", "--quick", "--out", str(tmp_path / "out"),
                 "--work", str(tmp_path / "work")]) == 0
    doc = json.loads((tmp_path / "out" / "accuracy.json").read_text())
    assert (tmp_path / "out" / "accuracy.png").stat().st_size > 1000
    coarse, fine = max(QUICK_FRACTIONS), min(QUICK_FRACTIONS)
    engines = {r["engine"] for r in doc["rows"]}
    assert "reference" in engines
    for engine in engines:
        for item in {r["item"] for r in doc["rows"]}:
            err = {r["fraction"]: r["error"] for r in doc["rows"]
                   if r["engine"] == engine and r["item"] == item}
            assert err[fine] < TARGET, (engine, item, err)
            assert err[fine] < err[coarse], (engine, item, err)
    # linear contacts with e = 0.4 need fine steps: t_c/20 is off by more than 1 % everywhere
    hooke = [r for r in doc["rows"] if r["item"] == "co3-hooke-e0.40" and r["fraction"] == coarse]
    assert all(r["error"] > TARGET for r in hooke), hooke


def test_pareto_front() -> None:
    rows = [{"fraction": 0.1, "wall_s": 1.0, "error": 0.1},
            {"fraction": 0.01, "wall_s": 2.0, "error": 0.01},
            {"fraction": 0.05, "wall_s": 3.0, "error": 0.05},  # dominated by 0.01
            {"fraction": 0.001, "wall_s": 4.0, "error": float("nan")}]
    assert pareto(rows) == [0.01, 0.1]


@pytest.mark.parametrize("argv", [["accuracy", "--engine", "nosuch"]])
def test_unknown_engine_is_refused(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2

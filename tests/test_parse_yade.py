"""The reader of the YADE scripts' particles.txt, on synthetic files (no yade needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from granbench.parse.yade_output import (
    COLUMNS,
    FILENAME,
    YadeOutputError,
    parse_rundir,
    read_particles,
)

HEADER = "# " + " ".join(COLUMNS) + "\n"


def _row(step: int, pid: int, x: float) -> list[float]:
    return [step, step * 1e-6, pid, x, 0.0, 0.1, 1.0, 0, 0, 0, 0, 0, -2.5, 0, 0, 0.01, 0.0117]


def _write(path: Path, rows: list[list[float]], header: str = HEADER) -> Path:
    with open(path, "w") as f:
        f.write(header)
        np.savetxt(f, np.array(rows), fmt="%.17g")
    return path


def test_reads_frames_sorted_with_int_steps_and_ids(tmp_path: Path) -> None:
    _write(tmp_path / FILENAME, [_row(0, 2, 0.5), _row(0, 1, -0.5), _row(10, 1, -0.4),
                                 _row(10, 2, 0.4)])
    df = parse_rundir(tmp_path)["particles"]
    assert tuple(df.columns) == COLUMNS
    assert df["step"].dtype == np.int64 and df["id"].dtype == np.int64
    assert df[["step", "id"]].values.tolist() == [[0, 1], [0, 2], [10, 1], [10, 2]]
    assert df["x"].tolist() == [-0.5, 0.5, -0.4, 0.4]
    assert df["time"].iloc[-1] == pytest.approx(1e-5)
    assert df["fx"].iloc[0] == -2.5


def test_full_precision_round_trip(tmp_path: Path) -> None:
    x = 0.1 + 0.2
    _write(tmp_path / FILENAME, [_row(0, 1, x)])
    assert read_particles(tmp_path / FILENAME)["x"].iloc[0] == x


def test_single_row_file(tmp_path: Path) -> None:
    _write(tmp_path / FILENAME, [_row(0, 1, 0.0)])
    assert len(read_particles(tmp_path / FILENAME)) == 1


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(YadeOutputError, match="no YADE output"):
        parse_rundir(tmp_path)


def test_wrong_header(tmp_path: Path) -> None:
    _write(tmp_path / FILENAME, [_row(0, 1, 0.0)], header="# step time id x y z\n")
    with pytest.raises(YadeOutputError, match="header"):
        read_particles(tmp_path / FILENAME)


def test_no_frames(tmp_path: Path) -> None:
    (tmp_path / FILENAME).write_text(HEADER)
    with pytest.raises(YadeOutputError, match="no frames"):
        read_particles(tmp_path / FILENAME)


def test_short_row(tmp_path: Path) -> None:
    (tmp_path / FILENAME).write_text(HEADER + "0 0 1 0.5\n")
    with pytest.raises(YadeOutputError):
        read_particles(tmp_path / FILENAME)


def test_non_finite(tmp_path: Path) -> None:
    row = _row(0, 1, 0.0)
    row[3] = float("nan")
    _write(tmp_path / FILENAME, [row])
    with pytest.raises(YadeOutputError, match="non-finite"):
        read_particles(tmp_path / FILENAME)


# --- scene outputs ---------------------------------------------------------------------------
def _table(path: Path, header: str, rows: list[list[float]]) -> None:
    with open(path, "w") as f:
        f.write("# " + header + "\n")
        np.savetxt(f, np.array(rows), fmt="%.17g")


def test_bed_run_gives_grains_and_series(tmp_path: Path) -> None:
    _table(tmp_path / "out_grains.txt", "id x y z vx vy vz radius",
           [[2, 0.1, 0.2, 0.003, 0, 0, 0, 0.003], [1, 0.0, 0.0, 0.003, 0, 0, 0, 0.003]])
    _table(tmp_path / "out_series.txt", "time ke", [[0.0, 1e-3], [0.01, 1e-6]])
    tables = parse_rundir(tmp_path)
    assert set(tables) == {"grains", "series"}
    assert tables["grains"]["id"].tolist() == [1, 2]
    assert tables["grains"]["id"].dtype == np.int64
    assert list(tables["series"].columns) == ["time", "ke"]


def test_tilt_run_gives_series_only(tmp_path: Path) -> None:
    _table(tmp_path / "out_series.txt", "time theta_deg ke surface_disp",
           [[0.0, 15.0, 0.0, 0.0], [0.01, 15.1, 1e-7, 1e-5]])
    tables = parse_rundir(tmp_path)
    assert list(tables) == ["series"]
    assert tables["series"].theta_deg.tolist() == [15.0, 15.1]


def test_slider_run_gives_the_plate_series(tmp_path: Path) -> None:
    _table(tmp_path / "out_series.txt", "time x y z vx vy vz bed_disp",
           [[0.0, 0.018, 0.024, 0.028, 0, 0, 0, 1e-6],
            [0.005, 0.0181, 0.024, 0.0279, 0.02, 0, -0.04, 2e-6]])
    tables = parse_rundir(tmp_path)
    assert list(tables) == ["series"]
    assert list(tables["series"].columns) == ["time", "x", "y", "z", "vx", "vy", "vz",
                                              "bed_disp"]
    assert tables["series"].vz.iloc[-1] == -0.04 and tables["series"].bed_disp.iloc[-1] == 2e-6


def test_slider_series_without_bed_disp_is_an_error(tmp_path: Path) -> None:
    # the contract's slider series carries bed_disp: a deck that lost it is refused
    _table(tmp_path / "out_series.txt", "time x y z vx vy vz",
           [[0.0, 0.018, 0.024, 0.028, 0, 0, 0]])
    with pytest.raises(YadeOutputError, match="header"):
        parse_rundir(tmp_path)


def test_bed_series_without_grains_is_an_error(tmp_path: Path) -> None:
    _table(tmp_path / "out_series.txt", "time ke", [[0.0, 1e-3]])
    with pytest.raises(YadeOutputError, match="both"):
        parse_rundir(tmp_path)


def test_scene_table_with_wrong_header_is_an_error(tmp_path: Path) -> None:
    _table(tmp_path / "out_series.txt", "time theta ke", [[0.0, 15.0, 0.0]])
    with pytest.raises(YadeOutputError, match="header"):
        parse_rundir(tmp_path)

"""Pure parser tests for LIGGGHTS dump and log text (no engine needed)."""

from __future__ import annotations

import warnings

import pytest

from granbench.parse.liggghts_dump import (
    TruncatedFrame,
    frames_from_text,
    frames_table,
    local_from_text,
    read_dump,
)
from granbench.parse.liggghts_log import thermo_from_text


def frame(step: int, header: str, rows: list[str], count: int | None = None) -> str:
    n = len(rows) if count is None else count
    return (f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\n"
            "ITEM: BOX BOUNDS ff ff ff\n-1 1\n-1 1\n0 2\n"
            f"ITEM: ATOMS {header}\n" + "".join(r + "\n" for r in rows))


def test_columns_come_from_header() -> None:
    text = frame(0, "id type x y z omegax omegay omegaz radius mass",
                 ["2 1 0.5 0 1 0 7 0 0.01 0.002", "1 1 -0.5 0 1 0 -7 0 0.01 0.002"])
    frames = list(frames_from_text(text))
    assert len(frames) == 1 and frames[0].box[2] == (0.0, 2.0)
    df = frames_table(iter(frames))
    assert list(df.columns) == ["step", "id", "type", "x", "y", "z", "wx", "wy", "wz", "radius",
                                "mass"]
    assert df["id"].dtype.kind == "i" and df["step"].dtype.kind == "i"
    assert df.loc[df.id == 2, "wy"].item() == 7.0


def test_column_order_and_count_may_change() -> None:
    text = (frame(0, "id x vx", ["1 0.0 1.0", "2 1.0 -1.0"])
            + frame(10, "x id vx", ["0.1 1 1.0"]))
    df = frames_table(frames_from_text(text))
    assert df.groupby("step").size().to_dict() == {0: 2, 10: 1}
    assert df.loc[df.step == 10, "x"].item() == pytest.approx(0.1)
    assert df.loc[df.step == 10, "id"].item() == 1


def test_frames_are_lazy() -> None:
    gen = frames_from_text(frame(0, "id x", ["1 0"]) + frame(1, "id x", ["1 1"]))
    assert next(gen).step == 0
    assert next(gen).step == 1


def test_truncated_last_frame_warns_and_is_skipped(tmp_path) -> None:
    full = frame(0, "id x", ["1 0.0", "2 1.0"])
    cut = frame(5, "id x", ["1 0.5"], count=2)
    path = tmp_path / "dump.particles"
    path.write_text(full + cut + "2 1.")  # second row cut mid-line -> wrong width
    with pytest.warns(TruncatedFrame, match="step 5 is truncated"):
        df = read_dump(path)
    assert sorted(set(df.step)) == [0]


def test_frame_without_data_section_warns() -> None:
    text = frame(0, "id x", ["1 0"]) + "ITEM: TIMESTEP\n7\nITEM: NUMBER OF ATOMS\n1\n"
    with pytest.warns(TruncatedFrame, match="step 7"):
        df = frames_table(frames_from_text(text))
    assert list(df.step) == [0]


def test_complete_dump_does_not_warn() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        frames_table(frames_from_text(frame(0, "id x", ["1 0"])))


def test_local_dump() -> None:
    text = ("ITEM: TIMESTEP\n3\nITEM: NUMBER OF ENTRIES\n2\nITEM: BOX BOUNDS ff ff ff\n"
            "0 1\n0 1\n0 1\nITEM: ENTRIES c_pc[1] c_pc[2] c_pc[3]\n1 2 0.5\n2 3 0.25\n"
            "ITEM: TIMESTEP\n4\nITEM: NUMBER OF ENTRIES\n0\nITEM: BOX BOUNDS ff ff ff\n"
            "0 1\n0 1\n0 1\nITEM: ENTRIES c_pc[1] c_pc[2] c_pc[3]\n")
    df = local_from_text(text)
    assert list(df.columns) == ["step", "c_pc[1]", "c_pc[2]", "c_pc[3]"]
    assert len(df) == 2 and df["c_pc[3]"].sum() == pytest.approx(0.75)


LOG = """LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, compiled 2022)
Setting up run ...
Memory usage per processor = 3.1 Mbytes
    Step    Atoms           nnow          kenow
       0        2              2    1.17e+00
     100        2              2    1.10e+00
Loop time of 0.001 on 1 procs for 100 steps with 2 atoms

WARNING: something odd (fix.cpp:12)
    Step    Atoms           nnow          kenow
     100        2              2    1.10e+00
WARNING: time-step is 525 % of rayleigh time
     200        1              1    5.0e+05
Loop time of 0.001 on 1 procs for 100 steps with 1 atoms
GRANBENCH_STATUS ok
"""


def test_thermo_blocks() -> None:
    df = thermo_from_text(LOG)
    assert list(df.columns) == ["block", "Step", "Atoms", "nnow", "kenow"]
    assert df.groupby("block").size().to_dict() == {0: 2, 1: 2}
    assert df["Step"].tolist() == [0, 100, 100, 200]
    assert df["kenow"].iloc[-1] == pytest.approx(5e5)


def test_thermo_block_cut_short_is_kept() -> None:
    df = thermo_from_text(LOG.split("Loop time of 0.001 on 1 procs for 100 steps with 1")[0])
    assert df["block"].max() == 1 and df["Step"].iloc[-1] == 200


def test_thermo_none() -> None:
    assert thermo_from_text("ERROR: Unknown command: foo\n").empty


def test_series_header_names_columns_and_cut_row_is_dropped() -> None:
    from granbench.parse.liggghts_log import series_from_text

    df = series_from_text("# time ke\n0 0\n0.01 2.5e-06\n0.02 1e-0")
    assert list(df.columns) == ["time", "ke"] and len(df) == 2 and df.ke.iloc[1] == 2.5e-6
    with pytest.raises(ValueError, match="expected 2 numbers"):
        series_from_text("# time ke\n0 0 1\n")
    with pytest.raises(ValueError, match="header"):
        series_from_text("0 0\n")


def test_data_file_and_groups_from_grains_table(tmp_path) -> None:
    import pandas as pd

    from granbench.engines.liggghts import grain_groups, write_data_file

    grains = pd.DataFrame({"id": [2, 1, 3], "x": [0.1, 0.2, 0.3], "y": 0.0, "z": 0.5,
                           "radius": 0.01, "frozen": [0, 1, 0], "surface": [1, 0, 1],
                           "vx": [1.0, 2.0, 3.0], "vy": 0.0, "vz": 0.0})
    path = tmp_path / "g.data"
    write_data_file(path, grains, 2500.0, [0.0, 0.0, -0.1], [1.0, 1.0, 1.0])
    text = path.read_text()
    assert "3 atoms" in text and "0.0 1.0 xlo xhi" in text and "-0.1 1.0 zlo zhi" in text
    atoms = text.split("Atoms\n\n")[1].split("\n\n")[0].splitlines()
    assert atoms[0] == "1 1 0.02 2500.0 0.2 0.0 0.5"  # sorted by id, diameter, density
    vel = text.split("Velocities\n\n")[1].splitlines()
    assert vel[0].startswith("1 0.0 0.0 0.0") and vel[1].startswith("2 1.0 ")  # frozen at rest
    g = grain_groups(grains)
    assert g["lig_frozen_ids"] == [[1]] and g["lig_surface_ids"] == [[2, 3]]
    many = grain_groups(pd.DataFrame({"id": range(1, 101), "frozen": 1}))
    assert [len(chunk) for chunk in many["lig_frozen_ids"]] == [40, 40, 20]

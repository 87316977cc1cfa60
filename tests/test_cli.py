"""The command line: exit codes and one-line errors, nothing run on bad input."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from granbench.cli import main

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    env = dict(os.environ, PYTHONPATH=path)
    return subprocess.run([sys.executable, "-m", "granbench", *args], capture_output=True,
                          text=True, cwd=cwd, env=env)


@pytest.mark.parametrize(
    "args, words",
    [
        (["render", "nocase", "--engine", "liggghts", "-o", "x"], ["CASE", "impact, incline, gas"]),
        (["render", "impact", "--engine", "abaqus", "-o", "x"], ["--engine", "liggghts, yade"]),
        (["render", "impact", "--engine", "yade", "--set", "radius_m=-1", "-o", "x"],
         ["radius_m", "out of range"]),
        (["render", "impact", "--engine", "yade", "--set", "colour=red", "-o", "x"],
         ["colour", "unknown parameter"]),
        (["render", "impact", "--engine", "liggghts", "--set",
          "geometry=wall\nshell rm -rf /", "-o", "x"], ["geometry", "one of pair, wall"]),
        (["run-scene", "tilt", "--engine", "reference", "--nprocs", "2", "-o", "x"],
         ["nprocs", "2 for reference, which runs on one core; allowed: 1"]),
        (["run-scene", "tilt", "--engine", "liggghts", "--nprocs", "0", "-o", "x"],
         ["nprocs", "allowed: an integer in [1, 1024]"]),
        (["verify", "--engine", "nope"], ["--engine", "unknown engine"]),
        (["verify", "--case", "co9"], ["--case", "unknown item"]),
        (["frobnicate"], ["invalid choice"]),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path, args, words):
    p = run_cli(*args, cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr
    for w in words:
        assert w in lines[0]
    assert not (tmp_path / "x").exists()  # nothing rendered, nothing run


def test_params_lists_units_and_ranges(capsys):
    assert main(["params", "incline"]) == 0
    out = capsys.readouterr().out
    assert "theta_deg" in out and "[0, 80] deg" in out


@pytest.mark.liggghts
def test_doctor_finds_engines_and_names_what_is_missing(tmp_path):
    p = run_cli("doctor", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "LIGGGHTS-PUBLIC 3.8.0" in p.stdout and "yade 2023" in p.stdout
    env = dict(os.environ, PATH=str(tmp_path), PYTHONPATH=str(ROOT))
    q = subprocess.run([sys.executable, "-m", "granbench", "doctor"], capture_output=True,
                       text=True, cwd=tmp_path, env=env)
    assert q.returncode == 1
    assert "liggghts  MISSING" in q.stdout and "apt-get install" in q.stdout
    assert "missing: liggghts" in q.stderr

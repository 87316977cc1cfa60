"""The instruction-count bench's arithmetic and refusals (the counts themselves need valgrind
and minutes: `python -m granbench.bench.instructions`, bench/results/instructions.json)."""

from __future__ import annotations

import pytest

from granbench.bench import instructions

SAMPLE = """version: 1
creator: callgrind-3.19.0
events: Ir
summary: 4695545863
fn=(1) main
0 12
totals: 4695545863
"""


def test_totals_line_is_read():
    assert instructions.callgrind_total(SAMPLE) == 4_695_545_863


def test_output_without_totals_is_refused():
    with pytest.raises(ValueError, match="totals"):
        instructions.callgrind_total("events: Ir\nsummary: 12\n")


def test_per_particle_step_is_the_difference_of_the_two_runs():
    # start-up (1e9) cancels: 300 extra steps of 2500 particles at 2500 Ir each
    short, long = 100, 400
    ir_short = 1_000_000_000 + short * 2500 * 2500
    ir_long = 1_000_000_000 + long * 2500 * 2500
    assert instructions.per_particle_step(ir_short, ir_long, short, long, 2500) == 2500.0


@pytest.mark.parametrize("short,long,ir_short,ir_long", [(400, 100, 1, 2), (100, 400, 5, 5)])
def test_a_long_run_that_is_not_longer_is_refused(short, long, ir_short, ir_long):
    with pytest.raises(ValueError, match="must exceed"):
        instructions.per_particle_step(ir_short, ir_long, short, long, 10)


def test_missing_valgrind_is_one_line_and_exit_2(monkeypatch, capsys):
    monkeypatch.setattr(instructions.shutil, "which", lambda exe: None)
    assert instructions.main([]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "instructions: needs valgrind and liggghts on PATH"

"""`python -m granbench.reference deck.json`: run one deck in the current directory.

Writes the case's tables next to the deck (particles.csv for the verification cases;
grains.csv + series.csv for `bed` and `point_bed`, series.csv for `tilt`, `slider`,
`drag` and `point_load`) and prints exactly one
final line `GRANBENCH_STATUS ok` or `GRANBENCH_STATUS unstable <reason>`. Exit status: 0 ok,
3 unstable, 2 input error (the message on stderr starts with "reference input error:").
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from granbench.errors import InputError
from granbench.reference import cases, drag, output, point_load, scenes, slider
from granbench.reference.neighbours import BlownUp


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m granbench.reference deck.json", file=sys.stderr)
        return 2
    deck = Path(argv[0])
    t0 = time.perf_counter()
    try:
        ctx = json.loads(deck.read_text())
        runs = {**dict.fromkeys(scenes.SCENES, scenes.run),
                **dict.fromkeys(point_load.CASES, point_load.run),
                "slider": slider.run_slider, "drag": drag.run_drag}
        if ctx.get("case") in runs:
            outcome, tables = runs[ctx["case"]](ctx, deck.parent)
            for name, table in tables.items():
                output.write_named(table, deck.parent, name)
            summary = f"{ctx['case']}: {outcome.steps} steps {outcome.reason}".rstrip()
        else:
            setup = cases.build(ctx, deck.parent)
            sim = setup.sim
            outcome = sim.run(setup.steps, setup.dump_every, setup.check_every)
            output.write_table(output.frames_table(sim.p, sim.frames), deck.parent)
            summary = (f"{outcome.steps} steps of dt {sim.dt:.6g} s, {sim.p.n} particles, "
                       f"{sim.nl.builds} neighbour builds")
    except InputError as exc:
        print(f"reference input error: {exc}", file=sys.stderr)
        return 2
    except (OSError, json.JSONDecodeError) as exc:
        print(f"reference input error: deck: {exc}", file=sys.stderr)
        return 2
    except BlownUp as exc:  # between two checks: the same verdict a check would have given
        print(f"GRANBENCH_STATUS unstable {exc}", flush=True)
        return 3
    print(f"reference: {summary}, {time.perf_counter() - t0:.3f} s")
    if outcome.status == "ok":
        print("GRANBENCH_STATUS ok", flush=True)
        return 0
    print(f"GRANBENCH_STATUS unstable {outcome.reason}", flush=True)
    return 3


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

"""`python -m granbench.reference deck.json`: run one deck in the current directory.

Writes particles.csv (the contract's table) next to the deck and prints exactly one final
line `GRANBENCH_STATUS ok` or `GRANBENCH_STATUS unstable <reason>`. Exit status: 0 ok,
3 unstable, 2 input error (the message on stderr starts with "reference input error:").
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from granbench.errors import InputError
from granbench.reference import cases, output


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m granbench.reference deck.json", file=sys.stderr)
        return 2
    deck = Path(argv[0])
    try:
        ctx = json.loads(deck.read_text())
        setup = cases.build(ctx)
    except InputError as exc:
        print(f"reference input error: {exc}", file=sys.stderr)
        return 2
    except (OSError, json.JSONDecodeError) as exc:
        print(f"reference input error: deck: {exc}", file=sys.stderr)
        return 2
    sim = setup.sim
    t0 = time.perf_counter()
    outcome = sim.run(setup.steps, setup.dump_every, setup.check_every)
    wall = time.perf_counter() - t0
    output.write_table(output.frames_table(sim.p, sim.frames), deck.parent)
    print(f"reference: {outcome.steps} steps of dt {sim.dt:.6g} s, {sim.p.n} particles, "
          f"{sim.nl.builds} neighbour builds, {wall:.3f} s")
    if outcome.status == "ok":
        print("GRANBENCH_STATUS ok", flush=True)
        return 0
    print(f"GRANBENCH_STATUS unstable {outcome.reason}", flush=True)
    return 3


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

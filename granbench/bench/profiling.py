"""cProfile summary of a reference simulation's timed steps (2D and 3D benches)."""

from __future__ import annotations

import cProfile
import io
import pstats
from pathlib import Path

from granbench.reference.simulation import Simulation


def profile_run(sim: Simulation, steps: int, top: int = 12) -> dict:
    """Profile `steps` steps of an already settled sim: per-function self time, the top
    rows, and the printable pstats text (under "text", for the console, not the json)."""
    pr = cProfile.Profile()
    pr.enable()
    sim.run(steps, 0, 1000)
    pr.disable()
    st = pstats.Stats(pr)
    total = st.total_tt
    rows = []
    for (file, line, func), (_cc, nc, tt, ct, _callers) in st.stats.items():
        rows.append({"function": f"{Path(file).name}:{line}({func})", "ncalls": nc,
                     "tottime_s": tt, "cumtime_s": ct, "tottime_share": tt / total})
    rows.sort(key=lambda r: -r["tottime_s"])
    text = io.StringIO()
    pstats.Stats(pr, stream=text).sort_stats("tottime").print_stats(top)
    return {"n": sim.p.n, "steps": steps, "total_s": total, "top": rows[:top],
            "text": text.getvalue()}

"""The plates' own friction while they slid, from a slider study's run series (its work/
directory, which `granbench pack` does not commit): mu_slide = tan theta - a / (g cos theta)
per slid run (scenes.slider.slide_friction), written as one CSV row per run.

    python3 -m granbench.bench.plate_slide data/paper-fig3a bench/results/plate-slide.csv

Runs recorded after mu_slide joined the slider summary carry it in their records already.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd

from granbench.parse.liggghts_log import read_series
from granbench.scenes.slider import SliderParams, slide_friction
from granbench.study.store import Store


def plate_slide(root: Path) -> pd.DataFrame:
    runs = Store(root).table("slider")
    fixed = json.loads((root / "study.json").read_text()).get("fixed", {})
    d = float(fixed.get("diameter_m", SliderParams().diameter_m))
    rows = []
    for r in runs[(runs.status == "ok") & (runs.outcome == "slid")].itertuples():
        path = root / "work" / r.id / "slider" / "series.txt"
        if not path.exists():
            continue
        mu = slide_friction(read_series(path), float(r.theta_deg), d)
        rows.append({"id": r.id, "seed": int(r.seed), "p_star": float(r.p_star),
                     "delta_theta_deg": float(r.delta_theta_deg), "theta_deg": float(r.theta_deg),
                     "mu_slide": mu})
    return pd.DataFrame(rows)


def main(argv: list[str]) -> int:
    root, out = Path(argv[0]), Path(argv[1])
    table = plate_slide(root)
    table.to_csv(out, index=False)
    print(table.groupby("p_star").mu_slide.agg(["mean", "std", "count"]).round(3))
    print(table.groupby("delta_theta_deg").mu_slide.agg(["mean", "std", "count"]).round(3))
    print(f"{len(table)} slid runs -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

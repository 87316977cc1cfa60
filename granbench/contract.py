"""The words of the engine contract an adapter branches on (docs/engine-contract.md), never
the case's name: what kind of domain the deck simulates, whether a rigid plate is part of it
and which tables it writes.

Every context carries them: `domain` (one of DOMAINS), `plate` (a rigid slider plate is a
third material, the grains' own with its own friction against them) and `writes` (the tables
the run leaves, with `series_columns` when one is a series)."""

from __future__ import annotations

from typing import Any

# packed_bed: grains in an x-y periodic (or walled) box on a base, z up; layer_2d: disks in
# the x-z plane between walls; periodic_cube: a fully periodic box; free: a few bodies and
# planes in an open box
DOMAINS = ("packed_bed", "layer_2d", "periodic_cube", "free")
TABLES = ("grains", "series", "particles")
# the two ways an engine keeps Mindlin's no-slip spring (engines/<name>.toml
# tangential_history, the impact deck's `tangential_history`): a displacement times the
# current kt, or the elastic force grown by kt per increment
TANGENTIAL_HISTORIES = ("total", "incremental")


def words(domain: str, writes: tuple[str, ...], series: tuple[str, ...] = (),
          plate: bool = False) -> dict[str, Any]:
    """The contract words of a context (checked: a typo here would send an adapter down
    the wrong branch)."""
    if domain not in DOMAINS:
        raise ValueError(f"domain {domain!r}; one of {', '.join(DOMAINS)}")
    if not writes or not set(writes) <= set(TABLES):
        raise ValueError(f"writes {writes!r}; a non-empty subset of {', '.join(TABLES)}")
    if ("series" in writes) != bool(series):
        raise ValueError("series_columns go with a series table, and only with one")
    return {"domain": domain, "plate": plate, "writes": list(writes),
            "series_columns": list(series)}

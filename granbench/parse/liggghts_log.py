"""Thermo blocks of a LIGGGHTS log (the format its engine core writes): a header line
starting with 'Step' up to 'Loop time'.

Every `run` writes one block; the table concatenates them with a `block` column (0, 1, ...).
Lines inside a block that are not rows of numbers (warnings, prints) are skipped.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd


def _row(line: str, width: int) -> list[float] | None:
    parts = line.split()
    if len(parts) != width:
        return None
    try:
        return [float(p) for p in parts]
    except ValueError:
        return None


def thermo_from_text(text: str) -> pd.DataFrame:
    tables: list[pd.DataFrame] = []
    header: list[str] | None = None
    rows: list[list[float]] = []

    def close() -> None:
        if header is not None:
            df = pd.DataFrame(rows, columns=header)
            df.insert(0, "block", len(tables))
            tables.append(df)

    for line in text.splitlines():
        s = line.strip()
        if header is None:
            if s.startswith("Step ") or s == "Step":
                header, rows = s.split(), []
        elif s.startswith("Loop time"):
            close()
            header = None
        else:
            row = _row(s, len(header))
            if row is not None:
                rows.append(row)
    close()  # a block cut short by a crash still counts
    if not tables:
        return pd.DataFrame(columns=["block", "Step"])
    out = pd.concat(tables, ignore_index=True)
    out["Step"] = out["Step"].astype("int64")
    return out


def read_thermo(path: Path | str) -> pd.DataFrame:
    return thermo_from_text(Path(path).read_text(errors="replace"))


def series_from_text(text: str, source: str = "<text>") -> pd.DataFrame:
    """A table a deck wrote with `print ... file/append`: a `# name name ...` header line, then
    rows of numbers. A last row without its newline (the run was killed mid-write) is dropped;
    a row of the wrong width is an error (the deck and the header disagree)."""
    lines = text.split("\n")
    if lines and lines[-1] != "":
        lines = lines[:-1]  # cut mid-write
    if not lines or not lines[0].startswith("#"):
        raise ValueError(f"{source}: first line must be a '# name name ...' header")
    names = lines[0][1:].split()
    rows = []
    for k, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        row = _row(line, len(names))
        if row is None:
            raise ValueError(f"{source}:{k}: expected {len(names)} numbers, got {line!r}")
        rows.append(row)
    return pd.DataFrame(rows, columns=names, dtype=float)


def read_series(path: Path | str) -> pd.DataFrame:
    path = Path(path)
    return series_from_text(path.read_text(errors="replace"), str(path))

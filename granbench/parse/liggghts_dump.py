"""Readers for LIGGGHTS `dump custom` (per-atom frames) and `dump local` (per-contact) text.

The columns always come from each frame's own `ITEM: ATOMS` / `ITEM: ENTRIES` header, never from
a fixed list: the deck decides what it dumps and the particle count may change between frames.
A frame cut short (the engine was killed or crashed while writing) is reported and skipped.
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

# LIGGGHTS per-atom names -> the contract's column names (unknown names pass through)
ATOM_COLUMNS: dict[str, str] = {
    "id": "id", "type": "type", "x": "x", "y": "y", "z": "z",
    "vx": "vx", "vy": "vy", "vz": "vz", "fx": "fx", "fy": "fy", "fz": "fz",
    "omegax": "wx", "omegay": "wy", "omegaz": "wz", "radius": "radius", "mass": "mass",
}
INT_COLUMNS = ("id", "type")


@dataclass
class Frame:
    step: int
    columns: list[str]  # LIGGGHTS names, as in the header
    data: np.ndarray  # (n, len(columns)) float
    box: list[tuple[float, float]]


class TruncatedFrame(Warning):
    """A dump frame that ends before its declared number of rows."""


def _items(lines: Iterator[str]) -> Iterator[tuple[str, list[str]]]:
    """(ITEM header text, following lines up to the next ITEM) pairs."""
    head: str | None = None
    body: list[str] = []
    for raw in lines:
        if not raw.endswith("\n"):
            continue  # a last line without newline was cut mid-write: its numbers may be short
        line = raw.rstrip("\n")
        if line.startswith("ITEM:"):
            if head is not None:
                yield head, body
            head, body = line[5:].strip(), []
        elif head is not None and line.strip():
            body.append(line)
    if head is not None:
        yield head, body


def _frames(lines: Iterator[str], entries: str, source: str) -> Iterator[Frame]:
    """Frames of a dump whose data section header starts with `entries` (ATOMS or ENTRIES)."""
    step: int | None = None
    count: int | None = None
    box: list[tuple[float, float]] = []
    for head, body in _items(lines):
        if head.startswith("TIMESTEP"):
            step, count, box = int(body[0].split()[0]) if body else None, None, []
        elif head.startswith("NUMBER OF"):
            count = int(body[0].split()[0]) if body else None
        elif head.startswith("BOX BOUNDS"):
            box = [tuple(float(v) for v in row.split()[:2]) for row in body]  # type: ignore[misc]
        elif head.startswith(entries):
            columns = head[len(entries):].split()
            # one split of the whole section: a row cut short leaves the count wrong
            values = " ".join(body).split()
            complete = (step is not None and count is not None and len(body) == count
                        and len(values) == count * len(columns))
            if not complete:
                warnings.warn(f"{source}: frame at step {step} is truncated ({len(body)} of "
                              f"{count} rows complete); skipped", TruncatedFrame, stacklevel=3)
            else:
                data = np.array(values, dtype=float).reshape(len(body), len(columns))
                yield Frame(step, columns, data, box)  # type: ignore[arg-type]
            step = count = None
    if step is not None:
        warnings.warn(f"{source}: frame at step {step} has no data section; skipped",
                      TruncatedFrame, stacklevel=3)


def read_frames(path: Path | str) -> Iterator[Frame]:
    """Frames of a `dump custom` file, read lazily one at a time."""
    path = Path(path)
    with open(path) as fh:
        yield from _frames(fh, "ATOMS", str(path))


def frames_from_text(text: str, source: str = "<text>") -> Iterator[Frame]:
    return _frames(io.StringIO(text), "ATOMS", source)


def _table(columns: list[str], data: np.ndarray, steps: np.ndarray) -> pd.DataFrame:
    names = [ATOM_COLUMNS.get(c, c) for c in columns]
    df = pd.DataFrame(data, columns=names)
    for c in INT_COLUMNS:
        if c in df:
            df[c] = df[c].astype(np.int64)
    df.insert(0, "step", steps.astype(np.int64))
    return df


def frame_table(frame: Frame) -> pd.DataFrame:
    """One frame as a DataFrame with contract column names and a `step` column."""
    return _table(frame.columns, frame.data, np.full(len(frame.data), frame.step))


def frames_table(frames: Iterator[Frame]) -> pd.DataFrame:
    """All frames in one table (columns may differ between frames; missing values are NaN).

    Consecutive frames with the same columns are stacked into one array first: one DataFrame
    per run of frames, not per frame (that was most of the parse time of a short run)."""
    tables: list[pd.DataFrame] = []
    columns: list[str] | None = None
    block: list[Frame] = []

    def flush() -> None:
        if block:
            steps = np.concatenate([np.full(len(f.data), f.step) for f in block])
            tables.append(_table(block[0].columns, np.vstack([f.data for f in block]), steps))
            block.clear()

    for frame in frames:
        if frame.columns != columns:
            flush()
            columns = frame.columns
        block.append(frame)
    flush()
    if not tables:
        return pd.DataFrame(columns=["step"])
    return pd.concat(tables, ignore_index=True) if len(tables) > 1 else tables[0]


def read_dump(path: Path | str) -> pd.DataFrame:
    return frames_table(read_frames(path))


def local_table(lines: Iterator[str], source: str) -> pd.DataFrame:
    """`dump local` (e.g. compute pair/gran/local) rows; columns from `ITEM: ENTRIES`."""
    tables = []
    for f in _frames(lines, "ENTRIES", source):
        df = pd.DataFrame(f.data, columns=f.columns)
        df.insert(0, "step", np.int64(f.step))
        tables.append(df)
    if not tables:
        return pd.DataFrame(columns=["step"])
    return pd.concat(tables, ignore_index=True)


def read_local(path: Path | str) -> pd.DataFrame:
    path = Path(path)
    with open(path) as fh:
        return local_table(fh, str(path))


def local_from_text(text: str, source: str = "<text>") -> pd.DataFrame:
    return local_table(io.StringIO(text), source)

"""The results store of a study directory.

Each finished run (ok or failed) is one record `records/<run id>.json`, written to a temporary
file and renamed, so a study killed at any moment (kill -9 included) leaves only whole records:
nothing finished is lost, nothing half-written looks finished. `study.h5` (h5py) holds the same
records as one table per kind plus provenance; it is rebuilt from the records, again through a
temporary file and a rename, so it is always readable.

A run id is a hash of the engine, its version and the fully resolved parameters.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pandas as pd

from granbench import __version__
from granbench.errors import InputError


def run_id(kind: str, engine: str, version: str, params: dict[str, Any]) -> str:
    blob = json.dumps({"kind": kind, "engine": engine, "version": version, "params": params},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


class Store:
    def __init__(self, root: Path):
        self.root = Path(root)
        self.records_dir = self.root / "records"

    def has(self, rid: str) -> bool:
        return (self.records_dir / f"{rid}.json").exists()

    def get(self, rid: str) -> dict[str, Any] | None:
        try:
            return json.loads((self.records_dir / f"{rid}.json").read_text())
        except FileNotFoundError:
            return None

    def put(self, record: dict[str, Any]) -> None:
        self.records_dir.mkdir(parents=True, exist_ok=True)
        record = {**record, "granbench_version": __version__}
        final = self.records_dir / f"{record['id']}.json"
        tmp = final.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(json.dumps(record, indent=1, default=str))
        os.replace(tmp, final)

    def records(self) -> list[dict[str, Any]]:
        if not self.records_dir.is_dir():
            return []
        return [json.loads(p.read_text()) for p in sorted(self.records_dir.glob("*.json"))]

    def table(self, kind: str) -> pd.DataFrame:
        rows = []
        for r in self.records():
            if r["kind"] != kind:
                continue
            rows.append({"id": r["id"], "status": r["status"], "engine": r["engine"],
                         "engine_version": r["engine_version"], "seed": r["params"]["seed"],
                         "wall_s": r["wall_s"], **r.get("point", {}), **r.get("summary", {})})
        return pd.DataFrame(rows)

    def write_h5(self) -> Path:
        """study.h5: one group per kind with a column per field, plus the records' JSON."""
        final = self.root / "study.h5"
        tmp = final.with_suffix(f".tmp{os.getpid()}")
        records = self.records()
        with h5py.File(tmp, "w") as h5:
            h5.attrs["granbench_version"] = __version__
            for kind in sorted({r["kind"] for r in records}):
                g = h5.create_group(kind)
                for col, values in self.table(kind).items():
                    arr = values.to_numpy()
                    if arr.dtype == object:
                        arr = np.asarray([json.dumps(v, default=str) if not isinstance(v, str)
                                          else v for v in arr], dtype=h5py.string_dtype())
                    g.create_dataset(col, data=arr)
            h5.create_dataset("records", data=np.asarray(
                [json.dumps(r, default=str) for r in records], dtype=h5py.string_dtype()))
        os.replace(tmp, final)
        return final

    @contextmanager
    def lock(self) -> Iterator[None]:
        """One `granbench run` per directory: a second one is refused, not interleaved."""
        self.root.mkdir(parents=True, exist_ok=True)
        fh = open(self.root / ".lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            raise InputError("--out", f"{self.root} is in use by another granbench run "
                             "(locked); wait for it or choose another directory") from None
        try:
            fh.write(str(os.getpid()))
            fh.flush()
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()

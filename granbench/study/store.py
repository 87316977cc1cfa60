"""The results store of a study directory.

Each finished run (ok or failed) is one record `records/<run id>.json`, written to a temporary
file and renamed, so a study killed at any moment (kill -9 included) leaves only whole records:
nothing finished is lost, nothing half-written looks finished. `study.h5` (h5py) holds the same
records as one table per kind plus provenance; it is rebuilt from the records, again through a
temporary file and a rename, so it is always readable.

`index.tsv` lets `granbench status` count 10^5 runs without reading 10^5 JSON files: one line
`id kind engine status inode size` is appended after each record is renamed into place. The records
stay the truth; the index is only a cache of them, checked against a directory listing: a
record whose inode or size has no matching line (killed between the rename and the append, a
retried run, or a record damaged in place) is read from its JSON, and a line whose record is
gone counts for nothing. `granbench run` rewrites the index from the records whenever the two
disagree.

Every file is written through a temporary file that is fsynced before the rename (and the
directory after it), so that a power cut cannot leave a renamed but empty record. A record that
is damaged all the same (0 bytes, torn, not a record) is never fatal: `granbench run` moves it
to records/quarantine/ and runs it again; `status`, `report` and `export` pass over it.

A run id is a hash of the engine, its version and the fully resolved parameters.

`records.jsonl.gz` is the packed form of the records (`granbench pack`): one JSON line per
record, what a study commits under data/<study>/. Packed records count as stored everywhere
(status, report, export, findings, and `run`, which skips them); a loose record of the same id
wins over a packed one.
"""

from __future__ import annotations

import contextlib
import fcntl
import gzip
import hashlib
import json
import math
import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from granbench import __version__
from granbench.errors import InputError

if TYPE_CHECKING:  # pandas and h5py are imported where used: `status` must start fast
    import pandas as pd

INDEX = "index.tsv"
PACKED = "records.jsonl.gz"
QUARANTINE = "quarantine"
RECORD_KEYS = ("id", "kind", "engine", "status")


def atomic_write(path: Path, data: bytes) -> int:
    """Write `data` to `path` via a fsynced temporary file and a rename; returns the inode.
    The temporary file is removed when the write fails (e.g. the disk is full)."""
    tmp = path.with_name(f"{path.name}.tmp{os.getpid()}-{threading.get_ident()}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
            inode = os.fstat(fh.fileno()).st_ino
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(path.parent)
    return inode


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot fsync a directory: the rename still stands
        pass
    finally:
        os.close(fd)


def parse_record(text: str) -> dict[str, Any] | None:
    """The record in `text`, or None when it is damaged (empty, torn, not a record)."""
    try:
        r = json.loads(text)
    except ValueError:
        return None
    if not isinstance(r, dict) or not all(isinstance(r.get(k), str) for k in RECORD_KEYS):
        return None
    return r


def run_id(kind: str, engine: str, version: str, params: dict[str, Any]) -> str:
    blob = json.dumps({"kind": kind, "engine": engine, "version": version, "params": params},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


class Entry(NamedTuple):
    """What status needs of one record (a tuple: 10^5 of them are built per status)."""

    kind: str
    engine: str
    status: str
    inode: str  # of the record file, as the directory listing gives it
    size: str = ""  # bytes of the record file ("" in indexes written before it was kept)


def _line(rid: str, e: Entry) -> str:
    return f"{rid}\t{e.kind}\t{e.engine}\t{e.status}\t{e.inode}\t{e.size}\n"


class Store:
    def has(self, rid: str) -> bool:
        return (self.records_dir / f"{rid}.json").exists() or rid in self.packed()

    def __init__(self, root: Path, repair: bool = False):
        """`repair`: move damaged records to records/quarantine/ (with the lock held, as
        `granbench run` does); otherwise they are only passed over."""
        self.root = Path(root)
        self.records_dir = self.root / "records"
        self.index_path = self.root / INDEX
        self.repair = repair
        self.damaged: list[Path] = []  # damaged records met (and quarantined when repairing)
        self.packed_path = self.root / PACKED
        self._packed: dict[str, dict[str, Any]] | None = None

    def packed(self) -> dict[str, dict[str, Any]]:
        """The packed records by id (read once per Store)."""
        if self._packed is None:
            self._packed = {}
            if self.packed_path.exists():
                with gzip.open(self.packed_path, "rt") as fh:
                    for line in fh:
                        r = parse_record(line) if line.strip() else None
                        if r is not None:
                            self._packed[r["id"]] = r
        return self._packed

    def pack(self) -> tuple[Path, int]:
        """Fold the loose records into records.jsonl.gz (sorted by id, written atomically) and
        remove them and the index: the compact form a study commits. Returns the path and the
        number of records it holds."""
        merged = dict(self.packed())
        loose = sorted(self.records_dir.glob("*.json")) if self.records_dir.is_dir() else []
        for path in loose:
            r = self._load(path)
            if r is not None:
                merged[r["id"]] = r
        text = "".join(json.dumps(merged[rid], sort_keys=True, default=str) + "\n"
                       for rid in sorted(merged))
        atomic_write(self.packed_path, gzip.compress(text.encode(), mtime=0))
        for path in loose:
            path.unlink()
        self.index_path.unlink(missing_ok=True)
        self._packed = merged
        return self.packed_path, len(merged)

    def _load(self, path: Path) -> dict[str, Any] | None:
        """The record at path; None when absent or damaged."""
        try:
            text = path.read_text(errors="replace")
        except FileNotFoundError:
            return None
        r = parse_record(text)
        if r is None:
            self._damaged(path)
        return r

    def _damaged(self, path: Path) -> None:
        if path in self.damaged:
            return
        self.damaged.append(path)
        if not self.repair:
            return
        qdir = self.records_dir / QUARANTINE
        qdir.mkdir(exist_ok=True)
        os.replace(path, qdir / f"{path.name}.{time.strftime('%Y%m%dT%H%M%S')}")

    def get(self, rid: str) -> dict[str, Any] | None:
        r = self._load(self.records_dir / f"{rid}.json")
        return r if r is not None else self.packed().get(rid)

    def write_text(self, name: str, text: str) -> Path:
        """A file of the study directory (e.g. study.json), written atomically."""
        self.root.mkdir(parents=True, exist_ok=True)
        atomic_write(self.root / name, text.encode())
        return self.root / name

    def put(self, record: dict[str, Any]) -> None:
        self.records_dir.mkdir(parents=True, exist_ok=True)
        record = {**record, "granbench_version": __version__}
        final = self.records_dir / f"{record['id']}.json"
        data = json.dumps(record, indent=1, default=str).encode()
        inode = str(atomic_write(final, data))
        self._append(_line(record["id"], Entry(record["kind"], record["engine"],
                                               record["status"], inode, str(len(data)))))

    def _append(self, text: str) -> None:
        # one write() on an O_APPEND file: a line is either whole or absent
        fd = os.open(self.index_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, text.encode())
        finally:
            os.close(fd)

    # --- fast counting ----------------------------------------------------------------------
    def _read_index(self) -> tuple[dict[str, Entry], int]:
        """Last line per id wins (a retried run appends a new one); malformed lines (a torn
        tail) are skipped. Returns the entries and the number of lines read."""
        entries: dict[str, Entry] = {}
        try:
            text = self.index_path.read_text()
        except FileNotFoundError:
            return entries, 0
        lines = text.split("\n")
        lines.pop()  # the part after the last newline: empty, or a line never finished
        for line in lines:
            rid, *rest = line.split("\t")
            if len(rest) in (4, 5) and rest[3].isdigit():
                entries[rid] = Entry._make(rest)
        return entries, len(lines)

    def entries(self) -> tuple[dict[str, Entry], bool]:
        """Every record's kind, engine and status, from the index where it matches the records
        directory, else from the record itself. Also says whether the index needs rewriting."""
        indexed, n_lines = self._read_index()
        out: dict[str, Entry] = {}
        if self.records_dir.is_dir():
            with os.scandir(self.records_dir) as it:
                for de in it:
                    if not de.name.endswith(".json"):
                        continue
                    rid, inode = de.name[:-5], str(de.inode())
                    try:
                        size = str(de.stat().st_size)
                    except FileNotFoundError:
                        continue
                    e = indexed.get(rid)
                    if e is None or e.inode != inode or e.size != size:
                        r = self._load(Path(de.path))
                        if r is None:  # removed since the listing, or damaged
                            continue
                        e = Entry(r["kind"], r["engine"], r["status"], inode, size)
                    out[rid] = e
        loose = dict(out)
        for rid, r in self.packed().items():
            out.setdefault(rid, Entry(r["kind"], r["engine"], r["status"], "packed"))
        return out, loose != indexed or n_lines != len(indexed)

    def reconcile_index(self) -> bool:
        """Rewrite the index from the records when they disagree (call with the lock held).
        Returns whether it was rewritten."""
        entries, stale = self.entries()
        if not stale:
            return False
        atomic_write(self.index_path,
                     "".join(_line(rid, e) for rid, e in sorted(entries.items())
                             if e.inode != "packed").encode())
        return True

    def counts(self, engine: str | None = None) -> dict[str, int]:
        """{"ok": n, "failed": m} over every record (of one engine if given)."""
        c = {"ok": 0, "failed": 0}
        for e in self.entries()[0].values():
            if engine is None or e.engine == engine:
                c["ok" if e.status == "ok" else "failed"] += 1
        return c

    # --- full records -----------------------------------------------------------------------
    def records(self) -> list[dict[str, Any]]:
        out = dict(self.packed())
        if self.records_dir.is_dir():
            for p in sorted(self.records_dir.glob("*.json")):
                r = self._load(p)
                if r is not None:
                    out[r["id"]] = r
        return [out[rid] for rid in sorted(out)]

    def table(self, kind: str) -> pd.DataFrame:
        import pandas as pd

        rows = []
        for r in self.records():
            if r["kind"] != kind:
                continue
            rows.append({"id": r["id"], "status": r["status"], "engine": r["engine"],
                         "engine_version": r["engine_version"], "seed": r["params"]["seed"],
                         "wall_s": r["wall_s"], "cpu_s": r.get("cpu_s", math.nan),
                         **r.get("point", {}), **r.get("summary", {})})
        return pd.DataFrame(rows)

    def write_h5(self) -> Path:
        """study.h5: one group per kind with a column per field, plus the records' JSON."""
        import h5py
        import numpy as np

        final = self.root / "study.h5"
        tmp = final.with_name(f"study.h5.tmp{os.getpid()}")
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
            h5.flush()
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, final)
        _fsync_dir(self.root)
        return final

    @contextmanager
    def repairing(self) -> Iterator[None]:
        """Quarantine damaged records while this (the lock holder) runs."""
        self.repair = True
        try:
            yield
        finally:
            self.repair = False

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

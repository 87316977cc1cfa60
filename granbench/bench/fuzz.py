"""Fuzzed study files: a valid study mutated by a seeded generator, each file then given to
`granbench run --dry-run` in this process. A traceback is any exception that escapes the
command line's main; every refusal must be one line naming the file.

Mutations: the listed hostile cases (non-UTF-8 bytes, `[[study]]`, `study = 5`, quoted numbers
and booleans, `name`/`out` of the wrong type, a key both fixed and swept, a grid value twice,
10^5 and 10^7 grid points, a `$` in the name), values of every TOML type put at random keys,
and raw byte damage (flips, truncation, insertion).
"""

from __future__ import annotations

import contextlib
import io
import random
import traceback
from dataclasses import dataclass
from pathlib import Path

from granbench.bench.harness import TINY_SLIDER_FIXED

BASE = """[study]
name = "fuzz"
scene = "slider"
engine = "reference"
repeats = 2
theta_a = 28.0
out = "OUT"

""" + TINY_SLIDER_FIXED + """
[grid]
delta_theta_deg = [3.0, 4.0]
p_star = [0.2, 5.0]
"""

# each must be refused; (old, new) replaced in BASE, or new text appended when old is ""
LISTED: list[tuple[str, str, str]] = [
    ("non-utf8", 'name = "fuzz"', 'name = "fu\xffzz"'),
    ("array-of-study", "[study]", "[[study]]"),
    ("study-is-number", "[study]", "study = 5\n[x]"),
    ("quoted-number", "young_pa = 5.0e6", 'young_pa = "5e6"'),
    ("quoted-bool", "max_time_s = 0.3", 'max_time_s = 0.3\nglued = "yes"'),
    ("name-number", 'name = "fuzz"', "name = 5"),
    ("name-dollar", 'name = "fuzz"', 'name = "a $x$ study"'),
    ("out-number", 'out = "OUT"', "out = -1"),
    ("out-table", 'out = "OUT"', "out = {a = 1}"),
    ("fixed-and-grid", "young_pa = 5.0e6", "young_pa = 5.0e6\np_star = 1.0"),
    ("duplicate-grid-value", "p_star = [0.2, 5.0]", "p_star = [0.2, 5.0, 0.2]"),
    ("duplicate-int-float", "p_star = [0.2, 5.0]", "p_star = [5, 5.0]"),
    ("grid-1e5", "p_star = [0.2, 5.0]", "p_star = [{}]".format(
        ", ".join(f"{0.1 + i * 1e-4:.4f}" for i in range(50_000)))),
    ("grid-1e7", "delta_theta_deg = [3.0, 4.0]\np_star = [0.2, 5.0]",
     "delta_theta_deg = [{}]\np_star = [{}]".format(
         ", ".join(f"{1 + i * 1e-3:.3f}" for i in range(3000)),
         ", ".join(f"{0.1 + i * 1e-3:.3f}" for i in range(3400)))),
    ("grid-nested", "p_star = [0.2, 5.0]", "p_star = [[0.2], [5.0]]"),
    ("grid-table", "p_star = [0.2, 5.0]", "p_star = {a = 0.2}"),
    ("fixed-is-array", "[fixed]", "fixed = [1]\n[fixedx]"),
    ("engine-list", 'engine = "reference"', "engine = [1]"),
    ("engines-nested", 'engine = "reference"', "engines = [[1]]"),
    ("scene-number", 'scene = "slider"', "scene = 3"),
    ("repeats-float", "repeats = 2", "repeats = 2.5"),
    ("theta-string", "theta_a = 28.0", 'theta_a = "28"'),
    ("theta-nan", "theta_a = 28.0", "theta_a = nan"),
    ("young-inf", "young_pa = 5.0e6", "young_pa = inf"),
    ("tilt-string", "", '\n[tilt]\nrate_deg_s = "20"\n'),
    ("tilt-array", "", "\n[[tilt]]\nrate_deg_s = 20.0\n"),
    ("date-value", "young_pa = 5.0e6", "young_pa = 1979-05-27"),
]

VALUES = ["12.0", "[2.0, 5.0]", "[0.5]", '"ok_name"', "4", '"slider"', '"drag"', '"x"',
          '""', '"5e6"', '"yes"', "true", "false", "0", "-1", "1e308", "-1e308", "inf",
          "-inf", "nan", "1.5", "[]", "[1, 2]", '["a"]', "[[1]]", "{}", "{a = 1}",
          "1979-05-27", "07:32:00", '"$x$"', '"../../etc"', '"a\\u0000b"', "999999999999",
          "[1, 1]", "[true, false]", '"\\n"']
KEYS = ["study.name", "study.scene", "study.engine", "study.engines", "study.repeats",
        "study.theta_a", "study.out", "study.nprocs", "study.colour", "fixed.young_pa",
        "fixed.glued", "fixed.length_d", "fixed.seed", "fixed.p_star", "grid.p_star",
        "grid.delta_theta_deg", "grid.glued", "grid.young_pa", "tilt.rate_deg_s",
        "tilt.length_d", "other.x"]


@dataclass
class Outcome:
    name: str
    code: int | None  # None: an exception escaped
    stderr: str
    traceback: str = ""

    @property
    def one_line(self) -> bool:
        return len(self.stderr.strip().splitlines()) <= 1


def _set_key(text: str, key: str, value: str) -> str:
    table, name = key.split(".")
    lines = text.splitlines()
    out, current, done = [], "", False
    for line in lines:
        s = line.strip()
        if s.startswith("[") and s.endswith("]"):
            if current == table and not done:
                out.append(f"{name} = {value}")
                done = True
            current = s.strip("[]")
        if current == table and s.split("=")[0].strip() == name:
            out.append(f"{name} = {value}")
            done = True
            continue
        out.append(line)
    if not done:
        if current != table:
            out.append(f"[{table}]")
        out.append(f"{name} = {value}")
    return "\n".join(out) + "\n"


def generate(n: int, seed: int, out_dir: Path) -> list[tuple[str, bytes]]:
    """The listed cases, then random mutations, n files in all: (name, bytes)."""
    rng = random.Random(seed)
    base = BASE.replace("OUT", str(out_dir))
    files: list[tuple[str, bytes]] = []
    for name, old, new in LISTED:
        text = (BASE + new if not old else BASE.replace(old, new, 1)).replace("OUT", str(out_dir))
        data = text.encode("utf-8")
        if name == "non-utf8":
            data = data.replace("\xff".encode(), b"\xff")
        files.append((name, data))
    while len(files) < n:
        kind = rng.random()
        if kind < 0.6:
            text = base
            for _ in range(rng.randint(1, 3)):
                text = _set_key(text, rng.choice(KEYS), rng.choice(VALUES))
            files.append((f"value-{len(files)}", text.encode()))
        else:
            data = bytearray(base.encode())
            for _ in range(rng.randint(1, 4)):
                i = rng.randrange(len(data))
                op = rng.random()
                if op < 0.4:
                    data[i] = rng.randrange(256)
                elif op < 0.7:
                    del data[i:i + rng.randint(1, 40)]
                else:
                    data[i:i] = bytes(rng.choice(b"[]{}=\"'\\#\n.,-0123456789eE\xc3\xff")
                                      for _ in range(rng.randint(1, 6)))
            files.append((f"bytes-{len(files)}", bytes(data)))
    return files[:n]


def try_file(name: str, path: Path, extra: list[str] | None = None) -> Outcome:
    """`granbench run PATH --dry-run` in this process, stdout discarded."""
    from granbench.cli import main

    err = io.StringIO()
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            code = main(["run", str(path), "--dry-run", *(extra or [])])
    except SystemExit as exc:  # argparse's own exit (code 2 with one line) is fine
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # noqa: BLE001 - an escaped exception is what is counted
        return Outcome(name, None, err.getvalue(), traceback.format_exc())
    return Outcome(name, code, err.getvalue())


def run(n: int, seed: int, work: Path) -> dict:
    work.mkdir(parents=True, exist_ok=True)
    outcomes = []
    for name, data in generate(n, seed, work / "out"):
        path = work / f"{name}.toml"
        path.write_bytes(data)
        outcomes.append(try_file(name, path))
    listed = {name for name, _, _ in LISTED}
    bad_listed = [o.name for o in outcomes if o.name in listed and o.code != 2]
    return {
        "n_files": len(outcomes),
        "tracebacks": sum(o.code is None for o in outcomes),
        "multi_line_errors": sum(o.code is not None and not o.one_line for o in outcomes),
        "other_exit": sum(o.code not in (None, 0, 2) for o in outcomes),
        "refused": sum(o.code == 2 for o in outcomes),
        "accepted": sum(o.code == 0 for o in outcomes),
        "listed_cases": len(listed),
        "listed_not_refused": bad_listed,
        "examples": [{"file": o.name, "code": o.code, "stderr": o.stderr.strip()[:200],
                      "traceback": o.traceback[-600:]}
                     for o in outcomes if o.code is None or not o.one_line][:10],
    }

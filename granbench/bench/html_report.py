"""`granbench bench report`: one HTML page over every benchmark result in a directory, with a
CSV per section table and the PNGs it links (relative links: the directory is the report).

build(results_dir, out_dir) reads the known files of bench/results/ that are present; a
missing one becomes a line saying which command writes it, a malformed one an InputError
naming the file (one line, no traceback). Every number on the page is read from a file, and
each section names its file and the command that reproduces it."""

from __future__ import annotations

import html
import json
import math
import numbers
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pandas as pd

from granbench import html_page
from granbench.bench import report_figures as figs
from granbench.bench import report_tables as tabs
from granbench.bench.accuracy import WALL_TIE
from granbench.bench.report import plot
from granbench.errors import InputError

SB = "python -m granbench.bench.scene_bench"
COMMANDS = {
    "stability.json": "granbench bench stability",
    "accuracy.json": "granbench bench accuracy",
    "scene_accuracy.json": "granbench bench accuracy --scene all",
    "overhead.json": "granbench bench overhead",
    "scenes.json": SB,
    "scenes_default_reference.json":
        f"{SB} --engines reference --timing-only --out bench/results/scenes_default_reference.json",
    "scenes_default_yade.json":
        f"{SB} --engines yade --timing-only --out bench/results/scenes_default_yade.json",
    "scenes_small_liggghts.json":
        f"{SB} --quick --engines liggghts --out bench/results/scenes_small_liggghts.json",
    "scenes_small_ry.json":
        f"{SB} --quick --engines reference,yade --out bench/results/scenes_small_ry.json",
}
# scene_bench.py's own default names for --quick and --scenes, read when present
EXTRA_SCENES = {"scenes_quick.json": f"{SB} --quick",
                "scenes_default_extra.json": f"{SB} --scenes drag,point-load"}
CSVS = ("headline.csv", "stability_summary.csv", "accuracy_summary.csv",
        "scene_accuracy_summary.csv", "scene_times.csv", "overhead.csv")
SCENE_FIGURE = "scene_accuracy_pareto.png"  # not scene_accuracy.png: that one is the bench's
KNOB_HEADERS = {"reference_value": "ref. value", "reference_sem": "ref. SE",
                "cheapest_value": "cheapest", "cheapest_wall_s": "its wall [s]",
                "default_wall_s": "default's wall [s]",
                "default_cost_ratio": "default / cheapest cost",
                "meets_target": "meets 1.5x", "pareto_values": "Pareto values"}


def esc(value: Any) -> str:
    return html.escape(str(value))


def cell(v: Any) -> str:
    """A table cell's text: 4 significant digits, integers whole, missing values empty."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, bool) or type(v).__name__ == "bool_":
        return "yes" if v else "no"
    if isinstance(v, numbers.Integral):
        return str(v)
    if isinstance(v, numbers.Real):
        a = abs(float(v))
        if a == 0 or 1e-3 <= a < 1e4:
            return f"{v:.4g}"
        return f"{v:.0f}" if 1e4 <= a < 1e9 else f"{v:.2e}"
    return str(v)


def table(df: pd.DataFrame) -> str:
    head = "".join(f"<th>{esc(c)}</th>" for c in df.columns)
    body = []
    for row in df.itertuples(index=False):
        tds = (f'<td{" class=n" if isinstance(v, numbers.Number) else ""}>{esc(cell(v))}</td>'
               for v in row)
        body.append("<tr>" + "".join(tds) + "</tr>")
    return f'<div class="wide"><table><tr>{head}</tr>{"".join(body)}</table></div>'


def load(path: Path) -> dict[str, Any] | None:
    """The JSON document, None when the file is missing, InputError when it is not readable."""
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError("results", f"{path}: not readable as JSON ({one_line(exc)})") from None
    if not isinstance(doc, dict):
        raise InputError("results", f"{path}: expected a JSON object, got "
                         f"{type(doc).__name__}")
    return doc


def one_line(exc: BaseException) -> str:
    return " ".join(f"{type(exc).__name__}: {exc}".split())


@contextmanager
def reading(path: Path) -> Iterator[None]:
    """A file whose keys or values are not what its benchmark writes: one line naming it."""
    try:
        yield
    except (KeyError, TypeError, ValueError, IndexError, AttributeError,
            ZeroDivisionError) as exc:
        raise InputError("results", f"{path}: unexpected content, not as the benchmark "
                         f"writes it ({one_line(exc)})") from None


class Page:
    """Collects sections, the CSVs and PNGs they write and the files they read."""

    def __init__(self, results: Path, out: Path):
        self.results, self.out = results, out
        self.written: list[Path] = []
        self.sources: list[tuple[str, str, str]] = []  # file, configuration, command

    def doc(self, name: str, command: str) -> dict[str, Any] | None:
        doc = load(self.results / name)
        if doc is not None:
            self.sources.append((name, str(doc.get("configuration", doc.get("sizes", ""))),
                                 command))
        return doc

    def source(self, name: str, command: str) -> str:
        path = self.results / name
        when = datetime.fromtimestamp(path.stat().st_mtime, UTC).strftime("%Y-%m-%d %H:%M UTC")
        return (f'<p class="src">From <code>{esc(name)}</code> (written {when}); reproduce '
                f"with <code>{esc(command)}</code>.</p>")

    def missing(self, name: str, command: str) -> str:
        return (f'<p class="missing"><code>{esc(name)}</code>: not run yet; '
                f"<code>{esc(command)}</code> writes it.</p>")

    def csv(self, name: str, df: pd.DataFrame) -> str:
        path = self.out / name
        df.to_csv(path, index=False)
        self.written.append(path)
        return f'<p class="src">Table: <a href="{esc(name)}">{esc(name)}</a>.</p>'

    def png(self, name: str, alt: str, src: Path | None = None, draw: Any = None) -> str:
        """src copied in when it exists (and is not the target itself), else draw(path)."""
        dst = self.out / name
        if src is not None and src.exists():
            if src.resolve() != dst.resolve():
                shutil.copyfile(src, dst)
                self.written.append(dst)
        elif draw is not None:
            draw(dst)
            self.written.append(dst)
        else:
            return ""
        return f'<p><img src="{esc(name)}" alt="{esc(alt)}"></p>'


def stability_section(p: Page, headline: list[dict[str, Any]]) -> str:
    name = "stability.json"
    doc = p.doc(name, COMMANDS[name])
    if doc is None:
        return p.missing(name, COMMANDS[name])
    with reading(p.results / name):
        tables = tabs.stability_tables(doc)
        headline += tabs.stability_headline(doc, name)
        body = [p.source(name, COMMANDS[name]),
                f"<p>Configuration {esc(doc.get('configuration'))}; "
                f"{len(doc.get('suspect_runs', []))} suspect runs (ok but not trustworthy); "
                f"{esc(cell(doc.get('wall_s')))} s in all. dt_R: Rayleigh step of the "
                "smallest grain; t_c: Hertz contact time.</p>"]
        for part, t in tables.items():
            body.append(f"<h3>{esc(part)}</h3>{table(t)}")
        if tables:
            body.append(p.csv("stability_summary.csv", tabs.stability_long(tables)))
        # the bench's own figure, redrawn only when the PNG is gone
        body.append(p.png("stability.png", "numerical stability", p.results / "stability.png",
                          lambda path: plot(path, doc)))
    return "".join(body)


def accuracy_section(p: Page) -> str:
    name = "accuracy.json"
    doc = p.doc(name, COMMANDS[name])
    if doc is None:
        return p.missing(name, COMMANDS[name])
    with reading(p.results / name):
        t = tabs.accuracy_table(doc)
        return (p.source(name, COMMANDS[name])
                + f"<p>Configuration {esc(doc.get('configuration'))}, target "
                f"{esc(cell(100 * doc['target']))} % relative error, {len(doc['rows'])} runs. "
                "Cheapest: among the dt / t_c that reach the target, the coarsest whose wall "
                f"time is within {esc(cell(100 * WALL_TIE))} % of the least (launch noise); "
                "coarsest: the largest such dt / t_c.</p>" + table(t)
                + p.csv("accuracy_summary.csv", t)
                + p.png("accuracy.png", "contact-level error vs wall time",
                        p.results / "accuracy.png", lambda path: figs.accuracy_figure(doc, path)))


def _engines(doc: dict[str, Any]) -> str:
    return ", ".join(f"{k} {v}" for k, v in (doc.get("engines") or {}).items())


def _per_value(points: pd.DataFrame) -> pd.DataFrame:
    """The per-value table without the knob-level columns that repeat on each of its rows in
    the CSV (on the page they stand in the per-knob table above)."""
    return points[[c for c in points.columns if c not in
                   ("reference_value", "rule", "default_cost_ratio", "meets_target")]]


def scene_accuracy_section(p: Page) -> str:
    return _scene_accuracy_main(p) + _scene_accuracy_partial(p)


def _scene_accuracy_partial(p: Page) -> str:
    """Sweeps of a few knobs written to results/scene_accuracy_*/ (`--knob ... --out`): their
    per-knob and per-value tables, after the main sweep."""
    body = []
    for path in sorted(p.results.glob("scene_accuracy_*/scene_accuracy.json")):
        name = str(path.relative_to(p.results))
        command = (f"granbench bench accuracy --scene ... --knob ... --out "
                   f"bench/results/{path.parent.name}")
        doc = p.doc(name, command)
        if doc is None:
            continue
        with reading(path):
            knobs, points = tabs.scene_accuracy_tables(doc)
            body.append(f"<h3>{esc(name)}</h3>" + p.source(name, command)
                        + f"<p>{esc(doc.get('seeds'))} seeds, engines {esc(_engines(doc))}.</p>"
                        + (table(knobs.rename(columns=KNOB_HEADERS)) + table(_per_value(points))
                           if len(knobs) else "<p>No knobs in the summary.</p>"))
    return "".join(body)


def _scene_accuracy_main(p: Page) -> str:
    name = "scene_accuracy.json"
    doc = p.doc(name, COMMANDS[name])
    if doc is None:
        return p.missing(name, COMMANDS[name])
    with reading(p.results / name):
        knobs, points = tabs.scene_accuracy_tables(doc)
        engines = _engines(doc)
        cost = doc.get("cost_target", tabs.COST_TARGET)
        setup = {k: doc[k] for k in ("base", "bed") if k in doc}
        intro = (f"<p>Configuration {esc(doc.get('configuration'))}, {esc(doc.get('seeds'))} "
                 f"seeds, engines {esc(engines)}; target {esc(cell(100 * doc['target']))} % "
                 f"relative error, the default at most {esc(cell(cost))}x the cheapest good "
                 "value's cost. Load average before "
                 f"{esc(tabs._load(doc.get('load_before')))}, after "
                 f"{esc(tabs._load(doc.get('load_after')))}; {esc(cell(doc.get('wall_s')))} s "
                 "in all. Errors are relative to the reference value; resolution: 2 standard "
                 "errors; bound: |error| + 2 standard errors. Rule 1pct: the cheapest value "
                 "shown within 1 %; best_reachable: no value resolves 1 %, the cheapest value "
                 "shown within the best bound any value reaches (best_bound)."
                 "</p><details><summary>"
                 "Benchmark set-up</summary><pre>"
                 f"{esc(json.dumps(setup, indent=1))}</pre></details>")
        if not len(knobs):
            return p.source(name, COMMANDS[name]) + intro + "<p>No knobs in the summary.</p>"
        return (p.source(name, COMMANDS[name]) + intro + "<h3>Per knob</h3>"
                + table(knobs.rename(columns=KNOB_HEADERS))
                + "<h3>Per knob value</h3>" + table(_per_value(points))
                + p.csv("scene_accuracy_summary.csv", points)
                + p.png(SCENE_FIGURE, "scene-level relative error vs wall time",
                        draw=lambda path: figs.scene_accuracy_figure(doc, path)))


def scene_times_section(p: Page, headline: list[dict[str, Any]]) -> str:
    rows: list[dict[str, Any]] = []
    body: list[str] = []
    seen: dict[str, str] = {}  # entry as JSON -> the file it was first read from
    loads: dict[str, str] = {}  # load_before as JSON -> the first file with it
    for name in [*list(COMMANDS)[4:], *EXTRA_SCENES]:
        command = COMMANDS.get(name) or EXTRA_SCENES[name]
        doc = p.doc(name, command)
        if doc is None:
            if name in COMMANDS:
                body.append(p.missing(name, command))
            continue
        with reading(p.results / name):
            body.append(f"<h3>{esc(name)}: {esc(tabs.size_label(doc))}</h3>"
                        + p.source(name, command) + "<p>Load average (1 / 5 / 15 min) before "
                        f"{esc(tabs._load(doc.get('load_before')))}, after "
                        f"{esc(tabs._load(doc.get('load_after', doc.get('load_now'))))}.</p>")
            new = 0
            for key, entry in doc["engines"].items():
                if not isinstance(entry, dict):
                    raise TypeError(f"engines.{key} is not an object")
                # scene_bench.py --quick writes scenes_quick.json; a copy renamed to
                # scenes_small_*.json must not count twice
                text = json.dumps(entry, sort_keys=True)
                if text in seen:
                    body.append(f"<p>{esc(key)}: the same measurement as in "
                                f"{esc(seen[text])}; not repeated.</p>")
                    continue
                seen[text], new = name, new + 1
                steps = tabs.scene_time_rows(doc, entry, name)
                rows += steps
                headline += tabs.skip_headline(doc, entry, name)
                if nvo := entry.get("naive_vs_optimised"):
                    headline += tabs.naive_headline(nvo, key, name)
                body.append(f"<h4>{esc(key)} ({esc(entry.get('version'))})</h4>" + table(
                    pd.DataFrame(steps)[["step", "wall_s", "outcome"]].rename(
                        columns={"wall_s": "wall [s]"})))
            if nvo := doc.get("naive_vs_optimised"):  # granbench/bench/naive_slider.py, one engine
                only = list(doc["engines"]) if len(doc["engines"]) == 1 else [""]
                headline += tabs.naive_headline(nvo, only[0], name)
            lb = json.dumps(doc.get("load_before"))
            if new and doc.get("load_before") and lb in loads:
                body.append(f"<p>{esc(name)} and {esc(loads[lb])} have the same load average "
                            "at their start: they ran at the same time, sharing the cores, so "
                            "their wall times include each other's load.</p>")
            if new:
                loads.setdefault(lb, name)
    if rows:
        body.append(p.csv("scene_times.csv", pd.DataFrame(rows)))
    name, command = "skips.json", "python -m granbench.bench.skips_bench"
    doc = p.doc(name, command)
    if doc is None:
        body.append(p.missing(name, command))
    else:
        with reading(p.results / name):
            skips = tabs.skips_headline(doc, name)
            headline += skips
            body.append(f"<h3>{esc(name)}: the other skips</h3>" + p.source(name, command)
                        + (table(pd.DataFrame(skips)) if skips else ""))
    return "".join(body)


def overhead_section(p: Page, headline: list[dict[str, Any]]) -> str:
    name = "overhead.json"
    doc = p.doc(name, COMMANDS[name])
    if doc is None:
        return p.missing(name, COMMANDS[name])
    with reading(p.results / name):
        t = tabs.overhead_table(doc)
        headline += tabs.overhead_headline(doc, name)
        # one column per engine: the table stays narrow however many steps are timed
        shown = t.set_index("engine").T.reset_index(names="per run")
        shown["per run"] = [label(c) for c in shown["per run"]]
        return (p.source(name, COMMANDS[name])
                + f"<p>Configuration {esc(doc.get('configuration'))}. Medians over the repeats "
                "of each step of one run through granbench (find, render, launch, classify, "
                "parse, store); bare engine: the same deck launched without granbench. Fixed "
                "cost: the steps other than launch, plus the median of launch minus bare run "
                "when positive.</p>" + table(shown) + p.csv("overhead.csv", t))


def label(column: str) -> str:
    """overhead.csv's column names as row labels: median_parse_s -> parse [s]."""
    c = column.removeprefix("median_")
    c = c[:-2] + " [s]" if c.endswith("_s") else c
    return c.replace("_pct", " %").replace("pct_", "% ").replace("_", " ")


def _shown(path: Path) -> str:
    """The results directory as a committed page may print it: relative to the working
    directory (the repository, for `make bench`), never the checkout's absolute path."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return path.name


def build(results_dir: Path, out_dir: Path) -> list[Path]:
    """Write out_dir/index.html with its CSVs and PNGs; return the files written."""
    results, out = Path(results_dir), Path(out_dir)
    if not results.is_dir():
        raise InputError("--results", f"{results} is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    for stale in (*CSVS, SCENE_FIGURE):  # ours only: a table of a file that is gone misleads
        (out / stale).unlink(missing_ok=True)
    p = Page(results, out)
    headline: list[dict[str, Any]] = []
    # computed in the headline's order (overhead, stability, skips), shown in the page's
    overhead = overhead_section(p, headline)
    sections = [("stability", "2. Numerical stability", stability_section(p, headline)),
                ("accuracy", "3. Contact-level accuracy", accuracy_section(p)),
                ("scene-accuracy", "4. Scene-level accuracy", scene_accuracy_section(p)),
                ("scene-times", "5. Scene wall times", scene_times_section(p, headline)),
                ("overhead", "6. Wrapper overhead", overhead)]
    if headline:
        head = pd.DataFrame(headline)
        top = table(head) + p.csv("headline.csv", head)
    else:
        top = "<p>No results to summarise yet.</p>"
    files = pd.DataFrame(p.sources, columns=["file", "configuration", "command"])
    toc = " &middot; ".join(f'<a href="#{a}">{esc(t)}</a>' for a, t, _ in sections)
    body = (f"<p>From {esc(_shown(results))} on "
            f"{datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}. {toc}</p>{table(files)}"
            f'<h2 id="headline">1. Headline ratios</h2><p>Each row names its file; sections '
            f"below give the details and the commands.</p>{top}"
            + "".join(f'<h2 id="{a}">{esc(t)}</h2>{b}' for a, t, b in sections))
    index = out / "index.html"
    index.write_text(html_page.page("granbench benchmarks", body))
    return [index, *p.written]

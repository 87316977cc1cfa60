"""The HTML reports open in a real browser (headless Chromium): no console messages or page
errors, every inlined figure decodes, and the page renders something that is not blank."""

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread
from test_compare import bell, synthetic_study

from granbench.study.compare import write_compare
from granbench.study.report import write_report

INSTALL = "apt-get install -y --no-install-recommends chromium"
# appended to a copy of the page: once everything has loaded, the result of decoding every
# image lands in the DOM that --dump-dom prints
PROBE = """<script>window.addEventListener("load", () => {
  const imgs = [...document.images];
  document.body.setAttribute("data-probe", JSON.stringify({
    images: imgs.length, widths: imgs.map(i => i.complete ? i.naturalWidth : -1)}));
});</script>"""


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if path := shutil.which(name):
            return path
    pytest.fail(f"headless Chromium is needed to check the HTML reports; install it: {INSTALL}")


def browse(page: Path, tmp: Path, *extra: str) -> subprocess.CompletedProcess:
    args = [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
            f"--user-data-dir={tmp / 'profile'}", "--enable-logging=stderr", "--v=0",
            "--virtual-time-budget=5000", *extra, page.as_uri()]
    return subprocess.run(args, capture_output=True, text=True, timeout=120)


def probe_page(page: Path, probe: Path, tmp: Path, *extra: str
               ) -> tuple[dict, subprocess.CompletedProcess]:
    """Open a copy of the page with PROBE appended (at `probe`) in headless Chromium; assert it
    ran without console messages and finished loading; the probe's result (images, widths) and
    the browser's run."""
    probe.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
    try:
        run = browse(probe, tmp, "--dump-dom", *extra)
    finally:
        probe.unlink()
    assert run.returncode == 0, run.stderr[-2000:]
    console = [ln for ln in run.stderr.splitlines() if ":CONSOLE" in ln]
    assert not console, "messages in the browser console:\n" + "\n".join(console)
    found = re.search(r'data-probe="([^"]*)"', run.stdout)
    assert found, "the page did not finish loading: " + run.stdout[:500]
    return json.loads(found.group(1).replace("&quot;", '"')), run


def check_page(page: Path, tmp: Path, min_images: int) -> None:
    shot = tmp / f"{page.parent.name}.png"
    result, run = probe_page(page, tmp / f"probe-{page.parent.name}.html", tmp,
                        f"--screenshot={shot}", "--window-size=1200,1600", "--hide-scrollbars")
    assert result["images"] >= min_images
    assert all(w > 100 for w in result["widths"]), f"images that did not decode: {result}"
    assert shot.exists(), run.stderr[-2000:]
    rgb = (imread(shot)[..., :3] * 255).astype(np.int32)
    colours = np.unique(rgb[..., 0] << 16 | rgb[..., 1] << 8 | rgb[..., 2])
    # a rendered report: mostly white paper, but also text and figures (many colours)
    assert rgb.std() > 10 and len(colours) > 50, (rgb.std(), len(colours))


def test_slider_report_with_two_engines_opens_cleanly(tmp_path):
    root = tmp_path / "two-engines"
    synthetic_study(root, {"liggghts": bell, "reference": bell}, packings=4)
    page = write_report(root)
    text = page.read_text()
    assert "Engine comparison" in text and "liggghts 3.8.0" in text and "reference 0.1" in text
    assert "engine time" in text and "P*<sub>s</sub>" in text and "ant" in text
    # the diagram per engine and the comparison figure
    check_page(page, tmp_path, min_images=3)


def test_compare_page_opens_cleanly(tmp_path):
    root = tmp_path / "cmp"
    synthetic_study(root, {"liggghts": bell, "yade": lambda p: 1 - bell(p)}, packings=3)
    check_page(write_compare(root), tmp_path, min_images=1)


@pytest.mark.parametrize("scene, summary", [
    ("point-load", lambda point, rng: {"p_star": float(0.3 * (1 + point["delta_theta_deg"])
                                                       * rng.lognormal(0, 0.2)),
                                       "destabilized": True}),
    ("drag", lambda point, rng: {"mu": 0.3 + 0.05 * np.log10(point["p_star"] / 0.6) ** 2
                                 + rng.normal(0, 0.01), "mu_std": 0.02}),
])
def test_scene_reports_open_cleanly(tmp_path, scene, summary):
    grid = {"delta_theta_deg": [1.0, 3.0, 6.0]} if scene == "point-load" else \
        {"p_star": [0.1, 0.3, 1.0, 3.0]}
    root = tmp_path / scene
    synthetic_study(root, {"liggghts": summary}, packings=4, scene=scene, grid=grid)
    page = write_report(root)
    assert "liggghts 3.8.0" in page.read_text()
    check_page(page, tmp_path, min_images=1)

"""The wheel carries every subpackage, the templates and the engine descriptors."""

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_every_subpackage_is_listed():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for p in (ROOT / "granbench").rglob("__init__.py")}
    assert found <= listed, f"add to pyproject packages: {sorted(found - listed)}"


@pytest.mark.slow
def test_non_editable_install_in_fresh_venv(tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)],
                   check=True)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", str(ROOT)], check=True,
                   capture_output=True)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = tmp_path / "deck"
    # run from an unrelated directory so nothing can come from the source tree
    p = subprocess.run([str(venv / "bin" / "granbench"), "render", "impact", "--engine",
                        "liggghts", "-o", str(out)], cwd=tmp_path, env=env, capture_output=True,
                       text=True)
    assert p.returncode == 0, p.stderr
    assert "pair_style" in (out / "deck.in").read_text()
    where = subprocess.run([str(py), "-c", "import granbench.resources as r; "
                            "print(r.templates_dir()); print(r.descriptors_dir())"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, check=True)
    for line in where.stdout.split():
        assert "site-packages" in line

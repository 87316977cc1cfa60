"""Where templates and engine descriptors live: inside the package when installed from a wheel
(granbench/templates, granbench/engine_descriptors), at the repository top in a source tree."""

from __future__ import annotations

from pathlib import Path

_PKG = Path(__file__).resolve().parent


def _first(*candidates: Path) -> Path:
    for c in candidates:
        if c.is_dir():
            return c
    raise FileNotFoundError(f"none of {', '.join(map(str, candidates))} exists")


def templates_dir() -> Path:
    return _first(_PKG / "templates", _PKG.parent / "templates")


def descriptors_dir() -> Path:
    return _first(_PKG / "engine_descriptors", _PKG.parent / "engines")
